#!/usr/bin/env python3
"""mutate.py BASE OUTDIR COUNT [SEED]: COUNT mutants of the image BASE in OUTDIR.

Each mutant N is made from random.Random(f"{SEED}:{basename}:{N}") alone, so any one case
can be remade: bit flips, bytes set to 0x00/0xff/random, a 2- or 4-byte field of the first
256 bytes set to an extreme (0, 0x7f.., 0x80.., 0xff..; either byte order), a truncation,
a run of random bytes inserted or a block duplicated. The mutation is in the file's name.
"""
import os
import random
import sys

EXTREMES2 = [b"\x00\x00", b"\xff\xff", b"\x7f\xff", b"\xff\x7f", b"\x80\x00", b"\x00\x80"]
EXTREMES4 = [b"\x00\x00\x00\x00", b"\xff\xff\xff\xff", b"\x7f\xff\xff\xff", b"\xff\xff\xff\x7f",
             b"\x80\x00\x00\x00", b"\x00\x00\x00\x80", b"\x00\x01\x00\x00", b"\x00\x00\x01\x00"]


def mutate(data: bytes, rng: random.Random):
    d = bytearray(data)
    kind = rng.choice(["flip", "flip", "byte", "field", "field", "field", "trunc", "insert", "dup"])
    if kind == "flip":
        for _ in range(rng.randint(1, 8)):
            i = rng.randrange(len(d))
            d[i] ^= 1 << rng.randrange(8)
    elif kind == "byte":
        for _ in range(rng.randint(1, 4)):
            d[rng.randrange(len(d))] = rng.choice([0, 255, rng.randrange(256)])
    elif kind == "field":
        v = rng.choice(EXTREMES2 + EXTREMES4)
        i = rng.randrange(max(1, min(len(d), 256) - len(v)))
        d[i:i + len(v)] = v
    elif kind == "trunc":
        d = d[:rng.randrange(1, len(d))]
    elif kind == "insert":
        i = rng.randrange(len(d))
        d[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 64)))
    else:
        i = rng.randrange(len(d))
        n = rng.randint(1, 256)
        d[i:i] = d[i:i + n]
    return kind, bytes(d)


def main():
    base, outdir, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
    seed = sys.argv[4] if len(sys.argv) > 4 else "attacktex"
    data = open(base, "rb").read()
    name = os.path.basename(base)
    os.makedirs(outdir, exist_ok=True)
    for n in range(count):
        rng = random.Random(f"{seed}:{name}:{n}")
        kind, out = mutate(data, rng)
        with open(os.path.join(outdir, f"{name}.{n:04d}.{kind}"), "wb") as f:
            f.write(out)


if __name__ == "__main__":
    main()
