# A one-node Slurm cluster on loopback for the tests and bench/cluster:
# source it after setting nothing; it defines $base (a temporary folder,
# removed at exit), exports SLURM_CONF, starts munged (unless one runs),
# slurmctld and slurmd, stops them at exit, and defines fail and wait_for.
# Callers check for root and the commands first (exit 77 when missing).
base=$(mktemp -d)
chmod 755 "$base"
pids=()
alive() { local s; s=$(ps -o stat= -p "$1" 2>/dev/null) || return 1; [[ $s != Z* ]]; }
cleanup() {
  scancel --user=root >/dev/null 2>&1 || true
  for p in "${pids[@]}"; do alive "$p" && kill -TERM "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do for _ in $(seq 20); do alive "$p" || break; sleep 0.25; done; kill -KILL "$p" 2>/dev/null || true; done
  rm -rf "$base"
}
trap cleanup EXIT
fail() {
  echo "${0##*/}: FAIL: $*" >&2
  tail -n 5 "$base"/log/* "$base"/work*/slurm/logs/* 2>/dev/null >&2 || true
  exit 1
}
# The cluster not coming up is this machine's matter (no rights, no
# network namespace, ...), not svodag's: the caller skips (exit 77).
start_or_skip() { # start_or_skip SECONDS WHAT COMMAND...
  local until=$((SECONDS + $1)) what=$2
  shift 2
  until "$@" >/dev/null 2>&1; do
    ((SECONDS < until)) || { echo "${0##*/}: SKIP: the local Slurm did not start ($what)"; tail -n 5 "$base"/log/* >&2 || true; exit 77; }
    sleep 0.5
  done
}
wait_for() { # wait_for SECONDS WHAT COMMAND...
  local until=$((SECONDS + $1)) what=$2
  shift 2
  until "$@" >/dev/null 2>&1; do ((SECONDS < until)) || fail "timed out: $what"; sleep 0.5; done
}

# munge: its key and directories as the Debian package expects them; a
# munged already running is used as it is.
mkdir -p "$base/log" "$base/state/ctld" "$base/state/d"
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  install -d -o munge -g munge -m 0700 /etc/munge /var/lib/munge /var/log/munge
  install -d -o munge -g munge -m 0755 /run/munge
  [ -s /etc/munge/munge.key ] || mungekey -c -k /etc/munge/munge.key
  chown munge:munge /etc/munge/munge.key
  chmod 0400 /etc/munge/munge.key
  setpriv --reuid=munge --regid=munge --init-groups /usr/sbin/munged -F >"$base/log/munged" 2>&1 &
  pids+=($!)
  start_or_skip 20 munged bash -c 'munge -n | unmunge'
fi

host=$(hostname -s)
node=$(slurmd -C | head -n1)
[[ $node == NodeName=* ]] || { echo "${0##*/}: SKIP: slurmd -C: $node"; exit 77; }
export SLURM_CONF=$base/slurm.conf
cat >"$SLURM_CONF" <<CONF
ClusterName=svodagtest
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=$base/state/ctld
SlurmdSpoolDir=$base/state/d
SlurmctldPidFile=$base/state/slurmctld.pid
SlurmdPidFile=$base/state/slurmd.pid
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
MailProg=/bin/true
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
${node/NodeName=* CPUs/NodeName=$host CPUs} NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=svodag Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld -D -f "$SLURM_CONF" >"$base/log/slurmctld" 2>&1 &
pids+=($!)
start_or_skip 60 "slurmctld up" bash -c 'scontrol ping | grep -q UP'
slurmd -D -f "$SLURM_CONF" >"$base/log/slurmd" 2>&1 &
pids+=($!)
start_or_skip 90 "node idle" bash -c "[[ \$(sinfo -hN -n $host -o %T) == idle ]]"

