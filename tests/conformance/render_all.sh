#!/usr/bin/env bash
# render_all.sh BINARY "FLAGS" OUTDIR: renders every scene of tests/data/conformance/suite.toml
# with rayflow `path` at its test spp and seed 1 (as tests/conformance.rs does) and compares
# each with its Mitsuba reference; for a machine without cargo (the GPU machine's job
# benches/device/jobs/conformance-glass.job), or to look at the images:
#   tests/conformance/render_all.sh target/release/rayflow "--backend cpu --quiet" target/conformance
set -u
bin=${1:?usage: render_all.sh BINARY FLAGS OUTDIR}
flags=${2:-}
out=${3:?usage: render_all.sh BINARY FLAGS OUTDIR}
data=$(dirname "${BASH_SOURCE[0]}")/../data/conformance
mkdir -p "$out"
# suite.toml's [[scene]] tables: name, file, spp and the optional `set = ["KEY=VALUE", ...]`,
# one line per scene: NAME FILE SPP [KEY=VALUE...].
awk '/^\[\[scene\]\]/ {if (n) print n, f, p, s; n = ""; s = ""}
     /^name = /{n=$3} /^file = /{f=$3} /^spp = /{p=$3}
     /^set = /{s=$0; sub(/^set = \[/, "", s); sub(/\]$/, "", s); gsub(/[",]/, " ", s)}
     END {if (n) print n, f, p, s}' "$data/suite.toml" | tr -d '"' |
while read -r name file spp sets; do
  extra=()
  for kv in $sets; do extra+=(--set "$kv"); done
  echo "== $name: $spp spp ${extra[*]}"
  # shellcheck disable=SC2086
  "$bin" render "$data/$file" $flags --spp "$spp" --seed 1 "${extra[@]}" --exr "$out/$name.exr" -o "$out/$name.png" &&
    "$bin" compare "$out/$name.exr" "$data/$name.exr"
done
