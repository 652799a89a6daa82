#!/usr/bin/env bash
# svodag-serve builds in colour, and reads no file a mesh names outside its
# own folder (service/README.md, "Colour and side files"):
#   - an uploaded zip (or tar) of OBJ + MTL + texture builds the bytes
#     `svodag build` makes of the same files, a zip of glTF + .bin + PNG
#     those of the glTF, a .glb upload those of the .glb; colour=false
#     those of --no-colour; colour_error=N those of --colour-error N; the
#     colour options are checked (400);
#   - hostile archives are refused 400/413 with the member named, and leave
#     nothing in ROOT/.uploads: ../x, /etc/passwd, a symlink, a hardlink, a
#     FIFO, a device, a member that inflates past --max-upload, too many
#     members, names too deep, too long, with control bytes or backslashes,
#     a name twice, no mesh or several;
#   - side files that climb out are refused with the place that names them
#     (job failed, its upload gone): an archive's mtllib /etc/passwd and
#     ../../secret.mtl, a .glb's buffer /etc/passwd, a plain OBJ upload's
#     mtllib, and an input under
#     --inputs whose mtllib or map_Kd leaves --inputs;
#   - a server started again removes an unpacked folder no job owns.
#   tests/serve_colour_test.sh SVODAG SVODAG_SERVE DATA_COLOUR_DIR
set -euo pipefail
svodag=$1
serve=$2
colour=$3
source "$(dirname "$0")/test_lib.sh"

head=$colour/lee-perry-smith
root=$work/root inputs=$work/inputs outside=$work/outside
mkdir -p "$root" "$inputs" "$outside"
echo "s3cret-token" >"$work/token"
echo "newmtl m" >"$outside/secret.mtl"
auth=(-H "Authorization: Bearer s3cret-token")
serve_here() {
  start_server --root "$root" --inputs "$inputs" --token-file "$work/token" --max-upload 3M \
    --build-threads 1 "$@"
}
# upload QUERY FILE: the status in $status; the job's id in $job when 202
upload() {
  job=
  status=$(code POST "/v1/builds?$1" "${auth[@]}" -H "Content-Type: application/octet-stream" --data-binary "@$2")
  if [ "$status" = 202 ]; then job=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body"); fi
}
# same_dag ID FILE: the job's DAG is FILE, byte for byte
same_dag() {
  expect 200 GET "/v1/dags/$1"
  cmp -s "$work/body" "$2" || fail "the DAG of job $1 is not $(basename "$2")"
}
# refused STATUS QUERY ARCHIVE WORDS: the upload is answered STATUS naming WORDS, nothing stays
refused() {
  upload "$2" "$3"
  [ "$status" = "$1" ] || fail "$(basename "$3"): status $status, expected $1: $(cat "$work/body")"
  grep -qF -- "$4" "$work/body" || fail "$(basename "$3"): the answer does not say '$4': $(cat "$work/body")"
  uploads_empty "$(basename "$3")"
}
# accepted QUERY FILE: the upload is answered 202; its job's id in $job
accepted() {
  upload "$1" "$2"
  [ "$status" = 202 ] || fail "$1 of $(basename "$2"): not accepted: $(cat "$work/body")"
}
# fails QUERY FILE WORDS: accepted, and the job fails naming WORDS; its upload goes
fails() {
  accepted "$1" "$2"
  wait_for "$job" failed
  grep -qF -- "$3" "$work/body" || fail "$(basename "$2"): the error does not say '$3': $(cat "$work/body")"
  uploads_empty "$(basename "$2")"
}

# The reference files: svodag build of the same files, in a folder of their own.
mkdir -p "$work/ref"
cp "$head/LeePerrySmith.obj" "$head/LeePerrySmith.mtl" "$head/Map-COL.jpg" "$work/ref/"
cp "$head/LeePerrySmith_plain.glb" "$work/ref/upload.glb"  # an upload's name: upload.FORMAT
grid=(--depth 6 --progress none)
"$svodag" build "$work/ref/LeePerrySmith.obj" "${grid[@]}" -o "$work/obj.svdag" 2>/dev/null
"$svodag" build "$work/ref/LeePerrySmith.obj" "${grid[@]}" --no-colour -o "$work/plain.svdag" 2>/dev/null
"$svodag" build "$work/ref/LeePerrySmith.obj" "${grid[@]}" --colour-error 8 -o "$work/e8.svdag" 2>/dev/null
"$svodag" build "$work/ref/upload.glb" "${grid[@]}" -o "$work/glb.svdag" 2>/dev/null
cp "$colour/avocado/Avocado_lite.gltf" "$colour/avocado/Avocado.bin" "$colour/avocado/Avocado_baseColor_1024.png" "$work/ref/"
"$svodag" build "$work/ref/Avocado_lite.gltf" "${grid[@]}" -o "$work/avocado.svdag" 2>/dev/null
cmp -s "$work/obj.svdag" "$work/plain.svdag" && fail "the reference with colour is the one without"

