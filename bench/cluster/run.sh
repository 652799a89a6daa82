#!/usr/bin/env bash
# The build as Slurm jobs on a one-node cluster started here, against
# svodag build of the same input; and what the merge costs as the number of
# tiles grows -> docs/cluster.md
#   bench/cluster/run.sh [BUILD_DIR] [DEPTH]      (root, slurm-wlm and munge)
set -euo pipefail
top=$(cd "$(dirname "$0")/../.." && pwd)
build=$(readlink -f "${1:-$top/build}")
depth=${2:-13}
svodag=$build/apps/svodag
mesh=$top/data/bunny.ply
for c in slurmctld slurmd sbatch munged; do command -v $c >/dev/null || { echo "bench/cluster: needs $c" >&2; exit 1; }; done
[ "$(id -u)" -eq 0 ] || { echo "bench/cluster: needs root (it starts munged and slurmd)" >&2; exit 1; }
# shellcheck source=tests/slurm_local.sh
source "$top/tests/slurm_local.sh"
now() { date +%s.%N; }
seconds() { awk -v a="$1" -v b="$2" 'BEGIN {printf "%.1f", b - a}'; }

# svodag build, one process with both cores.
t0=$(now)
"$svodag" build "$mesh" -o "$base/reference.svdag" --depth "$depth" --threads 2 2>/dev/null
t1=$(now)
single=$(seconds "$t0" "$t1")

rows=""
for shards in 1 2 4; do
  t0=$(now)
  out=$(SVODAG_CPUS_PER_TASK=1 SVODAG_MEMORY=2G SVODAG_PLAN_TIME=00:30:00 SVODAG_TILE_TIME=00:30:00 SVODAG_MERGE_TIME=00:30:00 \
    "$top/deploy/slurm/submit.sh" --work "$base/work-$shards" -o "$base/out-$shards.svdag" --shards "$shards" --svodag "$svodag" -- \
    "$mesh" --depth "$depth")
  merge=$(awk '$1 == "merge" {print $2}' <<<"$out")
  wait_for 3600 "merge $merge" bash -c "[ -z \"\$(squeue -h -j $merge 2>/dev/null)\" ]"
  t1=$(now)
  cmp -s "$base/out-$shards.svdag" "$base/reference.svdag" || fail "$shards shards: not the bytes of svodag build"
  merge_s=$(sed -n 's/.* bytes, \([0-9.]*\) s$/\1/p' "$base/work-$shards/slurm/logs/"svodag-merge-*.out)
  rows+="| $shards | $(seconds "$t0" "$t1") | $merge_s | identical |"$'\n'
done

# The merge alone as the tiles get more (surface tiles hold triangles).
merges=""
for k in 1 2 3 4; do
  tile_depth=$((depth - k))
  rm -rf "$base/m"
  jobs=$("$svodag" plan "$mesh" --work "$base/m" --depth "$depth" --tile-depth "$tile_depth" --threads 2 2>/dev/null | cut -d' ' -f1)
  "$svodag" tile --work "$base/m" --shard 0/1 --threads 2 2>/dev/null
  best=""
  for _ in 1 2 3; do
    "$svodag" merge --work "$base/m" -o "$base/m.svdag" --threads 2 --force --keep-work 2>"$base/merge.err"
    s=$(sed -n 's/.* bytes, \([0-9.]*\) s$/\1/p' "$base/merge.err")
    best=$(awk -v a="$best" -v b="$s" 'BEGIN {print (a == "" || b < a) ? b : a}')
  done
  cmp -s "$base/m.svdag" "$base/reference.svdag" || fail "tile depth $tile_depth: not the bytes of svodag build"
  merges+="| $((1 << (3 * k))) | $jobs | $tile_depth | $best |"$'\n'
done

{
  echo "# Builds on a cluster"
  echo
  echo "Made by \`bench/cluster/run.sh\` (commit $(git -C "$top" rev-parse --short HEAD), $(nproc) cores): a one-node Slurm"
  echo "(Debian's slurm-wlm and munge) on this machine, the bunny at $((1 << depth))³. Every job gets one CPU"
  echo "(\`--cpus-per-task=1\`), so N shards run N at once up to the two cores; \`svodag build\` gets both cores."
  echo "The wall time runs from submitting the three jobs to the merge's end, scheduling included."
  echo
  echo "\`svodag build\` (2 threads): **${single} s**."
  echo
  echo "| shards | submit to merged (s) | merge job (s) | bytes against svodag build |"
  echo "|---|---|---|---|"
  printf '%s' "$rows"
  echo
  echo "## The merge as the tiles get more"
  echo
  echo "\`svodag merge\` alone (2 threads, best of 3) over the same grid cut into more tiles; only tiles that"
  echo "hold triangles are jobs, so a surface fills a fraction of the grid's tiles."
  echo
  echo "| tiles in the grid | tile jobs | tile depth | merge (s) |"
  echo "|---|---|---|---|"
  printf '%s' "$merges"
} >"$top/docs/cluster.md"
cat "$top/docs/cluster.md"
