#!/usr/bin/env bash
# CLIENTS clients ask at once for the /meta of a DAG the server has not
# validated yet (renamed into its root after it started), and a /healthz
# goes out half a second later: each answer's status and time, and the
# server's CPU time over the run (one validation, or one per client) ->
# docs/serving.md ("A new DAG asked for by several clients at once").
#   bench/serve/validation.sh SVODAG_SERVE DAG [CLIENTS] [SERVER ARGS...]
set -euo pipefail
serve=$1
dag=$2
clients=${3:-4}
shift $(($# < 3 ? $# : 3))
work=$(mktemp -d)
serve_pid=
cleanup() {
  [ -n "$serve_pid" ] && kill "$serve_pid" 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
mkdir -p "$work/root"
"$serve" --root "$work/root" --port 0 --threads 2 "$@" >"$work/serve.out" 2>"$work/serve.err" &
serve_pid=$!
for _ in $(seq 200); do
  port=$(sed -n 's/.*listening on http:\/\/127.0.0.1:\([0-9]*\).*/\1/p' "$work/serve.out")
  [ -n "$port" ] && break
  sleep 0.05
done
[ -n "$port" ] || { echo "the server did not start: $(cat "$work/serve.err")" >&2; exit 1; }
base=http://127.0.0.1:$port
cpu() { awk '{print $14 + $15}' "/proc/$serve_pid/stat"; } # user + system, in clock ticks
cp "$dag" "$work/root/.new"
before=$(cpu)
mv "$work/root/.new" "$work/root/big.svdag"
waiters=()
for k in $(seq "$clients"); do
  curl -s -o /dev/null -w '%{http_code} %{time_total}\n' --max-time 900 "$base/v1/dags/big/meta" >"$work/client-$k" &
  waiters+=($!)
done
sleep 0.5
health=$(curl -s -o /dev/null -w '%{http_code} %{time_total}' --max-time 900 "$base/healthz")
wait "${waiters[@]}"
after=$(cpu)
echo "DAG: $(basename "$dag") ($(stat -c %s "$dag") bytes); $clients clients; server args: --threads 2 $*"
for k in $(seq "$clients"); do echo "client $k: $(cat "$work/client-$k")"; done
echo "healthz (sent 0.5 s after): $health"
echo "server CPU over the run: $(echo "$before $after $(getconf CLK_TCK)" | awk '{printf "%.1f s", ($2 - $1) / $3}')"
curl -s "$base/metrics" | grep '^svodag_validations_started_total' || true