# Archives made here: python3's zipfile and tarfile write every kind of member.
python3 - "$work" "$head" <<'PY'
import io, os, sys, tarfile, warnings, zipfile
warnings.simplefilter("ignore")  # zipfile warns of the name written twice on purpose
work, head = sys.argv[1], sys.argv[2]
def z(name, members, compression=zipfile.ZIP_DEFLATED):
    with zipfile.ZipFile(os.path.join(work, name), "w", compression) as f:
        for member, data in members:
            f.writestr(member, data)
def t(name, infos):
    with tarfile.open(os.path.join(work, name), "w") as f:
        for info, data in infos:
            f.addfile(info, io.BytesIO(data) if data is not None else None)
def member(name, kind=tarfile.REGTYPE, data=b"", link=""):
    info = tarfile.TarInfo(name)
    info.type, info.linkname, info.size = kind, link, len(data) if kind == tarfile.REGTYPE else 0
    return info, data if kind == tarfile.REGTYPE else None
read = lambda n: open(os.path.join(head, n), "rb").read()
obj, mtl, jpg = read("LeePerrySmith.obj"), read("LeePerrySmith.mtl"), read("Map-COL.jpg")
tri = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
z("head.zip", [("LeePerrySmith.obj", obj), ("LeePerrySmith.mtl", mtl), ("Map-COL.jpg", jpg)])
t("head.tar", [member("./", tarfile.DIRTYPE), member("./LeePerrySmith.obj", data=obj),
               member("./LeePerrySmith.mtl", data=mtl), member("./Map-COL.jpg", data=jpg)])
z("climb.zip", [("m.obj", tri), ("../x", b"x")])
z("absolute.zip", [("m.obj", tri), ("/etc/passwd", b"x")])
t("symlink.tar", [member("m.obj", data=tri), member("link.mtl", tarfile.SYMTYPE, link="/etc/passwd")])
t("hardlink.tar", [member("m.obj", data=tri), member("hard.mtl", tarfile.LNKTYPE, link="/etc/passwd")])
t("fifo.tar", [member("m.obj", data=tri), member("pipe.mtl", tarfile.FIFOTYPE)])
t("device.tar", [member("m.obj", data=tri), member("zero", tarfile.CHRTYPE)])
z("bomb.zip", [("m.obj", tri), ("bomb.bin", b"\0" * (8 << 20))])
z("many.zip", [("m.obj", tri)] + [("f%d" % i, b"") for i in range(1001)])
z("two.zip", [("a.obj", tri), ("b/c.obj", tri)])
z("none.zip", [("readme.txt", b"no mesh")])
z("deep.zip", [("m.obj", tri), ("/".join(["d"] * 17) + "/x", b"x")])
z("long.zip", [("m.obj", tri), ("n" * 1025, b"x")])
z("control.zip", [("m.obj", tri), ("a\x01b", b"x")])
z("backslash.zip", [("m.obj", tri), ("..\\x", b"x")])
with zipfile.ZipFile(os.path.join(work, "twice.zip"), "w") as f:
    f.writestr("m.obj", tri)
    f.writestr("m.mtl", b"a")
    f.writestr("m.mtl", b"b")
avocado = os.path.join(os.path.dirname(head), "avocado")
z("avocado.zip", [(n, open(os.path.join(avocado, n), "rb").read())
                  for n in ("Avocado_lite.gltf", "Avocado.bin", "Avocado_baseColor_1024.png")])
# A .glb whose buffer is a file of the server: its folder holds the .glb alone.
import json, struct
doc = json.dumps({"asset": {"version": "2.0"}, "buffers": [{"byteLength": 4, "uri": "/etc/passwd"}]}).encode()
doc += b" " * (-len(doc) % 4)
with open(os.path.join(work, "outside.glb"), "wb") as f:
    f.write(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(doc)) + struct.pack("<I4s", len(doc), b"JSON") + doc)
