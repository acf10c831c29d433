#!/usr/bin/env bash
# Session 10's batch (~4 min): the GPU cache builds with the film-scaled placement
# (cache.quad_min=0, the default since session 10: 4-pixel quads at 1024x768, 8 at
# 1920x1200) on the teapot, the dragon and the Conference room against the old 2-pixel
# quads (issue 5), the 2048-spp 1920x1200 Conference reference (gzipped back in 15 MB
# pieces), then the quick Conference suite against it (issue 6's 2 s target).
LIMIT=${LIMIT:-230}
source benches/device/prelude.sh
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
T="--integrator direct+cache $R --spp 1 --size 1024x768"
step cache_teapot cache.txt 20 $P $B render cornell-teapot $T --exr /tmp/c_t.exr
step cache_teapot_q2 cache.txt 20 $P $B render cornell-teapot $T --set cache.quad_min=2 --exr /tmp/c_t2.exr
step cache_dragon cache.txt 30 $P $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz $T --exr /tmp/c_d.exr
step cache_dragon_q2 cache.txt 30 $P $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz $T --set cache.quad_min=2 --exr /tmp/c_d2.exr
C="render ../shared/scenes/conference --size 1920x1200 $R"
step cache_conference cache.txt 30 env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=2 $B $C --integrator direct+cache --spp 1 --exr /tmp/c_c.exr
step conf_ref conference.txt 60 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
[ -f /tmp/conf_ref.exr ] && { ln -sf /tmp/conf_ref.exr ../shared/reference/conference_1920x1200_ref.exr; gzip -1 -c /tmp/conf_ref.exr | split -b 15M - $OUT/conf_ref.exr.gz.; }
step conf_quick bench.txt $(( LIMIT - SECONDS > 30 ? LIMIT - SECONDS : 30 )) $B bench benches/suites/conference-gpu-quick.toml --out /tmp/conf_quick --quiet
mkdir -p $RES/conf_quick && ( cd /tmp/conf_quick 2>/dev/null && cp -r summary.md results.csv $RES/conf_quick/ 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
