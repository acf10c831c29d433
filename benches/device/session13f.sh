#!/usr/bin/env bash
# Session 13, last batch: with a real submission between runs (and before a render's clock),
# which lets wgpu free the last run's buffers off the next run's clock: teapot-gpu-1e3.toml
# (now readable at its short budgets), the teapot alone at short budgets, then
# conference-gpu-1e3.toml with its 2048-spp reference if time is left.
LIMIT=${LIMIT:-280}
source benches/device/prelude.sh
export RAYFLOW_GPU_BATCH_LOG=1
step teapot_1e3 bench.txt 100 $B bench benches/suites/teapot-gpu-1e3.toml --out /tmp/t1e3 --quiet
mkdir -p $RES/teapot_1e3 && ( cd /tmp/t1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/teapot_1e3/ 2>/dev/null )
unset RAYFLOW_GPU_BATCH_LOG
H="render cornell-teapot --size 1024x768 $R"
F=$FAST
for s in 1 2 3; do for t in 0.08 0.09 0.1; do
  n=fast_${t}_s$s; step $n solo.txt 20 $B $H --integrator hybrid --time $t --seed $s $F --exr /tmp/$n.exr; cmpi solo.txt /tmp/$n.exr $REF
done; done
for c in "hyb01:--integrator hybrid --time 0.1" "hyb012:--integrator hybrid --time 0.12" "path01:--integrator path --time 0.1" "path015:--integrator path --time 0.15"; do
  n=${c%%:*}; step $n solo.txt 20 $B $H ${c#*:} --exr /tmp/$n.exr; cmpi solo.txt /tmp/$n.exr $REF
done
C="render ../shared/scenes/conference --size 1920x1200 $R"
step conf_ref conference.txt 60 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
[ -f /tmp/conf_ref.exr ] && ln -sf /tmp/conf_ref.exr ../shared/reference/conference_1920x1200_ref.exr
step conf_1e3 bench.txt $(( LIMIT - SECONDS > 40 ? LIMIT - SECONDS : 40 )) $B bench benches/suites/conference-gpu-1e3.toml --out /tmp/c1e3 --quiet
mkdir -p $RES/conf_1e3 && ( cd /tmp/c1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/conf_1e3/ 2>/dev/null )
imgs img_teapot.tgz /tmp/t1e3/images \( -name 'hybrid_fast_cache__0.1s*' -o -name 'path__0.1s*' \)
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
