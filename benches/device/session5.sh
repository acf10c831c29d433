#!/usr/bin/env bash
# Session 5's second batch (~3-4 min): the GPU cache build after the batched readbacks, the
# one-batch gather pool and the once-per-build miss queries, with a per-pass profile; the
# hybrid spp ladder on the teapot (time to relMSE 1e-3), the GPU stress scenes session4.sh
# did not reach, and the Conference room with the fast cache. Stage as for session4.sh.
LIMIT=${LIMIT:-200}
source benches/device/prelude.sh
FAST="--set cache.quad_size=64 --set cache.position_threshold=16 --set cache.sectors_theta=8 --set cache.sectors_phi=24"
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
# 1. Issue 5: cache builds (the third build's line is the steady state).
step cache_teapot cache.txt 30 $P $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_t.exr
step cache_teapot_fast cache.txt 30 $P $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 $FAST --exr /tmp/c_tf.exr
step cache_dragon cache.txt 30 $P $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_d.exr
# 2. Issue 6: hybrid ladder on the teapot at 1024x768 against the Mitsuba reference.
T="render cornell-teapot --size 1024x768 $R"
for n in 2 4 8; do
  step hybrid$n hybrid.txt 20 $B $T --integrator hybrid --spp $n --exr /tmp/h$n.exr
  step hybrid_fast$n hybrid.txt 20 $B $T --integrator hybrid --spp $n $FAST --exr /tmp/hf$n.exr
done
step path48 hybrid.txt 20 $B $T --integrator path --spp 48 --exr /tmp/p48.exr
for i in h2 h4 h8 hf2 hf4 hf8 p48; do cmpi hybrid.txt /tmp/$i.exr $REF; done
cmpi hybrid.txt /tmp/hf8.exr $REF --heatmap $RES/teapot_hybrid_fast8_heat.png; pack
# 3. Issue 8: the GPU stress scenes the first batch did not reach.
step stress_last stress.txt 45 $B stress --backend gpu --rays 1000000 --leak-rays 10000000 --scenes stress:huge-tiny,stress:zfight:5000,stress:tiny-light,stress:nested-glass,stress:big:200000 --out /tmp/s3
# 4. Issue 6: the Conference room 1920x1200 with the fast cache, against a 1024-spp GPU reference.
C="render $RAYFLOW_SCENES/conference --size 1920x1200 $R"
step conf_ref conference.txt 35 $B $C --spp 1024 --seed 7777 --exr /tmp/conf_ref.exr
step conf_hybrid_fast16 conference.txt 25 env RAYFLOW_CACHE_PROFILE=1 $B $C --integrator hybrid --spp 16 $FAST --exr /tmp/chf16.exr
step conf_path128 conference.txt 25 $B $C --spp 128 --exr /tmp/cp128.exr
for i in chf16 cp128; do cmpi conference.txt /tmp/$i.exr /tmp/conf_ref.exr; done
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
