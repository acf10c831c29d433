#!/usr/bin/env bash
# Session 7's first batch (~7.5 min): the figures list (GPU cache build with its profile and a
# gather_depth=8 diagnostic, the teapot hybrid ladder, the Conference room at 1920x1200 with
# a 2048-spp reference that comes back for the CPU figure), the cache cost/accuracy suite
# (benches/suites/teapot-gpu-cache.toml), 4096-spp references of the paper suite's
# Conference room and dragon (kept in /tmp/refs for session7b.sh on the same warm machine),
# then paper.toml's cornell-teapot with one repetition (its other scenes run in session7b.sh).
LIMIT=${LIMIT:-540}
source benches/device/prelude.sh  # loaders, ../shared links, $B, step, pack
source benches/device/session6-figures.sh
step tune bench.txt 150 $B bench benches/suites/teapot-gpu-cache.toml --out /tmp/tune --quiet
mkdir -p $RES/tune && ( cd /tmp/tune 2>/dev/null && cp -r summary.md results.csv plots $RES/tune/ 2>/dev/null )
REFS=/tmp/refs; mkdir -p $REFS
step ref_conference refs.txt 90 $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr
step ref_dragon refs.txt 90 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
cp $REFS/*.json $RES/ 2>/dev/null
# The bench gets what is left of the limit; a cut-off bench keeps its finished scenes.
step paper_a bench.txt $(( LIMIT - SECONDS > 60 ? LIMIT - SECONDS : 60 )) $B bench benches/suites/paper.toml --scenes cornell-teapot --repetitions 1 --references $REFS --out /tmp/paper_a --quiet
mkdir -p $RES/paper_a && ( cd /tmp/paper_a 2>/dev/null && cp -r summary.md results.csv results.json plots $RES/paper_a/ 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
