#!/usr/bin/env bash
# svodag-serve end to end: the real server on a free loopback port, talked to
# with curl. Every endpoint, the security cases, a kill -9 during a build
# and a restart that resumes it, and readers while a build writes. A build
# the test acts on is held at a crash point (SVODAG_CRASH_AT=...:stop), never
# assumed to be still running.
#   tests/serve_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
source "$(dirname "$0")/test_lib.sh"

root=$work/root inputs=$work/inputs outside=$work/outside
mkdir -p "$root" "$inputs/sub" "$outside"
cp "$mesh" "$inputs/scan.ply"
cp "$mesh" "$inputs/sub/deep.ply"
cp "$mesh" "$outside/secret.ply"
ln -s "$outside/secret.ply" "$inputs/escape.ply"
echo "ply garbage" >"$inputs/bad.ply"
"$svodag" build "$mesh" -o "$root/bunny.svdag" --depth 8 2>/dev/null
"$svodag" build "$mesh" -o "$outside/other.svdag" --depth 7 2>/dev/null
ln -s "$outside/other.svdag" "$root/evil.svdag"
# A damaged DAG (one byte flipped in the middle) and an upload left behind by
# a server that died while receiving it.
cp "$root/bunny.svdag" "$root/broken.svdag"
printf '\xff' | dd of="$root/broken.svdag" bs=1 seek=$(( $(stat -c %s "$root/bunny.svdag") / 2 )) conv=notrunc 2>/dev/null
mkdir -p "$root/.uploads"
echo "half a mesh" >"$root/.uploads/upload-stale1"
echo "s3cret-token" >"$work/token"

serve_here() { # NO_TOKEN=1: without --token-file
  local token=(--token-file "$work/token")
  [ "${NO_TOKEN:-}" = 1 ] && token=()
  start_server --root "$root" --inputs "$inputs" "${token[@]}" --max-upload 2M --timeout 2 --max-previews 2 \
    --build-threads 1 "$@"
}
auth=(-H "Authorization: Bearer s3cret-token")
json_error() { grep -q '"error"' "$work/body" || fail "no JSON error body: $(cat "$work/body")"; }
# Builds of a server started so stop at their first built tile.
hold=tile-built:1:stop
submit() { # submit JSON: the new build's id
  expect 202 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d "$1"
  sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body"
}

serve_here

# --- health, metrics, listing ---------------------------------------------------
expect 200 GET /healthz
grep -q '"ok"' "$work/body" || fail "healthz body"
wait_validated
grep -q '"id":"bunny"' "$work/body" || fail "the DAG is not listed: $(cat "$work/body")"
grep -q '"depth":8' "$work/body" || fail "listing lacks the depth"
grep -q 'evil' "$work/body" && fail "a symlink out of the root is listed"
grep -q 'broken' "$work/body" && fail "a damaged DAG is listed"
expect 500 GET /v1/dags/broken
grep -q 'is not valid' "$work/body" || fail "the damaged DAG's error: $(cat "$work/body")"
[ ! -e "$root/.uploads/upload-stale1" ] || fail "a stale upload was kept"
[ "$(header Access-Control-Allow-Origin)" = "*" ] || fail "no CORS header"

