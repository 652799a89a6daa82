#!/usr/bin/env python3
"""Remakes the seed corpus of the mesh reader fuzzer in tests/corpus/mesh/:

    tests/fuzz/make_mesh_corpus.py tests/corpus/mesh

One small mesh per format and variant (valid-*), and broken ones (bad-*) for
the faults the readers check, so that the fuzzer starts from every header
form and every error path. The files are deterministic and only a few bytes
to a few KB each. Inputs the fuzzer once crashed on (crash-*) are added by
hand and left alone here. Not run by the build or the tests.
"""
import base64
import json
import os
import struct
import subprocess
import sys
import tempfile

# The reference mesh of the unit tests: a quad and four triangles.
VERTICES = [(0, 0, 0), (1, 0, 0), (1, 1.75, 0), (-2.5, 1, 0.25), (0.5, 0.5, 3)]
POLYGONS = [(0, 1, 2, 3), (0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4)]
TRIANGLES = [(p[0], p[k], p[k + 1]) for p in POLYGONS for k in range(1, len(p) - 1)]

BIG = 1 << 60  # a vertex count no file holds


def ply_header(fmt, vertex_count, face_count, vertex_props=("float x", "float y", "float z"),
               face_list="list uchar int vertex_indices", before="", after=""):
    lines = ["ply", "format %s 1.0" % fmt, "comment made by make_mesh_corpus.py", before.rstrip("\n")]
    lines += ["element vertex %d" % vertex_count] + ["property " + p for p in vertex_props]
    lines += ["element face %d" % face_count, "property " + face_list, after.rstrip("\n"), "end_header"]
    return ("\n".join(l for l in lines if l) + "\n").encode()


def ascii_ply():
    body = "".join("%g %g %g\n" % v for v in VERTICES)
    body += "".join("%d %s\n" % (len(p), " ".join(map(str, p))) for p in POLYGONS)
    return ply_header("ascii", len(VERTICES), len(POLYGONS)) + body.encode()


def binary_ply(endian, coord="f", coord_name="float", index="i", index_name="int", count="B", count_name="uchar"):
    e = "<" if endian == "little" else ">"
    header = ply_header("binary_%s_endian" % endian, len(VERTICES), len(POLYGONS),
                        vertex_props=("%s x" % coord_name, "%s y" % coord_name, "%s z" % coord_name),
                        face_list="list %s %s vertex_indices" % (count_name, index_name))
    body = b"".join(struct.pack(e + coord * 3, *v) for v in VERTICES)
    body += b"".join(struct.pack(e + count + index * len(p), len(p), *p) for p in POLYGONS)
    return header + body


def extras_ply():
    """Binary, with an element before the vertices, extra vertex properties
    (one of them a list) and an element after the faces."""
    header = ("ply\nformat binary_little_endian 1.0\n"
              "element camera 1\nproperty float view_x\nproperty list uchar float k\n"
              "element vertex %d\nproperty uchar red\nproperty double z\nproperty list uchar short tags\n"
              "property double x\nproperty float y\n"
              "element face %d\nproperty uchar flags\nproperty list ushort uint vertex_indices\n"
              "property list uchar float uv\n"
              "element edge 2\nproperty int vertex1\nproperty int vertex2\n"
              "end_header\n" % (len(VERTICES), len(POLYGONS))).encode()
    body = struct.pack("<fBff", 1.5, 2, 0.25, 0.5)
    for i, (x, y, z) in enumerate(VERTICES):
        body += struct.pack("<Bd", i, z) + struct.pack("<B" + "h" * (i % 3), i % 3, *range(i % 3))
        body += struct.pack("<df", x, y)
    for p in POLYGONS:
        body += struct.pack("<BH" + "I" * len(p), 7, len(p), *p) + struct.pack("<Bff", 2, 0.0, 1.0)
    body += struct.pack("<iiii", 0, 1, 1, 2)
    return header + body


def colour_ply():
    # Per-vertex uchar colours and a per-face ushort colour (docs/colour.md).
    header = ply_header("ascii", len(VERTICES), len(POLYGONS),
                        vertex_props=("float x", "float y", "float z", "uchar red", "uchar green", "uchar blue"),
                        after="property ushort red\nproperty ushort green\nproperty ushort blue")
    body = "".join("%g %g %g %d %d %d\n" % (v + (40 * i, 255 - 40 * i, 128)) for i, v in enumerate(VERTICES))
    body += "".join("%d %s %d 0 65535\n" % (len(p), " ".join(map(str, p)), 9000 * i) for i, p in enumerate(POLYGONS))
    return header + body.encode()


