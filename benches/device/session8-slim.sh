#!/usr/bin/env bash
# Session 8's slim batch (~4.5 min), for a nearly spent device budget: the dragon's GPU cache
# build with its profile (issue 5), paper.toml's Conference room and dragon with one
# repetition (issue 7: the first GPU bench past 29 runs since the bench shares one GPU
# context), then the 2048-spp 1920x1200 Conference reference that comes back gzipped in
# 15 MB pieces for the CPU figure (issue 6) and, if time is left, the Conference hybrid suite.
LIMIT=${LIMIT:-240}
source benches/device/prelude.sh
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
step cache_dragon cache.txt 30 $P $B render $RAYFLOW_SCENES/dragon/dragon_res2.obj.gz --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c_d.exr
REFS=/tmp/refs; mkdir -p $REFS
step ref_conference refs.txt 60 $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr
step ref_dragon refs.txt 60 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
cp $REFS/*.json $RES/ 2>/dev/null
step paper_b bench.txt 150 $B bench benches/suites/paper.toml --scenes conference,dragon --repetitions 1 --references $REFS --out /tmp/paper_b --quiet
mkdir -p $RES/paper_b && ( cd /tmp/paper_b 2>/dev/null && cp -r summary.md results.csv results.json plots $RES/paper_b/ 2>/dev/null )
C="render ../shared/scenes/conference --size 1920x1200 $R"
step conf_ref conference.txt 60 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
[ -f /tmp/conf_ref.exr ] && { ln -sf /tmp/conf_ref.exr ../shared/reference/conference_1920x1200_ref.exr; gzip -1 -c /tmp/conf_ref.exr | split -b 15M - $OUT/conf_ref.exr.gz.; }
step conf_suite bench.txt $(( LIMIT - SECONDS > 20 ? LIMIT - SECONDS : 20 )) $B bench benches/suites/conference-gpu-hybrid.toml --out /tmp/conf_suite --quiet
mkdir -p $RES/conf_suite && ( cd /tmp/conf_suite 2>/dev/null && cp -r summary.md results.csv plots $RES/conf_suite/ 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
