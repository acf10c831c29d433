#!/usr/bin/env bash
# Session 15, third batch: the bench now warms the GPU's clocks before each timed run
# (src/render_gpu/clock_warmup.rs). teapot-gpu-1e3.toml again with the batch log (each
# warm-up prints its submissions' times) and nvidia-smi sampling; then single renders with
# the warm-up forced on and off, to see whether a fresh process needs it.
LIMIT=${LIMIT:-260}
source benches/device/prelude.sh
# The first build of a process with the gather's loop length set after the warm-up.
C="render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768"
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
S1="--set cache.sectors_theta=8 --set cache.sectors_phi=24 --set cache.max_passes=1"
for k in 1 2; do step q32_8x24_1pass_$k cache.txt 20 $P $B $C $S1 --exr /tmp/c.exr; done
step defaults cache.txt 20 $P $B $C --exr /tmp/c.exr
step dragon cache.txt 20 $P $B render benches/suites/scenes/dragon.toml --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c.exr
( nvidia-smi --query-gpu=timestamp,memory.used,utilization.gpu,clocks.sm,power.draw --format=csv -lms 100 > $RES/smi.csv 2>&1 ) &
SMI=$!
step t1e3_warm bench.txt 120 env RAYFLOW_GPU_BATCH_LOG=1 $B bench benches/suites/teapot-gpu-1e3.toml --out /tmp/t1e3 --quiet
mkdir -p $RES/t1e3_warm && ( cd /tmp/t1e3 && cp -r summary.md results.csv plots $RES/t1e3_warm/ 2>/dev/null )
# The same without the warm-up, on the same card (session 15's other calls ran on an H100).
step t1e3_nowarm bench.txt 90 env RAYFLOW_GPU_WARM_CLOCKS=0 RAYFLOW_GPU_BATCH_LOG=1 $B bench benches/suites/teapot-gpu-1e3.toml --out /tmp/t1e3n --quiet
mkdir -p $RES/t1e3_nowarm && ( cd /tmp/t1e3n && cp -r summary.md results.csv $RES/t1e3_nowarm/ 2>/dev/null )
kill $SMI; gzip -f $RES/smi.csv
H="render cornell-teapot --size 1024x768 $R"
for wc in 0 1; do for s in 1 2; do
  n=path_0.1_w${wc}_s$s; step $n solo.txt 20 env RAYFLOW_GPU_WARM_CLOCKS=$wc RAYFLOW_GPU_BATCH_LOG=1 $B $H --integrator path --time 0.1 --seed $s --exr /tmp/$n.exr; cmpi solo.txt /tmp/$n.exr $REF
  n=fast_0.1_w${wc}_s$s; step $n solo.txt 20 env RAYFLOW_GPU_WARM_CLOCKS=$wc RAYFLOW_GPU_BATCH_LOG=1 $B $H --integrator hybrid --time 0.1 --seed $s $FAST --exr /tmp/$n.exr; cmpi solo.txt /tmp/$n.exr $REF
done; done
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