def colour_obj():
    # Texture coordinates on every corner; its mtllib is not there (read uncoloured, with a warning).
    text = "mtllib absent.mtl\nusemtl skin\n" + "".join("v %g %g %g\nvt 0.%d 0.5\n" % (v + (i,)) for i, v in enumerate(VERTICES))
    text += "".join("f %s\n" % " ".join("%d/%d" % (k + 1, k + 1) for k in p) for p in POLYGONS)
    return text.encode()


def obj():
    return ("# a comment\nmtllib scene.mtl\no thing\nv 0 0 0\nv 1 0 0\r\nv +1 1.75 0 1.0\nvt 0 0\nvn 0 0 1\n"
            "g group\nusemtl stone\ns 1\n\n   v -2.5 1 0.25\nf 1 2 3 4\nv 0.5 0.5 \\\n  3\nf 1/1 2/1 5/1\n"
            "f 2//1 3//1 -1//1\nf -3/1/1 -2/1/1 -1/1/1\nl 1 2\nf\t4 1 5   # trailing comment\n").encode()


def ascii_stl(name="thing"):
    out = "solid %s\n" % name
    for t in TRIANGLES:
        out += "  facet normal 0 0 1\n    outer loop\n"
        out += "".join("      vertex %g %g %g\n" % VERTICES[i] for i in t)
        out += "    endloop\n  endfacet\n"
    return (out + "endsolid %s\n" % name).encode()


def binary_stl(header=b"binary STL from make_mesh_corpus.py", count=None, triangles=TRIANGLES):
    out = header.ljust(80, b"\0")[:80] + struct.pack("<I", len(triangles) if count is None else count)
    for t in triangles:
        out += struct.pack("<3f", 0, 0, 1) + b"".join(struct.pack("<3f", *VERTICES[i]) for i in t) + b"\0\0"
    return out


def off(header="OFF\n", vertices=VERTICES, polygons=POLYGONS, extra=""):
    out = header + "# comment\n%d %d 0\n" % (len(vertices), len(polygons))
    out += "".join("%g %g %g%s\n" % (v + (extra,)) for v in vertices)
    out += "".join("%d %s\n" % (len(p), " ".join(map(str, p))) for p in polygons)
    return out.encode()


def gltf_json(buffer_uri, material=True, extra=None):
    """The reference triangles as glTF 2.0: float positions, u16 indices,
    float COLOR_0, a node transform, a base colour factor."""
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "translation": [1, 0, 0], "scale": [2, 2, 2]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "COLOR_0": 2}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(VERTICES), "type": "VEC3",
             "min": [min(v[a] for v in VERTICES) for a in range(3)],
             "max": [max(v[a] for v in VERTICES) for a in range(3)]},
            {"bufferView": 1, "componentType": 5123, "count": 3 * len(TRIANGLES), "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5126, "count": len(VERTICES), "type": "VEC3"}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 12 * len(VERTICES)},
            {"buffer": 0, "byteOffset": 12 * len(VERTICES), "byteLength": 6 * len(TRIANGLES)},
            {"buffer": 0, "byteOffset": 12 * len(VERTICES) + 8 * len(TRIANGLES),
             "byteLength": 12 * len(VERTICES)}],
        "buffers": [{"byteLength": len(gltf_buffer())}],
    }
    if buffer_uri:
        doc["buffers"][0]["uri"] = buffer_uri
    if material:
        doc["materials"] = [{"pbrMetallicRoughness": {"baseColorFactor": [0.5, 1, 1, 1]}}]
        doc["meshes"][0]["primitives"][0]["material"] = 0
    doc.update(extra or {})
    return json.dumps(doc, separators=(",", ":")).encode()


def gltf_buffer():
    data = b"".join(struct.pack("<3f", *v) for v in VERTICES)
    indices = b"".join(struct.pack("<3H", *t) for t in TRIANGLES)
    data += indices + b"\0" * (8 * len(TRIANGLES) - len(indices))  # 4-aligned
    return data + b"".join(struct.pack("<3f", i / 5, 0.5, 1 - i / 5) for i in range(len(VERTICES)))


