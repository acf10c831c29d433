#!/usr/bin/env bash
# Session 11's batch (~4-5 min): the GPU figures issues 5 and 6 still lack, with the
# film-scaled placement (cache.quad_min=0, the default since session 10).
#  1. Cache builds at 1024x768 (issue 5: teapot < 20 ms, dragon < 100 ms): the defaults, the
#     old 2-pixel quads and the fast cache (64-px quads, 8x24 sectors).
#  2. teapot-gpu-1e3.toml: time to relMSE 1e-3 on the teapot (issue 6: hybrid < 0.1 s).
#  3. The 2048-spp 1920x1200 Conference reference (gzipped back in 15 MB pieces), its cache
#     build, then conference-gpu-1e3.toml against it (issue 6: hybrid < 2 s).
LIMIT=${LIMIT:-270}
source benches/device/prelude.sh
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
T="--integrator direct+cache $R --spp 1 --size 1024x768"
step cache_teapot cache.txt 20 $P $B render cornell-teapot $T --exr /tmp/c_t.exr
step cache_teapot_q2 cache.txt 20 $P $B render cornell-teapot $T --set cache.quad_min=2 --exr /tmp/c_t2.exr
step cache_teapot_fast cache.txt 20 $P $B render cornell-teapot $T $FAST --exr /tmp/c_tf.exr
step cache_dragon cache.txt 30 $P $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz $T --exr /tmp/c_d.exr
cmpi cache.txt /tmp/c_t.exr $REF
cmpi cache.txt /tmp/c_tf.exr $REF
step teapot_1e3 bench.txt 70 $B bench benches/suites/teapot-gpu-1e3.toml --out /tmp/t1e3 --quiet
mkdir -p $RES/teapot_1e3 && ( cd /tmp/t1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/teapot_1e3/ 2>/dev/null )
C="render ../shared/scenes/conference --size 1920x1200 $R"
step conf_ref conference.txt 60 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
[ -f /tmp/conf_ref.exr ] && { ln -sf /tmp/conf_ref.exr ../shared/reference/conference_1920x1200_ref.exr; gzip -1 -c /tmp/conf_ref.exr | split -b 15M - $OUT/conf_ref.exr.gz.; }
step cache_conference cache.txt 30 env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=2 $B $C --integrator direct+cache --spp 1 --set lights.sampler=bvh --exr /tmp/c_c.exr
step conf_1e3 bench.txt $(( LIMIT - SECONDS > 40 ? LIMIT - SECONDS : 40 )) $B bench benches/suites/conference-gpu-1e3.toml --out /tmp/c1e3 --quiet
mkdir -p $RES/conf_1e3 && ( cd /tmp/c1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/conf_1e3/ 2>/dev/null )
# The images a person looks at (issue 6): hybrid, reference and heatmap of the teapot at 0.1 s.
for f in /tmp/t1e3/images/cornell-teapot/hybrid__0.1s.png /tmp/t1e3/images/cornell-teapot/hybrid__0.1s_heatmap.png; do [ -f $f ] && cp $f $OUT/; done
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
