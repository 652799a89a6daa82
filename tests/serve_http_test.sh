#!/usr/bin/env bash
# svodag-serve's HTTP protocol layer end to end, against the real server with
# raw sockets (python3) and curl: the port is its own, message framing
# (RFC 9112 §6), Host, the header limit, ranges and conditional requests,
# slow clients bounded per address and per request, 405 before 401, and no
# server path in an error.
#   tests/serve_http_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
source "$(dirname "$0")/test_lib.sh"

root=$work/root
mkdir -p "$root" "$work/root2"  # root2: a second server's (one server per root)
"$svodag" build "$mesh" -o "$root/bunny.svdag" --depth 8 2>/dev/null
echo "s3cret-token" >"$work/token"

serve_here() { start_server --root "$root" --token-file "$work/token" --build-threads 1 "$@"; }
# raw NAME: sends $work/NAME.req as it is and prints what came back: the
# status of each response, then "closed" if the server closed the
# connection (a response that never comes ends the read after 10 s: "open").
raw() {
  python3 - "$port" "$work/$1.req" <<'PY'
import re, socket, sys
s = socket.create_connection(("127.0.0.1", int(sys.argv[1])))
s.settimeout(10)
try:
    s.sendall(open(sys.argv[2], "rb").read())
except OSError:
    pass  # refused mid-send: what was answered is read below
got, state = b"", "open"
try:
    while True:
        d = s.recv(65536)
        if not d:
            state = "closed"
            break
        got += d
except ConnectionResetError:
    state = "closed"
except socket.timeout:
    pass
print(" ".join([status.decode() for status in re.findall(rb"^HTTP/1\.[01] (\d{3})", got, re.M)] + [state]))
PY
}
request() { printf "$2" >"$work/$1.req"; }
expect_raw() { # expect_raw NAME "STATUSES END"
  local got
  got=$(raw "$1")
  [ "$got" = "$2" ] || fail "$1: got \"$got\", expected \"$2\""
}
# A Content-Length libmicrohttpd cannot parse it refuses itself, before the
# server sees the request; its 400 (0.9.75) repeats the status line.
expect_refused() { # expect_refused NAME STATUS: that status first, nothing else answered, closed
  local got
  got=$(raw "$1")
  [[ "$got" =~ ^$2( $2)*\ closed$ ]] || fail "$1: got \"$got\", expected $2 and closed"
}
auth=(-H "Authorization: Bearer s3cret-token")

serve_here

# --- a port in use is an error, unless sharing is asked for ----------------------
rc=0
timeout 20 "$serve" --root "$work/root2" --port "$port" >/dev/null 2>"$work/second.err" || rc=$?
[ $rc -ne 0 ] && [ $rc -ne 124 ] || fail "a second server on port $port started (rc $rc)"
grep -q "address in use" "$work/second.err" || fail "the second server's error does not say the address is in use: $(cat "$work/second.err")"
grep -q -- "--reuse-port" "$work/second.err" || fail "the error does not name --reuse-port"
stop_server
serve_here --reuse-port
first=$pid
"$serve" --root "$work/root2" --port "$port" --reuse-port >"$work/second.out" 2>"$work/second.err" &
second=$!
second_listening() {
  local alive=1
  kill -0 "$second" 2>/dev/null || alive=0
  grep -q "listening on" "$work/second.out" && return 0
  [ "$alive" = 1 ] || fail "--reuse-port: the second server did not start: $(cat "$work/second.err")"
  return 1
}
wait_until "--reuse-port: the second server did not start" second_listening
kill -TERM $second
wait $second || fail "the second server did not stop cleanly"
pid=$first
stop_server
serve_here

