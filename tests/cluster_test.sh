#!/usr/bin/env bash
# The build in steps, as a cluster runs it: plan, tile shards (concurrently,
# twice, one missing), merge; the result is byte-identical to svodag build.
#   tests/cluster_test.sh SVODAG MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
cd "$work"
cp "$mesh" scan.ply

for fill in surface solid; do
  rm -rf w out.svdag ref.svdag
  "$svodag" build scan.ply -o ref.svdag --depth 10 --tile-depth 7 --fill "$fill" 2>/dev/null
  jobs=$("$svodag" plan scan.ply --work w --depth 10 --tile-depth 7 --fill "$fill" 2>/dev/null)
  [[ "$jobs" =~ ^[0-9]+\ tile\ jobs$ ]] || fail "plan printed '$jobs'"
  python3 -c 'import json, sys; p = json.load(open("w/plan.json")); n = int(sys.argv[1])
assert p["tile_jobs"] == n and len(p["tiles"]) == n and all(t["triangles"] > 0 for t in p["tiles"]), p["tile_jobs"]' "${jobs%% *}" ||
    fail "plan.json does not list the $jobs"
  # Shards 0 and 2 of 3 at once; shard 1 is left out.
  "$svodag" tile --work w --shard 0/3 2>/dev/null &
  a=$!
  "$svodag" tile --work w --shard 2/3 2>/dev/null &
  b=$!
  wait $a || fail "shard 0/3 failed"
  wait $b || fail "shard 2/3 failed"
  set +e
  "$svodag" merge --work w -o out.svdag 2>err; code=$?
  set -e
  [ $code -eq 2 ] || fail "merge with a shard missing exited $code"
  grep -q "tiles are missing or damaged: tiles " err && grep -q "in shards 1/3" err || fail "merge did not name the missing shard: $(cat err)"
  [ ! -e out.svdag ] || fail "a refused merge wrote a file"
  # Running a shard again builds nothing new; the missing one completes it.
  "$svodag" tile --work w --shard 0/3 2>err
  grep -q "shard 0/3: 0 tiles built" err || fail "a shard run twice built again: $(cat err)"
  "$svodag" tile --work w --shard 1/3 2>/dev/null
  "$svodag" merge --work w -o out.svdag 2>/dev/null
  cmp -s out.svdag ref.svdag || fail "$fill: plan/tile/merge differs from svodag build"
  ls -R w | grep -q 'tmp-' && fail "a temporary file was left"
done

# Input errors: a shard of no plan, a bad shard, the same shard twice at once.
mkdir empty
set +e
"$svodag" tile --work empty --shard 0/2 2>err; code=$?
set -e
[ $code -eq 2 ] && grep -q "no plan here" err || fail "tile without a plan: $code $(cat err)"
rm -rf w
"$svodag" plan scan.ply --work w --depth 9 --tile-depth 7 >/dev/null 2>&1
for bad in 2/2 -1/2 1 a/b 1/0; do
  set +e
  "$svodag" tile --work w --shard "$bad" 2>err; code=$?
  set -e
  [ $code -eq 2 ] || fail "--shard $bad exited $code"
done
# While a shard runs: the same shard again, and a merge, are refused.
rm -rf w
"$svodag" plan scan.ply --work w --depth 12 --tile-depth 8 >/dev/null 2>&1
# The shard is held at its first built tile (not assumed to be still running).
SVODAG_CRASH_AT=tile-built:1:stop "$svodag" tile --work w --shard 0/1 --threads 1 2>/dev/null &
a=$!
wait_stopped "$a" "the shard"
set +e
"$svodag" tile --work w --shard 0/1 2>err; same=$?
"$svodag" merge --work w -o x.svdag 2>err2; merge=$?
set -e
kill -CONT $a
wait $a || fail "the running shard failed"
[ $same -eq 9 ] && grep -q "is running already" err || fail "the same shard twice at once: $same $(cat err)"
[ $merge -eq 9 ] && grep -q "another build is using this work directory" err2 || fail "merge during a shard: $merge $(cat err2)"
[ ! -e x.svdag ] || fail "a refused merge wrote a file"
"$svodag" merge --work w -o x.svdag 2>/dev/null
"$svodag" build scan.ply -o y.svdag --depth 12 2>/dev/null
cmp -s x.svdag y.svdag || fail "depth 12: plan/tile/merge differs from svodag build"
# A merge killed after its output is renamed into place, before it cleans up:
# the same merge again finds its output finished (as svodag build does), where
# it refused it as a file that "exists already".
hide_kill_notices
rm -rf w x.svdag y.svdag
"$svodag" plan scan.ply --work w --depth 9 --tile-depth 7 >/dev/null 2>&1
"$svodag" tile --work w --shard 0/1 2>/dev/null
set +e
SVODAG_CRASH_AT=output-renamed:1 "$svodag" merge --work w -o x.svdag 2>/dev/null; code=$?
set -e
[ $code -eq 137 ] || fail "the merge was not killed after its rename: $code"
"$svodag" merge --work w -o x.svdag 2>err || fail "the merge run again after its rename: $(cat err)"
grep -q "x.svdag: written already by this merge" err || fail "the merge run again said: $(cat err)"
[ -z "$(ls w/tiles)" ] || fail "the merge run again left its tiles"
"$svodag" build scan.ply -o y.svdag --depth 9 2>/dev/null
cmp -s x.svdag y.svdag || fail "the merge killed after its rename differs from svodag build"
echo "cluster_test: ok"
