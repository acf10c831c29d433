#!/usr/bin/env bash
# Lead's last-chance batch (session 4, ~5 device minutes left; session4.sh is the full one): the figures still missing, most
# important first, each step capped, the whole batch stopping new steps after $LIMIT s.
# Needs .gpu/bin/rayflow (stripped release build of this tree), .gpu/scenes/{conference,dragon},
# .gpu/cornell_teapot_1024x768_ref.exr; carry [".gl", ".gpu"]. Results: $OUT/results.tgz and $OUT/summary.txt.
LIMIT=${LIMIT:-200}
source benches/device/prelude.sh
# 1. Issue 5: GPU cache build (3 builds, the last one's line), lookup cost per structure.
for s in "teapot cornell-teapot" "dragon $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz"; do
  set -- $s
  step cache_$1 cache.txt 30 env RAYFLOW_CACHE_BUILDS=3 RAYFLOW_CACHE_LOOKUP_COST=1 $B render $2 --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_$1.exr
done
# 2. Issue 6: hybrid (plain and adaptive) against path on the teapot at 1024x768.
T="render cornell-teapot --size 1024x768 $R"
step hybrid16 hybrid.txt 25 $B $T --integrator hybrid --spp 16 --exr /tmp/h16.exr
step hybrid_adaptive hybrid.txt 25 $B $T --integrator hybrid --spp 64 --set adaptive.enabled=true --exr /tmp/ha.exr --sample-map $RES/teapot_hybrid_adaptive_map.png
step path256 hybrid.txt 25 $B $T --integrator path --spp 256 --exr /tmp/p256.exr
for i in h16 ha p256; do cmpi hybrid.txt /tmp/$i.exr $REF; done
cmpi hybrid.txt /tmp/h16.exr $REF --heatmap $RES/teapot_hybrid16_heat.png; pack
# 3. Issue 8: 10^7 leak rays through the closed meshes on the GPU; a 10M-triangle GPU render.
step stress_closed stress.txt 30 $B stress --backend gpu --rays 1000000 --leak-rays 10000000 --scenes stress:grazing,stress:closed-mesh --out /tmp/s1
step big1e7 stress.txt 30 /usr/bin/time -v $B render stress:big:1e7 --backend gpu --size 1280x720 --spp 16 -o /tmp/big.png
# 4. Issue 9: flat vs one identity instance, and a moving sphere, on the GPU.
step motion motion_step.txt 40 env OUT=$RES MOTION_CPU=0 ROUNDS=1 GPU_SPP=64 bash benches/device/motion.sh
# 5. Issue 6: the Conference room at 1920x1200 against a GPU `path` reference (own seed).
C="render $RAYFLOW_SCENES/conference --size 1920x1200 $R"
step conf_ref conference.txt 45 $B $C --spp 1024 --seed 7777 --exr /tmp/conf_ref.exr
step conf_hybrid16 conference.txt 30 $B $C --integrator hybrid --spp 16 --exr /tmp/ch16.exr
step conf_path64 conference.txt 25 $B $C --spp 64 --exr /tmp/cp64.exr
for i in ch16 cp64; do cmpi conference.txt /tmp/$i.exr /tmp/conf_ref.exr; done
cmpi conference.txt /tmp/ch16.exr /tmp/conf_ref.exr --heatmap $RES/conf_hybrid16_heat.png; pack
# 6. Issue 7: the paper's comparison on the teapot (all GPU variants).
step paper_teapot bench.txt 60 $B bench benches/suites/paper-gpu-teapot.toml --out /tmp/pt --quiet
cp /tmp/pt/summary.md $RES/paper_teapot_summary.md 2>/dev/null
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
