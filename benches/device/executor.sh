#!/usr/bin/env bash
# helper "executor" (session 3): run from the repo root on the device after the lead's
# prefix (debs unpacked, VK_DRIVER_FILES set, binary .gpu/bin/rayflow). Writes
# $OUT/executor.txt. Measures, on cornell-teapot 1024x768 at 64 spp with --backend gpu:
#  1. fused vs split traversal in the render graph (K = 8 and K = 2), wall time and paths/s
#     (the "gpu:" summary line), without and with RAYFLOW_GPU_TIMESTAMPS=1 (per-stage times);
#  2. adaptive path on the GPU (GPU tile statistics) vs the CPU-scheduled adaptive render.
# Budget: well under 120 s (each render is ~1-3 s on an H100).
set -u
log=$OUT/executor.txt
B=.gpu/bin/rayflow
R="$B render cornell-teapot --backend gpu --size 1024x768 --quiet"
REF=.gpu/cornell_teapot_1024x768_ref.exr
step() { local name=$1; shift; echo "=== $name: $*" >> $log; ( time timeout 40 "$@" ) >> $log 2>&1; echo "rc=$?" >> $log; }
nvidia-smi -L >> $log 2>&1
step fused           $R --spp 64 --set 'traversal.scheme="fused"' --exr /tmp/ex_fused.exr
step split_k8        $R --spp 64 --set 'traversal.scheme="split"' --set traversal.leaf_list=8 --exr /tmp/ex_split8.exr
step split_k2        $R --spp 64 --set 'traversal.scheme="split"' --set traversal.leaf_list=2 -o /tmp/ex_split2.png
step fused_ts   env RAYFLOW_GPU_TIMESTAMPS=1 $R --spp 64 --set 'traversal.scheme="fused"' -o /tmp/ex_fused_ts.png
step split_k8_ts env RAYFLOW_GPU_TIMESTAMPS=1 $R --spp 64 --set 'traversal.scheme="split"' --set traversal.leaf_list=8 -o /tmp/ex_split8_ts.png
echo "=== fused vs split images (must be identical: relMSE 0)" >> $log
$B compare /tmp/ex_split8.exr /tmp/ex_fused.exr >> $log 2>&1
$B compare /tmp/ex_fused.exr $REF >> $log 2>&1
# 2. adaptive path on the GPU: tile statistics on the device, per-tile errors only come back
step adaptive_gpu    $R --spp 256 --set adaptive.enabled=true --exr /tmp/ex_adapt.exr --sample-map /tmp/ex_adapt_map.png
step uniform_gpu_256 $R --spp 256 --exr /tmp/ex_uni256.exr
echo "=== adaptive (256 spp cap) vs reference, then uniform 256 spp vs reference" >> $log
$B compare /tmp/ex_adapt.exr $REF >> $log 2>&1
$B compare /tmp/ex_uni256.exr $REF >> $log 2>&1
cp /tmp/ex_adapt_map.png $OUT/executor_sample_map.png 2>/dev/null
# 3. --gpus 2 as two logical devices on the one H100 (no multi-GPU machine is lent): checks
#    the merged image equals the single-device one on real hardware; NOT a scaling figure.
step gpus2_logical env RAYFLOW_GPU_LOGICAL_DEVICES=1 $R --spp 64 --gpus 2 --exr /tmp/ex_gpus2.exr
echo "=== --gpus 2 (logical) vs one device (fused run above): relMSE must be 0" >> $log
$B compare /tmp/ex_gpus2.exr /tmp/ex_fused.exr >> $log 2>&1
