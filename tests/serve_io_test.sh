#!/usr/bin/env bash
# svodag-serve's own file system calls fail as clear errors (service/README.md):
#   - at startup, a root whose folders cannot be made (a file in the place
#     of .work, .uploads or .svodag-serve) exits 5 naming the path (it was
#     an uncaught filesystem_error, exit 70);
#   - a submission that meets a full disk (crash point job-submit, failing
#     as ENOSPC) is 507, its upload gone (it was 500);
#   - a full disk met by the server's own call for a job makes it wait for
#     disk (it failed), one under the jobs database in a cancel is 507 (it
#     was 500), and a preview that cannot be renamed into its cache is 507
#     with nothing cached (it was 500).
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

# A reserve of half the free space: a build from --inputs is taken, and no
# disk grows by that meanwhile, so a job that waits for disk stays waiting.
reserve=$(($(df --output=avail -B1 "$work" | tail -1) / 2))
# A full disk met by the server's own call for a job (crash point
# job-output-status: the status of its output) makes it wait for disk, as a
# build's exit 5 does (it failed the job).
root=$work/root-job
mkdir -p "$root"
SVODAG_CRASH_AT=job-output-status:1:enospc start_server --root "$root" --inputs "$inputs" \
  --svodag "$svodag" --disk-reserve "$reserve"
expect 202 POST /v1/builds -H "Content-Type: application/json" -d '{"input": "scan.ply", "depth": 6}'
id=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
wait_for "$id" waiting_for_disk
grep -q "\"error\":\"$id.svdag: cannot read its status: No space left on device (the disk is full) (the job waits for disk: " \
  "$work/body" || fail "the waiting job's error: $(cat "$work/body")"
expect 200 DELETE "/v1/builds/$id"
grep -q '"state":"cancelled"' "$work/body" || fail "the waiting job was not cancelled: $(cat "$work/body")"
stop_server

# The jobs database on a full disk under a request no route answers itself
# (crash point job-cancel-record: the cancel's write fails as SQLITE_FULL):
# 507, the job as it was (it was 500, and the job left its queue).
root=$work/root-cancel
mkdir -p "$root"
cat >"$work/short-svodag" <<'SH'
#!/bin/sh
echo "svodag: error: a tile: write failed at byte 0: No space left on device (the disk is full)" >&2
echo "svodag: failure-kind: disk-full" >&2
exit 5
SH
chmod +x "$work/short-svodag"
SVODAG_CRASH_AT=job-cancel-record:1:enospc start_server --root "$root" --inputs "$inputs" \
  --svodag "$work/short-svodag" --disk-reserve "$reserve"
expect 202 POST /v1/builds -H "Content-Type: application/json" -d '{"input": "scan.ply", "depth": 6}'
id=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
wait_for "$id" waiting_for_disk
expect 507 DELETE "/v1/builds/$id"
grep -q '"error":"jobs database: database or disk is full"' "$work/body" ||
  fail "the cancel's 507: $(cat "$work/body")"
job_in "$id" waiting_for_disk || fail "a cancel not recorded changed the job: $seen"
expect 200 DELETE "/v1/builds/$id"  # the next write is recorded
grep -q '"state":"cancelled"' "$work/body" || fail "the job was not cancelled: $(cat "$work/body")"
stop_server

# A preview whose picture cannot be renamed into the cache for a full disk
# (crash point preview-rename) is 507 with nothing cached (it was 500).
root=$work/root-preview
mkdir -p "$root"
"$svodag" build "$mesh" -o "$root/d.svdag" --depth 6 --progress none 2>"$work/err" ||
  fail "the DAG to preview: $(cat "$work/err")"
SVODAG_CRASH_AT=preview-rename:1:enospc start_server --root "$root"
expect 507 GET "/v1/dags/d/preview.png?width=32&height=32"
grep -q '"error":"preview: .svodag-serve/previews/.rendering-[0-9]*.png: cannot rename to .svodag-serve/previews/[0-9a-f]*-32x32-35-20.png: No space left on device (the disk is full)"' \
  "$work/body" || fail "the preview's 507: $(cat "$work/body")"
is_empty "$root/.svodag-serve/previews" || fail "a preview refused for the disk: $seen"
expect 200 GET "/v1/dags/d/preview.png?width=32&height=32"  # the next one is cached
[ "$(ls -A "$root/.svodag-serve/previews" | wc -l)" = 1 ] || fail "the preview was not cached"
stop_server
echo "serve_io_test: ok"
