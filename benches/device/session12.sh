#!/usr/bin/env bash
# Session 12's batch (~5 min): what session 11's H200 run left.
#  1. The teapot and Conference cache builds with the defaults changed late in session 11
#     (`cache.miss_fraction = 0.02`, `cache.quad_size = 0`: 64-pixel initial quads at
#     1024x768, 128 at 1920x1200), against session 11's (0.005 and 32: teapot 0.113 s).
#  2. (after the dragon, 3.) teapot-gpu-1e3.toml again with that default (issue 6: hybrid < 0.1 s).
#  3. paper.toml's dragon part (issue 7: the paper suite at full sizes on the GPU; the teapot
#     and Conference parts ran in session 11), with its 4096-spp reference.
#  4. The batch log of a short path and hybrid render (where a 0.1-s budget goes).
#  5. If time is left, conference-gpu-1e3.toml with the default (needs the 2048-spp reference).
LIMIT=${LIMIT:-280}
source benches/device/prelude.sh
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
T="--integrator direct+cache $R --spp 1 --size 1024x768"
step cache_teapot cache.txt 20 $P $B render cornell-teapot $T --exr /tmp/c_t.exr
step cache_teapot_mf005 cache.txt 20 $P $B render cornell-teapot $T --set cache.miss_fraction=0.005 --set cache.quad_size=32 --exr /tmp/c_t5.exr
# Where a short GPU time budget goes: every batch's wall time (RAYFLOW_GPU_BATCH_LOG=1).
BL="env RAYFLOW_GPU_BATCH_LOG=1 RAYFLOW_CACHE_PROFILE=1"
step batchlog_path batch.txt 20 $BL $B render cornell-teapot $R --size 1024x768 --time 0.4 --exr /tmp/bl_p.exr
cmpi batch.txt /tmp/bl_p.exr $REF
step batchlog_hybrid batch.txt 20 $BL $B render cornell-teapot $R --integrator hybrid --size 1024x768 --time 0.15 --exr /tmp/bl_h.exr
cmpi batch.txt /tmp/bl_h.exr $REF
# The dragon part of paper.toml first after the quick steps: the one piece issue 7 lacks.
REFS=/tmp/refs; mkdir -p $REFS
step ref_dragon refs.txt 90 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
step paper_d bench.txt 120 $B bench benches/suites/paper.toml --scenes dragon --repetitions 1 --references $REFS --out /tmp/paper_d --quiet
mkdir -p $RES/paper_d && ( cd /tmp/paper_d 2>/dev/null && cp -r summary.md results.csv plots $RES/paper_d/ 2>/dev/null )
# The hybrid render in memory-budget pools (now) against one pass per batch (before).
step hybrid16_pool batch.txt 20 $BL $B render cornell-teapot $R --integrator hybrid --size 1024x768 --spp 16 --exr /tmp/h16.exr
step hybrid16_pass batch.txt 20 env RAYFLOW_GPU_POOL=786432 $BL $B render cornell-teapot $R --integrator hybrid --size 1024x768 --spp 16 --exr /tmp/h16p.exr
step teapot_1e3 bench.txt 70 $B bench benches/suites/teapot-gpu-1e3.toml --out /tmp/t1e3 --quiet
mkdir -p $RES/teapot_1e3 && ( cd /tmp/t1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/teapot_1e3/ 2>/dev/null )
C="render ../shared/scenes/conference --size 1920x1200 $R"
step cache_conference cache.txt 30 env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=2 $B $C --integrator direct+cache --spp 1 --set lights.sampler=bvh --exr /tmp/c_c.exr
step conf_ref conference.txt 60 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
[ -f /tmp/conf_ref.exr ] && ln -sf /tmp/conf_ref.exr ../shared/reference/conference_1920x1200_ref.exr
step conf_1e3 bench.txt $(( LIMIT - SECONDS > 40 ? LIMIT - SECONDS : 40 )) $B bench benches/suites/conference-gpu-1e3.toml --out /tmp/c1e3 --quiet
mkdir -p $RES/conf_1e3 && ( cd /tmp/c1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/conf_1e3/ 2>/dev/null )
# Images a person can look at (issue 6): the hybrid renders and heatmaps, one tgz each
# (under 16 MiB, or left out), beside results.tgz.
imgs img_teapot.tgz /tmp/t1e3/images \( -name 'hybrid__0.1s*' -o -name 'hybrid__0.15s*' -o -name 'path__0.15s*' \)
imgs img_dragon.tgz /tmp/paper_d/images -name '*hybrid*__1s*'
imgs img_conf.tgz /tmp/c1e3/images -name '*mf0.05*__1s*'
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
