#!/usr/bin/env bash
# Session 13, second batch: short budgets inside one bench process ran 2-3x slower per
# batch than alone (diag-batches.toml). The same mini-suite with the binary before
# (.gpu/bin/rayflow_before: doubling batch cap, no settling between runs) and after
# (no cap; the bench waits for the GPU to free each run's buffers), with the SM clock
# logged every 10 ms; per-stage GPU times of a one-pass batch; the teapot alone at 0.1 s.
LIMIT=${LIMIT:-150}
source benches/device/prelude.sh
nvidia-smi --query-gpu=timestamp,clocks.sm,clocks.mem,power.draw,pstate --format=csv,noheader -lms 10 > $RES/clocks.txt 2>&1 &
CL=$!
export RAYFLOW_GPU_BATCH_LOG=1
for b in rayflow_before rayflow; do
  echo "=== clock mark $b $(date +%H:%M:%S.%N)" >> $RES/clocks.txt
  step diag_$b diag.txt 60 .gpu/bin/$b bench benches/device/diag-batches.toml --out /tmp/diag_$b --quiet
  grep -E "^\| .(path|hybrid)" /tmp/diag_$b/summary.md >> $RES/diag.txt
done
kill $CL
T="render cornell-teapot --size 1024x768 $R"
F=$FAST
RAYFLOW_GPU_TIMESTAMPS=1 step ts_hyb stages.txt 20 $B $T --integrator hybrid --spp 4 $F
RAYFLOW_GPU_TIMESTAMPS=1 step ts_path stages.txt 20 $B $T --integrator path --spp 4
for c in "path01:--integrator path --time 0.1" "hyb01:--integrator hybrid --time 0.1" "hyb012:--integrator hybrid --time 0.12" "fast01:--integrator hybrid --time 0.1 $F" "fast01s2:--integrator hybrid --time 0.1 --seed 2 $F" "fast008:--integrator hybrid --time 0.08 $F"; do
  n=${c%%:*}; RAYFLOW_CACHE_PROFILE=1 step $n solo.txt 20 $B $T ${c#*:} --exr /tmp/$n.exr; cmpi solo.txt /tmp/$n.exr $REF
done
pack
