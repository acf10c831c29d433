#!/usr/bin/env bash
# Session 6's first batch (~9 min): GPU references for the Conference room and the dragon,
# then the paper's full three-scene suite (benches/suites/paper.toml, issue 7) at full size.
LIMIT=${LIMIT:-560}
source benches/device/prelude.sh  # loaders, ../shared links, $B, step, pack
REFS=/tmp/refs; mkdir -p $REFS
step ref_conference refs.txt 90 $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr
step ref_dragon refs.txt 90 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
# The bench gets what is left of the limit; a cut-off bench still leaves its finished runs.
step paper bench.txt $(( LIMIT - SECONDS > 60 ? LIMIT - SECONDS : 60 )) $B bench benches/suites/paper.toml --references $REFS --out /tmp/paper --quiet
( cd /tmp/paper 2>/dev/null && cp -r summary.md results.csv results.json plots $RES/ 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
