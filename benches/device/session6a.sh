#!/usr/bin/env bash
# Session 6's first batch (~7 min): GPU references for the Conference room and the dragon
# (4096 spp, in /tmp/refs for session6b.sh on the same warm machine), then the paper's
# suite (benches/suites/paper.toml, issue 7) at full size on its first two scenes; the
# dragon runs in session6b.sh (the whole suite outlasts one 10-minute call).
LIMIT=${LIMIT:-560}
source benches/device/prelude.sh  # loaders, ../shared links, $B, step, pack
REFS=/tmp/refs; mkdir -p $REFS
step ref_conference refs.txt 90 $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr
step ref_dragon refs.txt 90 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
cp $REFS/*.json $RES/ 2>/dev/null
# The bench gets what is left of the limit; a cut-off bench keeps its finished scenes.
step paper_a bench.txt $(( LIMIT - SECONDS > 60 ? LIMIT - SECONDS : 60 )) $B bench benches/suites/paper.toml --scenes cornell-teapot,conference --references $REFS --out /tmp/paper_a --quiet
mkdir -p $RES/paper_a && ( cd /tmp/paper_a 2>/dev/null && cp -r summary.md results.csv results.json plots $RES/paper_a/ 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
