#!/usr/bin/env bash
# Session 6's second batch (~5 min), on the machine session6a.sh warmed: the paper suite's
# dragon (references from /tmp/refs, rendered again if the machine is a fresh one), then
# the GPU cache build and hybrid on the teapot after the GPU-resident miss lookups, and the
# Conference room at 1920x1200 (a 1024-spp GPU reference, path, hybrid, heatmap).
LIMIT=${LIMIT:-540}
source benches/device/prelude.sh
REFS=/tmp/refs; mkdir -p $REFS
[ -e $REFS/dragon_1024x768.exr ] || step ref_dragon refs.txt 90 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
step paper_b bench.txt 300 $B bench benches/suites/paper.toml --scenes dragon --references $REFS --out /tmp/paper_b --quiet
mkdir -p $RES/paper_b && ( cd /tmp/paper_b 2>/dev/null && cp -r summary.md results.csv results.json plots $RES/paper_b/ 2>/dev/null )
source benches/device/session6-figures.sh
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
