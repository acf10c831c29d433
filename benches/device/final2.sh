#!/usr/bin/env bash
# Lead's batch 2 (session 3): GPU references for conference and dragon, then the paper suite.
LIMIT=${LIMIT:-600}
source benches/device/prelude.sh  # loaders, ../shared links, $B
REFS=/tmp/refs; mkdir -p $REFS
L=$OUT/paper_log.txt
{ nvidia-smi -L; date; } > $L 2>&1
( time $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr ) >> $L 2>&1
( time $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr ) >> $L 2>&1
( time timeout ${BENCH_LIMIT:-470} $B bench benches/suites/paper.toml --references $REFS --out /tmp/paper --quiet ) >> $L 2>&1
echo "bench rc=$?" >> $L
cd /tmp/paper 2>/dev/null && tar czf $OUT/paper.tgz summary.md results.csv results.json plots 2>/dev/null; cp summary.md $OUT/ 2>/dev/null
