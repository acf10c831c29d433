#!/usr/bin/env bash
# Lead's one-call batch (session 4, ~10 device minutes left): the figures still missing, most
# important first, each step capped, the whole batch stopping new steps after $LIMIT s.
# Needs .gpu/bin/rayflow (stripped release build of this tree), .gpu/scenes/{conference,dragon},
# .gpu/cornell_teapot_1024x768_ref.exr; carry [".gl", ".gpu"]. Results: $OUT/results.tgz and $OUT/summary.txt.
LIMIT=${LIMIT:-430}
source benches/device/prelude.sh
# 1. Issue 5: GPU cache build (3 builds; the last one's line), lookup cost per structure.
for s in "teapot cornell-teapot" "dragon $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz"; do
  set -- $s
  step cache_$1 cache.txt 40 env RAYFLOW_CACHE_BUILDS=3 RAYFLOW_CACHE_LOOKUP_COST=1 $B render $2 --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_$1.exr
done
step cache_teapot_fast cache.txt 30 env RAYFLOW_CACHE_BUILDS=3 $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 $FAST --exr /tmp/c_fast.exr
# 2. Issue 6: hybrid against path on the teapot at 1024x768.
T="render cornell-teapot --size 1024x768 $R"
step hybrid64_cold hybrid.txt 30 $B $T --integrator hybrid --spp 64 --exr /tmp/h64c.exr
step hybrid64 hybrid.txt 30 $B $T --integrator hybrid --spp 64 --exr /tmp/h64.exr
step hybrid16 hybrid.txt 30 $B $T --integrator hybrid --spp 16 --exr /tmp/h16.exr
step hybrid4 hybrid.txt 30 $B $T --integrator hybrid --spp 4 --exr /tmp/h4.exr
step hybrid_adaptive hybrid.txt 30 $B $T --integrator hybrid --spp 64 --set adaptive.enabled=true --exr /tmp/ha.exr --sample-map $RES/teapot_hybrid_adaptive_map.png
step hybrid_fast4 hybrid.txt 30 $B $T --integrator hybrid --spp 4 $FAST --exr /tmp/hf4.exr
step hybrid_fast16 hybrid.txt 30 $B $T --integrator hybrid --spp 16 $FAST --exr /tmp/hf16.exr
step path32 hybrid.txt 30 $B $T --integrator path --spp 32 --exr /tmp/p32.exr
step path64 hybrid.txt 30 $B $T --integrator path --spp 64 --exr /tmp/p64.exr
step path256 hybrid.txt 30 $B $T --integrator path --spp 256 --exr /tmp/p256.exr
for i in h64 h16 h4 ha hf4 hf16 p32 p64 p256; do cmpi hybrid.txt /tmp/$i.exr $REF; done
cmpi hybrid.txt /tmp/h16.exr $REF --heatmap $RES/teapot_hybrid16_heat.png
# 3. Issue 6: Conference room 1920x1200, reference from `path` on the GPU with its own seed.
C="render $RAYFLOW_SCENES/conference --size 1920x1200 $R"
step conf_ref conference.txt 70 $B $C --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
step conf_hybrid4 conference.txt 40 $B $C --integrator hybrid --spp 4 --exr /tmp/ch4.exr
step conf_hybrid16 conference.txt 40 $B $C --integrator hybrid --spp 16 --exr /tmp/ch16.exr
step conf_hybrid_adaptive conference.txt 40 $B $C --integrator hybrid --spp 16 --set adaptive.enabled=true --exr /tmp/cha.exr
step conf_path64 conference.txt 30 $B $C --spp 64 --exr /tmp/cp64.exr
step conf_path256 conference.txt 40 $B $C --spp 256 --exr /tmp/cp256.exr
for i in ch4 ch16 cha cp64 cp256; do cmpi conference.txt /tmp/$i.exr /tmp/conf_ref.exr; done
cmpi conference.txt /tmp/ch16.exr /tmp/conf_ref.exr --heatmap $RES/conf_hybrid16_heat.png
# 4. Issue 8: stress at 10^6 mixed rays / 10^7 leak rays, and a 10M-triangle GPU render.
step stress_closed stress.txt 35 $B stress --backend gpu --rays 1000000 --leak-rays 10000000 --scenes stress:grazing,stress:closed-mesh --out /tmp/s1
step stress_rest stress.txt 35 $B stress --backend gpu --rays 1000000 --leak-rays 10000000 --scenes stress:room,stress:offset:1e5,stress:offset:1e7,stress:scale:1e-4,stress:scale:1e4,stress:needles,stress:zfight:5000,stress:tiny-light,stress:nested-glass,stress:big:200000 --out /tmp/s2
step big1e7 stress.txt 30 /usr/bin/time -v $B render stress:big:1e7 --backend gpu --size 1280x720 --spp 16 -o /tmp/big.png
# 5. Issue 7: the paper's comparison on the teapot (all GPU variants).
step paper_teapot bench.txt 90 $B bench benches/suites/paper-gpu-teapot.toml --out /tmp/pt --quiet
cp /tmp/pt/summary.md $RES/paper_teapot_summary.md 2>/dev/null
(cd /tmp/pt 2>/dev/null && tar czf $RES/paper_teapot.tgz summary.md results.csv plots 2>/dev/null)
# 6. Issue 9 (GPU half of motion.sh) and issue 3 (split vs fused in the render graph).
step motion motion_step.txt 60 env OUT=$RES MOTION_CPU=0 ROUNDS=1 GPU_SPP=64 bash benches/device/motion.sh
E="render cornell-teapot --size 1024x768 $R --spp 64"
step fused exec.txt 20 $B $E --set traversal.scheme=fused --exr /tmp/ef.exr
step split8 exec.txt 20 $B $E --set traversal.scheme=split --set traversal.leaf_list=8 --exr /tmp/es.exr
cmpi exec.txt /tmp/es.exr /tmp/ef.exr
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
