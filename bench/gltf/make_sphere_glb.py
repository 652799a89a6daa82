#!/ usr / bin / env python3
"""A .glb of a UV sphere of N x N quads (2 N^2 triangles, (N+1)^2 vertices,
u32 indices), for the glTF reader's memory bench (docs/memory.md).

  bench/gltf/make_sphere_glb.py 1500 sphere.glb   # 4.5 M triangles, 81 MB
"""
import json
import math
import struct
import sys
from array import array


def sphere(n):
    positions = array("f")
    for i in range(n + 1):
        theta = math.pi * i / n
        for j in range(n + 1):
            phi = 2 * math.pi * j / n
            positions.extend((math.sin(theta) * math.cos(phi), math.cos(theta),
                              math.sin(theta) * math.sin(phi)))
    indices = array("I")
    for i in range(n):
        for j in range(n):
            a, b = i * (n + 1) + j, (i + 1) * (n + 1) + j
            indices.extend((a, b, a + 1, a + 1, b, b + 1))
    return positions, indices


def glb(n):
    positions, indices = sphere(n)
    pos, idx = positions.tobytes(), indices.tobytes()
    document = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(positions) // 3,
             "type": "VEC3", "min": [-1, -1, -1], "max": [1, 1, 1]},
            {"bufferView": 1, "componentType": 5125, "count": len(indices), "type": "SCALAR"}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(pos)},
                        {"buffer": 0, "byteOffset": len(pos), "byteLength": len(idx)}],
        "buffers": [{"byteLength": len(pos) + len(idx)}],
    }
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    binary = pos + idx
    chunks = (struct.pack("<II", len(text), 0x4E4F534A) + text +
              struct.pack("<II", len(binary), 0x004E4942) + binary)
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


if __name__ == "__main__":
    with open(sys.argv[2], "wb") as out:
        out.write(glb(int(sys.argv[1])))
