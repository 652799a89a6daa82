#!/usr/bin/env bash
# The browser viewer of svodag-serve (service/viewer.h, service/web):
# its routes, headers and file rules with curl, then the page itself in
# headless Chromium (tests/view_test.py), on the bunny, the coloured head
# scan (plain and compact) and a compact bunny; the page's decoding in Node first
# (tests/web_test.mjs). Skipped (77) without Debian's chromium,
# chromium-driver, python3-selenium and nodejs (deploy/install-deps.sh).
#   tests/view_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
for need in /usr/bin/chromium /usr/bin/chromedriver /usr/bin/node; do
  [ -x "$need" ] || { echo "view_test: skipped: no $need (bash deploy/install-deps.sh installs it)" >&2; exit 77; }
done
/usr/bin/python3 -c "import selenium, PIL, numpy" 2>/dev/null ||
  { echo "view_test: skipped: no python3-selenium, python3-pil or numpy (bash deploy/install-deps.sh)" >&2; exit 77; }
source "$(dirname "$0")/test_lib.sh"

mkdir -p "$work/root"
"$svodag" build "$mesh" -o "$work/root/bunny.svdag" --depth 9 --threads 2 >/dev/null 2>&1 || fail "cannot build the bunny"
# The head scan in colour (data/colour), and the bunny compact under each group.
"$svodag" build "$top/data/colour/lee-perry-smith/LeePerrySmith.obj" -o "$work/root/head.svdag" --depth 10 --threads 2 \
  >/dev/null 2>&1 || fail "cannot build the head"
"$svodag" build "$top/data/colour/lee-perry-smith/LeePerrySmith.obj" -o "$work/root/head-bounded.svdag" --depth 8 --threads 2 \
  --colour-error 6 >/dev/null 2>&1 || fail "cannot build the head with bounded colour error"
"$svodag" convert "$work/root/head.svdag" -o "$work/root/head-compact.svdag" --encoding compact >/dev/null 2>&1 ||
  fail "cannot convert the head to the compact encoding"
for group in 8 48; do
  "$svodag" build "$mesh" -o "$work/root/bunny-compact$group.svdag" --depth 9 --threads 2 --encoding compact --symmetry $group \
    >/dev/null 2>&1 || fail "cannot build the compact bunny"
done

# Files whose names are no DAG id (markup in them): never listed, so never on the index page.
cp "$work/root/bunny.svdag" "$work/root/<img src=x onerror=alert(1)>.svdag"
cp "$work/root/bunny.svdag" "$work/root/a\"b'c.svdag"

# The viewer's files from beside the binary (the build tree's share/svodag/web).
start_server --root "$work/root"
wait_validated
[ "$(grep -o '"id":' "$work/body" | wc -l)" = 6 ] || fail "/v1/dags lists names that are no DAG id: $(cat "$work/body")"
# Every answer, errors included, says nosniff and has a policy, once each.
for request in "GET /" "GET /view/bunny" "GET /web/view.js" "HEAD /web/view.js -I" "GET /web/nothing.js" "GET /view/nothing" \
  "GET /view/.hidden" "POST /view/bunny" "DELETE /web/view.js" "GET /v1/dags/nothing/meta"; do
  code $request >/dev/null
  [ "$(grep -ic '^X-Content-Type-Options: nosniff' "$work/headers")" = 1 ] || fail "$request: not one X-Content-Type-Options: nosniff"
  [ "$(grep -ic "^Content-Security-Policy: default-src 'none'" "$work/headers")" = 1 ] || fail "$request: not one Content-Security-Policy"
