#!/usr/bin/env bash
# helper "stress-fix" (issue 8): on the H100, after the lead's prefix (binary .gpu/bin/rayflow
# built from the final tree, VK_DRIVER_FILES set). Writes $OUT/stress-fix.txt. < 120 s.
#  1. `rayflow stress --backend gpu --rays 1000000 --leak-rays 10000000`: per scene the
#     mixed rays through every CPU backend + the GPU tracer (CPU vs GPU disagreement),
#     10^7 rays from inside the closed meshes (leaks, CPU reference and GPU), self-hit rates
#     per offset method (none / eps 1e-4 / int-ULP |p| = old offset / int-ULP = new
#     vertex-scaled offset). Lines are printed as each scene finishes, so a timeout still
#     leaves the finished scenes; grazing and closed-mesh run first. huge-tiny runs apart
#     with 2e5 rays / 1e6 leak rays: its BVH is ~100x slower (the 2e6-unit triangles'
#     boxes cover everything), 3e6 leak rays took 300 s on the 2 CPU cores here.
#  2. A GPU render of stress:big:1e7 (~10^7 triangles): accel build time, Mrays/s, and the
#     peak GPU memory line of the report.
set -u
B=.gpu/bin/rayflow
log=$OUT/stress-fix.txt
: > "$log"
echo "== $(date -u +%H:%M:%S) $(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null)" >> "$log"
first=stress:grazing,stress:closed-mesh
echo "== stress --backend gpu --rays 1000000 --leak-rays 10000000 --scenes $first (timeout 35 s)" >> "$log"
timeout 35 $B stress --backend gpu --rays 1000000 --leak-rays 10000000 --scenes $first \
    --out /tmp/sf1 >> "$log" 2>&1
echo "rc=$?" >> "$log"
echo "== stress --backend gpu --rays 200000 --leak-rays 1000000 --scenes stress:huge-tiny (timeout 20 s)" >> "$log"
timeout 20 $B stress --backend gpu --rays 200000 --leak-rays 1000000 --scenes stress:huge-tiny \
    --out /tmp/sf3 >> "$log" 2>&1
echo "rc=$?" >> "$log"
rest=stress:room,stress:offset:1e5,stress:offset:1e7,stress:scale:1e-4,stress:scale:1e4,stress:needles,stress:zfight:5000,stress:tiny-light,stress:nested-glass,stress:big:200000
echo "== stress --backend gpu --rays 1000000 --leak-rays 10000000 --scenes (the other 10) (timeout 30 s)" >> "$log"
timeout 30 $B stress --backend gpu --rays 1000000 --leak-rays 10000000 --scenes $rest \
    --out /tmp/sf2 >> "$log" 2>&1
echo "rc=$?" >> "$log"
echo "== render stress:big:1e7 --backend gpu 1280x720 16 spp (timeout 25 s)" >> "$log"
/usr/bin/time -v timeout 25 $B render stress:big:1e7 --backend gpu --size 1280x720 --spp 16 \
    --quiet -o /tmp/big1e7.png > /tmp/big.out 2> /tmp/big.err
echo "rc=$?" >> "$log"
cat /tmp/big.out >> "$log"
grep -E "Maximum resident|Elapsed" /tmp/big.err >> "$log"
grep -v "XDG_RUNTIME_DIR" /tmp/big.err | grep -vE "^\s" | tail -5 >> "$log"
[ -f /tmp/big1e7.json ] && grep -oE '"(accel_build_seconds|mrays_per_s|rays_traced|seconds|peak_gpu_bytes|gpu_bytes)": *[0-9.e+-]+' /tmp/big1e7.json >> "$log"
echo "== done $(date -u +%H:%M:%S)" >> "$log"
