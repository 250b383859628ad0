#!/usr/bin/env bash
# A real single-node Slurm on localhost, for the tests that submit `sbatch --array` jobs.
#   bash scripts/slurm-local.sh start    install (Debian, as root) + configure + start; idempotent
#   bash scripts/slurm-local.sh stop     stop slurmd and slurmctld (munged is left running)
#   bash scripts/slurm-local.sh status   show the daemons and `sinfo`; exit 0 if usable, 1 if not
# Meant for throwaway Debian machines and containers where we are root and there is no systemd:
# the daemons are started directly and tracked through their pid files.
set -euo pipefail

CONF=/etc/slurm/slurm.conf
LOGDIR=/var/log/slurm
MARK="# Written by scpg scripts/slurm-local.sh; rewritten whenever its content would change."
H="$(hostname -s)"

say() { echo "slurm-local: $*" >&2; }
die() { say "ERROR: $*"; exit 1; }

# Is the pid in pid file $1 a live process?
# (The daemons remove their pid file as they exit, so the file may vanish under us.)
pid_of() { cat "$1" 2>/dev/null || true; }
alive() { local pid; pid="$(pid_of "$1")"; [[ -n "${pid}" ]] && kill -0 "${pid}" 2>/dev/null; }

node_state() { { sinfo -h -n "${H}" -o %T 2>/dev/null || true; } | head -n 1; }

