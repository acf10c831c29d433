#!/usr/bin/env bash
# Session 5's third batch (~2.5 min): the GPU cache build and hybrid after the staging and
# set-up changes (f2e29d8..), against the same steps of session5.sh. Stage as for session4.sh.
LIMIT=${LIMIT:-150}
source benches/device/prelude.sh
FAST="--set cache.quad_size=64 --set cache.position_threshold=16 --set cache.sectors_theta=8 --set cache.sectors_phi=24"
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
step cache_teapot cache.txt 30 $P RAYFLOW_CACHE_LOOKUP_COST=1 $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_t.exr
step cache_teapot_fast cache.txt 30 $P $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 $FAST --exr /tmp/c_tf.exr
step cache_dragon cache.txt 30 $P RAYFLOW_CACHE_LOOKUP_COST=1 $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_d.exr
T="render cornell-teapot --size 1024x768 $R"
for n in 4 6 8; do
  step hybrid$n hybrid.txt 20 env RAYFLOW_CACHE_PROFILE=1 $B $T --integrator hybrid --spp $n --exr /tmp/h$n.exr
done
step hybrid_fast6 hybrid.txt 20 $B $T --integrator hybrid --spp 6 $FAST --exr /tmp/hf6.exr
step hybrid64 hybrid.txt 20 $B $T --integrator hybrid --spp 64 --exr /tmp/h64.exr
step hybrid_t025 hybrid.txt 20 $B $T --integrator hybrid --time 0.25 --exr /tmp/ht.exr
step path_t01 hybrid.txt 20 $B $T --integrator path --time 0.1 --exr /tmp/pt1.exr
step path_t02 hybrid.txt 20 $B $T --integrator path --time 0.2 --exr /tmp/pt2.exr
for i in h4 h6 h8 hf6 h64 ht pt1 pt2; do cmpi hybrid.txt /tmp/$i.exr $REF; done
cmpi hybrid.txt /tmp/h6.exr $REF --heatmap $RES/teapot_hybrid6_heat.png
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
