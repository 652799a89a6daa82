#!/usr/bin/env bash
# svodag-serve's files end to end: what it opens, locks, names and cleans.
#   - a symlink (or another file) renamed over a served DAG between requests
#     is never read: the listing, the file, its meta and its preview;
#   - a file changed in place with its mtime put back is validated again;
#   - a second server on the same root is refused, the first keeps serving;
#   - ended jobs leave no work directory, and errors name files as the
#     client knows them (never the server's absolute paths);
#   - a build past --build-time-limit fails with that error (the build is
#     held at a crash point, so it cannot finish first);
#   - a build past --build-max-voxels fails with the build's error;
#   - a DAG the catalogue cannot describe is refused for its own id only.
#   tests/serve_files_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
source "$(dirname "$0")/test_lib.sh"

root=$work/root inputs=$work/inputs outside=$work/outside
mkdir -p "$root" "$inputs" "$outside"
cp "$mesh" "$inputs/scan.ply"
echo "ply garbage" >"$inputs/bad.ply"
"$svodag" build "$mesh" -o "$root/bunny.svdag" --depth 8 2>/dev/null
"$svodag" build "$mesh" -o "$outside/other.svdag" --depth 7 2>/dev/null
"$svodag" build "$mesh" -o "$work/nine.svdag" --depth 9 2>/dev/null
cp "$root/bunny.svdag" "$root/swap.svdag"
# Debris a server that died left: a work directory no job owns.
mkdir -p "$root/.work/0123456789abcdef/tiles"

# start NAME [args...]: a server on a free port, one of several at once;
# $base_NAME, $pid_NAME (killed at exit with $pids)
start() {
  launch_server "serve-$1" --root "$root" --inputs "$inputs" --build-threads 1 --timeout 5 "${@:2}"
  pids+=("$pid")
  printf -v "pid_$1" %s "$pid"
  printf -v "base_$1" %s "$base"
  pid=
}
stop() { # stop NAME
  local pid_var="pid_$1"
  kill -TERM "${!pid_var}"
  wait "${!pid_var}" || fail "server $1 did not stop cleanly"
}
# code, expect and wait_for here take the server's URL: two servers answer at once.
# code URL [curl args...]: the status; body in $work/body
code() {
  local url=$1
  shift
  rm -f "$work/body"
  curl -s --max-time 20 -o "$work/body" -w '%{http_code}' "$@" "$url"
}
expect() { # expect STATUS URL [curl args...]
  local want=$1 got
  shift
  got=$(code "$@")
  [ "$got" = "$want" ] || fail "$1: status $got, expected $want: $(cat "$work/body")"
}
submit() { # submit BASE JSON: the new build's id
  expect 202 "$1/v1/builds" -H "Content-Type: application/json" -d "$2"
  sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body"
}
job_at() { # BASE ID STATE
  expect 200 "$1/v1/builds/$2"
  seen=$(cat "$work/body")
  grep -q "\"state\":\"$3\"" "$work/body"
}
wait_for() { wait_until "build $2 never reached $3" job_at "$@"; } # wait_for BASE ID STATE
no_server_paths() { # no_server_paths FILE WHAT
  grep -q -e "$work" -e /proc/self "$1" && fail "$2 names a server path: $(cat "$1")"
  return 0
}

start a
A=$base_a

# --- the root's debris is cleaned at start -------------------------------------
[ ! -e "$root/.work/0123456789abcdef" ] || fail "a work directory no job owns was kept"

# --- one server per root ------------------------------------------------------
set +e
timeout 20 "$serve" --root "$root" --inputs "$inputs" --port 0 >"$work/second.out" 2>"$work/second.err"
second=$?
set -e
[ "$second" -ne 0 ] || fail "a second server on the same root started"
grep -q "another svodag-serve (pid $pid_a) is serving this root" "$work/second.err" || fail "the second server's message: $(cat "$work/second.err")"
grep -q listening "$work/second.out" && fail "the second server listened"
expect 200 "$A/v1/dags/bunny"
cmp -s "$work/body" "$root/bunny.svdag" || fail "the first server stopped serving"

# --- a symlink renamed over a served DAG is never followed -------------------
expect 200 "$A/v1/dags/swap"
cmp -s "$work/body" "$root/swap.svdag" || fail "swap: other bytes"
ln -s "$outside/other.svdag" "$root/.swap-link"
mv -T "$root/.swap-link" "$root/swap.svdag"
for path in /v1/dags/swap /v1/dags/swap/meta "/v1/dags/swap/preview.png?width=16&height=16&azimuth=11"; do
  got=$(code "$A$path")
  [ "$got" = 404 ] || fail "GET $path after a symlink was renamed over it: $got"
