#!/usr/bin/env bash
# hybrid-gpu helper (issue 6: the hybrid integrator on the GPU executor). Run from the repo
# root on the device after the lead's prefix (debs unpacked, VK_DRIVER_FILES set,
# RAYFLOW_SCENES, .gpu/bin/rayflow built from the final tree in release). Writes
# $OUT/hybrid-gpu.txt (+ hybrid-gpu-summary.txt, hybrid-gpu-heatmap.png). ~30-60 s (each
# run capped at 40 s).
#
# Measures cornell-teapot at 1024x768 on the GPU against .gpu/cornell_teapot_1024x768_ref.exr:
#  - `--integrator hybrid --backend gpu --spp 64` (cache built on the GPU, no miss passes on
#    the GPU; run twice, the second is the warm one), and at --spp 16;
#  - `--integrator path --backend gpu --spp 256`;
#  - hybrid 64 spp with cache.render_miss_passes=8 (miss passes on the CPU, 16 cores);
#  each with its time ("hybrid (gpu): cache N records in X s" = cache build without shader
#  set-up; "hybrid (gpu render ...): render Y s"; "rendered ... in T s" = cache + render) and
#  `rayflow compare` (relMSE, etc.).
set -u
log=$OUT/hybrid-gpu.txt
B=.gpu/bin/rayflow
REF=.gpu/cornell_teapot_1024x768_ref.exr
run() {
  local name=$1; shift
  echo "=== $name: $*" >> $log
  ( time timeout 40 "$@" ) >> $log 2>&1
  echo "rc=$?" >> $log
}
cmp() {
  local name=$1 img=$2; shift 2
  echo "=== compare $name: $img vs $REF" >> $log
  timeout 30 $B compare "$img" $REF "$@" >> $log 2>&1
  echo "rc=$?" >> $log
}
T="render cornell-teapot --size 1024x768 --backend gpu"
run hybrid64_cold $B $T --integrator hybrid --spp 64 --exr /tmp/hg_hybrid64_cold.exr
run hybrid64 $B $T --integrator hybrid --spp 64 --exr /tmp/hg_hybrid64.exr
run hybrid16 $B $T --integrator hybrid --spp 16 --exr /tmp/hg_hybrid16.exr
run path256 $B $T --integrator path --spp 256 --exr /tmp/hg_path256.exr
# The CPU miss passes between the GPU cache build and the GPU render (records where the
# G-buffer never looked: through the glass and mirror); their time is in "cache ... in X s".
echo "=== hybrid64_misspasses: cache.render_miss_passes=8" >> $log
( time timeout 40 $B $T --integrator hybrid --set cache.render_miss_passes=8 --spp 64 --exr /tmp/hg_hybrid64_mp.exr ) >> $log 2>&1
echo "rc=$?" >> $log
cmp hybrid64 /tmp/hg_hybrid64.exr --heatmap $OUT/hybrid-gpu-heatmap.png
cmp hybrid16 /tmp/hg_hybrid16.exr
cmp path256 /tmp/hg_path256.exr
cmp hybrid64_misspasses /tmp/hg_hybrid64_mp.exr
grep -E "^===|^rc=|^real|^hybrid|^rendered|^cache|relMSE|rel_mse|RMSE|backend gpu" $log > $OUT/hybrid-gpu-summary.txt