def glb(json_bytes, binary):
    json_bytes += b" " * (-len(json_bytes) % 4)
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<I4s", len(json_bytes), b"JSON") + json_bytes
    chunks += struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def draco(ply):
    """The PLY through Debian's draco_encoder (deploy/install-deps.sh installs it)."""
    with tempfile.TemporaryDirectory() as d:
        with open(os.path.join(d, "in.ply"), "wb") as f:
            f.write(ply)
        subprocess.run(["draco_encoder", "-i", os.path.join(d, "in.ply"), "-o", os.path.join(d, "out.drc")],
                       check=True, stdout=subprocess.DEVNULL)
        with open(os.path.join(d, "out.drc"), "rb") as f:
            return f.read()


def files():
    yield "valid-ascii.ply", ascii_ply()
    yield "valid-binary-le.ply", binary_ply("little")
    yield "valid-binary-be-double.ply", binary_ply("big", "d", "double", "H", "ushort", "H", "uint16")
    yield "valid-binary-float-indices.ply", binary_ply("little", index="f", index_name="float")
    yield "valid-extras.ply", extras_ply()
    yield "valid.obj", obj()
    yield "valid-colour.ply", colour_ply()
    yield "valid-colour-vt.obj", colour_obj()
    yield "valid-ascii.stl", ascii_stl()
    yield "valid-binary.stl", binary_stl()
    yield "valid-binary-solid-header.stl", binary_stl(header=b"solid but binary")
    yield "valid.off", off()
    data_uri = "data:application/octet-stream;base64," + base64.b64encode(gltf_buffer()).decode()
    yield "valid.gltf", gltf_json(data_uri)
    yield "valid.glb", glb(gltf_json(None), gltf_buffer())
    yield "valid.drc", draco(ascii_ply())
    yield "valid-required-quantization.gltf", gltf_json(data_uri, extra={"extensionsRequired": ["KHR_mesh_quantization"]})
    yield "valid-coff-counts-on-header.off", ("COFF 5 5 0\n" + "".join(
        "%g %g %g 255 0 0 255\n" % v for v in VERTICES) + "".join(
        "%d %s\n" % (len(p), " ".join(map(str, p))) for p in POLYGONS)).encode()
    # What exporters write: lone-CR lines, a UTF-8 mark, free text in a PLY header,
    # triangle strips, concave and non-planar polygons, a binary STL of count 0.
    yield "valid-cr-only.ply", ascii_ply().replace(b"\n", b"\r")
    yield "valid-cr-only.obj", obj().replace(b"\r\n", b"\n").replace(b"\n", b"\r")
    yield "valid-cr-only.off", off().replace(b"\n", b"\r")
    yield "valid-utf8-mark.obj", b"\xef\xbb\xbf" + obj()
    yield "valid-free-text-header.ply", ascii_ply().replace(b"element vertex", b"Created by Blender3D 247\nelement vertex", 1)
    strips = ply_header("ascii", len(VERTICES), 1).replace(b"element face 1", b"element tristrips 1")
    yield "valid-tristrips.ply", strips + b"".join(b"%g %g %g\n" % v for v in VERTICES) + b"9 0 1 2 3 -1 4 4 0 1\n"
    yield "valid-concave.obj", (b"v 2 1 0\nv 1 1 0\nv 1 2 0\nv 0 2 0\nv 0 0 0\nv 2 0 0\nf 1 2 3 4 5 6\n"
                                b"v 0 0 5\nv 1 0 5\nv 1 1 6\nv 0 1 5\nf 7 8 9 10\n"
                                b"v 0 0 1\nv 1 1 1\nv 1 0 1\nv 0 1 1\nf 11 12 13 14\n")
    yield "valid-binary-count-zero.stl", binary_stl(count=0)

    # PLY
    yield "bad-ply-element-no-properties.ply", (
        b"ply\nformat binary_little_endian 1.0\nelement junk 18446744073709551615\n" + binary_ply("little")[
            len(b"ply\nformat binary_little_endian 1.0\n"):])
    yield "bad-ply-vertex-count-2e60.ply", binary_ply("little").replace(
        b"element vertex 5", b"element vertex %d" % BIG)
    yield "bad-ply-vertex-count-2e60-ascii.ply", ascii_ply().replace(b"element vertex 5", b"element vertex %d" % BIG)
    yield "bad-ply-face-count-2e60.ply", binary_ply("little").replace(b"element face 5", b"element face %d" % BIG)
    yield "bad-ply-truncated.ply", binary_ply("little")[:-7]
    uint_counts = binary_ply("little", count="I", count_name="uint")
    yield "bad-ply-list-length.ply", uint_counts[:-16] + struct.pack("<I", 0xFFFFFFFF) + uint_counts[-12:]
    yield "bad-ply-index-out-of-range.ply", ascii_ply().replace(b"\n3 2 3 4\n", b"\n3 2 3 99\n")
    yield "bad-ply-nan.ply", ascii_ply().replace(b"\n1 0 0\n", b"\n1 nan 0\n", 1)
    yield "bad-ply-no-end-header.ply", ascii_ply().split(b"end_header")[0]
    yield "bad-ply-unknown-type.ply", ascii_ply().replace(b"float x", b"float128 x")
    yield "bad-ply-trailing-face.ply", ascii_ply().replace(b"element face 5", b"element face 4")
    yield "bad-ply-trailing-binary.ply", binary_ply("little") + b"\x03\0\0\0\0"
    # OBJ
    yield "bad-obj-index.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\nf 0 1 2\nf -9 1 2\n"
    yield "bad-obj-nan.obj", b"v 0 0 0\nv 1 inf 0\nv 0 1 0\nf 1 2 3\n"
    yield "bad-obj-two-vertices.obj", b"v 0 0 0\nv 1 0 0\nf 1 2\nf 1/x 2 3\n"
    yield "bad-obj-utf16.obj", b"\xff\xfe" + "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".encode("utf-16-le")
    # STL
    yield "bad-stl-truncated.stl", binary_stl()[:-20]
    yield "bad-stl-count-huge.stl", binary_stl(count=0xFFFFFFFF)
    yield "bad-stl-trailing.stl", binary_stl(count=2) + b"xyz"
    yield "bad-stl-nan.stl", binary_stl()[:96] + struct.pack("<f", float("nan")) + binary_stl()[100:]
    yield "bad-stl-ascii-four-vertices.stl", ascii_stl().replace(
        b"      vertex 0 0 0\n", b"      vertex 0 0 0\n      vertex 7 7 7\n", 1)
    yield "bad-stl-ascii-unclosed.stl", ascii_stl().rsplit(b"    endloop", 1)[0]
    # OFF
    yield "bad-off-vertex-count-2e60.off", off().replace(b"\n5 5 0\n", b"\n%d 5 0\n" % BIG)
    yield "bad-off-face-count-2e60.off", off().replace(b"\n5 5 0\n", b"\n5 %d 0\n" % BIG)
    yield "bad-off-face-length.off", off().replace(b"\n3 3 0 4\n", b"\n999999999999 3 0 4\n")
    yield "bad-off-nan.off", off().replace(b"\n-2.5 1 0.25\n", b"\n-2.5 NaN 0.25\n")
    yield "bad-off-binary.off", b"OFF BINARY\n" + struct.pack(">iii", 3, 1, 0)
    yield "bad-off-trailing-face.off", off().replace(b"\n5 5 0\n", b"\n5 4 0\n")
    # glTF
    yield "bad-gltf-accessor-past-view.gltf", gltf_json(data_uri).replace(b'"count":5,"type":"VEC3","min"', b'"count":9,"type":"VEC3","min"')
    yield "bad-gltf-required-meshopt.gltf", gltf_json(data_uri, extra={"extensionsRequired": ["EXT_meshopt_compression"]})
    yield "bad-gltf-index-out-of-range.glb", glb(gltf_json(None), gltf_buffer().replace(struct.pack("<3H", *TRIANGLES[0]), struct.pack("<3H", 0, 1, 99), 1))


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: make_mesh_corpus.py <output dir>")
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    for name, data in files():
        with open(os.path.join(out, name), "wb") as f:
            f.write(data)
        print("%s (%d bytes)" % (name, len(data)))


if __name__ == "__main__":
    main()
