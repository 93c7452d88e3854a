#!/usr/bin/env bash
# A single-node Slurm on this machine (Debian 12's slurm-wlm 22.05 and munge), to try the
# workflow's Slurm profile: slurmctld and slurmd on this host, one partition "study" with all
# its CPUs and 20000 MB, memory and cores as consumable resources. No systemd needed: the
# daemons are started directly. As root:
#   bash workflow/scripts/slurm_localhost.sh          # install, configure, start; then sinfo
#   bash workflow/scripts/slurm_localhost.sh stop     # stop the daemons it started
# It writes /etc/slurm/slurm.conf (an existing one is kept as slurm.conf.bak-<date>).
set -euo pipefail
node="$(hostname -s)"
conf=/etc/slurm/slurm.conf

stop() {
  for d in slurmd slurmctld; do
    [ -s "/run/slurm/$d.pid" ] && kill "$(cat "/run/slurm/$d.pid")" 2>/dev/null || true
  done
  [ -s /run/munge/munged.pid ] && kill "$(cat /run/munge/munged.pid)" 2>/dev/null || true
}
if [ "${1:-}" = stop ]; then stop; exit 0; fi

command -v slurmctld >/dev/null && command -v munged >/dev/null ||
  apt-get install -y slurm-wlm munge

cpus="$(nproc)"
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/slurm /run/munge
chown slurm:slurm /var/spool/slurmctld /var/log/slurm /run/slurm
chown munge:munge /run/munge
[ -f "$conf" ] && ! grep -q "written by workflow/scripts/slurm_localhost.sh" "$conf" &&
  cp "$conf" "$conf.bak-$(date +%Y%m%d-%H%M%S)"
cat > "$conf" <<EOF
# written by workflow/scripts/slurm_localhost.sh: one node, this host
ClusterName=local
SlurmctldHost=$node
SlurmUser=slurm
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurm/slurmctld.pid
SlurmdPidFile=/run/slurm/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
# no cgroup plugins: this container has no writable cgroup hierarchy of its own
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
# cores and memory are what jobs ask for (--cpus-per-task, --mem)
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
# no slurmdbd: sacct is unavailable, Snakemake falls back to scontrol, which knows a job for
# MinJobAge seconds after it ended
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MinJobAge=3600
ReturnToService=2
SlurmctldTimeout=60
SlurmdTimeout=60
KillWait=60
NodeName=$node CPUs=$cpus RealMemory=20000 State=UNKNOWN
PartitionName=study Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF

pgrep -x munged >/dev/null || runuser -u munge -- /usr/sbin/munged
munge -n | unmunge >/dev/null && echo "munge: ok"
pgrep -x slurmctld >/dev/null || /usr/sbin/slurmctld
pgrep -x slurmd >/dev/null || /usr/sbin/slurmd
for _ in $(seq 30); do
  sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)' && break
  sleep 1
done
sinfo
srun -N1 -n1 hostname
