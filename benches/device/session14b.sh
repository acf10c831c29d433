#!/usr/bin/env bash
# Session 14, second batch (issue 5): the placement quadtree on the GPU, the G-buffer left
# there, and the last allowed pass without miss lookups. Cache builds (third of three, and
# the first), then what the cheaper settings cost the hybrid render at 0.1 s, then
# teapot-gpu-1e3.toml if time is left.
LIMIT=${LIMIT:-280}
source benches/device/prelude.sh
C="render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768"
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
RR1="--set cache.gather_rr_start=1"
ONE="--set cache.max_passes=1"
S824="--set cache.sectors_theta=8 --set cache.sectors_phi=24"
step warm cache.txt 20 $B $C $FAST --exr /tmp/c.exr
for c in "fast:$FAST" "fast_rr1:$FAST $RR1" "fast_1pass:$FAST $ONE" "fast_rr1_1pass:$FAST $RR1 $ONE" "q32_8x24_1pass:$S824 $ONE" "q32_8x24_rr1_1pass:$S824 $RR1 $ONE" "defaults:"; do
  step ${c%%:*} cache.txt 20 $P $B $C ${c#*:} --exr /tmp/c.exr
done
step lookup_cost cache.txt 30 env RAYFLOW_CACHE_LOOKUP_COST=1 $B $C $FAST --exr /tmp/c.exr
step dragon cache.txt 20 $P $B render benches/suites/scenes/dragon.toml --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c.exr
step conference cache.txt 30 $P $B render ../shared/scenes/conference --integrator direct+cache $R --spp 1 --size 1920x1200 --exr /tmp/c.exr
H="render cornell-teapot --size 1024x768 $R"
for c in "path:--integrator path" "fast:--integrator hybrid $FAST" "fast_rr1:--integrator hybrid $FAST $RR1" "fast_1pass:--integrator hybrid $FAST $ONE" "fast_rr1_1pass:--integrator hybrid $FAST $RR1 $ONE" "q32_8x24_1pass:--integrator hybrid $S824 $ONE" "q32_8x24_rr1_1pass:--integrator hybrid $S824 $RR1 $ONE" "defaults:--integrator hybrid"; do
  for s in 1 2 3; do
    n=${c%%:*}_0.1_s$s; step $n solo.txt 20 $B $H --time 0.1 --seed $s ${c#*:} --exr /tmp/$n.exr; cmpi solo.txt /tmp/$n.exr $REF
  done
done
step teapot_1e3 bench.txt $(( LIMIT - SECONDS > 30 ? LIMIT - SECONDS : 30 )) $B bench benches/suites/teapot-gpu-1e3.toml --out /tmp/t1e3 --quiet
mkdir -p $RES/teapot_1e3 && ( cd /tmp/t1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/teapot_1e3/ 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
