#!/usr/bin/env python3
"""Prints the layout bytes of a .svdag's compact interior levels (kind 4;
docs/format.md, section 14), distinct and sorted: "1 2" for a file that
mixes layouts 1 and 2.
    tests/support/compact_layouts.py FILE"""
import struct
import sys

data = open(sys.argv[1], "rb").read()
sections = struct.unpack_from("<I", data, 16)[0]
layouts = set()
for i in range(sections):
    kind, _, offset = struct.unpack_from("<IIQ", data, 80 + 40 * i)
    if kind == 4:
        layouts.add(data[offset + 5])
print(" ".join(str(layout) for layout in sorted(layouts)))
