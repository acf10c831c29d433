#!/usr/bin/env bash
# Shared prologue of the device batches (sourced by session4.sh and session4-quick.sh): the
# loader prefix, the ../shared links the suites need, the result folder and its packing, and
# the `step` / `cmpi` helpers. LIMIT (seconds) must be set before sourcing.
set -u
[ -n "${NO_PREFIX:-}" ] || { for f in .gl/*.deb; do dpkg -x $f / >/dev/null; done; ldconfig; }
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
export RAYFLOW_SCENES=$PWD/.gpu/scenes
mkdir -p ../shared/scenes ../shared/reference
# The suites name ../shared (absent on the device): link the carried copies, never over a real one.
[ -e ../shared/scenes/conference ] || ln -s $PWD/.gpu/scenes/conference ../shared/scenes/conference
[ -e ../shared/scenes/dragon ] || ln -s $PWD/.gpu/scenes/dragon ../shared/scenes/dragon
[ -e ../shared/reference/cornell_teapot_1024x768_ref.exr ] || ln -s $PWD/.gpu/cornell_teapot_1024x768_ref.exr ../shared/reference/cornell_teapot_1024x768_ref.exr
B=${B:-.gpu/bin/rayflow}
# Everything goes to $RES, packed into $OUT/results.tgz after every step (at most 8 files
# come back, and a call cut off at its limit still returns the last pack).
RES=/tmp/res; mkdir -p $RES
pack() { tar czf $OUT/results.tgz -C $RES . 2>/dev/null; grep -hE "^===|^rc=|^real|relMSE|rel_mse|records|Mrays|paths/s|^cache|^hybrid|^rendered|lookup cost|leak|NaN|mismatch|self-hit|Maximum resident|peak" $RES/*.txt > $OUT/summary.txt 2>/dev/null; }
REF=.gpu/cornell_teapot_1024x768_ref.exr
{ nvidia-smi -L; nproc; date -u; } > $RES/machine.txt 2>&1
# step NAME LOG CAP CMD...: runs CMD under `time` and a cap, unless the batch is past LIMIT.
step() {
  local name=$1 log=$RES/$2 cap=$3; shift 3
  if (( SECONDS > LIMIT )); then echo "=== $name: SKIPPED (batch at ${SECONDS}s)" >> $log; return; fi
  echo "=== $name [t=${SECONDS}s]: $*" >> $log
  ( time timeout $cap "$@" ) >> $log 2>&1; echo "rc=$?" >> $log; pack
}
cmpi() { local log=$RES/$1; shift; echo "=== compare $*" >> $log; timeout 20 $B compare "$@" >> $log 2>&1; }
R="--backend gpu --quiet"
# The suites' "fast cache" (teapot-gpu-1e3.toml): coarse placement, 8x24 gather sectors.
FAST="--set cache.quad_size=64 --set cache.position_threshold=16 --set cache.sectors_theta=8 --set cache.sectors_phi=24"
# imgs OUTNAME DIR [find predicates]: up to 8 of DIR's PNGs into $OUT/OUTNAME (a tgz), left out
# if over 15 MB (each file that comes back must stay under 16 MiB).
imgs() { local out=$OUT/$1 dir=$2; shift 2; [ -d $dir ] || return; ( cd $dir && find . "$@" -name '*.png' | head -8 | tar czf $out -T - ) 2>/dev/null; [ -f $out ] && (( $(stat -c %s $out) > 15000000 )) && rm -f $out; }
