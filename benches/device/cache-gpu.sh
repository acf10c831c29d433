#!/usr/bin/env bash
# cache-gpu helper (issue 5, GPU half). Run from the repo root on the device after the lead's
# prefix (debs unpacked, VK_DRIVER_FILES set, RAYFLOW_SCENES, .gpu/bin/rayflow built from the
# final tree in release). Writes $OUT/cache-gpu.txt and cache-gpu-summary.txt. ~60-110 s
# (each run is capped at 45 s).
#
# Measures, at 1024x768, for cornell-teapot and the dragon (dragon_res2):
#  - the irradiance-cache build with its G-buffer and gather passes on the GPU (placement,
#    neighbour clamping, the lookup structure and the miss lookups on the CPU): each run builds
#    it 3 times (RAYFLOW_CACHE_BUILDS=3; lines "cache build on the GPU: ..." for builds 1-2,
#    the "cache: N records (...), build X s = placement + gathering + structure + miss lookups"
#    line for build 3). Targets on the H100: teapot < 20 ms, dragon < 100 ms.
#  - the lookup cost per query of each structure (octree, kdtree, hashgrid, brute) on the GPU
#    and on one CPU thread, at every usable G-buffer pixel (RAYFLOW_CACHE_LOOKUP_COST=1,
#    "lookup cost ..." lines).
#  - the build with 8x24 sectors instead of 16x48 (teapot only, no lookup cost).
set -u
log=$OUT/cache-gpu.txt
B=.gpu/bin/rayflow
run() {
  local name=$1 cost=$2; shift 2
  echo "=== $name: $*" >> $log
  ( time RAYFLOW_CACHE_BUILDS=3 RAYFLOW_CACHE_LOOKUP_COST=$cost timeout 45 "$@" ) >> $log 2>&1
  echo "rc=$?" >> $log
}
R="--integrator direct+cache --backend gpu --spp 1 --size 1024x768 --quiet"
run teapot 1 $B render cornell-teapot $R --exr /tmp/cache_teapot.exr
run dragon 1 $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz $R --exr /tmp/cache_dragon.exr
run teapot_16x48 0 $B render cornell-teapot $R --set cache.sectors_theta=16 --set cache.sectors_phi=48 --exr /tmp/cache_teapot16.exr
grep -E "^cache|^===|^rc=|^real" $log > $OUT/cache-gpu-summary.txt
