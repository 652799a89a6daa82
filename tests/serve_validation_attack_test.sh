#!/usr/bin/env bash
# Hostile cases of svodag-serve's validation on validator threads (the
# cases and what was seen: docs/robustness.md, "Attack validation"). Each
# validation is held at the crash point catalog-describe (mode hold), never
# raced against the clock:
#   - a server stopped (SIGTERM) while requests wait for a held validation
#     answers every one of them 503 with Retry-After before it goes, and
#     stops at once;
#   - a file truncated, grown, renamed or deleted while it is validated: the
#     request waiting for it gets the verdict on what is there (500 naming
#     the cut or the tail, 404), and the server goes on;
#   - a client that hangs up while it waits costs nothing after;
#   - thirty new files asked for at once with one validator held: all wait
#     (no HTTP thread held), each is validated once, all get 200;
#   - a client stopped (SIGSTOP) while the answer is due gets every byte;
#   - ids spelled with percent escapes, ../, too long, a leading dot;
#   - a build published into the root, its validation held: 503 with
#     Retry-After and named in the listing until it ends;
#   - a FIFO, a directory, a symlink named ID.svdag: 404, never listed.
#   tests/serve_validation_attack_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
source "$(dirname "$0")/test_lib.sh"

root=$work/root
mkdir -p "$root" "$work/dags"
"$svodag" build "$mesh" -o "$work/dags/eight.svdag" --depth 8 2>/dev/null
"$svodag" build "$mesh" -o "$work/dags/six.svdag" --depth 6 2>/dev/null
cp "$work/dags/eight.svdag" "$root/held.svdag"
mkfifo "$work/hold"
export SVODAG_CRASH_HOLD=$work/hold

# ask K PATH: GET PATH in the background; status in $work/status-K, body
# in $work/body-K, headers in $work/headers-K; its pid joins `clients`.
clients=()
ask() {
  curl -s --max-time 300 -o "$work/body-$1" -D "$work/headers-$1" -w '%{http_code}' "$base$2" >"$work/status-$1" &
  clients+=($!)
  pids+=($!)
}
status_of() { cat "$work/status-$1"; }

# --- SIGTERM while requests wait: each answered 503, the server stops at once ---
# Six rounds: without the wait for the answers, libmicrohttpd's stop won the
# race to the resumed connections about one stop in two (one round: the
# test failed 5 runs in 10).
cp "$work/dags/six.svdag" "$root/queued.svdag" # behind the held one
for round in $(seq 6); do
  SVODAG_CRASH_AT=catalog-describe:1:hold start_server --root "$root" --validation-wait 300 --threads 2
  validation_held
  clients=()
  for k in $(seq 6); do ask "$k" /v1/dags/held/meta; done
  ask 7 /v1/dags/queued/meta
  wait_until "the requests never all waited" metric_is svodag_validation_waiting_requests 7
  kill -TERM "$pid"
  wait "$pid" || fail "the server stopped with status $?"
  pid=
  wait "${clients[@]}" || true
  pids=() # all ended
  for k in $(seq 7); do
    [ "$(status_of "$k")" = 503 ] || fail "round $round, request $k, waiting when the server stopped: status $(status_of "$k") (000: closed unanswered)"
    grep -qi '^Retry-After: ' "$work/headers-$k" || fail "request $k: 503 without Retry-After"
    grep -q '"validating":true' "$work/body-$k" || fail "request $k: $(cat "$work/body-$k")"
  done
done
rm "$root/queued.svdag"

# --- a file truncated, grown, renamed or deleted while it is validated --------
# The validation reads the inode it opened; each waiter gets the verdict on
# what it read, or 404 once the name is gone, and the server goes on.
for change in truncate grow rename delete; do
  cp "$work/dags/eight.svdag" "$root/held.svdag"
  SVODAG_CRASH_AT=catalog-describe:1:hold start_server --root "$root" --validation-wait 300
  validation_held
  clients=()
  ask 1 /v1/dags/held/meta
  wait_until "the request never waited ($change)" metric_is svodag_validation_waiting_requests 1
  case $change in
    truncate) truncate -s $(($(stat -c %s "$root/held.svdag") / 2)) "$root/held.svdag" ;;
    grow) printf 'tail' >>"$root/held.svdag" ;;
    rename) mv "$root/held.svdag" "$root/moved.svdag" ;;
    delete) rm "$root/held.svdag" ;;
  esac
  release_validation
  wait "${clients[@]}" || true
  case $change in
    truncate) want=500 says='file is truncated' ;;
    grow) want=500 says='4 bytes follow the last section' ;;
    rename | delete) want=404 says='"error":"no DAG held"' ;;
  esac
  [ "$(status_of 1)" = $want ] || fail "$change while validated: status $(status_of 1), expected $want: $(cat "$work/body-1")"
  grep -q "$says" "$work/body-1" || fail "$change while validated: $(cat "$work/body-1")"
  expect 200 GET /healthz
  if [ $change = rename ]; then
    expect 200 GET /v1/dags/moved/meta
    rm "$root/moved.svdag"
  fi
  stop_server
done

