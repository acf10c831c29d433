#!/usr/bin/env bash
# Sourced by run.sh on the device machine: the Vulkan loader, the ../shared links the suites
# name, the result folder and its packing into $OUT, and `step`. Set LIMIT (seconds) first;
# NO_PREFIX=1 skips unpacking the loader packages (a machine that has them, or a dry run here).
set -u
: "${OUT:?OUT must name the folder whose files come back}"
if [ -z "${NO_PREFIX:-}" ]; then
  for f in .gl/*.deb; do dpkg -x "$f" / >/dev/null; done
  ldconfig
  export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
fi
# The suites and `rayflow study` look in ../shared (absent on the device): link the carried
# copies there, never over a real one.
mkdir -p ../shared/scenes ../shared/reference
for s in conference dragon; do
  [ -e ../shared/scenes/$s ] || [ ! -e .gpu/scenes/$s ] || ln -s "$PWD/.gpu/scenes/$s" ../shared/scenes/$s
done
REF=../shared/reference/cornell_teapot_1024x768_ref.exr
[ -e $REF ] || [ ! -e .gpu/cornell_teapot_1024x768_ref.exr ] || ln -s "$PWD/.gpu/cornell_teapot_1024x768_ref.exr" $REF
# The binary, and the flags of a quiet GPU render.
B=${B:-.gpu/bin/rayflow}
R="--backend gpu --quiet"
# Every step logs into $RES; after each, $RES is packed into $OUT/results.tgz without images,
# EXRs and films (at most 8 files of 16 MiB come back, and a call cut off at its limit still
# returns the last pack), and the lines worth a first look go to $OUT/summary.txt.
RES=${RES:-/tmp/res}
mkdir -p "$RES" "$OUT"
pack() {
  tar czf "$OUT/results.tgz" -C "$RES" --exclude='*.exr' --exclude='*.film' --exclude='images' . 2>/dev/null
  grep -hE "^===|^rc=|^real|relMSE|rel_mse|records|Mrays|^cache|^hybrid|^rendered|lookup cost|leak|NaN|mismatch|Maximum resident|peak" \
    "$RES"/*.txt > "$OUT/summary.txt" 2>/dev/null
  return 0
}
# imgs NAME DIR [find predicates]: up to 8 of DIR's PNGs into $OUT/NAME (a tgz), dropped when
# over 15 MB.
imgs() {
  local out=$OUT/$1 dir=$2; shift 2
  [ -d "$dir" ] || return 0
  ( cd "$dir" && find . "$@" -name '*.png' | head -8 | tar czf "$out" -T - ) 2>/dev/null
  if [ -f "$out" ] && (( $(stat -c %s "$out") > 15000000 )); then rm -f "$out"; fi
  return 0
}
{ nvidia-smi -L; nproc; date -u; } > "$RES/machine.txt" 2>&1
# step LOG CAP COMMAND: runs the shell command under `time` and a cap of CAP seconds, logging
# into $RES/LOG, unless the batch has run past LIMIT seconds; then packs.
step() {
  local log=$RES/$1 cap=$2 cmd=$3
  if (( SECONDS > LIMIT )); then
    echo "=== SKIPPED at ${SECONDS}s (past LIMIT=$LIMIT): $cmd" >> "$log"
    return 0
  fi
  echo "=== [t=${SECONDS}s, cap ${cap}s] $cmd" >> "$log"
  ( time timeout "$cap" bash -o pipefail -c "$cmd" ) >> "$log" 2>&1
  echo "rc=$?" >> "$log"
  pack
}
export B R RES REF OUT
export -f pack imgs
