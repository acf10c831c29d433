#!/usr/bin/env bash
# Session 9's tiny batch (~3 min) for a device budget of a few minutes: the 2048-spp
# 1920x1200 Conference reference (gzipped back in 15 MB pieces for the CPU figure, issue 6),
# the dragon's GPU cache build with its profile (issue 5), then the quick Conference suite
# (issue 6's 2 s target) and, if time is left, the teapot's cache build profile.
LIMIT=${LIMIT:-170}
source benches/device/prelude.sh
C="render ../shared/scenes/conference --size 1920x1200 $R"
step conf_ref conference.txt 60 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
[ -f /tmp/conf_ref.exr ] && { ln -sf /tmp/conf_ref.exr ../shared/reference/conference_1920x1200_ref.exr; gzip -1 -c /tmp/conf_ref.exr | split -b 15M - $OUT/conf_ref.exr.gz.; }
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
step cache_dragon cache.txt 30 $P $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_d.exr
step conf_quick bench.txt $(( LIMIT - SECONDS > 30 ? LIMIT - SECONDS : 30 )) $B bench benches/suites/conference-gpu-quick.toml --out /tmp/conf_quick --quiet
mkdir -p $RES/conf_quick && ( cd /tmp/conf_quick 2>/dev/null && cp -r summary.md results.csv $RES/conf_quick/ 2>/dev/null )
step cache_teapot cache.txt 20 $P $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_t.exr
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