# --- a client that hangs up while it waits ------------------------------------
cp "$work/dags/eight.svdag" "$root/held.svdag"
SVODAG_CRASH_AT=catalog-describe:1:hold start_server --root "$root" --validation-wait 300
validation_held
clients=()
ask 1 /v1/dags/held
wait_until "the request never waited" metric_is svodag_validation_waiting_requests 1
kill "${clients[0]}"
wait "${clients[0]}" || true
release_validation
wait_until "a gone client still counts as waiting" metric_is svodag_validation_waiting_requests 0
expect 200 GET /v1/dags/held/meta
stop_server

# --- a client that does not read when its validation ends ---------------------
# Stopped (SIGSTOP) while it waits for the whole file: the server answers
# everyone else meanwhile, and the client gets every byte once it goes on.
SVODAG_CRASH_AT=catalog-describe:1:hold start_server --root "$root" --validation-wait 300
validation_held
clients=()
ask 1 /v1/dags/held
wait_until "the request never waited" metric_is svodag_validation_waiting_requests 1
kill -STOP "${clients[0]}"
release_validation
wait_until "the validation never ended" metric_is svodag_validation_waiting_requests 0
expect 200 GET /v1/dags/held/meta
expect 200 GET /healthz
kill -CONT "${clients[0]}"
wait "${clients[0]}" || true
[ "$(status_of 1)" = 200 ] || fail "the slow client: status $(status_of 1)"
cmp -s "$work/body-1" "$root/held.svdag" || fail "the slow client did not get the file's bytes"
stop_server

# --- ids spelled with escapes --------------------------------------------------
start_server --root "$root" --validation-wait 300
expect 200 GET /v1/dags/%68eld/meta # "held", percent-encoded: the same DAG
grep -q '"id":"held"' "$work/body" || fail "%68eld: $(cat "$work/body")"
expect 404 GET /v1/dags/..%2Fheld/meta
expect 400 GET "/v1/dags/$(printf 'x%.0s' $(seq 129))/meta"
expect 400 GET /v1/dags/.held/meta
stop_server

# --- more new files than validators and HTTP threads ---------------------------
# held is held on the one validator; thirty new files wait behind it, each
# request suspended (the two HTTP threads answer meanwhile).
for k in $(seq 30); do cp "$work/dags/six.svdag" "$root/new$k.svdag"; done
SVODAG_CRASH_AT=catalog-describe:1:hold start_server --root "$root" --validation-wait 300 --threads 2
validation_held
clients=()
for k in $(seq 30); do ask "$k" "/v1/dags/new$k/meta"; done
wait_until "the thirty never all waited" metric_is svodag_validation_waiting_requests 30
expect 200 GET /healthz
[ "$(metric 'svodag_validations{state="queued"}')" = 30 ] || fail "queued: $(metric 'svodag_validations{state="queued"}'), expected 30"
release_validation
wait "${clients[@]}" || true
for k in $(seq 30); do
  [ "$(status_of "$k")" = 200 ] || fail "new$k: status $(status_of "$k"): $(cat "$work/body-$k")"
done
[ "$(metric svodag_validations_started_total)" = 31 ] || fail "validations started: $(metric svodag_validations_started_total), expected 31 (each file once)"
stop_server
rm "$root"/new*.svdag

# --- a build published into the root, its validation held ---------------------
# The build's file is validated when it is first asked for: 503 with
# Retry-After while held, named in the listing, 200 after.
inputs=$work/inputs
mkdir -p "$inputs"
cp "$mesh" "$inputs/scan.ply"
echo "s3cret" >"$work/token"
SVODAG_CRASH_AT=catalog-describe:2:hold start_server --root "$root" --inputs "$inputs" \
  --token-file "$work/token" --validation-wait 0
wait_validated # held, the first validation
expect 202 POST /v1/builds -H "Authorization: Bearer s3cret" -H "Content-Type: application/json" -d '{"input": "scan.ply", "depth": 6}'
build=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
wait_for "$build" done
expect 503 GET "/v1/dags/$build/meta"
[ -n "$(header Retry-After)" ] || fail "the build's DAG: 503 without Retry-After"
validation_held
expect 503 GET "/v1/dags/$build/meta"
expect 200 GET /v1/dags
grep -q "\"validating\":\[\"$build\"\]" "$work/body" || fail "the listing while the build's DAG is held: $(cat "$work/body")"
release_validation
wait_validated
grep -q "\"id\":\"$build\"" "$work/body" || fail "the build's DAG is not listed: $(cat "$work/body")"
expect 200 GET "/v1/dags/$build/meta"
stop_server
rm "$root/$build.svdag"

# --- a FIFO, a directory and symlinks named ID.svdag ---------------------------
mkfifo "$root/fifo.svdag"
mkdir "$root/dir.svdag"
ln -s held.svdag "$root/link.svdag"
ln -s /etc/passwd "$root/outside.svdag"
start_server --root "$root"
wait_validated
[ "$(grep -o '"id":"[^"]*"' "$work/body")" = '"id":"held"' ] || fail "the listing: $(cat "$work/body")"
grep -q '"validating":\[\]' "$work/body" || fail "the listing: $(cat "$work/body")"
for id in fifo dir link outside; do
  expect 404 GET "/v1/dags/$id/meta"
  grep -q "\"error\":\"no DAG $id\"" "$work/body" || fail "$id: $(cat "$work/body")"
done
expect 200 GET /healthz
stop_server

echo "serve_validation_attack_test: ok"
