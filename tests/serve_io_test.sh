#!/usr/bin/env bash
# svodag-serve's own file system calls fail as clear errors (service/README.md):
#   - at startup, a root whose folders cannot be made (a file in the place
#     of .work, .uploads or .svodag-serve) exits 5 naming the path (it was
#     an uncaught filesystem_error, exit 70);
#   - a submission that meets a full disk (crash point job-submit, failing
#     as ENOSPC) is 507, its upload gone (it was 500).
#   tests/serve_io_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
source "$(dirname "$0")/test_lib.sh"
inputs=$work/inputs
mkdir -p "$inputs"
cp "$mesh" "$inputs/scan.ply"

for folder in .work .uploads .svodag-serve; do
  root=$work/root-${folder#.}
  mkdir -p "$root"
  : >"$root/$folder"
  code=$(exit_of "$serve" --port 0 --root "$root" --svodag "$svodag")
  [ "$code" = 5 ] || fail "a file in the place of $folder: exit $code, not 5: $(cat "$work/err")"
  [ "$(cat "$work/err")" = "svodag-serve: $root/$folder: cannot create the folder: Not a directory" ] ||
    fail "a file in the place of $folder: $(cat "$work/err")"
done

root=$work/root
mkdir -p "$root"
SVODAG_CRASH_AT=job-submit:1:enospc start_server --root "$root" --inputs "$inputs" --svodag "$svodag"
expect 507 POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" \
  --data-binary "@$mesh"
grep -q '"error":"cannot take the build: crash point job-submit: a write: No space left on device (the disk is full)"' \
  "$work/body" || fail "the 507's reason: $(cat "$work/body")"
uploads_empty "the refused upload was left in .uploads"
# The next submission (the crash point's second call) is taken and built.
expect 202 POST /v1/builds -H "Content-Type: application/json" -d '{"input": "scan.ply", "depth": 6}'
id=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
wait_for "$id" done
stop_server
echo "serve_io_test: ok"
