#!/usr/bin/env bash
# svodag-serve validates new and changed DAG files on validator threads of
# its own, one validation per file at a time, never on an HTTP thread. A
# validation is held at the crash point catalog-describe (mode hold: that
# thread alone waits, the server goes on) while the test checks that
#   - twelve requests for the file wait for that one validation, and the
#     server's two HTTP threads answer every other request meanwhile;
#   - once it ends, the twelve get the file's description;
#   - past --validation-wait a request is answered 503 with Retry-After
#     and a JSON body saying the DAG is being validated;
#   - the listing does not wait: it names what is being validated;
#   - a file replaced again and again while it is validated is validated
#     once more after, not once per listing;
#   - a server stops at once with a validation held, answering the
#     requests that wait for it 503.
# (A compact file of 66 MB took 7-10 s to validate, one of 600 MB a minute,
# on the HTTP thread of each request that asked.)
#   tests/serve_validation_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
source "$(dirname "$0")/test_lib.sh"

root=$work/root
mkdir -p "$root" "$work/dags"
"$svodag" build "$mesh" -o "$root/held.svdag" --depth 8 2>/dev/null
"$svodag" build "$mesh" -o "$work/dags/six.svdag" --depth 6 2>/dev/null
"$svodag" build "$mesh" -o "$work/dags/seven.svdag" --depth 7 2>/dev/null
cp "$work/dags/six.svdag" "$work/dags/other.svdag"
mkfifo "$work/hold"
export SVODAG_CRASH_HOLD=$work/hold

# --- requests wait for the one validation, holding no HTTP thread --------------
# Two validators: the first validation (held's, the only file at start) is
# held, the second validator takes the files that come after.
SVODAG_CRASH_AT=catalog-describe:1:hold start_server --root "$root" --threads 2 \
  --validation-threads 2 --validation-wait 300
validation_held
clients=()
for k in $(seq 12); do
  curl -s --max-time 300 -o "$work/meta-$k" -w '%{http_code}' "$base/v1/dags/held/meta" >"$work/status-$k" &
  clients+=($!)
done
pids+=("${clients[@]}")
wait_until "the twelve requests never all waited" metric_is svodag_validation_waiting_requests 12
# Both HTTP threads are free: the server answers everything else.
expect 200 GET /healthz
mv "$work/dags/other.svdag" "$root/other.svdag"
expect 200 GET /v1/dags/other/meta # validated by the other validator meanwhile
expect 200 GET /v1/dags
grep -q '"validating":\["held"\]' "$work/body" || fail "the listing does not say held is being validated: $(cat "$work/body")"
grep -q '"id":"other"' "$work/body" || fail "the listing lacks other: $(cat "$work/body")"
grep -q '"id":"held"' "$work/body" && fail "the listing names held before it is validated"
# One validation of held however many asked (and one of other).
[ "$(metric svodag_validations_started_total)" = 2 ] || fail "validations started: $(metric svodag_validations_started_total), expected 2"
for k in $(seq 12); do [ ! -s "$work/status-$k" ] || fail "request $k was answered while held: $(cat "$work/status-$k")"; done
release_validation
wait "${clients[@]}"
expect 200 GET /v1/dags/held/meta
for k in $(seq 12); do
  [ "$(cat "$work/status-$k")" = 200 ] || fail "request $k: status $(cat "$work/status-$k"): $(cat "$work/meta-$k")"
  cmp -s "$work/meta-$k" "$work/body" || fail "request $k got another description: $(head -c 200 "$work/meta-$k")"
done
[ "$(metric svodag_validations_started_total)" = 2 ] || fail "validations started after: $(metric svodag_validations_started_total)"
[ "$(metric svodag_validation_waiting_requests)" = 0 ] || fail "requests still wait"
stop_server

# --- past the wait: 503, Retry-After, and why --------------------------------
# One validator: held (first in order) is held, other waits behind it.
SVODAG_CRASH_AT=catalog-describe:1:hold start_server --root "$root" --validation-wait 1
validation_held
for path in /v1/dags/held /v1/dags/held/meta "/v1/dags/held/preview.png?width=8&height=8" /view/held; do
  expect 503 GET "$path"
  [ -n "$(header Retry-After)" ] || fail "GET $path: 503 without Retry-After"
  grep -q '"error":"the DAG held is being validated; ask again in a moment"' "$work/body" || fail "GET $path: $(cat "$work/body")"
  grep -q '"validating":true' "$work/body" || fail "GET $path: the body does not say validating: $(cat "$work/body")"
done
expect 200 GET /healthz
expect 200 GET /v1/dags
grep -q '"dags":\[\],"validating":\["held","other"\]' "$work/body" || fail "the listing while held: $(cat "$work/body")"

# --- a file replaced while it is validated: validated once more, after ---------
for version in six seven six seven; do
  cp "$work/dags/$version.svdag" "$root/.next"
  mv -T "$root/.next" "$root/held.svdag"
  expect 200 GET /v1/dags
  grep -q '"validating":\["held","other"\]' "$work/body" || fail "the listing of a changing file: $(cat "$work/body")"
  [ "$(metric 'svodag_validations{state="queued"}')" = 2 ] || fail "queued: $(metric 'svodag_validations{state="queued"}'), expected held once and other"
done
[ "$(metric svodag_validations_started_total)" = 1 ] || fail "validations started while held: $(metric svodag_validations_started_total)"
release_validation
wait_validated
[ "$(metric svodag_validations_started_total)" = 3 ] || fail "validations started: $(metric svodag_validations_started_total), expected held, other and held's last version"
expect 200 GET /v1/dags/held/meta
grep -q '"depth":7' "$work/body" || fail "held is not its last version: $(head -c 300 "$work/body")"

# --- a server stops at once with a validation held -----------------------------
# Its waiting requests are answered 503 (none is left suspended, which
# libmicrohttpd cannot stop with), and the held validator is not waited for.
stop_server
SVODAG_CRASH_AT=catalog-describe:1:hold start_server --root "$root" --validation-wait 300
validation_held
clients=()
for k in 1 2 3; do
  curl -s --max-time 300 -o "$work/stopping-$k" -w '%{http_code}' "$base/v1/dags/held/meta" >"$work/stopping-status-$k" &
  clients+=($!)
done
pids+=("${clients[@]}")
wait_until "the three requests never all waited" metric_is svodag_validation_waiting_requests 3
stop_server
wait "${clients[@]}"
for k in 1 2 3; do
  [ "$(cat "$work/stopping-status-$k")" = 503 ] || fail "a request waiting when the server stopped: $(cat "$work/stopping-status-$k") $(cat "$work/stopping-$k")"
done
echo "serve_validation_test: ok"
