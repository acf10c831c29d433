#!/usr/bin/env bash
# Lead's batch 2 (session 3): GPU references for conference and dragon, then the paper suite.
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
export RAYFLOW_SCENES=$PWD/.gpu/scenes
mkdir -p ../shared/scenes ../shared/reference
[ -e ../shared/scenes/conference ] || ln -s $PWD/.gpu/scenes/conference ../shared/scenes/conference
[ -e ../shared/scenes/dragon ] || ln -s $PWD/.gpu/scenes/dragon ../shared/scenes/dragon
[ -e ../shared/reference/cornell_teapot_1024x768_ref.exr ] || ln -s $PWD/.gpu/cornell_teapot_1024x768_ref.exr ../shared/reference/cornell_teapot_1024x768_ref.exr
B=.gpu/bin/rayflow
REFS=/tmp/refs; mkdir -p $REFS
L=$OUT/paper_log.txt
{ nvidia-smi -L; date; } > $L 2>&1
( time $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr ) >> $L 2>&1
( time $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr ) >> $L 2>&1
( time timeout ${BENCH_LIMIT:-470} $B bench benches/suites/paper.toml --references $REFS --out /tmp/paper --quiet ) >> $L 2>&1
echo "bench rc=$?" >> $L
cd /tmp/paper 2>/dev/null && tar czf $OUT/paper.tgz summary.md results.csv results.json plots 2>/dev/null; cp summary.md $OUT/ 2>/dev/null
