#!/usr/bin/env bash
# deploy/slurm/submit.sh for real: a one-node Slurm cluster (Debian's
# slurm-wlm and munge) started on loopback by this test and stopped after.
# The array build must give the bytes of svodag build; a failing shard
# leaves the merge unrun, `svodag merge` names its tiles, and resubmitting
# just that shard completes the build.
#   tests/slurm_test.sh SVODAG MESH      (exit 77: skipped, no Slurm or not root)
set -euo pipefail
svodag=$(readlink -f "$1")
mesh=$(readlink -f "$2")
top=$(cd "$(dirname "$0")/.." && pwd)
for c in slurmctld slurmd sbatch squeue scontrol munged munge; do
  command -v $c >/dev/null || { echo "slurm_test: SKIP: no $c (apt-get install slurm-wlm munge)"; exit 77; }
done
[ "$(id -u)" -eq 0 ] || { echo "slurm_test: SKIP: needs root to start munged and slurmd"; exit 77; }

# shellcheck source=tests/slurm_local.sh
source "$(dirname "$0")/slurm_local.sh"

job_state() { scontrol -o show job "$1" | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | sort -u | tr '\n' ' '; }
wait_done() { wait_for 300 "jobs $*" bash -c "[ -z \"\$(squeue -h -j $(IFS=,; echo "$*") -t PD,R,CG 2>/dev/null)\" ]"; }
submit() { # submit WORK SVODAG: the job ids in $plan $tiles $merge
  local out
  out=$(SVODAG_CPUS_PER_TASK=1 SVODAG_MEMORY=1G SVODAG_PARTITION=svodag SVODAG_PLAN_TIME=00:10:00 SVODAG_TILE_TIME=00:10:00 \
    SVODAG_MERGE_TIME=00:10:00 "$top/deploy/slurm/submit.sh" --work "$1" -o "$1/out.svdag" --shards 4 --svodag "$2" -- \
    "$mesh" --depth 11 --tile-depth 8)
  plan=$(awk '$1 == "plan" {print $2}' <<<"$out")
  tiles=$(awk '$1 == "tiles" {print $2}' <<<"$out")
  merge=$(awk '$1 == "merge" {print $2}' <<<"$out")
  [ -n "$plan" ] && [ -n "$tiles" ] && [ -n "$merge" ] || fail "submit.sh printed: $out"
}
"$svodag" build "$mesh" -o "$base/reference.svdag" --depth 11 2>/dev/null

# 1. The whole build on the cluster.
submit "$base/work1" "$svodag"
wait_done "$plan" "$tiles" "$merge"
[ "$(job_state "$merge")" = "COMPLETED " ] || fail "merge job: $(job_state "$merge")"
[ "$(job_state "$tiles")" = "COMPLETED " ] || fail "tile array: $(job_state "$tiles")"
cmp -s "$base/work1/out.svdag" "$base/reference.svdag" || fail "the Slurm build differs from svodag build"

# 2. Shard 1 of 4 fails (a wrapper stands in for a node that dies); the
# merge, waiting on every shard, never runs.
cat >"$base/flaky" <<WRAP
#!/bin/bash
if [ -e "$base/break-shard-1" ] && [[ " \$* " == *" --shard 1/4 "* ]]; then echo "node lost" >&2; exit 1; fi
exec "$svodag" "\$@"
WRAP
chmod +x "$base/flaky"
touch "$base/break-shard-1"
submit "$base/work2" "$base/flaky"
wait_for 300 "shards done" bash -c "[ -z \"\$(squeue -h -j $plan,$tiles -t PD,R,CG 2>/dev/null)\" ]"
[[ "$(job_state "$tiles")" == *FAILED* ]] || fail "shard 1 did not fail: $(job_state "$tiles")"
# Slurm has judged the merge's afterok unmeetable: it will not run.
wait_for 60 "the merge's dependency judged never satisfied" bash -c \
  "squeue -h -j $merge -o %r | grep -q DependencyNeverSatisfied"
[ ! -e "$base/work2/out.svdag" ] || fail "the merge ran after a failed shard"
scancel "$merge"
set +e
"$svodag" merge --work "$base/work2" -o "$base/work2/out.svdag" 2>"$base/err"; code=$?
set -e
[ $code -eq 2 ] && grep -q "in shards 1/4" "$base/err" || fail "merge did not name shard 1/4: $(cat "$base/err")"
# Resubmit just that shard, then the merge.
rm "$base/break-shard-1"
redo=$(sbatch --parsable --partition=svodag --cpus-per-task=1 --mem=1G --array=1 "$base/work2/slurm/tile.sh")
redo=${redo%%;*}
again=$(sbatch --parsable --partition=svodag --cpus-per-task=1 --mem=1G --dependency=afterok:"$redo" "$base/work2/slurm/merge.sh")
again=${again%%;*}
wait_done "$redo" "$again"
[ "$(job_state "$again")" = "COMPLETED " ] || fail "the resubmitted merge: $(job_state "$again")"
cmp -s "$base/work2/out.svdag" "$base/reference.svdag" || fail "the build after resubmitting a shard differs"
echo "slurm_test: ok"
