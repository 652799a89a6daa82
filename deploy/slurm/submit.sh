#!/usr/bin/env bash
# A svodag build as Slurm jobs: `svodag plan`, then an array job of
# `svodag tile` shards, then `svodag merge` once every shard succeeded.
#
#   deploy/slurm/submit.sh --work DIR -o OUT.svdag [--shards N] [--svodag PATH] -- MESH... [plan options]
#
# e.g. deploy/slurm/submit.sh --work /scratch/city.work -o /data/city.svdag --shards 64 -- city-*.ply --voxel-size 0.05
#
# DIR must be on a file system every node sees. Prints the three job ids.
# A shard that fails leaves the merge pending (afterok); after fixing the
# cause, resubmit that shard and the merge (the commands are printed, and
# written to DIR/slurm/resubmit.txt):
#   sbatch --array=I DIR/slurm/tile.sh && sbatch DIR/slurm/merge.sh
set -euo pipefail

# --- what users change -------------------------------------------------------
PARTITION=${SVODAG_PARTITION:-}          # sbatch -p; empty: the cluster's default
PLAN_TIME=${SVODAG_PLAN_TIME:-02:00:00}  # scan and partition: one pass over the meshes
TILE_TIME=${SVODAG_TILE_TIME:-04:00:00}  # one shard of tiles
MERGE_TIME=${SVODAG_MERGE_TIME:-04:00:00}
CPUS_PER_TASK=${SVODAG_CPUS_PER_TASK:-4}
MEMORY=${SVODAG_MEMORY:-8G}              # sbatch --mem; svodag gets 3/4 of it as --memory
EXTRA_SBATCH=${SVODAG_SBATCH_OPTIONS:-}  # anything else sbatch should get, e.g. "--account=vis --qos=normal"
# -----------------------------------------------------------------------------

work= output= shards=16 svodag=$(command -v svodag || true)
while [ $# -gt 0 ]; do
  case $1 in
    --work) work=$2; shift 2 ;;
    -o|--output) output=$2; shift 2 ;;
    --shards) shards=$2; shift 2 ;;
    --svodag) svodag=$2; shift 2 ;;
    --) shift; break ;;
    *) echo "submit.sh: unknown option $1 (meshes and plan options go after --)" >&2; exit 2 ;;
  esac
done
[ -n "$work" ] && [ -n "$output" ] && [ $# -gt 0 ] || { sed -n '2,16p' "$0" >&2; exit 2; }
[[ "$shards" =~ ^[1-9][0-9]*$ ]] || { echo "submit.sh: --shards $shards: want a positive number" >&2; exit 2; }
[ -x "$svodag" ] || { echo "submit.sh: cannot run svodag (give --svodag PATH)" >&2; exit 2; }
command -v sbatch >/dev/null || { echo "submit.sh: no sbatch here" >&2; exit 2; }

svodag=$(readlink -f "$svodag")
mkdir -p "$work/slurm/logs"
work=$(readlink -f "$work")
output=$(readlink -m "$output")
# Memory for svodag: 3/4 of what Slurm grants, in MiB.
mem_mib=$(awk -v m="$MEMORY" 'BEGIN { u = substr(m, length(m)); v = substr(m, 1, length(m) - 1) + 0
  if (u == "G") v *= 1024; else if (u == "T") v *= 1048576; else if (u != "M") v = m / 1048576; printf "%d", v * 3 / 4 }')

# The meshes and options, quoted for the job script.
plan_args=$(printf '%q ' "$@")
common=(--parsable --cpus-per-task="$CPUS_PER_TASK" --mem="$MEMORY")
[ -n "$PARTITION" ] && common+=(--partition="$PARTITION")
# shellcheck disable=SC2206
[ -n "$EXTRA_SBATCH" ] && common+=($EXTRA_SBATCH)

cat >"$work/slurm/plan.sh" <<SCRIPT
#!/bin/bash
#SBATCH --job-name=svodag-plan
#SBATCH --output=$work/slurm/logs/%x-%j.out
set -euo pipefail
exec "$svodag" plan $plan_args --work "$work" --memory ${mem_mib}M --threads "\${SLURM_CPUS_PER_TASK:-1}" --progress none
SCRIPT
cat >"$work/slurm/tile.sh" <<SCRIPT
#!/bin/bash
#SBATCH --job-name=svodag-tile
#SBATCH --output=$work/slurm/logs/%x-%A_%a.out
set -euo pipefail
exec "$svodag" tile --work "$work" --shard "\${SLURM_ARRAY_TASK_ID}/$shards" --memory ${mem_mib}M --threads "\${SLURM_CPUS_PER_TASK:-1}"
SCRIPT
cat >"$work/slurm/merge.sh" <<SCRIPT
#!/bin/bash
#SBATCH --job-name=svodag-merge
#SBATCH --output=$work/slurm/logs/%x-%j.out
set -euo pipefail
exec "$svodag" merge --work "$work" -o "$output" --memory ${mem_mib}M --threads "\${SLURM_CPUS_PER_TASK:-1}" --force
SCRIPT
chmod +x "$work/slurm/"*.sh

plan=$(sbatch "${common[@]}" --time="$PLAN_TIME" "$work/slurm/plan.sh")
plan=${plan%%;*}
tiles=$(sbatch "${common[@]}" --time="$TILE_TIME" --dependency=afterok:"$plan" --array=0-$((shards - 1)) "$work/slurm/tile.sh")
tiles=${tiles%%;*}
merge=$(sbatch "${common[@]}" --time="$MERGE_TIME" --dependency=afterok:"$tiles" "$work/slurm/merge.sh")
merge=${merge%%;*}
resubmit="sbatch ${common[*]:1} --time=$TILE_TIME --array=I $work/slurm/tile.sh && sbatch ${common[*]:1} --time=$MERGE_TIME $work/slurm/merge.sh"
echo "$resubmit" >"$work/slurm/resubmit.txt"
echo "plan $plan"
echo "tiles $tiles ($shards shards)"
echo "merge $merge"
echo "logs in $work/slurm/logs; a failed shard I: $resubmit"