# --- message framing (RFC 9112 §6.3): refused and closed, nothing pipelined is read ----
# Two Content-Lengths: the bytes after the first length hold a request that
# must not be answered.
request dup-length 'POST /v1/dags HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\nContent-Length: 44\r\n\r\nhelloGET /healthz HTTP/1.1\r\nHost: x\r\n\r\n'
expect_raw dup-length "400 closed"
request dup-length-get 'GET /healthz HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\nContent-Length: 38\r\n\r\nGET /healthz HTTP/1.1\r\nHost: x\r\n\r\n'
expect_raw dup-length-get "400 closed"
request length-list 'GET /healthz HTTP/1.1\r\nHost: x\r\nContent-Length: 0, 38\r\n\r\nGET /healthz HTTP/1.1\r\nHost: x\r\n\r\n'
expect_refused length-list 400
request length-and-chunked 'POST /v1/builds HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n'
expect_raw length-and-chunked "400 closed"
request length-text 'GET /healthz HTTP/1.1\r\nHost: x\r\nContent-Length: abc\r\n\r\n'
expect_refused length-text 400
# A space before the colon: not a Content-Length to libmicrohttpd, so the
# body would be read as the next request.
request spaced-length 'POST /v1/dags HTTP/1.1\r\nHost: x\r\nContent-Length : 5\r\n\r\nhelloGET /healthz HTTP/1.1\r\nHost: x\r\n\r\n'
expect_raw spaced-length "400 closed"
request spaced-chunked 'GET /healthz HTTP/1.1\r\nHost: x\r\nTransfer-Encoding : chunked\r\n\r\n0\r\n\r\n'
expect_raw spaced-chunked "400 closed"
# A transfer coding the server does not implement: 501, not silence.
request gzip-chunked 'POST /v1/builds HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: gzip, chunked\r\n\r\n0\r\n\r\n'
expect_raw gzip-chunked "501 closed"
request gzip 'POST /v1/builds HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: gzip\r\n\r\n'
expect_raw gzip "501 closed"
# chunked itself works (the refusal is about the coding, not the header).
request chunked 'POST /v1/builds/0123456789abcdef HTTP/1.1\r\nHost: x\r\nConnection: close\r\nTransfer-Encoding: chunked\r\n\r\n2\r\n{}\r\n0\r\n\r\n'
expect_raw chunked "405 closed"
# Host: required in HTTP/1.1, once.
request no-host 'GET /healthz HTTP/1.1\r\n\r\n'
expect_raw no-host "400 closed"
request two-hosts 'GET /healthz HTTP/1.1\r\nHost: a\r\nHost: b\r\n\r\n'
expect_raw two-hosts "400 closed"
request http10 'GET /healthz HTTP/1.0\r\n\r\n'
expect_raw http10 "200 closed"
# Keep-alive and pipelining still work for well-framed requests.
request pipelined 'GET /healthz HTTP/1.1\r\nHost: x\r\n\r\nGET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n'
expect_raw pipelined "200 200 closed"

# --- the header limit is the documented 16 KiB: 431 past it ---------------------------
big() { head -c "$1" /dev/zero | tr '\0' a; }
printf 'GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\nX-Big: %s\r\n\r\n' "$(big 16000)" >"$work/under.req"
expect_raw under "200 closed"
printf 'GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: %s\r\n\r\n' "$(big 16500)" >"$work/over.req"
expect_raw over "431 closed"
printf 'GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: %s\r\n\r\n' "$(big 100000)" >"$work/far-over.req"
# Far past it libmicrohttpd answers 431 and resets the connection while the
# client still sends: the answer may be lost, never is the request served.
got=$(raw far-over)
[ "$got" = "431 closed" ] || [ "$got" = "closed" ] || fail "a 100 kB header: got \"$got\""

# --- ranges: positions past 2^64 are unsatisfiable (416), not malformed ----------------
size=$(stat -c %s "$root/bunny.svdag")
expect 416 GET /v1/dags/bunny -H "Range: bytes=99999999999999999999-"
[ "$(header Content-Range)" = "bytes */$size" ] || fail "416 Content-Range: $(header Content-Range)"
expect 206 GET /v1/dags/bunny -H "Range: bytes=0-99999999999999999999"
[ "$(header Content-Range)" = "bytes 0-$((size - 1))/$size" ] || fail "a 20-digit last position: $(header Content-Range)"
expect 206 GET /v1/dags/bunny -H "Range: bytes=-99999999999999999999"
expect 400 GET /v1/dags/bunny -H "Range: bytes=x-1"

# --- If-Modified-Since and If-Range with a date (RFC 9110 §13.1.3, §13.1.5) --------------
expect 200 GET /v1/dags/bunny
modified=$(header Last-Modified)
etag=$(header ETag)
earlier=$(date -u -R -d "$modified - 1 second" | sed 's/+0000/GMT/')
later=$(date -u -R -d "$modified + 1 day" | sed 's/+0000/GMT/')
expect 304 GET /v1/dags/bunny -H "If-Modified-Since: $modified"
[ ! -s "$work/body" ] || fail "304 with a body"
expect 304 GET /v1/dags/bunny -H "If-Modified-Since: $later"
expect 200 GET /v1/dags/bunny -H "If-Modified-Since: $earlier"
cmp -s "$work/body" "$root/bunny.svdag" || fail "If-Modified-Since: other bytes"
expect 200 GET /v1/dags/bunny -H "If-Modified-Since: not a date"
# If-None-Match decides when both are there.
expect 200 GET /v1/dags/bunny -H 'If-None-Match: "0000000000000000"' -H "If-Modified-Since: $modified"
expect 304 GET /v1/dags/bunny -H "If-None-Match: W/$etag"
expect 200 GET /v1/dags/bunny -H "If-None-Match: \"x${etag//\"/}\""
expect 206 GET /v1/dags/bunny -H "Range: bytes=0-15" -H "If-Range: $modified"
[ "$(header Content-Range)" = "bytes 0-15/$size" ] || fail "If-Range with the Last-Modified date: $(header Content-Range)"
expect 200 GET /v1/dags/bunny -H "Range: bytes=0-15" -H "If-Range: $earlier"
cmp -s "$work/body" "$root/bunny.svdag" || fail "If-Range with another date must give the whole file"
expect 200 GET /v1/dags/bunny -H "Range: bytes=0-15" -H "If-Range: W/$etag"
expect 206 GET /v1/dags/bunny -H "Range: bytes=0-15" -H "If-Range: $etag"

