#!/usr/bin/env bash
# Session 6's combined batch (~8 min), for when one call is all the device gives: the GPU
# cache build and hybrid on the teapot after the GPU-resident miss lookups, the Conference
# room at 1920x1200 (a 1024-spp GPU reference, path, hybrid, heatmap), then GPU references
# for the Conference room and the dragon (4096 spp) and the paper's whole suite
# (benches/suites/paper.toml, issue 7) at full size with one repetition (two outlast a call).
LIMIT=${LIMIT:-560}
source benches/device/prelude.sh
source benches/device/session6-figures.sh
REFS=/tmp/refs; mkdir -p $REFS
step ref_conference refs.txt 90 $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr
step ref_dragon refs.txt 90 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
cp $REFS/*.json $RES/ 2>/dev/null
# The bench gets what is left of the limit; a cut-off bench keeps its finished scenes.
step paper bench.txt $(( LIMIT - SECONDS > 60 ? LIMIT - SECONDS : 60 )) $B bench benches/suites/paper.toml --repetitions 1 --references $REFS --out /tmp/paper --quiet
mkdir -p $RES/paper && ( cd /tmp/paper 2>/dev/null && cp -r summary.md results.csv results.json plots $RES/paper/ 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
