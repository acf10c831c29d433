#!/usr/bin/env bash
# Session 15 (issue 5): session14c.sh's batch again (its results were lost when the session's
# machine restarted mid-call), with the lookup cost per query and the Conference room build.
# Cache builds first (first and third of three, in two processes each), then the hybrid
# render's error at short budgets with the one-pass cache, then diag-batches.toml with and
# without the executor's clear of its slots at set-up, then teapot-gpu-1e3.toml.
LIMIT=${LIMIT:-420}
source benches/device/prelude.sh
C="render cornell-teapot --integrator direct+cache $R --spp 1 --size 1024x768"
P="env RAYFLOW_CACHE_PROFILE=1 RAYFLOW_CACHE_BUILDS=3"
RR1="--set cache.gather_rr_start=1"
ONE="--set cache.max_passes=1"
S824="--set cache.sectors_theta=8 --set cache.sectors_phi=24"
step warm cache.txt 20 $B $C $FAST --exr /tmp/c.exr
for c in "q32_8x24_1pass:$S824 $ONE" "fast_1pass:$FAST $ONE" "q32_8x24_rr1_1pass:$S824 $RR1 $ONE" "fast:$FAST" "defaults:"; do
  for k in 1 2; do step ${c%%:*}_$k cache.txt 20 $P $B $C ${c#*:} --exr /tmp/c.exr; done
done
step lookup_cost cache.txt 30 env RAYFLOW_CACHE_LOOKUP_COST=1 $B $C $FAST --exr /tmp/c.exr
for k in 1 2; do step dragon_$k cache.txt 20 $P $B render benches/suites/scenes/dragon.toml --integrator direct+cache $R --spp 1 --size 1024x768 --exr /tmp/c.exr; done
step conference cache.txt 30 $P $B render ../shared/scenes/conference --integrator direct+cache $R --spp 1 --size 1920x1200 --exr /tmp/c.exr
H="render cornell-teapot --size 1024x768 $R"
for s in 1 2 3; do for t in 0.06 0.08 0.1; do
  n=one_${t}_s$s; step $n solo.txt 20 $B $H --integrator hybrid --time $t --seed $s $S824 $ONE --exr /tmp/$n.exr -o /tmp/$n.png; cmpi solo.txt /tmp/$n.exr $REF --heatmap /tmp/${n}_heatmap.png
done; done
for s in 1 2; do for t in 0.08 0.1; do
  n=fast_${t}_s$s; step $n solo.txt 20 $B $H --integrator hybrid --time $t --seed $s $FAST --exr /tmp/$n.exr; cmpi solo.txt /tmp/$n.exr $REF
done; done
for t in 0.1 0.2; do n=path_$t; step $n solo.txt 20 $B $H --integrator path --time $t --seed 1 --exr /tmp/$n.exr; cmpi solo.txt /tmp/$n.exr $REF; done
mkdir -p /tmp/pics && cp /tmp/one_0.08_s1.png /tmp/one_0.08_s1_heatmap.png /tmp/pics/ 2>/dev/null
step records cache.txt 20 $B $C $S824 $ONE --cache-records /tmp/pics/one_pass_records.png -o /tmp/pics/one_pass_direct_cache.png
imgs img.tgz /tmp/pics
step diag bench.txt 60 env RAYFLOW_GPU_BATCH_LOG=1 $B bench benches/device/diag-batches.toml --out /tmp/diag --quiet
mkdir -p $RES/diag && ( cd /tmp/diag 2>/dev/null && cp -r summary.md results.csv $RES/diag/ 2>/dev/null )
# The same without the slots' clear at set-up (wgpu zero-fills them on first use instead).
step diag_noclear bench.txt 60 env RAYFLOW_GPU_CLEAR_SLOTS=0 RAYFLOW_GPU_BATCH_LOG=1 $B bench benches/device/diag-batches.toml --out /tmp/diag0 --quiet
mkdir -p $RES/diag_noclear && ( cd /tmp/diag0 2>/dev/null && cp -r summary.md results.csv $RES/diag_noclear/ 2>/dev/null )
step teapot_1e3 bench.txt $(( LIMIT - SECONDS > 30 ? LIMIT - SECONDS : 30 )) $B bench benches/suites/teapot-gpu-1e3.toml --out /tmp/t1e3 --quiet
mkdir -p $RES/teapot_1e3 && ( cd /tmp/t1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/teapot_1e3/ 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
