#!/usr/bin/env bash
# A render in parts through Slurm on this machine: installs a one-node cluster (Debian's
# slurm-wlm and munge, slurmctld and slurmd here, as root), renders SCENE once in one
# process, then as an N-task array of `rayflow render --part K/N` jobs, merges the parts and
# compares the two images byte for byte. Prints the wall times (one process, the array from
# submission to its last task, the merge).
#
#   scripts/slurm-parts.sh [RAYFLOW_BINARY] [SCENE]        (N=8 SIZE=480x300 SPP=16 by default)
#
# docs/parts.md holds what it printed. Each task renders with one thread
# (RAYON_NUM_THREADS=1), the one-process render with all of them.
set -euo pipefail
B=$(realpath "${1:-target/release/rayflow}")
SCENE=${2:-cornell-teapot}
N=${N:-8}
SIZE=${SIZE:-480x300}
SPP=${SPP:-16}
work=$(mktemp -d /tmp/rayflow-slurm.XXXXXX)
chmod 755 "$work"

# 1. The cluster: one node, this machine.
if ! command -v sbatch >/dev/null; then
  DEBIAN_FRONTEND=noninteractive apt-get install -y slurm-wlm munge
fi
host=$(hostname -s)
cpus=$(nproc)
mem=$(free -m | awk '/^Mem:/ { print int($2 * 0.8) }')
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
cat > /etc/slurm/slurm.conf <<EOF
ClusterName=rayflow
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
[ -s /etc/munge/munge.key ] || mungekey --create --force
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
pgrep -x munged >/dev/null || su -s /bin/sh munge -c "munged" || munged --force
pgrep -x slurmctld >/dev/null || slurmctld
pgrep -x slurmd >/dev/null || slurmd
for _ in $(seq 60); do
  sinfo -h -o %T 2>/dev/null | grep -qE "idle|mixed" && break
  sleep 1
done
sinfo

# 2. One process.
t0=$(date +%s.%N)
"$B" render "$SCENE" --backend cpu --size "$SIZE" --spp "$SPP" --quiet --exr "$work/whole.exr" >/dev/null
t1=$(date +%s.%N)

# 3. The array: part K of N per task.
jid=$(sbatch --parsable --array="0-$((N - 1))" --cpus-per-task=1 -o "$work/task-%a.out" \
  --export=ALL,RAYON_NUM_THREADS=1 \
  --wrap "\"$B\" render \"$SCENE\" --backend cpu --size $SIZE --spp $SPP --quiet --exr \"$work/part_\$SLURM_ARRAY_TASK_ID.exr\" --part \$SLURM_ARRAY_TASK_ID/$N")
while squeue -h -j "$jid" 2>/dev/null | grep -q .; do sleep 0.2; done
t2=$(date +%s.%N)
sacct -j "$jid" -n -o JobID,State,Elapsed 2>/dev/null || true
for k in $(seq 0 $((N - 1))); do
  [ -f "$work/part_$k.exr" ] || { echo "part $k/$N missing:"; cat "$work/task-$k.out"; exit 1; }
done

# 4. The merge, and the comparison.
"$B" merge "$work"/part_*.exr -o "$work/merged.exr" >/dev/null
t3=$(date +%s.%N)
echo "one process: $(echo "$t1 - $t0" | bc) s; $N-part array (submission to the last task): $(echo "$t2 - $t1" | bc) s; merge: $(echo "$t3 - $t2" | bc) s"
if cmp -s "$work/whole.exr" "$work/merged.exr"; then
  echo "merged image = one-process image, byte for byte ($work)"
else
  echo "merged image differs from the one-process image ($work)"
  exit 1
fi
