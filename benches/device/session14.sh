#!/usr/bin/env bash
# Session 14, first batch (issue 5, the teapot cache under 20 ms): cache builds after the
# G-buffer read-back went from 52 to 32 B a pixel (usable bits and gather points made on the
# GPU), the gathered columns' read-back was cut to the batch's records and the miss thinning
# stopped sorting every miss; then the cheaper settings each, and what they cost the hybrid
# render's error at 0.1 s.
LIMIT=${LIMIT:-240}
source benches/device/prelude.sh
C="render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768"
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
step defaults cache.txt 20 $P $B $C --exr /tmp/c.exr
step fast cache.txt 20 $P $B $C $FAST --exr /tmp/c.exr
step fast_ts cache.txt 20 env RAYFLOW_GPU_TIMESTAMPS=1 $P $B $C $FAST --exr /tmp/c.exr
step fast_rr1 cache.txt 20 $P $B $C $FAST --set cache.gather_rr_start=1 --exr /tmp/c.exr
step fast_1pass cache.txt 20 $P $B $C $FAST --set cache.max_passes=1 --exr /tmp/c.exr
step fast_6x18 cache.txt 20 $P $B $C $FAST --set cache.sectors_theta=6 --set cache.sectors_phi=18 --exr /tmp/c.exr
step q32_8x24_1pass cache.txt 20 $P $B $C --set cache.sectors_theta=8 --set cache.sectors_phi=24 --set cache.max_passes=1 --exr /tmp/c.exr
step dragon cache.txt 20 $P $B render benches/suites/scenes/dragon.toml --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c.exr
H="render cornell-teapot --size 1024x768 $R --integrator hybrid"
for c in "fast:$FAST" "fast_rr1:$FAST --set cache.gather_rr_start=1" "fast_1pass:$FAST --set cache.max_passes=1" "fast_6x18:$FAST --set cache.sectors_theta=6 --set cache.sectors_phi=18"; do
  for s in 1 2; do for t in 0.09 0.1; do
    n=${c%%:*}_${t}_s$s; step $n solo.txt 20 $B $H --time $t --seed $s ${c#*:} --exr /tmp/$n.exr; cmpi solo.txt /tmp/$n.exr $REF
  done; done
done
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
