#!/usr/bin/env bash
# svodag-serve against nginx serving the same file, with wrk on loopback ->
# docs/serving.md
#   bench/serve/run.sh [BUILD_DIR] [SECONDS_PER_RUN] [SOAK_SECONDS]
# Needs wrk and nginx (Debian: wrk, nginx-light; bench/serve/install.sh).
set -euo pipefail
top=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$top/build}
seconds=${2:-10}
soak=${3:-300}
work=$(mktemp -d)
serve_pid= nginx_pid=
cleanup() {
  [ -n "$serve_pid" ] && kill "$serve_pid" 2>/dev/null || true
  [ -n "$nginx_pid" ] && kill "$nginx_pid" 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
command -v wrk >/dev/null && command -v nginx >/dev/null || { echo "bench/serve: needs wrk and nginx (bash bench/serve/install.sh)" >&2; exit 1; }

# A DAG of about 20 MB: the bunny at 4096^3.
mkdir -p "$work/root"
"$build/apps/svodag" build "$top/data/bunny.ply" -o "$work/root/bunny.svdag" --depth 12 2>/dev/null
size=$(stat -c %s "$work/root/bunny.svdag")
chmod a+rx "$work" "$work/root" && chmod a+r "$work/root/bunny.svdag"  # nginx workers run as another user

# wrk's 128 connections all come from 127.0.0.1: past the per-address limit.
"$build/apps/svodag-serve" --root "$work/root" --port 0 --threads 2 --max-connections-per-ip 1024 >"$work/serve.out" 2>"$work/serve.err" &
serve_pid=$!
for _ in $(seq 100); do
  port=$(sed -n 's/.*127.0.0.1:\([0-9]*\).*/\1/p' "$work/serve.out")
  [ -n "$port" ] && break
  sleep 0.1
done
# nginx as a user would set it up for static files: 2 workers (the cores
# here), sendfile, keep-alive, no access log.
nginx_port=$((port + 1))
cat >"$work/nginx.conf" <<NGINX
worker_processes 2;
daemon off;
pid $work/nginx.pid;
error_log $work/nginx-error.log;
events { worker_connections 4096; }
http {
  access_log off;
  sendfile on;
  tcp_nopush on;
  keepalive_requests 1000000;
  server {
    listen 127.0.0.1:$nginx_port;
    location = /v1/dags/bunny { alias $work/root/bunny.svdag; default_type application/octet-stream; etag on; }
  }
}
NGINX
nginx -c "$work/nginx.conf" -p "$work" &
nginx_pid=$!
sleep 1
curl -sf -o /dev/null "http://127.0.0.1:$nginx_port/v1/dags/bunny" || { echo "nginx did not start" >&2; cat "$work/nginx-error.log" >&2; exit 1; }

# One wrk run: requests/s, p50, p99, errors.
measure() { # measure URL CONNECTIONS [header]
  local url=$1 c=$2 threads=$(( $2 < 2 ? 1 : 2 ))
  shift 2
  local out
  # A 10 s client timeout: at 128 connections a 20 MB body takes seconds, and
  # wrk's default of 2 s would count its own impatience as errors.
  out=$(wrk -t"$threads" -c"$c" -d"${seconds}s" --timeout 10s --latency "$@" "$url")
  local rps p50 p99 errors
  rps=$(awk '/^Requests\/sec/ {print $2}' <<<"$out")
  p50=$(awk '$1 == "50%" {print $2}' <<<"$out")
  p99=$(awk '$1 == "99%" {print $2}' <<<"$out")
  errors=$(awk '/Non-2xx/ {n += $NF} /Socket errors/ {for (i = 4; i <= NF; i += 2) n += $i} END {print n + 0}' <<<"$out")
  echo "$rps $p50 $p99 $errors"
}

{
  echo "# Serving DAGs"
  echo
  echo "Made by \`bench/serve/run.sh\` (commit $(git -C "$top" rev-parse --short HEAD), $(nproc) cores): wrk on loopback"
  echo "against \`svodag-serve --threads 2\` and nginx $(nginx -v 2>&1 | sed 's/.*nginx\///') (2 workers, sendfile) serving the same"
  echo "file ($size bytes, the bunny at 4096³), ${seconds} s per run, client and servers sharing the machine's cores."
  echo
  echo "Goal (issue 5): at least 0.8× nginx's requests/s everywhere, no errors, memory flat over a five-minute run."
  echo
  echo "| request | connections | svodag-serve req/s | p50 | p99 | errors | nginx req/s | p50 | p99 | errors | ratio |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|"
  for kind in range whole; do
    for c in 1 16 128; do
      if [ $kind = range ]; then
        args=(-H "Range: bytes=4096-8191")
        label="4 KiB range"
      else
        args=()
        label="whole file"
      fi
      read -r srps sp50 sp99 serr < <(measure "http://127.0.0.1:$port/v1/dags/bunny" "$c" "${args[@]}")
      read -r nrps np50 np99 nerr < <(measure "http://127.0.0.1:$nginx_port/v1/dags/bunny" "$c" "${args[@]}")
      ratio=$(awk -v a="$srps" -v b="$nrps" 'BEGIN {printf "%.2f", a / b}')
      echo "| $label | $c | $srps | $sp50 | $sp99 | $serr | $nrps | $np50 | $np99 | $nerr | **${ratio}×** |"
    done
  done
  echo
  # Memory over a long run: resident set size of svodag-serve, sampled
  # every 30 s while wrk keeps 16 connections busy with range requests.
  echo "## Memory over ${soak} s (16 connections, 4 KiB ranges)"
  echo
  echo "| t (s) | svodag-serve RSS (MB) |"
  echo "|---|---|"
  wrk -t2 -c16 -d"${soak}s" --timeout 10s -H "Range: bytes=4096-8191" "http://127.0.0.1:$port/v1/dags/bunny" >"$work/soak.txt" &
  wrk_pid=$!
  for t in $(seq 0 30 "$soak"); do
    [ "$t" -gt 0 ] && sleep 30
    kill -0 "$wrk_pid" 2>/dev/null || break
    rss=$(awk '/VmRSS/ {printf "%.1f", $2 / 1024}' "/proc/$serve_pid/status")
    echo "| $t | $rss |"
  done
  wait "$wrk_pid"
  echo
  echo "The soak run: $(awk '/^Requests\/sec/ {print $2}' "$work/soak.txt") req/s, $(awk '/requests in/ {print $1}' "$work/soak.txt") requests," \
    "errors: $(awk '/Non-2xx/ {n += $NF} /Socket errors/ {for (i = 4; i <= NF; i += 2) n += $i} END {print n + 0}' "$work/soak.txt")."
} >"$top/docs/serving.md"
cat "$top/docs/serving.md"
