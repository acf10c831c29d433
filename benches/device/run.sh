#!/usr/bin/env bash
# run.sh JOBFILE [PART...]: runs the steps a job file lists on the device machine (see
# README.md beside this script), logging into $RES and packing the results into $OUT.
#
# A job file holds one step a line, `CAP LOG COMMAND`: the step's cap in seconds, the log
# file (in $RES) its output goes to, and a shell command, which may use $B (the binary),
# $R (--backend gpu --quiet), $RES, $REF (the 1024x768 teapot reference) and $OUT. `# ...`
# lines are comments; `[NAME]` starts a part. With PART arguments (or PART=a,b) only those
# parts run, in the file's order; without, all of them. List references before the benches
# that need them.
#
# LIMIT (default 560 s): no step starts after it, so a call ends within its 10 minutes.
# DRY=1 prints the steps that would run and runs nothing.
set -u
here=$(dirname "${BASH_SOURCE[0]}")
job=${1:?usage: run.sh JOBFILE [PART...]}
shift
[ -f "$job" ] || { echo "run.sh: no job file $job" >&2; exit 2; }
parts=" ${*:-${PART:-}} "
parts=${parts//,/ }
wanted() { [ "$parts" = "  " ] || [[ "$parts" == *" $1 "* ]]; }

# The steps to run, checked before anything runs: a malformed line stops the job.
steps=()
part=""
n=0
while IFS= read -r line || [ -n "$line" ]; do
  n=$((n + 1))
  trimmed="${line#"${line%%[![:space:]]*}"}"
  case "$trimmed" in
    "" | "#"*) continue ;;
    "["*"]") part=${trimmed#[}; part=${part%]}; continue ;;
  esac
  read -r cap log cmd <<< "$trimmed"
  if ! [[ "$cap" =~ ^[0-9]+$ ]] || [ -z "${cmd:-}" ]; then
    echo "run.sh: $job:$n: expected 'CAP LOG COMMAND', got: $line" >&2
    exit 2
  fi
  wanted "$part" && steps+=("$cap"$'\t'"$log"$'\t'"$cmd")
done < "$job"
if [ ${#steps[@]} -eq 0 ]; then
  echo "run.sh: $job has no steps in part(s)${parts}" >&2
  exit 2
fi

if [ -n "${DRY:-}" ]; then
  for s in "${steps[@]}"; do IFS=$'\t' read -r cap log cmd <<< "$s"; echo "[$cap s -> $log] $cmd"; done
  exit 0
fi

LIMIT=${LIMIT:-560}
source "$here/prelude.sh"
label=${parts// /,}; label=${label#,}; label=${label%,}
echo "=== job $job, parts: ${label:-all}" >> "$RES/job.txt"
for s in "${steps[@]}"; do
  IFS=$'\t' read -r cap log cmd <<< "$s"
  step "$log" "$cap" "$cmd"
done
pack