# The last error lines of the given logs, less the PMIx plugin's harmless complaints (the
# Debian build looks for a PMIx library it does not depend on); the last lines if none.
show_logs() {
  local f
  for f in "$@"; do
    [[ -s "${f}" ]] || continue
    say "--- ${f}:"
    { grep -Ei 'error|fatal|fail|drain|invalid' "${f}" | grep -Evi 'pmix|MPI:' || tail -n 5 "${f}"; } \
      | tail -n 10 >&2
  done
}
slurm_logs() { show_logs "${LOGDIR}/slurmctld.log" "${LOGDIR}/slurmd.log" "${LOGDIR}"/*.stderr; }

write_conf() {
  local mem cpus
  cpus="$(nproc)"
  # Leave ~1 GiB to the OS; slurmd drains the node if RealMemory exceeds what it finds.
  mem=$(( $(awk '/^MemTotal:/ {print int($2 / 1024)}' /proc/meminfo) - 1024 ))
  # proctrack/linuxproc and task/none instead of the cgroup plugins: containers without systemd
  # or cgroup delegation (and gVisor-like sandboxes) give slurmd no cgroup tree of its own, and
  # the cgroup plugins then refuse to start. linuxproc tracks job processes by parent pid, which
  # is enough for scancel here. No accounting daemon (slurmdbd): sacct reports that accounting
  # storage is disabled, which is expected; `scontrol show job` knows finished jobs for MinJobAge.
  # batch_sched_delay=0, sched_min_interval=0: start the next array task as soon as one ends
  # (Slurm's defaults let a one-node cluster idle ~2 s between short tasks; docs/benchmarks.md).
  # CR_Core_Memory makes --mem count for scheduling; DefMemPerCPU gives jobs that don't ask
  # for memory a share per core, or each would be given the whole node and they'd run serially.
  cat <<EOF
${MARK}
ClusterName=local
SlurmctldHost=${H}
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
DefMemPerCPU=$(( mem / cpus ))
ReturnToService=2
SlurmUser=root
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmdSpoolDir=/var/spool/slurmd
StateSaveLocation=/var/spool/slurmctld
SlurmctldLogFile=${LOGDIR}/slurmctld.log
SlurmdLogFile=${LOGDIR}/slurmd.log
MinJobAge=300
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
MailProg=/bin/true
KillWait=5
NodeName=${H} CPUs=${cpus} RealMemory=${mem} State=UNKNOWN
PartitionName=debug Nodes=${H} Default=YES MaxTime=INFINITE State=UP
EOF
}

stop_daemons() {
  local d pid i
  for d in slurmd slurmctld; do
    pid="$(pid_of "/run/${d}.pid")"
    if [[ -n "${pid}" ]] && kill -0 "${pid}" 2>/dev/null; then
      say "stopping ${d} (pid ${pid})"
      kill "${pid}" 2>/dev/null || true
      for (( i = 0; i < 100; i++ )); do kill -0 "${pid}" 2>/dev/null || break; sleep 0.2; done
      if kill -0 "${pid}" 2>/dev/null; then kill -9 "${pid}" 2>/dev/null || true; sleep 0.5; fi
    fi
    rm -f "/run/${d}.pid"
  done
}

start() {
  [[ "$(id -u)" == 0 ]] || die "must run as root (or: sudo bash scripts/slurm-local.sh start)"
  if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    say "installing slurm-wlm and munge"
    apt-get update -q >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge >&2
  fi

  # munge: the package generates /etc/munge/munge.key; without systemd nothing starts munged.
  mkdir -p /run/munge /var/log/munge /var/lib/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge
  [[ -s /etc/munge/munge.key ]] || su -s /bin/sh munge -c 'mungekey --create' >&2
  if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    say "starting munged"
    su -s /bin/sh munge -c /usr/sbin/munged </dev/null >/dev/null 2>&1 \
      || { show_logs /var/log/munge/munged.log; die "munged did not start"; }
  fi
  munge -n | unmunge 2>&1 | grep -q 'STATUS: *Success' \
    || { show_logs /var/log/munge/munged.log; die "munge -n | unmunge does not report Success"; }

  mkdir -p /etc/slurm /var/spool/slurmd /var/spool/slurmctld "${LOGDIR}"
  local new
  new="$(write_conf)"
  if [[ ! -f "${CONF}" ]] || [[ "$(cat "${CONF}")" != "${new}" ]]; then
    # A configuration this script did not write belongs to a real cluster (or to someone's own
    # setup): never replace it unless asked to.
    if [[ -f "${CONF}" ]] && ! head -n 1 "${CONF}" | grep -qF "${MARK}"; then
      [[ "${SCPG_SLURM_FORCE:-0}" == 1 ]] \
        || die "${CONF} was not written by this script (a real cluster's?): leaving it and its daemons alone; SCPG_SLURM_FORCE=1 replaces it"
      say "replacing ${CONF}, which this script did not write (SCPG_SLURM_FORCE=1)"
    fi
    printf '%s\n' "${new}" > "${CONF}"
    say "wrote ${CONF}"
    if alive /run/slurmctld.pid || alive /run/slurmd.pid; then
      say "configuration changed: restarting the daemons"
      stop_daemons
    fi
  fi

  # The daemons fork into the background themselves; their stdio goes to files so that a caller
  # reading this script's output through a pipe is not kept waiting by them.
  local d
  for d in slurmctld slurmd; do
    if ! alive "/run/${d}.pid"; then
      say "starting ${d}"
      "/usr/sbin/${d}" </dev/null >"${LOGDIR}/${d}.stderr" 2>&1 \
        || { slurm_logs; die "${d} did not start"; }
    fi
  done

  # Wait for the node to register. With ReturnToService=2 a DOWN node comes back by itself once
  # slurmd registers with a valid configuration; a DRAINED one (e.g. after a crash) needs resume.
  local state="" i
  for (( i = 0; i < 120; i++ )); do
    state="$(node_state)"
    case "${state}" in
      idle|mixed|allocated|completing)
        alive /run/slurmd.pid || break  # slurmd exited (e.g. rejected the configuration)
        say "ready: node ${H} is ${state}"; return 0 ;;
      inval*) break ;;  # slurmd found less than the configuration promises; no use waiting
      down|drain*) scontrol update nodename="${H}" state=resume >/dev/null 2>&1 || true ;;
    esac
    sleep 0.5
  done
  slurm_logs
  sinfo -R >&2 || true
  alive /run/slurmd.pid || die "slurmd exited; see ${LOGDIR}/slurmd.log"
  die "node ${H} not usable after 60 s (state: '${state:-no answer from slurmctld}')"
}

status() {
  local ok=0 d state
  for d in slurmctld slurmd; do
    if alive "/run/${d}.pid"; then echo "${d}: running (pid $(pid_of "/run/${d}.pid"))"
    else echo "${d}: not running"; ok=1; fi
  done
  if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then echo "munged: running"
  else echo "munged: not running"; ok=1; fi
  sinfo 2>&1 || ok=1
  state="$(node_state)"
  case "${state}" in idle|mixed|allocated|completing) ;; *) ok=1 ;; esac
  (( ok == 0 )) && say "usable" || say "not usable"
  return "${ok}"
}

# Not root: go on as root through a password-less sudo where there is one.
if [[ "$(id -u)" != 0 && "${1:-}" =~ ^(start|stop)$ ]] && command -v sudo >/dev/null \
  && sudo -n true 2>/dev/null; then
  exec sudo -n bash "${BASH_SOURCE[0]}" "$@"
fi

case "${1:-}" in
  start) start ;;
  stop) stop_daemons; say "stopped" ;;
  status) status ;;
  *) echo "usage: bash scripts/slurm-local.sh start|stop|status" >&2; exit 2 ;;
esac
