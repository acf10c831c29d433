#!/usr/bin/env bash
# Session 15, second batch: why teapot-gpu-1e3.toml's runs from its 6th on are slow (session
# 15's first call: `path` 4 spp at 0.08 s, 115 Mrays/s, where alone it gets 20+; the
# three-variant diag-batches.toml is not slowed). The whole suite with the batch log and
# nvidia-smi sampling the GPU's memory, utilisation and clocks every 100 ms; then the suite
# without its `path adaptive` variant.
LIMIT=${LIMIT:-200}
source benches/device/prelude.sh
( nvidia-smi --query-gpu=timestamp,memory.used,utilization.gpu,clocks.sm,power.draw --format=csv -lms 100 > $RES/smi.csv 2>&1 ) &
SMI=$!
step t1e3_log bench.txt 90 env RAYFLOW_GPU_BATCH_LOG=1 $B bench benches/suites/teapot-gpu-1e3.toml --out /tmp/t1e3 --quiet
mkdir -p $RES/t1e3_log && ( cd /tmp/t1e3 && cp -r summary.md results.csv $RES/t1e3_log/ 2>/dev/null )
echo "=== smi mark: no adaptive starts $(date -u +%T.%N)" >> $RES/bench.txt
awk 'BEGIN{skip=0} /^\[\[variant\]\]/{buf=$0; getline; if ($0 ~ /path adaptive/) {getline; next} print buf} {print}' benches/suites/teapot-gpu-1e3.toml > benches/suites/t1e3-noadaptive.toml
grep -c variant benches/suites/t1e3-noadaptive.toml >> $RES/bench.txt
step t1e3_noadaptive bench.txt 80 env RAYFLOW_GPU_BATCH_LOG=1 $B bench benches/suites/t1e3-noadaptive.toml --out /tmp/t1e3b --quiet
mkdir -p $RES/t1e3_noadaptive && ( cd /tmp/t1e3b && cp -r summary.md results.csv $RES/t1e3_noadaptive/ 2>/dev/null )
kill $SMI; gzip -f $RES/smi.csv
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
