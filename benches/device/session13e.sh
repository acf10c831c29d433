#!/usr/bin/env bash
# Session 13, fifth batch: the cache passes' work items uploaded at set-up (flushed, not
# copied in the first build's first submission), the gather's loop length known up front,
# the render's work items flushed before its clock starts. Cache builds (first against
# third), then issue 6's teapot at short budgets, each render its own process, 3 seeds.
LIMIT=${LIMIT:-150}
source benches/device/prelude.sh
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
T="--integrator direct+cache $R --spp 1 --size 1024x768"
F=$FAST
step cache_teapot cache.txt 20 $P $B render cornell-teapot $T --exr /tmp/c_t.exr
step cache_teapot_fast cache.txt 20 $P $B render cornell-teapot $T $F --exr /tmp/c_tf.exr
step cache_dragon cache.txt 30 $P $B render benches/suites/scenes/dragon.toml $T --exr /tmp/c_d.exr
H="render cornell-teapot --size 1024x768 $R"
for s in 1 2 3; do for t in 0.08 0.09 0.1; do
  n=fast_${t}_s$s; step $n solo.txt 20 $B $H --integrator hybrid --time $t --seed $s $F --exr /tmp/$n.exr -o /tmp/$n.png; cmpi solo.txt /tmp/$n.exr $REF --heatmap /tmp/${n}_heat.png
done; done
for c in "hyb01:--integrator hybrid --time 0.1" "hyb011:--integrator hybrid --time 0.11" "hyb012:--integrator hybrid --time 0.12" "hyb012s2:--integrator hybrid --time 0.12 --seed 2" "path01:--integrator path --time 0.1" "path015:--integrator path --time 0.15" "path02:--integrator path --time 0.2"; do
  n=${c%%:*}; step $n solo.txt 20 $B $H ${c#*:} --exr /tmp/$n.exr -o /tmp/$n.png; cmpi solo.txt /tmp/$n.exr $REF --heatmap /tmp/${n}_heat.png
done
( cd /tmp && tar czf $OUT/img_teapot.tgz fast_0.1_s1.png fast_0.1_s1_heat.png path01.png path01_heat.png hyb012.png hyb012_heat.png 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
