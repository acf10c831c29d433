#!/usr/bin/env bash
# Lead's batch 1 (session 3): the finished helpers' H100 scripts.
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
export RAYFLOW_SCENES=$PWD/.gpu/scenes
{ nvidia-smi -L; nproc; date; } > $OUT/machine.txt 2>&1
for s in "$@"; do
  echo "=== $s $(date +%T)" >> $OUT/batch.txt
  timeout 125 bash .gpu/$s.sh >> $OUT/batch.txt 2>&1; echo "rc=$? $(date +%T)" >> $OUT/batch.txt
done
