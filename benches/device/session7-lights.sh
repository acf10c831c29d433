# Sourced by session7b.sh with LIGHTS=1 (after prelude.sh): the light BVH against the power
# CDF on the Conference room at 1920x1200 (`path` and `hybrid`), against the 2048-spp
# reference session6-figures.sh left in /tmp (rendered again on a fresh machine).
C="render ../shared/scenes/conference --size 1920x1200 $R"
[ -e /tmp/conf_ref.exr ] || step conf_ref conference.txt 120 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
L="--set lights.sampler=bvh"
step conf_path32_power lights.txt 20 $B $C --integrator path --spp 32 --exr /tmp/lp32.exr
step conf_path32_bvh lights.txt 20 $B $C --integrator path --spp 32 $L --exr /tmp/lb32.exr
step conf_path128_bvh lights.txt 20 $B $C --integrator path --spp 128 $L --exr /tmp/lb128.exr
step conf_hybrid16_bvh lights.txt 30 env RAYFLOW_CACHE_PROFILE=1 $B $C --integrator hybrid --spp 16 $L --exr /tmp/lh16.exr
step conf_hybrid64_bvh lights.txt 30 $B $C --integrator hybrid --spp 64 $L --exr /tmp/lh64.exr
# Several shadow rays per sample (the paper's soft shadows): on the CPU at 160x108 four
# halved path's relMSE at 1.66x the time, so direct light is most of the Conference's noise.
step conf_hybrid16_bvh_s4 lights.txt 30 $B $C --integrator hybrid --spp 16 $L --set shadow.rays=4 --exr /tmp/lh16s4.exr
step conf_hybrid32_bvh_s4 lights.txt 30 $B $C --integrator hybrid --spp 32 $L --set shadow.rays=4 --exr /tmp/lh32s4.exr
step conf_path64_bvh_s4 lights.txt 30 $B $C --integrator path --spp 64 $L --set shadow.rays=4 --exr /tmp/lb64s4.exr
for i in lp32 lb32 lb128 lh16 lh64 lh16s4 lh32s4 lb64s4; do cmpi lights.txt /tmp/$i.exr /tmp/conf_ref.exr; done
cmpi lights.txt /tmp/lh64.exr /tmp/conf_ref.exr --heatmap $RES/conf_hybrid64_bvh_heat.png
