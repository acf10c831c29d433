#!/usr/bin/env bash
# Session 13, fourth batch (H100): issue 5's cache builds and issue 6's teapot renders with
# the new defaults (quad_size 32, batches without the doubling cap), and a look at the bench
# process's slow batches after a hybrid run (per-thread CPU use, 0.2-s samples).
LIMIT=${LIMIT:-150}
source benches/device/prelude.sh
( RAYFLOW_GPU_BATCH_LOG=1 $B bench benches/device/diag-batches.toml --out /tmp/diag --quiet > $RES/diag.txt 2>&1 ) &
PB=$!; sleep 0.3
top -b -H -d 0.2 -n 60 -p $(pgrep -f "bench benches/device/diag" | head -1) > $RES/top.txt 2>&1
wait $PB; grep -E "^\| .(path|hybrid)" /tmp/diag/summary.md >> $RES/diag.txt; pack
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
T="--integrator direct+cache $R --spp 1 --size 1024x768"
F=$FAST
step cache_teapot cache.txt 20 $P $B render cornell-teapot $T --exr /tmp/c_t.exr
step cache_teapot_fast cache.txt 20 $P $B render cornell-teapot $T $F --exr /tmp/c_tf.exr
step cache_dragon cache.txt 30 $P $B render benches/suites/scenes/dragon.toml $T --exr /tmp/c_d.exr
step cache_conf cache.txt 40 $P $B render ../shared/scenes/conference --integrator direct+cache $R --spp 1 --size 1920x1200 --exr /tmp/c_c.exr
H="render cornell-teapot --size 1024x768 $R"
for c in "fast008:--integrator hybrid --time 0.08 $F" "fast01:--integrator hybrid --time 0.1 $F" "fast01s2:--integrator hybrid --time 0.1 --seed 2 $F" "fast01s3:--integrator hybrid --time 0.1 --seed 3 $F" "hyb01:--integrator hybrid --time 0.1" "hyb012:--integrator hybrid --time 0.12" "hyb012s2:--integrator hybrid --time 0.12 --seed 2" "path01:--integrator path --time 0.1" "path015:--integrator path --time 0.15" "path02:--integrator path --time 0.2" "path025:--integrator path --time 0.25"; do
  n=${c%%:*}; step $n solo.txt 20 $B $H ${c#*:} --exr /tmp/$n.exr -o /tmp/$n.png; cmpi solo.txt /tmp/$n.exr $REF --heatmap /tmp/${n}_heat.png
done
( cd /tmp && tar czf $OUT/img_teapot.tgz fast01.png fast01_heat.png path01.png path01_heat.png hyb012.png hyb012_heat.png 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