# --- the file: ETag, 304, HEAD, ranges ------------------------------------------------
size=$(stat -c %s "$root/bunny.svdag")
expect 200 GET /v1/dags/bunny
cmp -s "$work/body" "$root/bunny.svdag" || fail "GET gave other bytes"
etag=$(header ETag)
[[ "$etag" =~ ^\"[0-9a-f]{16}\"$ ]] || fail "ETag $etag"
[ "$(header Content-Length)" = "$size" ] || fail "Content-Length"
[ -n "$(header Last-Modified)" ] && [ -n "$(header Cache-Control)" ] || fail "Last-Modified / Cache-Control missing"
[ "$(header Accept-Ranges)" = bytes ] || fail "Accept-Ranges"
grep -q "\"checksum\":\"${etag//\"/}\"" <(curl -s "$base/v1/dags") || fail "the listing's checksum is not the ETag"
expect 304 GET /v1/dags/bunny -H "If-None-Match: $etag"
[ ! -s "$work/body" ] || fail "304 with a body"
touch "$work/body"
expect 200 GET /v1/dags/bunny -H 'If-None-Match: "0000000000000000"'
curl -s -I "$base/v1/dags/bunny" -o /dev/null -D "$work/headers" -w '%{size_download}' | grep -qx 0 || fail "HEAD sent a body"
[ "$(header Content-Length)" = "$size" ] || fail "HEAD Content-Length"
expect 206 GET /v1/dags/bunny -H "Range: bytes=0-15"
cmp -s "$work/body" <(head -c 16 "$root/bunny.svdag") || fail "range 0-15"
[ "$(header Content-Range)" = "bytes 0-15/$size" ] || fail "Content-Range $(header Content-Range)"
expect 206 GET /v1/dags/bunny -H "Range: bytes=-10"
cmp -s "$work/body" <(tail -c 10 "$root/bunny.svdag") || fail "suffix range"
expect 206 GET /v1/dags/bunny -H "Range: bytes=$((size - 5))-"
cmp -s "$work/body" <(tail -c 5 "$root/bunny.svdag") || fail "open range"
expect 206 GET /v1/dags/bunny -H "Range: bytes=0-3, 100-103"
header Content-Type | grep -q "multipart/byteranges; boundary=" || fail "multipart type"
grep -aq "Content-Range: bytes 0-3/$size" "$work/body" && grep -aq "Content-Range: bytes 100-103/$size" "$work/body" || fail "multipart parts"
# Overlapping ranges are sent once; an unknown unit is ignored.
expect 206 GET /v1/dags/bunny -H "Range: bytes=0-99, 50-149, 0-"
[ "$(header Content-Range)" = "bytes 0-$((size - 1))/$size" ] || fail "overlapping ranges were not merged: $(header Content-Range)"
expect 200 GET /v1/dags/bunny -H "Range: items=0-3"
expect 416 GET /v1/dags/bunny -H "Range: bytes=$size-"
[ "$(header Content-Range)" = "bytes */$size" ] || fail "416 Content-Range"
json_error
expect 400 GET /v1/dags/bunny -H "Range: bytes=abc"
json_error
expect 400 GET /v1/dags/bunny -H "Range: bytes=10-5"
code GET /v1/dags/bunny -H "Range: bytes=0-3" -H 'If-Range: "1111111111111111"' | grep -qx 200 || fail "If-Range with another ETag must give the whole file"

# --- meta: the level table locates each level -----------------------------------
expect 200 GET /v1/dags/bunny/meta
python3 - "$work/body" "$root/bunny.svdag" <<'PY' || fail "meta"
import json, sys
meta = json.load(open(sys.argv[1]))
data = open(sys.argv[2], "rb").read()
assert meta["header"]["depth"] == 8 and len(meta["levels"]) == 7, meta
last = meta["levels"][-1]
assert last["kind"] == "leaves" and last["offset"] + last["bytes"] <= len(data)
assert meta["metadata"]["tool"] == "svodag"
PY

# --- names that must never reach the file system ---------------------------------
for path in "/v1/dags/..%2F..%2Fetc%2Fpasswd" "/v1/dags/%2e%2e" "/v1/dags/.hidden" "/v1/dags/a%00b" "/v1/dags/a%2Fb" \
  "/v1/dags/$(printf 'x%.0s' $(seq 200))" "/v1/dags/evil" "/v1/dags/..%2Foutside%2Fother" "/v1/builds/..%2F..%2Fetc"; do
  got=$(code GET "$path")
  [ "$got" = 400 ] || [ "$got" = 404 ] || fail "GET $path gave $got"
  json_error
done
for input in '../outside/secret.ply' '/etc/passwd' 'escape.ply' 'sub/../../outside/secret.ply' 'a\u0000b.ply' \
  "$(printf 'y%.0s' $(seq 300)).ply" 'missing.ply' ''; do
  got=$(code POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d "{\"input\": \"$input\", \"depth\": 6}")
  [ "$got" = 400 ] || [ "$got" = 404 ] || fail "build of \"$input\" gave $got: $(cat "$work/body")"
  json_error
done

# --- malformed requests, auth -----------------------------------------------------
expect 401 POST /v1/builds -H "Content-Type: application/json" -d '{"input": "scan.ply"}'
[ -n "$(header WWW-Authenticate)" ] || fail "401 without WWW-Authenticate"
expect 401 POST /v1/builds -H "Authorization: Bearer wrong" -H "Content-Type: application/json" -d '{"input": "scan.ply"}'
expect 400 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d '{"input": "scan.ply",'
json_error
expect 400 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d '{"input": "scan.ply", "color": "red"}'
grep -q 'unknown parameter' "$work/body" || fail "unknown parameter not named"
expect 400 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d '{"input": "scan.ply", "depth": 99}'
expect 400 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d '{"input": "scan.ply", "mode": "fast"}'
expect 404 GET /nowhere
json_error
expect 405 PUT /v1/dags/bunny
[ -n "$(header Allow)" ] || fail "405 without Allow"
expect 404 GET /v1/builds/0123456789abcdef
expect 401 DELETE /v1/builds/0123456789abcdef
expect 204 OPTIONS /v1/dags/bunny -H "Origin: https://viewer.example" -H "Access-Control-Request-Method: GET"
header Access-Control-Allow-Methods | grep -q GET || fail "preflight"
# A header far over the limit is refused, not served.
got=$(code GET /healthz -H "X-Big: $(head -c 100000 /dev/zero | tr '\0' a)" || true)
[ "$got" != 200 ] || fail "a 100 kB header was accepted"
# A client that stops mid-request is dropped after --timeout (2 s).
exec 3<>"/dev/tcp/127.0.0.1/$port"
printf 'GET /healthz HTTP/1.1\r\nHost: x\r\n' >&3
if timeout 6 cat <&3 >/dev/null; then :; else fail "a slow client was not timed out"; fi
exec 3>&-

# --- a build from --inputs gives the bytes of svodag build ------------------------
"$svodag" build "$inputs/scan.ply" -o "$work/reference.svdag" --depth 9 2>/dev/null
id=$(submit '{"input": "scan.ply", "depth": 9, "mode": "conservative"}')
[ -n "$id" ] || fail "no build id"
[ "$(header Location)" = "/v1/builds/$id" ] || fail "Location"
wait_for "$id" done
expect 200 GET "/v1/dags/$id"
cmp -s "$work/body" "$work/reference.svdag" || fail "the served build differs from svodag build"
grep -q '"input":"scan.ply"' <(curl -s "$base/v1/builds/$id") || fail "status lacks the input"
# from a subfolder
id2=$(submit '{"input": "sub/deep.ply", "depth": 6}')
wait_for "$id2" done

# --- an uploaded mesh: the same voxels as the file ----------------------------------
expect 202 POST "/v1/builds?format=ply&depth=9" "${auth[@]}" -H "Content-Type: application/octet-stream" --data-binary "@$mesh"
up=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
wait_for "$up" done
a=$(curl -s "$base/v1/dags/$up/meta" | python3 -c 'import json,sys; print([l["xxh3"] for l in json.load(sys.stdin)["levels"]])')
b=$(curl -s "$base/v1/dags/$id/meta" | python3 -c 'import json,sys; print([l["xxh3"] for l in json.load(sys.stdin)["levels"]])')
[ "$a" = "$b" ] || fail "the uploaded mesh gave other levels"
[ -z "$(ls "$root/.uploads")" ] || fail "an upload was left behind: $(ls "$root/.uploads")"
# An uploaded OBJ whose material library names a file of the server (a
# FIFO, which would hold the build): refused at its line, never opened
# (its side files must lie in its own upload folder; serve_colour_test.sh).
mkfifo "$outside/trap.mtl"
printf 'mtllib %s\nmtllib ../../outside/trap.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' "$outside/trap.mtl" >"$work/trap.obj"
expect 202 POST "/v1/builds?format=obj&depth=6" "${auth[@]}" -H "Content-Type: application/octet-stream" --data-binary "@$work/trap.obj"
trap_id=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
wait_for "$trap_id" failed
grep -q "upload.obj:1: mtllib: side file .*trap.mtl: absolute" "$work/body" || fail "the trap OBJ's error: $(cat "$work/body")"
head -c 3000000 /dev/urandom >"$work/big.bin"
expect 413 POST "/v1/builds?format=ply&depth=6" "${auth[@]}" -H "Content-Type: application/octet-stream" --data-binary "@$work/big.bin"
json_error
expect 400 POST "/v1/builds?format=xyz&depth=6" "${auth[@]}" -H "Content-Type: application/octet-stream" --data-binary "@$mesh"
uploads_empty "a refused upload was left behind"

# --- a failing build names its input ------------------------------------------------
bad=$(submit '{"input": "bad.ply", "depth": 6}')
wait_for "$bad" failed
grep -q 'bad.ply' "$work/body" || fail "the failure does not name the input: $(cat "$work/body")"

# --- previews ---------------------------------------------------------------------
expect 200 GET "/v1/dags/bunny/preview.png?width=64&height=48&azimuth=10&elevation=30"
[ "$(head -c 8 "$work/body" | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ] || fail "preview is not a PNG"
[ "$(ls "$root/.svodag-serve/previews" | wc -l)" = 1 ] || fail "preview not cached"
expect 200 GET "/v1/dags/bunny/preview.png?width=64&height=48&azimuth=10&elevation=30"
[ "$(ls "$root/.svodag-serve/previews" | wc -l)" = 1 ] || fail "preview cached twice"
# The cache keeps at most --max-previews pictures, the newest.
expect 200 GET "/v1/dags/bunny/preview.png?width=32&height=32&azimuth=20"
expect 200 GET "/v1/dags/bunny/preview.png?width=32&height=32&azimuth=30"
[ "$(ls "$root/.svodag-serve/previews" | wc -l)" = 2 ] || fail "preview cache not pruned to 2: $(ls "$root/.svodag-serve/previews")"
ls "$root/.svodag-serve/previews" | grep -q -- '-32x32-30-20.png$' || fail "the newest preview was evicted"
expect 400 GET "/v1/dags/bunny/preview.png?width=0"
expect 400 GET "/v1/dags/bunny/preview.png?zoom=2"

# --- readers while a build writes: every response whole, the listing only valid DAGs ----
"$svodag" build "$inputs/scan.ply" -o "$work/reference11.svdag" --depth 11 --threads 1 2>/dev/null
busy=$(submit '{"input": "scan.ply", "depth": 11}')
sum=$(sha256sum <"$root/bunny.svdag")
for round in $(seq 8); do
  readers=()
  for k in $(seq 8); do
    curl -s "$base/v1/dags/bunny" -o "$work/read-$k" &
    readers+=($!)
  done
  curl -s "$base/v1/dags" -o "$work/list" &
  readers+=($!)
  wait "${readers[@]}"  # not a bare wait: the server is a background job too
  for k in $(seq 8); do [ "$(sha256sum <"$work/read-$k")" = "$sum" ] || fail "a reader got other bytes while a build ran"; done
  python3 -c 'import json,sys; json.load(open(sys.argv[1]))' "$work/list" || fail "the listing was not JSON during a build"
  grep -q '\.tmp' "$work/list" && fail "the listing shows a temporary file"
done
wait_for "$busy" done
cmp -s "$root/$busy.svdag" "$work/reference11.svdag" || fail "the build read during differs from svodag build"

# From here the builds stop at their first built tile, until the test acts.
stop_server
SVODAG_CRASH_AT=$hold serve_here

# --- a cancelled build leaves nothing --------------------------------------------------
slow=$(submit '{"input": "scan.ply", "depth": 11}')
wait_held "$slow"
expect 200 DELETE "/v1/builds/$slow" "${auth[@]}"
wait_for "$slow" cancelled
wait_gone "$root/.work/$slow"
[ ! -e "$root/$slow.svdag" ] || fail "a cancelled build wrote its output"

# --- kill -9 during a build, restart: it resumes and gives the same bytes -------------
big=$(submit '{"input": "scan.ply", "depth": 11}')
wait_held "$big"
grep -q '"state":"running"' <(curl -s "$base/v1/builds/$big") || fail "the held build is not running: $(curl -s "$base/v1/builds/$big")"
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
pid=
# The build dies with the server (PR_SET_PDEATHSIG): wait until it is gone.
wait_ended "$held" "the build outlived the killed server"
serve_here
wait_for "$big" done
expect 200 GET "/v1/dags/$big"
cmp -s "$work/body" "$work/reference11.svdag" || fail "the resumed build differs from an uninterrupted one"

# Every path and method of docs/openapi.yaml is routed (not the generic 404
# or a 405).
openapi=$(dirname "$0")/../docs/openapi.yaml
python3 - "$openapi" "$base" "$big" <<'PY' || fail "the server does not follow docs/openapi.yaml"
import sys, urllib.request, urllib.error, yaml
spec, base, build = yaml.safe_load(open(sys.argv[1])), sys.argv[2], sys.argv[3]
for path, item in spec["paths"].items():
    for method in ("get", "head", "post", "delete"):
        if method not in item:
            continue
        url = base + path.replace("{id}", "bunny" if path.startswith("/v1/dags") else build)
        request = urllib.request.Request(url, method=method.upper(), data=b"{}" if method == "post" else None,
                                         headers={"Authorization": "Bearer s3cret-token", "Content-Type": "application/json"})
        try:
            urllib.request.urlopen(request).read()
        except urllib.error.HTTPError as e:
            body = e.read().decode(errors="replace")
            assert e.code != 405 and "no such resource" not in body, (method, path, e.code, body)
PY

expect 200 GET /metrics
grep -q 'svodag_http_requests_total{route="/v1/dags/{id}",status="200"}' "$work/body" || fail "metrics: requests"
grep -q 'svodag_builds{state="done"}' "$work/body" && grep -q 'svodag_build_duration_seconds_count' "$work/body" || fail "metrics: builds"
grep -q 'svodag_http_response_bytes_total' "$work/body" || fail "metrics: bytes"

# SIGTERM to the server's process group while a build runs (what Ctrl-C or
# a service manager does): the server stops, the build stays "running" (not
# failed), and the next start finishes it with the same bytes.
stop_server
SVODAG_CRASH_AT=$hold serve_here
term=$(submit '{"input": "scan.ply", "depth": 11}')
wait_held "$term"
kill -TERM -- "-$pid"
wait "$pid" || fail "the server did not stop cleanly on SIGTERM"
pid=
NO_TOKEN=1 serve_here
expect 200 GET "/v1/builds/$term"
grep -q '"state":"failed"' "$work/body" && fail "a build was marked failed by the server's stop: $(cat "$work/body")"
wait_for "$term" done
expect 200 GET "/v1/dags/$term"
cmp -s "$work/body" "$work/reference11.svdag" || fail "the build resumed after SIGTERM differs"

# Without a token, a write from a browser (it sends Origin) is refused; a
# tool's is not.
expect 401 POST /v1/builds -H "Origin: https://evil.example" -H "Content-Type: text/plain" --data-binary "@$mesh"
expect 202 POST /v1/builds -H "Content-Type: application/json" -d '{"input": "scan.ply", "depth": 6}'
stop_server
echo "serve_test: ok"