z("mtl-absolute.zip", [("m.obj", b"mtllib /etc/passwd\n" + tri)])
z("mtl-climb.zip", [("sub/m.obj", b"mtllib ../../secret.mtl\n" + tri)])
mtl_link = mtl.replace(b"map_Kd Map-COL.jpg", b"map_Kd link.jpg")
t("map-symlink.tar", [member("LeePerrySmith.obj", data=obj), member("LeePerrySmith.mtl", data=mtl_link),
                      member("link.jpg", tarfile.SYMTYPE, link=os.path.join(head, "Map-COL.jpg"))])
PY

serve_here

# --- coloured uploads: the bytes of svodag build ------------------------------
accepted "format=zip&depth=6" "$work/head.zip"
zip_job=$job
accepted "format=tar&depth=6" "$work/head.tar"
tar_job=$job
accepted "format=zip&depth=6&colour=false" "$work/head.zip"
plain_job=$job
accepted "format=zip&depth=6&colour_error=8&mesh=LeePerrySmith.obj" "$work/head.zip"
e8_job=$job
accepted "format=glb&depth=6" "$work/ref/upload.glb"
glb_job=$job
accepted "format=zip&depth=6" "$work/avocado.zip"
avocado_job=$job
for j in "$zip_job" "$tar_job" "$plain_job" "$e8_job" "$glb_job" "$avocado_job"; do wait_for "$j" done; done
same_dag "$avocado_job" "$work/avocado.svdag"
expect 200 GET "/v1/builds/$plain_job"
grep -q '"colour":false' "$work/body" || fail "colour=false: the job says $(cat "$work/body")"
expect 200 GET "/v1/builds/$e8_job"
grep -q '"colour":true' "$work/body" && grep -q '"colour_error":8' "$work/body" || fail "colour_error=8: the job says $(cat "$work/body")"
same_dag "$zip_job" "$work/obj.svdag"
same_dag "$tar_job" "$work/obj.svdag"
same_dag "$plain_job" "$work/plain.svdag"
same_dag "$e8_job" "$work/e8.svdag"
same_dag "$glb_job" "$work/glb.svdag"
expect 200 GET "/v1/dags/$zip_job/meta"
grep -q '"colour"' "$work/body" || fail "the zip's DAG lists no colour attribute: $(cat "$work/body")"
uploads_empty "the coloured uploads"

# --- the colour options are checked ----------------------------------------------
refused 400 "format=zip&colour=yes" "$work/head.zip" "colour must be true or false"
refused 400 "format=zip&colour_error=256" "$work/head.zip" "colour_error must be a whole number 0..255"
refused 400 "format=zip&colour_error=x" "$work/head.zip" "colour_error must be a whole number 0..255"
refused 400 "format=zip&colour=false&colour_error=3" "$work/head.zip" "colour_error is for builds with colour"
refused 400 "format=zip&fill=solid&colour=true" "$work/head.zip" "colour is for fill surface"
refused 400 "format=obj&mesh=a.obj" "$head/LeePerrySmith.obj" "mesh is for archive uploads"
expect 400 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d '{"input": "x.obj", "colour": 1}'
grep -q "colour must be true or false" "$work/body" || fail "JSON colour 1: $(cat "$work/body")"
expect 400 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d '{"input": "x.obj", "colour_error": -1}'
grep -q "colour_error must be a whole number 0..255" "$work/body" || fail "JSON colour_error -1: $(cat "$work/body")"