done
cmp -s "$work/body" "$outside/other.svdag" && fail "the server read the file outside the root"
curl -s "$A/v1/dags" | grep -q '"id":"swap"' && fail "a symlink is listed"
# Another DAG renamed over it is validated and served at once, with its own ETag.
cp "$work/nine.svdag" "$root/.swap-new"
mv -T "$root/.swap-new" "$root/swap.svdag"
expect 200 "$A/v1/dags/swap"
cmp -s "$work/body" "$work/nine.svdag" || fail "the DAG renamed over the symlink is not served"
expect 200 "$A/v1/dags/swap/preview.png?width=16&height=16&azimuth=12"

# --- a file changed in place, its mtime put back, is validated again ----------
stamp=$(stat -c %y "$root/swap.svdag")
printf '\xff' | dd of="$root/swap.svdag" bs=1 seek=$(( $(stat -c %s "$root/swap.svdag") / 2 )) conv=notrunc 2>/dev/null
touch -d "$stamp" "$root/swap.svdag"
expect 500 "$A/v1/dags/swap"
grep -q '"error":"the DAG swap is not valid: swap.svdag: ' "$work/body" || fail "the changed file's error: $(cat "$work/body")"
no_server_paths "$work/body" "a DAG's error"

# --- a FIFO named like a DAG holds no request ---------------------------------
mkfifo "$root/pipe.svdag"
expect 404 "$A/v1/dags/pipe"
expect 200 "$A/v1/dags"
grep -q '"id":"bunny"' "$work/body" || fail "the listing lost bunny: $(cat "$work/body")"

# --- ended jobs leave no work directory; errors name what the client named ------
done_id=$(submit "$A" '{"input": "scan.ply", "depth": 8}')
wait_for "$A" "$done_id" done
wait_gone "$root/.work/$done_id"
bad_id=$(submit "$A" '{"input": "bad.ply", "depth": 6}')
wait_for "$A" "$bad_id" failed
grep -q '"error":"\(error: \)\?bad.ply:1: ' "$work/body" || fail "the failure does not name bad.ply as the client did: $(cat "$work/body")"
no_server_paths "$work/body" "a failed job's error"
wait_gone "$root/.work/$bad_id"
expect 202 "$A/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$inputs/bad.ply"
up_id=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
wait_for "$A" "$up_id" failed
grep -q '"error":"\(error: \)\?upload.ply:1: ' "$work/body" || fail "the upload's failure does not name upload.ply: $(cat "$work/body")"
no_server_paths "$work/body" "a failed upload's error"
stop a

# --- a build past the time limit fails, held so it cannot finish first ---------
SVODAG_CRASH_AT=tile-built:1:stop start b --build-time-limit 1
slow=$(submit "$base_b" '{"input": "scan.ply", "depth": 9}')
wait_for "$base_b" "$slow" failed
grep -q '"error":"the build exceeded the time limit of 1 s"' "$work/body" || fail "the time limit's error: $(cat "$work/body")"
wait_gone "$root/.work/$slow"
[ ! -e "$root/$slow.svdag" ] || fail "a build over its time limit wrote its output"
pgrep -f -- "--work $root/.work/$slow " >/dev/null && fail "the build over its time limit still runs"
stop b

# --- a build past --build-max-voxels fails with the build's own error ----------
start d --build-max-voxels 1000
big=$(submit "$base_d" '{"input": "scan.ply", "depth": 8}')
wait_for "$base_d" "$big" failed
grep -q '"error":"\(error: \)\?the build exceeded its limit of 1000 voxels at tile [0-9]* (' "$work/body" || fail "the voxel limit's error: $(cat "$work/body")"
no_server_paths "$work/body" "the voxel limit's error"
wait_gone "$root/.work/$big"
[ ! -e "$root/$big.svdag" ] || fail "a build over its voxel limit wrote its output"
stop d

# --- a DAG that cannot be described is refused for its own id only -------------
# The first description the server makes throws (an exception no caller
# expects); its start-up scan makes it, for "0", the first id in sorted order.
cp "$root/bunny.svdag" "$root/0.svdag"
SVODAG_CRASH_AT=catalog-describe:1:throw start c
listed_all() { # BASE: the listing names no DAG being validated
  expect 200 "$1/v1/dags"
  seen=$(cat "$work/body")
  grep -q '"validating":\[\]' "$work/body"
}
wait_until "the server never validated its root" listed_all "$base_c"
grep -q '"id":"bunny"' "$work/body" || fail "the listing lost bunny: $(cat "$work/body")"
grep -q '"id":"0"' "$work/body" && fail "a DAG that could not be described is listed"
expect 500 "$base_c/v1/dags/0"
grep -q '0.svdag: cannot describe it' "$work/body" || fail "the refused DAG's error: $(cat "$work/body")"
expect 500 "$base_c/v1/dags/0/meta"
expect 200 "$base_c/v1/dags/bunny/meta"
expect 200 "$base_c/healthz"
stop c
echo "serve_files_test: ok"
