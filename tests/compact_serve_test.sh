#!/usr/bin/env bash
# svodag-serve lists a compact (version-2) file and answers its /meta from
# the validated compact levels, never expanding them to the plain DAG: the
# server runs with the crash point of that expansion armed (it would be
# killed there), and /meta is the JSON it always was, field by field from
# the file's own header and table (docs/compact.md, "In place everywhere").
# A file with colour lists its colour attribute, and its preview is in colour.
#   tests/compact_serve_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
source "$(dirname "$0")/test_lib.sh"

mkdir "$work/root"
"$svodag" build "$mesh" -o "$work/plain.svdag" --depth 8 --progress none
"$svodag" convert "$work/plain.svdag" -o "$work/root/c48.svdag" --encoding compact --symmetry 48
"$svodag" convert "$work/plain.svdag" -o "$work/root/c8.svdag" --encoding compact --symmetry 8
# A file with colour (bounded error 4): /meta lists the attribute.
"$svodag" build "$(dirname "$0")/data/avocado_lite.ply" -o "$work/root/avocado.svdag" --depth 7 \
  --colour-error 4 --progress none
# The same with compact levels: /meta and the preview from the compact levels
# in place (the expansion's crash point is armed), still in colour.
"$svodag" convert "$work/root/avocado.svdag" -o "$work/root/cavocado.svdag" --encoding compact

SVODAG_CRASH_AT=svdag-expand-compact:1 start_server --root "$work/root"
wait_validated
for id in c48 c8; do
  grep -q "\"id\":\"$id\"" "$work/body" || fail "$id is not listed: $(cat "$work/body")"
done
for id in c48 c8; do
  expect 200 GET "/v1/dags/$id/meta"
  python3 - "$work/root/$id.svdag" "$work/body" "$id" <<'PY' || fail "/v1/dags/$id/meta differs from the file"
import json, struct, sys
path, body, id = sys.argv[1:]
data = open(path, "rb").read()
magic, version, depth, sections, flags = struct.unpack_from("<8sIIII", data, 0)
origin, voxel_size = list(struct.unpack_from("<3d", data, 24)), struct.unpack_from("<d", data, 48)[0]
voxels, _, header_checksum = struct.unpack_from("<QQQ", data, 56)
table = [struct.unpack_from("<IIQQQQ", data, 80 + 40 * i) for i in range(sections)]
levels = [{"level": i, "kind": "compact-leaves" if i == depth - 2 else "compact-interior",
           "offset": offset, "bytes": length, "xxh3": f"{checksum:016x}"}
          for i, (kind, level, offset, length, items, checksum) in enumerate(table[:-1])]
_, _, offset, length, _, _ = table[-1]
expected = {
    "id": id, "bytes": len(data), "checksum": f"{header_checksum:016x}",
    "header": {"depth": depth, "voxels": voxels, "origin": origin, "voxel_size": voxel_size,
               "encoding": "compact"},
    "levels": levels,
    "attributes": [],  # no colour in this file
    "metadata": json.loads(data[offset:offset + length]),
}
got = json.load(open(body))
assert version == 2 and got == expected, (got, expected)
PY
done
kill -0 "$pid" 2>/dev/null || fail "the server is gone"
# The voxels the file's header counts are those of the plain file.
plain_voxels=$("$svodag" info "$work/plain.svdag" | sed -n 's/^voxels *//p')
grep -Eq "\"voxels\":$plain_voxels[,}]" "$work/body" || fail "the voxel count differs from the plain file's"
for id in avocado cavocado; do
expect 200 GET /v1/dags/$id/meta
python3 - "$work/body" "$id" "$work/root/$id.svdag" <<'PY' || fail "the colour attribute is not in /meta of $id: $(cat "$work/body")"
import json, struct, sys
meta = json.load(open(sys.argv[1]))
attributes = meta["attributes"]
assert len(attributes) == 1, attributes
a = attributes[0]
assert (a["name"], a["type"], a["encoding"], a["max_error"]) == ("colour", "rgb8", "bounded-error", 4), a
assert a["bytes"] > 0, a
# Its sections (for the viewer) are the table's entries of kinds 6, 7 and 8, in table order.
data = open(sys.argv[3], "rb").read()
count = struct.unpack_from("<I", data, 16)[0]
kinds = {6: "colour-directory", 7: "colour-counts", 8: "colour-data"}
table = [struct.unpack_from("<IIQQQQ", data, 80 + 40 * i) for i in range(count)]
expected = [{"kind": kinds[k], "level": l, "offset": o, "bytes": n, "items": items, "xxh3": f"{xxh3:016x}"}
            for k, l, o, n, items, xxh3 in table if k in kinds]
assert a["sections"] == expected and sum(s["bytes"] for s in expected) == a["bytes"], (a["sections"], expected)
assert meta["header"]["encoding"] == ("compact" if sys.argv[2] == "cavocado" else "plain"), meta["header"]
PY
# Its preview is in colour: green is the largest channel of most of the
# avocado's pixels, and of none shaded in the default (warm grey) albedo.
expect 200 GET "/v1/dags/$id/preview.png?width=64&height=64"
cp "$work/body" "$work/$id.png"
/usr/bin/python3 - "$work/body" <<'PY' || fail "the preview of coloured DAG $id is not in colour"
import sys
from PIL import Image
image = Image.open(sys.argv[1]).convert("RGB")
pixels = list(image.getdata())
background = pixels[0]
hit = [p for p in pixels if p != background]
green = [p for p in hit if p[1] > p[0] and p[1] > p[2]]
assert len(hit) > 200 and len(green) > 0.5 * len(hit), (len(hit), len(green))
PY
done
cmp -s "$work/avocado.png" "$work/cavocado.png" || fail "the compact file's preview differs from the plain file's"
stop_server
echo "$test_name: ok"