# --- the method before the token: 405, not 401 ----------------------------------------
expect 405 POST /v1/builds/0123456789abcdef -H "Content-Type: application/json" -d '{}'
[ "$(header Allow)" = "GET, HEAD, DELETE" ] || fail "Allow: $(header Allow)"
expect 405 PUT /v1/builds -H "Content-Type: application/json" -d '{}'
expect 401 DELETE "/v1/builds/not*valid"
expect 400 DELETE "/v1/builds/not*valid" "${auth[@]}"

# --- errors never show the server's paths ----------------------------------------------
printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1 2\n' >"$work/broken.ply"
expect 202 POST "/v1/builds?format=ply&depth=6" "${auth[@]}" -H "Content-Type: application/octet-stream" --data-binary "@$work/broken.ply"
up=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
wait_for "$up" failed  # done: a broken upload was built
grep -q "upload.ply" "$work/body" || fail "the upload's error does not name upload.ply: $(cat "$work/body")"
if grep -q -e "$work" -e "$root" -e '\.uploads' "$work/body"; then fail "the upload's error shows a server path: $(cat "$work/body")"; fi
for path in /v1/dags/bunny /v1/dags/bunny/meta; do
  curl -s "$base$path" -H "Range: bytes=x" -o "$work/body"
  if grep -q -e "$work" "$work/body"; then fail "$path: an error shows a server path"; fi
done

# --- slow clients: bounded per address and per request ----------------------------------
stop_server
serve_here --max-connections 8 --max-connections-per-ip 4 --header-timeout 2 --request-timeout 4 --timeout 60
python3 - "$port" <<'PY' || fail "slow clients kept a legitimate request from being answered"
import socket, sys, threading, time
port = int(sys.argv[1])

def connect(source):
    s = socket.socket()
    s.bind((source, 0))
    s.settimeout(20)
    s.connect(("127.0.0.1", port))
    return s

def answered(s, keep_alive=True):
    """One GET /healthz on s: True when it is answered 200."""
    try:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n" + (b"" if keep_alive else b"Connection: close\r\n") + b"\r\n")
        got = b""
        while b"\r\n\r\n" not in got or not got.rstrip().endswith(b"}"):
            d = s.recv(4096)
            if not d:
                return False
            got += d
        return got.startswith(b"HTTP/1.1 200")
    except OSError:
        return False

def legitimate():
    start = time.monotonic()
    ok = answered(connect("127.0.0.2"), keep_alive=False)
    return ok, time.monotonic() - start

# 1. Twenty connections from one address: four are served (the per-address
# limit), the rest refused; a client at another address is answered.
held = [connect("127.0.0.1") for _ in range(20)]
served = [s for s in held if answered(s)]
assert len(served) == 4, f"{len(served)} of 20 connections from one address were served, expected 4"
ok, took = legitimate()
assert ok, "a request from another address was not answered while one address held its limit"
print(f"per address: 4 of 20 connections served; another address answered in {took:.2f} s")
for s in held:
    s.close()

# 2. Eight addresses fill every slot, each with a request that never ends:
# four send a header line after line, four a body byte after byte, each
# well within the idle timeout. The header and request timeouts close them,
# and the waiting legitimate request is answered.
slow = [connect(f"127.0.0.{10 + k}") for k in range(8)]
for s in slow:
    assert answered(s), "a slow client's first request was not answered"
stop = threading.Event()
closed = [None] * 8  # seconds until the server closed it

def trickle(k, s):
    start = time.monotonic()
    try:
        if k < 4:
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
        else:
            s.sendall(b"POST /v1/builds HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer s3cret-token\r\n"
                      b"Content-Type: application/json\r\nContent-Length: 60000\r\n\r\n{")
        while not stop.is_set():
            s.sendall(b"X-Slow: 1\r\n" if k < 4 else b" ")
            s.settimeout(0.25)
            try:
                if s.recv(4096) == b"":
                    break
            except socket.timeout:
                pass
        else:
            return
    except OSError:
        pass
    closed[k] = time.monotonic() - start

threads = [threading.Thread(target=trickle, args=(k, s)) for k, s in enumerate(slow)]
for t in threads:
    t.start()
ok, took = legitimate()
assert ok, "the legitimate request was not answered while slow clients held every slot"
print(f"slow requests in every slot: the legitimate one answered in {took:.2f} s")
give_up = time.monotonic() + 30
for t in threads:
    t.join(timeout=max(0, give_up - time.monotonic()))
stop.set()
for t in threads:
    t.join()
assert all(c is not None for c in closed), f"slow clients still open: {closed}"
print("slow clients closed after (s): " + " ".join(f"{c:.1f}" for c in closed))
PY
expect 200 GET /healthz
stop_server

echo "serve_http_test: ok"
