#!/usr/bin/env bash
# Path-traced references of the glossy Cornell box on the H100 (rayflow path, GPU).
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
B=.gpu/bin/rayflow
nvidia-smi -L > $OUT/refs.txt 2>&1
for s in 128 256; do
  /usr/bin/time -v $B render scenes/data/cornell_glossy/scene.toml --backend gpu --spp 65536 --size ${s}x${s} --quiet --exr $OUT/cornell_glossy_${s}_ref.exr >> $OUT/refs.txt 2>&1
done
