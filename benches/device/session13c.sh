#!/usr/bin/env bash
# Session 13, third batch: the new defaults (cache.quad_size=32, no doubling cap on timed
# batches, warm-up renders in the bench) on the suites that matter for issues 5-7.
#  1. diag-batches.toml: does the warm-up take the slow batches off the timed runs?
#  2. teapot-gpu-1e3.toml (issue 6's 0.1-s target).
#  3. paper-gpu-hybrid.toml: the Conference room and the dragon, quad_size 32 against auto.
#  4. conference-gpu-1e3.toml at 1920x1200 (issue 6's 2-s target), with its 2048-spp reference.
LIMIT=${LIMIT:-480}
source benches/device/prelude.sh
RAYFLOW_GPU_BATCH_LOG=1 step diag diag.txt 60 $B bench benches/device/diag-batches.toml --out /tmp/diag --quiet
grep -E "^\| .(path|hybrid)" /tmp/diag/summary.md >> $RES/diag.txt
step teapot_1e3 bench.txt 120 $B bench benches/suites/teapot-gpu-1e3.toml --out /tmp/t1e3 --quiet
mkdir -p $RES/teapot_1e3 && ( cd /tmp/t1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/teapot_1e3/ 2>/dev/null )
REFS=/tmp/refs; mkdir -p $REFS
step ref_c refs.txt 60 $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr $REFS/conference_1000x676.exr
step ref_d refs.txt 90 $B render benches/suites/scenes/dragon.toml --backend gpu --spp 4096 --size 1024x768 --quiet --exr $REFS/dragon_1024x768.exr
step paper_h bench.txt 150 $B bench benches/suites/paper-gpu-hybrid.toml --references $REFS --out /tmp/paper_h --quiet
mkdir -p $RES/paper_h && ( cd /tmp/paper_h 2>/dev/null && cp -r summary.md results.csv plots $RES/paper_h/ 2>/dev/null )
C="render ../shared/scenes/conference --size 1920x1200 $R"
step conf_ref conference.txt 60 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
[ -f /tmp/conf_ref.exr ] && ln -sf /tmp/conf_ref.exr ../shared/reference/conference_1920x1200_ref.exr
step conf_1e3 bench.txt $(( LIMIT - SECONDS > 40 ? LIMIT - SECONDS : 40 )) $B bench benches/suites/conference-gpu-1e3.toml --out /tmp/c1e3 --quiet
mkdir -p $RES/conf_1e3 && ( cd /tmp/c1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/conf_1e3/ 2>/dev/null )
imgs img_teapot.tgz /tmp/t1e3/images \( -name 'hybrid_fast_cache__0.1s*' -o -name 'hybrid__0.12s*' -o -name 'path__0.1s*' \)
imgs img_paper.tgz /tmp/paper_h/images -name 'hybrid__2s*'
imgs img_conf.tgz /tmp/c1e3/images -name 'hybrid_bvh_s4__1s*'
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
