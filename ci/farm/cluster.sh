#!/usr/bin/env bash
# A one-node Slurm cluster on this machine for testing the farm recipe (as root):
#   ci/farm/cluster.sh start   # munged, slurmctld and slurmd on localhost, partition "debug"
#   ci/farm/cluster.sh stop
# Needs Debian's slurm-wlm and munge (ci/install-deps.sh installs them). Fails loudly when a
# daemon does not come up.
set -euo pipefail
conf=/etc/slurm/slurm.conf
case "${1:-}" in
start)
  command -v slurmctld >/dev/null && command -v munged >/dev/null || {
    echo "cluster.sh: slurm-wlm and munge are not installed (run ci/install-deps.sh)" >&2
    exit 1
  }
  [ -f /etc/munge/munge.key ] || mungekey -c
  chown munge:munge /etc/munge/munge.key
  install -d -o munge -g munge -m 0755 /run/munge
  pgrep -x munged >/dev/null || runuser -u munge -- /usr/sbin/munged
  mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
  cat >"$conf" <<CONF
ClusterName=eyerays
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ReturnToService=2
MaxArraySize=10001
NodeName=localhost CPUs=$(nproc) State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
  pgrep -x slurmctld >/dev/null || slurmctld -c
  pgrep -x slurmd >/dev/null || slurmd -N localhost
  for _ in $(seq 60); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
      sinfo
      exit 0
    fi
    sleep 0.5
  done
  echo "cluster.sh: the node did not come up; logs:" >&2
  tail -n 20 /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log >&2 || true
  exit 1
  ;;
stop)
  pkill -x slurmd || true
  pkill -x slurmctld || true
  ;;
*)
  echo "usage: $0 start|stop" >&2
  exit 2
  ;;
esac