done
# HEAD is GET without the body; a range or a condition on a viewer file gets the whole file.
expect 200 GET /web/view.js
whole=$(wc -c <"$work/body")
expect 200 HEAD /web/view.js -I
[ "$(header Content-Length)" = "$whole" ] || fail "HEAD /web/view.js: Content-Length $(header Content-Length), not $whole"
expect 200 GET /web/view.js -H 'Range: bytes=0-9'
[ "$(wc -c <"$work/body")" = "$whole" ] || fail "a range of /web/view.js is not the whole file"
expect 200 GET /web/view.js -H 'If-None-Match: *'
expect 200 GET /
[[ "$(header Content-Type)" == "text/html; charset=utf-8" ]] || fail "/: Content-Type $(header Content-Type)"
csp=$(header Content-Security-Policy)
[[ "$csp" == *"default-src 'none'"* && "$csp" == *"script-src 'self'"* && "$csp" != *unsafe* ]] || fail "/: Content-Security-Policy \"$csp\""
expect 200 GET /view/bunny
[ -n "$(header Content-Security-Policy)" ] || fail "/view/bunny: no Content-Security-Policy"
grep -q 'src="/web/view.js"' "$work/body" || fail "/view/bunny: not the viewer page"
expect 200 GET /web/view.js
[[ "$(header Content-Type)" == "text/javascript; charset=utf-8" && "$(header X-Content-Type-Options)" == nosniff ]] ||
  fail "/web/view.js: Content-Type $(header Content-Type)"
expect 200 GET /web/trace.frag.glsl
[[ "$(header Content-Type)" == "text/plain; charset=utf-8" ]] || fail "/web/trace.frag.glsl: Content-Type $(header Content-Type)"
# Nothing in the scripts evaluates a string as code or keeps state in the browser.
for f in "$top"/service/web/*.js; do
  grep -nE '\beval\(|new Function|set(Timeout|Interval)\( *["'\''`]|innerHTML|document\.cookie|localStorage' "$f" &&
    fail "$(basename "$f") evaluates strings as code or keeps state"
done
expect 404 GET /view/nothing
expect 400 GET /view/.hidden
expect 405 POST /view/bunny
expect 405 DELETE /
# The other requests that look for files outside: a second server on a copy
# of the files with a symlink, a FIFO, a folder, a file too large and one of
# an unknown kind in it.
stop_server
cp -r "$(dirname "$serve")/../share/svodag/web" "$work/web"
ln -s /etc/passwd "$work/web/passwd.js"
mkfifo "$work/web/fifo.js"
mkdir "$work/web/folder.js"
echo secret >"$work/web/secret.txt"
head -c $((4 * 1024 * 1024 + 1)) /dev/zero >"$work/web/big.js"  # past the 4 MiB a viewer file may have
echo 'x' >"$work/secret.js"
start_server --root "$work/root" --web "$work/web"
for path in /web/passwd.js /web/fifo.js /web/folder.js /web/big.js /web/secret.txt /web/../secret.js /web/%2e%2e/secret.js \
  /web/..%2fsecret.js /web/.%2e/secret.js /web/%2fetc%2fpasswd /web/ /web/view.js%00.html /web/View.js /view/../web/view.js \
  /web/%252e%252e/secret.js /web/..%5csecret.js '/web/..\secret.js' /web/%c0%ae%c0%ae/secret.js /web/view.JS /web/VIEW.js \
  /web/view.js. /web/view.js/ "/web/$(printf 'a%.0s' $(seq 3000)).js" /view/%2e%2e%2fweb%2fview.js /view/bunny%00; do
  got=$(code GET "$path" --path-as-is)
  [ "$got" = 404 ] || [ "$got" = 400 ] || fail "GET $path: $got, expected 404"
  ! grep -q 'root:\|secret\|^x$' "$work/body" || fail "GET $path served a file from outside"
done
expect 200 GET /web/view.js

/usr/bin/node "$tests_dir/web_test.mjs" "$base" "$work/root" bunny head head-compact bunny-compact8 bunny-compact48 || fail "the page's decoding (above)"
/usr/bin/python3 "$tests_dir/view_test.py" "$base" "$svodag" "$work/root/bunny.svdag" bunny "$work" \
  "$work/root/head.svdag" head "$work/root/bunny-compact48.svdag" bunny-compact48 "$work/root/head-bounded.svdag" head-bounded head-compact ||
  fail "the page (above)"
stop_server
echo "view_test: ok"