# --- hostile archives: refused at the member, nothing left ------------------------
refused 400 "format=zip" "$work/climb.zip" 'archive member \"../x\": a name with ..'
refused 400 "format=zip" "$work/absolute.zip" 'archive member \"/etc/passwd\": an absolute name'
refused 400 "format=tar" "$work/symlink.tar" 'archive member \"link.mtl\": a symlink'
refused 400 "format=tar" "$work/hardlink.tar" 'archive member \"hard.mtl\": a hard link'
refused 400 "format=tar" "$work/fifo.tar" 'archive member \"pipe.mtl\": not a regular file or a folder'
refused 400 "format=tar" "$work/device.tar" 'archive member \"zero\": not a regular file or a folder'
refused 413 "format=zip" "$work/bomb.zip" 'archive member \"bomb.bin\": the archive unpacks to more than 3145728 bytes'
refused 400 "format=zip" "$work/many.zip" "the archive has more than 1000 members"
refused 400 "format=zip" "$work/two.zip" "the archive holds 2 meshes (a.obj, b/c.obj): name the one to build with mesh=NAME"
refused 400 "format=zip" "$work/none.zip" "the archive holds no mesh"
refused 400 "format=zip" "$work/deep.zip" "more than 16 folders deep"
refused 400 "format=zip" "$work/long.zip" "a name longer than 1024 bytes"
refused 400 "format=zip" "$work/control.zip" 'archive member \"a?b\": a name with a control byte or a backslash'
# libarchive reads a zip's backslashes as separators (Windows' zips), as the MTL reader does.
refused 400 "format=zip" "$work/backslash.zip" 'archive member \"../x\": a name with ..'
refused 400 "format=zip" "$work/twice.zip" 'archive member \"m.mtl\": named twice in the archive'
refused 400 "format=zip&mesh=../a.obj" "$work/two.zip" 'archive member \"../a.obj\": a name with ..'
refused 400 "format=zip" "$work/head.tar" "the upload is not a zip archive"
refused 400 "format=tar" "$work/map-symlink.tar" 'archive member \"link.jpg\": a symlink'
# Several meshes with mesh=NAME: that one is built.
accepted "format=zip&depth=5&mesh=b/c.obj" "$work/two.zip"
wait_for "$job" done
uploads_empty "two.zip"

# --- side files that climb out: the build fails at the line naming them ----------
fails "format=zip&depth=5" "$work/mtl-absolute.zip" "m.obj:1: mtllib: side file /etc/passwd: absolute"
fails "format=zip&depth=5" "$work/mtl-climb.zip" "sub/m.obj:1: mtllib: side file ../../secret.mtl: names .."
fails "format=glb&depth=5" "$work/outside.glb" "upload.glb: buffer 0: side file /etc/passwd: absolute"
# A plain OBJ upload: its folder holds it alone; a FIFO it names is never opened.
mkfifo "$outside/trap.mtl"
printf 'mtllib %s\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' "$outside/trap.mtl" >"$work/trap.obj"
fails "format=obj&depth=5" "$work/trap.obj" "upload.obj:1: mtllib: side file $outside/trap.mtl: absolute"
printf 'mtllib ../../outside/secret.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$work/climb.obj"
fails "format=obj&depth=5" "$work/climb.obj" "upload.obj:1: mtllib: side file ../../outside/secret.mtl: names .."
# Inputs under --inputs: their side files must stay under --inputs.
mkdir -p "$inputs/sub"
printf 'mtllib ../../outside/secret.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$inputs/sub/climb.obj"
ln -s "$outside/secret.mtl" "$inputs/link.mtl"
printf 'mtllib link.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$inputs/linked.obj"
for input in sub/climb.obj linked.obj; do
  expect 202 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d "{\"input\": \"$input\", \"depth\": 5}"
  id=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
  wait_for "$id" failed
  want="sub/climb.obj:1: mtllib: side file ../../outside/secret.mtl: names .."
  [ "$input" = linked.obj ] && want="linked.obj:1: mtllib: side file link.mtl: resolves outside"
  grep -qF -- "$want" "$work/body" || fail "$input: the error does not say '$want': $(cat "$work/body")"
done
# The same input, with its library inside --inputs, builds in colour.
cp "$head/LeePerrySmith.obj" "$head/LeePerrySmith.mtl" "$head/Map-COL.jpg" "$inputs/"
expect 202 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d '{"input": "LeePerrySmith.obj", "depth": 6}'
id=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
wait_for "$id" done
same_dag "$id" "$work/obj.svdag"
expect 202 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d '{"input": "LeePerrySmith.obj", "depth": 6, "colour": false}'
id=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body")
wait_for "$id" done
same_dag "$id" "$work/plain.svdag"
stop_server

# --- a restart removes unpacked folders no job owns ----------------------------------
mkdir -p "$root/.uploads/upload-stale.d/sub"
echo x >"$root/.uploads/upload-stale.d/sub/m.obj"
serve_here
[ -e "$root/.uploads/upload-stale.d" ] && fail "a stale unpacked folder was kept"
stop_server
echo "$test_name: ok"
