#!/usr/bin/env bash
# helper "motion" (issue 9): the cost of the two-level accel's top level in a CPU render of
# the Conference room, flat accel vs the same room placed by one identity [[instance]]
# (two-level: top level + ray transform per instance), interleaved twice, same binary,
# same host. Writes $OUT/motion.txt. Runs from the repo root after the lead's prefix
# (RAYFLOW_SCENES set, binary .gpu/bin/rayflow). ~60 s. "flat" = the room as a plain
# [[mesh]] of the same TOML (the scene-folder load of the room differs from it by ~1e-7
# RMSE, not investigated). With the GPU part below, ~90 s.
set -u
B=${B:-.gpu/bin/rayflow}
S=${RAYFLOW_SCENES:-$PWD/.gpu/scenes}/conference
T=/tmp/conference_instanced.toml
cat > $T <<TOML
name = "conference-instanced"
[camera]
eye = [9.144, 2.1336, -6.4008]
target = [8.383238, 1.926853, -5.785578]
vfov = 36.4
[film]
width = 1000
height = 676
[[mesh]]
file = "$S/conference.obj.gz"
name = "room"
prototype = true
[[instance]]
mesh = "room"
TOML
# The same room as a plain mesh (same loader, so the two must match bit for bit).
P=/tmp/conference_plain.toml
grep -v -e '^prototype' -e '^\[\[instance' -e '^mesh = ' $T > $P
log=$OUT/motion.txt
: > $log
nproc >> $log
# MOTION_CPU=0 skips the CPU half; ROUNDS sets the interleaved rounds (default 2).
for round in $(seq $([ "${MOTION_CPU:-1}" = 1 ] && echo ${ROUNDS:-2} || echo 0)); do
  k=0
  for scene in $P $T; do
    k=$((k+1))
    echo "=== round $round: $scene" >> $log
    timeout 40 $B render $scene --size 500x338 --spp 4 --quiet --exr /tmp/m$k.exr 2>&1 | grep -E "rendered|error" >> $log
  done
done
[ "${MOTION_CPU:-1}" = 1 ] && echo "=== flat vs one identity instance (expected RMSE 0: bit-identical)" >> $log
[ "${MOTION_CPU:-1}" = 1 ] && timeout 20 $B compare /tmp/m2.exr /tmp/m1.exr 2>&1 | grep -E "RMSE|error" >> $log
# helper "motion-gpu": the same on the GPU (two_level.wgsl: top level over instance bounds,
# ray into the instance at its time, BVH2 walk of the mesh), then a moving scene: the room
# (static, its own identity instance) and a sphere that moves 0.7 and turns 90 degrees
# over the shutter (per-path time, slerp per instance visit, hit attributes at the time;
# moving emitters are refused, so the room itself stays). ~30 s.
M=/tmp/conference_moving.toml
cat > $M <<TOML
name = "conference-moving"
[camera]
eye = [9.144, 2.1336, -6.4008]
target = [8.383238, 1.926853, -5.785578]
vfov = 36.4
shutter = [0, 1]
[film]
width = 1000
height = 676
[material.ball]
kd = [0.7, 0.7, 0.7]
[[mesh]]
file = "$S/conference.obj.gz"
[[mesh]]
shape = "sphere"
radius = 0.3
segments = 64
rings = 32
name = "ball"
material = "ball"
prototype = true
[[instance]]
mesh = "ball"
translate = [7.0, 1.3, -4.6]
[instance.close]
translate = [6.4, 1.4, -4.2]
rotate_y_deg = 90
TOML
for round in $(seq ${ROUNDS:-2}); do
  k=0
  for scene in $P $T; do
    k=$((k+1))
    echo "=== gpu round $round: $scene" >> $log
    timeout 25 $B render $scene --backend gpu --size ${GPU_SIZE:-1000x676} --spp ${GPU_SPP:-64} --quiet --exr /tmp/g$k.exr 2>&1 | grep -E "rendered|error" >> $log
  done
done
echo "=== gpu flat vs one identity instance (expected RMSE ~0)" >> $log
timeout 20 $B compare /tmp/g2.exr /tmp/g1.exr 2>&1 | grep -E "RMSE|error" >> $log
# The same scene with the shutter closed (no time sampling, poses at open) names the
# cost of motion over a static two-level accel; interleaved, first runs compile shaders.
M0=/tmp/conference_moving_closed.toml
sed -e 's/^shutter = \[0, 1\]/shutter = [0, 0]/' -e 's/^name = "conference-moving"/name = "conference-moving-closed"/' $M > $M0
for round in $(seq ${ROUNDS:-2}); do
  for scene in $M0 $M; do
    echo "=== gpu round $round: sphere in the room, 2 instances: $scene" >> $log
    timeout 25 $B render $scene --backend gpu --size ${GPU_SIZE:-1000x676} --spp ${GPU_SPP:-64} --quiet --exr /tmp/g3.exr 2>&1 | grep -E "rendered|error" >> $log
  done
done
