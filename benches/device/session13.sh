#!/usr/bin/env bash
# Session 13's batch (~6 min): what session 12's H100 run left.
#  1. teapot-gpu-1e3.toml again, now that a render's clock starts after the whole-pass work
#     items are written (session 12's suite rows carry 66-80 ms of that upload).
#  2. The Conference stall: `hybrid` shadow.rays=4 with the defaults levelled off at 2.1e-3 on
#     the H100 (mf0.05 rr1 did not). Its images and heatmaps come back this time, with the
#     direct+cache image of the same cache, so the records at fault can be found.
#  3. The same at 1000x676 over seeds and settings (paper.toml's `hybrid` levelled off at 5e-4).
#  4. conference-gpu-1e3.toml again after the clock fix.
LIMIT=${LIMIT:-330}
source benches/device/prelude.sh
step teapot_1e3 bench.txt 60 $B bench benches/suites/teapot-gpu-1e3.toml --out /tmp/t1e3 --quiet
mkdir -p $RES/teapot_1e3 && ( cd /tmp/t1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/teapot_1e3/ 2>/dev/null )
C="render ../shared/scenes/conference --size 1920x1200 $R"
step conf_ref conference.txt 60 $B $C --integrator path --spp 2048 --seed 7777 --exr /tmp/conf_ref.exr
[ -f /tmp/conf_ref.exr ] && ln -sf /tmp/conf_ref.exr ../shared/reference/conference_1920x1200_ref.exr
step conf_s4 conference.txt 20 $B $C --integrator hybrid --set shadow.rays=4 --time 2 --exr /tmp/conf_s4.exr -o /tmp/conf_s4.png
cmpi conference.txt /tmp/conf_s4.exr /tmp/conf_ref.exr --heatmap /tmp/conf_s4_heat.png
step conf_dc conference.txt 20 $B $C --integrator direct+cache --spp 16 --cache-records /tmp/conf_records.png --exr /tmp/conf_dc.exr -o /tmp/conf_dc.png
# The same question at 1000x676, where paper.toml's `hybrid` (defaults) levelled off at 5e-4
# (session 11, old defaults: 2.1e-4): luck of one record set (another seed) or the
# session-11 defaults (quad_size 32, miss_fraction 0.005) or the gather roulette (rr 1)?
step ref_c1000 refs.txt 45 $B render ../shared/scenes/conference --backend gpu --spp 4096 --size 1000x676 --quiet --exr /tmp/ref_c1000.exr
H1="render ../shared/scenes/conference --size 1000x676 $R --integrator hybrid --time 2"
for c in "auto:" "seed2:--seed 2" "q32:--set cache.quad_size=32" "old:--set cache.quad_size=32 --set cache.miss_fraction=0.005" "rr1:--set cache.gather_rr_start=1"; do
  n=${c%%:*}; step c1000_$n conference.txt 15 $B $H1 ${c#*:} --exr /tmp/c1000_$n.exr; cmpi conference.txt /tmp/c1000_$n.exr /tmp/ref_c1000.exr
done
step conf_1e3 bench.txt $(( LIMIT - SECONDS > 40 ? LIMIT - SECONDS : 40 )) $B bench benches/suites/conference-gpu-1e3.toml --out /tmp/c1e3 --quiet
mkdir -p $RES/conf_1e3 && ( cd /tmp/c1e3 2>/dev/null && cp -r summary.md results.csv plots $RES/conf_1e3/ 2>/dev/null )
( cd /tmp && tar czf $OUT/img_conf_s4.tgz conf_s4.png conf_s4_heat.png conf_records.png conf_dc.png 2>/dev/null )
[ -f $OUT/img_conf_s4.tgz ] && (( $(stat -c %s $OUT/img_conf_s4.tgz) > 15000000 )) && rm -f $OUT/img_conf_s4.tgz
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
