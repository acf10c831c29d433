#!/usr/bin/env bash
# Session 7's second batch (~6 min), best on the machine session7a.sh warmed (its /tmp/refs;
# a fresh machine renders them again): paper.toml's Conference room and dragon with one
# repetition, then, where the binary has it, `path` and `hybrid` on the Conference room at
# 1920x1200 with the light BVH against the power CDF.
LIMIT=${LIMIT:-540}
source benches/device/prelude.sh
REFS=/tmp/refs; mkdir -p $REFS
[ -e $REFS/conference_1000x676.exr ] || step ref_conference refs.txt 90 $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr
[ -e $REFS/dragon_1024x768.exr ] || step ref_dragon refs.txt 90 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
cp $REFS/*.json $RES/ 2>/dev/null
step paper_b bench.txt 330 $B bench benches/suites/paper.toml --scenes conference,dragon --repetitions 1 --references $REFS --out /tmp/paper_b --quiet
mkdir -p $RES/paper_b && ( cd /tmp/paper_b 2>/dev/null && cp -r summary.md results.csv results.json plots $RES/paper_b/ 2>/dev/null )
[ -n "${LIGHTS:-}" ] && source benches/device/session7-lights.sh
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
