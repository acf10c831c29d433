#!/usr/bin/env bash
# Session 6's last-chance batch (~4.5 min): the GPU cache build and the teapot hybrid after
# this session's changes, then 2048-spp GPU references and the paper suite's two scenes
# that never ran on a GPU (conference, dragon; one repetition).
LIMIT=${LIMIT:-250}
source benches/device/prelude.sh
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
step cache_teapot cache.txt 30 $P $B render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_t.exr
step cache_dragon cache.txt 30 $P $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_d.exr
T="render cornell-teapot --size 1024x768 $R"
step hybrid4 hybrid.txt 20 env RAYFLOW_CACHE_PROFILE=1 $B $T --integrator hybrid --spp 4 --exr /tmp/h4.exr
step hybrid6 hybrid.txt 20 $B $T --integrator hybrid --spp 6 --exr /tmp/h6.exr
step hybrid_s824_6 hybrid.txt 20 $B $T --integrator hybrid --spp 6 --set cache.sectors_theta=8 --set cache.sectors_phi=24 --exr /tmp/hs6.exr
for i in h4 h6 hs6; do cmpi hybrid.txt /tmp/$i.exr $REF; done
REFS=/tmp/refs; mkdir -p $REFS
step ref_conference refs.txt 60 $B render ../shared/scenes/conference --backend gpu --spp 2048 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr
step ref_dragon refs.txt 60 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 2048 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
cp $REFS/*.json $RES/ 2>/dev/null
step paper bench.txt $(( LIMIT - SECONDS > 60 ? LIMIT - SECONDS : 60 )) $B bench benches/suites/paper.toml --scenes conference,dragon --repetitions 1 --references $REFS --out /tmp/paper --quiet
mkdir -p $RES/paper && ( cd /tmp/paper 2>/dev/null && cp -r summary.md results.csv results.json plots $RES/paper/ 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
