# Sourced by session6b.sh and session6c.sh (after prelude.sh): the GPU cache build with
# RAYFLOW_CACHE_PROFILE=1 (one step timestamped), the teapot hybrid ladder with the default,
# 8x24-sector and fast caches against path, and the Conference room at 1920x1200 (a 1024-spp
# GPU reference, path, hybrid).
FAST="--set cache.quad_size=64 --set cache.position_threshold=16 --set cache.sectors_theta=8 --set cache.sectors_phi=24"
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
step cache_teapot cache.txt 30 $P RAYFLOW_CACHE_LOOKUP_COST=1 $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_t.exr
step cache_teapot_ts cache.txt 30 env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=2 RAYFLOW_GPU_TIMESTAMPS=1 $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_tts.exr
step cache_teapot_fast cache.txt 30 $P $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 $FAST --exr /tmp/c_tf.exr
# Diagnostic (session 7): the gather pass at gather_depth 8 and at the old default 32 (the
# default is 12 since session 7: the roulette tail beyond it is near-empty bounces).
step cache_teapot_depth8 cache.txt 20 env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=2 $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --set cache.gather_depth=8 --exr /tmp/c_t8.exr
step cache_teapot_depth32 cache.txt 20 env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=2 $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --set cache.gather_depth=32 --exr /tmp/c_t32.exr
step cache_dragon cache.txt 30 $P $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_d.exr
T="render cornell-teapot --size 1024x768 $R"
for n in 4 6 8; do
  step hybrid$n hybrid.txt 20 env RAYFLOW_CACHE_PROFILE=1 $B $T --integrator hybrid --spp $n --exr /tmp/h$n.exr
done
step hybrid_fast6 hybrid.txt 20 $B $T --integrator hybrid --spp 6 $FAST --exr /tmp/hf6.exr
step hybrid_fast4 hybrid.txt 20 $B $T --integrator hybrid --spp 4 $FAST --exr /tmp/hf4.exr
S824="--set cache.sectors_theta=8 --set cache.sectors_phi=24"
step hybrid_s824_6 hybrid.txt 20 env RAYFLOW_CACHE_PROFILE=1 $B $T --integrator hybrid --spp 6 $S824 --exr /tmp/hs6.exr
step hybrid_s824_4 hybrid.txt 20 $B $T --integrator hybrid --spp 4 $S824 --exr /tmp/hs4.exr
for t in 0.1 0.12 0.15; do step hybrid_t$t hybrid.txt 20 $B $T --integrator hybrid --time $t --exr /tmp/ht$t.exr; done
for t in 0.1 0.2; do step path_t$t hybrid.txt 20 $B $T --integrator path --time $t --exr /tmp/pt$t.exr; done
for i in h4 h6 h8 hf6 hf4 hs6 hs4 ht0.1 ht0.12 ht0.15 pt0.1 pt0.2; do cmpi hybrid.txt /tmp/$i.exr $REF; done
cmpi hybrid.txt /tmp/h6.exr $REF --heatmap $RES/teapot_hybrid6_heat.png
C="render ../shared/scenes/conference --size 1920x1200 $R"
step conf_ref conference.txt 120 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
step conf_path128 conference.txt 20 $B $C --integrator path --spp 128 --exr /tmp/conf_p128.exr
step conf_hybrid16 conference.txt 30 env RAYFLOW_CACHE_PROFILE=1 $B $C --integrator hybrid --spp 16 --exr /tmp/conf_h16.exr
for i in conf_p128 conf_h16; do cmpi conference.txt /tmp/$i.exr /tmp/conf_ref.exr; done
# The 1920x1200 reference comes back (gzipped, in 15 MB pieces) for the CPU's Conference figure.
[ -f /tmp/conf_ref.exr ] && gzip -1 -c /tmp/conf_ref.exr | split -b 15M - $OUT/conf_ref.exr.gz.
