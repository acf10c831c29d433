#!/usr/bin/env bash
# Session 7's last-chance batch (~7 min, for a budget that allows one call): the figures
# list (GPU cache build with its profile and the gather-depth diagnostics, the teapot hybrid
# ladder, the Conference room at 1920x1200 with a 2048-spp reference), the light BVH on the
# Conference room (session7-lights.sh), then the cache cost/accuracy suite, cut off at LIMIT
# (a cut-off bench keeps what finished). No paper suite: it outlasts what is left.
LIMIT=${LIMIT:-420}
source benches/device/prelude.sh
source benches/device/session6-figures.sh
source benches/device/session7-lights.sh
step tune bench.txt $(( LIMIT - SECONDS > 30 ? LIMIT - SECONDS : 30 )) $B bench benches/suites/teapot-gpu-cache.toml --out /tmp/tune --quiet
mkdir -p $RES/tune && ( cd /tmp/tune 2>/dev/null && cp -r summary.md results.csv plots $RES/tune/ 2>/dev/null )
echo "=== batch done at ${SECONDS}s" >> $RES/machine.txt; pack
