#!/usr/bin/env bash
# svodag-serve against what the attack "Attack svc" (docs/robustness.md) found:
#   - archives whose member names are UTF-8 (a zip's flag 11, a pax tar's
#     path) build the bytes `svodag build` makes of the same files, in
#     colour (they were refused, "the zip archive is malformed after 0
#     members: Pathname cannot be converted from UTF-8 to current locale");
#   - a member name, or a mesh=NAME, that is not UTF-8 is 400 naming the
#     member, nothing left in ROOT/.uploads (it was a 500 from the JSON
#     library, "invalid UTF-8 byte", its unpacked folder left behind);
#   - a tar member's own records (a pax record of 900 kB, gzipped to 1 KB) over
#     64 KiB are 400 (1000 of them inflated 1 GB for a 1 MB upload);
#   - a preview whose cache folder cannot be listed for the prune (crash
#     point preview-prune) is answered, the picture cached, the folder named
#     on stderr (the request failed, 500);
#   - on a root out of inodes (a tmpfs with nr_inodes; skipped without
#     mount rights): an upload is 507 with its reason ("cannot store the
#     upload" alone), and a build that waits for disk resumes and is done
#     once inodes are freed though no byte is (it waited for ever).
#   tests/serve_attacksvc_test.sh SVODAG SVODAG_SERVE DATA_DIR
set -euo pipefail
svodag=$1
serve=$2
data=$3
source "$(dirname "$0")/test_lib.sh"
avocado=$data/colour/avocado
root=$work/root inputs=$work/inputs
mkdir -p "$root" "$inputs"
echo "s3cret-token" >"$work/token"
auth=(-H "Authorization: Bearer s3cret-token")
job_of() { sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body"; }
upload() { # upload STATUS QUERY FILE: the answer is STATUS; the job's id in $job when 202
  expect "$1" POST "/v1/builds?$2" "${auth[@]}" -H "Content-Type: application/octet-stream" \
    --data-binary "@$3"
  job=$(job_of)
}

# The OBJ, its MTL and its texture under UTF-8 names, as members and as files.
mkdir -p "$work/ref"
python3 - "$work" "$avocado" <<'PY'
import io, os, sys, tarfile, zipfile
work, avocado = sys.argv[1], sys.argv[2]
read = lambda n: open(os.path.join(avocado, n), "rb").read()
obj = read("Avocado_lite.obj").replace(b"mtllib Avocado_lite.mtl", "mtllib café.mtl".encode())
mtl = read("Avocado_lite.mtl").replace(b"Avocado_baseColor_1024.png", "tëxture ü.png".encode())
png = read("Avocado_baseColor_1024.png")
utf8 = [("avö.obj", obj), ("café.mtl", mtl), ("tëxture ü.png", png)]
for name, data in utf8:
    open(os.path.join(work, "ref", name), "wb").write(data)
with zipfile.ZipFile(os.path.join(work, "utf8.zip"), "w") as f:  # flag 11: UTF-8 names
    for name, data in utf8:
        f.writestr(name, data)
def tar(path, members, format):
    with tarfile.open(os.path.join(work, path), "w", format=format, encoding="utf-8",
                      errors="surrogateescape") as f:
        for name, data in members:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            f.addfile(info, io.BytesIO(data))
tar("utf8.tar", utf8, tarfile.PAX_FORMAT)  # a pax header's path
# Names that are not UTF-8 (the byte 0xff), in a GNU tar, which keeps bytes.
tar("latin.tar", [("av\udcff.obj", obj), ("caf\udcff.mtl", mtl)], tarfile.GNU_FORMAT)
tar("plain.tar", [("m.obj", obj), ("n\udcff.obj", obj)], tarfile.GNU_FORMAT)
import gzip
open(os.path.join(work, "utf8.tar.gz"), "wb").write(gzip.compress(open(os.path.join(work, "utf8.tar"), "rb").read()))
# A pax record of 900 kB before the mesh, 1 KB gzipped (1000 of them inflated to 1 GB;
# libarchive refuses one of 1 MB).
with tarfile.open(os.path.join(work, "pax-record.tar.gz"), "w:gz", format=tarfile.PAX_FORMAT) as f:
    info = tarfile.TarInfo("avo.obj")
    info.size, info.pax_headers = len(obj), {"comment": "a" * 900000}
    f.addfile(info, io.BytesIO(obj))
PY
"$svodag" build "$work/ref/avö.obj" --depth 6 --progress none -o "$work/utf8.svdag" 2>/dev/null
"$svodag" build "$data/bunny.ply" --depth 6 --progress none -o "$root/d.svdag" 2>/dev/null

SVODAG_CRASH_AT=preview-prune:1:enospc start_server --root "$root" --token-file "$work/token" \
  --max-upload 4M --build-threads 1
# --- UTF-8 names: built, in colour, as svodag builds the files --------------------
upload 202 "format=zip&depth=6" "$work/utf8.zip"
zip_job=$job
upload 202 "format=tar&depth=6" "$work/utf8.tar"
tar_job=$job
upload 202 "format=tar&depth=6" "$work/utf8.tar.gz"
gz_job=$job
for j in "$zip_job" "$tar_job" "$gz_job"; do
  wait_for "$j" done
  grep -q '"input":"avö.obj"' "$work/body" || fail "the job's input: $(cat "$work/body")"
  expect 200 GET "/v1/dags/$j"
  cmp -s "$work/body" "$work/utf8.svdag" || fail "job $j: not the bytes of svodag build"
  expect 200 GET "/v1/dags/$j/meta"
  grep -q '"name":"colour"' "$work/body" || fail "job $j: no colour: $(cat "$work/body")"
done
# --- names that are not UTF-8: 400 naming the member, nothing left -----------------
upload 400 "format=tar&depth=6" "$work/latin.tar"
grep -q '"error":"archive member \\"av.*\.obj\\": a name that is not UTF-8"' "$work/body" ||
  fail "latin.tar: $(cat "$work/body")"
uploads_empty "latin.tar's folder was left"
upload 400 "format=tar&depth=6&mesh=n%ff.obj" "$work/plain.tar"
grep -q 'a name that is not UTF-8' "$work/body" || fail "mesh=n%ff.obj: $(cat "$work/body")"
uploads_empty "plain.tar's folder was left"

# --- a tar member's records are bounded as they inflate: 400 before the next ----------
upload 400 "format=tar&depth=6" "$work/pax-record.tar.gz"
grep -q '"error":"the tar archive.s records before member 1 take [0-9]* bytes (at most 65536)"' \
  "$work/body" || fail "pax-record.tar.gz: $(cat "$work/body")"
uploads_empty "pax-record.tar.gz's folder was left"

# --- a prune that cannot list the cache: the picture is answered and cached --------
expect 200 GET "/v1/dags/d/preview.png?width=16&height=16"
[ "$(head -c 4 "$work/body" | od -An -c | tr -d ' ')" = "211PNG" ] || fail "the preview is no PNG"
[ "$(ls "$root/.svodag-serve/previews" | wc -l)" = 1 ] || fail "the picture was not cached"
grep -q "svodag-serve: the previews in $root/.svodag-serve/previews are not pruned: " \
  "$test_scratch/serve.err" || fail "no line names the folder: $(cat "$test_scratch/serve.err")"
expect 200 GET "/v1/dags/d/preview.png?width=16&height=16"  # from the cache
stop_server

# --- a root out of inodes ------------------------------------------------------------
disk=$work/disk
mkdir -p "$disk"
if ! mount -t tmpfs -o size=64m,nr_inodes=400 tmpfs "$disk" 2>/dev/null; then
  echo "$test_name: ok (the inode part skipped: cannot mount a tmpfs here)"
  exit 0
fi
at_exit 'umount -l "$disk" 2>/dev/null'
cp "$data/bunny.ply" "$inputs/scan.ply"
root=$disk
start_server --root "$root" --inputs "$inputs" --token-file "$work/token" --build-threads 1 \
  --disk-reserve 0
mkdir "$disk/filler"
while touch "$disk/filler/$((n = ${n:-0} + 1))" 2>/dev/null; do :; done
upload 507 "format=ply&depth=6" "$data/bunny.ply"
grep -q '"error":"cannot store the upload: No space left on device"' "$work/body" ||
  fail "the upload's 507: $(cat "$work/body")"
expect 202 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" \
  -d '{"input": "scan.ply", "depth": 6}'
id=$(job_of)
wait_for "$id" waiting_for_disk
before=$(df -B1 --output=avail "$disk" | tail -1)
rm -rf "$disk/filler"  # inodes back, and the bytes of empty files: none
# Under the 1 MiB of bytes that would resume it by themselves.
[ $(($(df -B1 --output=avail "$disk" | tail -1) - before)) -lt 1048576 ] || fail "the filler freed bytes"
wait_for "$id" done
expect 200 GET "/v1/dags/$id"
stop_server
echo "$test_name: ok"
