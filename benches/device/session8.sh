#!/usr/bin/env bash
# Session 8's batch (~8-9 min on an H200): the dragon and Conference GPU cache builds with
# their profiles (issue 5), paper.toml's Conference room and dragon with one repetition
# (issue 7; the first GPU bench run past 29 runs since the bench shares one GPU context),
# a 2048-spp 1920x1200 Conference reference (it comes back gzipped in 15 MB pieces for the
# CPU figure) and the Conference hybrid tuning suite against it (issue 6), then the
# teapot cache-pass suite (issues 5/6). Steps past LIMIT are skipped; a cut-off bench keeps
# its finished scenes.
LIMIT=${LIMIT:-500}
source benches/device/prelude.sh
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
step cache_dragon cache.txt 40 $P $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_d.exr
step cache_teapot cache.txt 30 $P $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_t.exr
# Session 10: quads stopping at 8 pixels (cache.quad_min=8; 2 is the default).
step cache_teapot_q8 cache.txt 30 $P $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --set cache.quad_min=8 --exr /tmp/c_t8.exr
step cache_dragon_q8 cache.txt 40 $P $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz --integrator direct+cache $R --spp 1 --size 1024x768 --set cache.quad_min=8 --exr /tmp/c_d8.exr
# Diagnostic: a 4 GiB slot budget lets a gather pass run as one 2^23-path batch (2 GiB: two).
step cache_teapot_pool4g cache.txt 30 $P RAYFLOW_GPU_POOL_MIB=4096 $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_t4.exr
REFS=/tmp/refs; mkdir -p $REFS
step ref_conference refs.txt 90 $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr
step ref_dragon refs.txt 90 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
cp $REFS/*.json $RES/ 2>/dev/null
step paper_b bench.txt 240 $B bench benches/suites/paper.toml --scenes conference,dragon --repetitions 1 --references $REFS --out /tmp/paper_b --quiet
mkdir -p $RES/paper_b && ( cd /tmp/paper_b 2>/dev/null && cp -r summary.md results.csv results.json plots $RES/paper_b/ 2>/dev/null )
C="render ../shared/scenes/conference --size 1920x1200 $R"
step conf_ref conference.txt 120 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
[ -f /tmp/conf_ref.exr ] && { ln -sf /tmp/conf_ref.exr ../shared/reference/conference_1920x1200_ref.exr; gzip -1 -c /tmp/conf_ref.exr | split -b 15M - $OUT/conf_ref.exr.gz.; }
step cache_conference cache.txt 40 env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=2 $B $C --integrator direct+cache --spp 1 --set lights.sampler=bvh --exr /tmp/c_c.exr
step cache_conference_q8 cache.txt 30 env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=2 $B $C --integrator direct+cache --spp 1 --set lights.sampler=bvh --set cache.quad_min=8 --exr /tmp/c_c8.exr
step conf_suite bench.txt 240 $B bench benches/suites/conference-gpu-hybrid.toml --out /tmp/conf_suite --quiet
mkdir -p $RES/conf_suite && ( cd /tmp/conf_suite 2>/dev/null && cp -r summary.md results.csv plots $RES/conf_suite/ 2>/dev/null )
step teapot_passes bench.txt $(( LIMIT - SECONDS > 40 ? LIMIT - SECONDS : 40 )) $B bench benches/suites/teapot-gpu-passes.toml --out /tmp/tp --quiet
mkdir -p $RES/teapot_passes && ( cd /tmp/tp 2>/dev/null && cp -r summary.md results.csv plots $RES/teapot_passes/ 2>/dev/null )
# Last, if time is left: lookup cost per query on the Conference cache (206k records; the
# CPU brute-force scan alone takes tens of seconds).
step lookup_conference cache.txt 90 env RAYFLOW_CACHE_LOOKUP_COST=1 $B $C --integrator direct+cache --spp 1 --set lights.sampler=bvh --exr /tmp/c_c2.exr
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
