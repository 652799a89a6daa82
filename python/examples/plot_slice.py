#!/usr/bin/env python3
"""Plots one slice of a .svdag (a file or an svodag-serve URL) with matplotlib.

    python3 python/examples/plot_slice.py bunny.svdag slice.png --level 9 --z 0.5

--z is the slice's height as a fraction of the grid; only the levels that
--level needs are read (over HTTP, fetched).
"""

import argparse

import matplotlib

matplotlib.use("Agg")  # a file, no display needed
import matplotlib.pyplot as plt

import svodag


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dag", help=".svdag file or http(s) URL")
    parser.add_argument("output", help="picture to write (.png, .pdf, .svg)")
    parser.add_argument("--level", type=int, default=None, help="grid of 2**LEVEL cells (default: the voxels)")
    parser.add_argument("--z", type=float, default=0.5, help="height of the slice, 0 to 1 (default 0.5)")
    args = parser.parse_args()

    dag = svodag.open(args.dag)
    level = dag.depth if args.level is None else args.level
    n = 1 << level
    z = min(n - 1, max(0, int(args.z * n)))
    cells = dag.dense(((0, 0, z), (n, n, z + 1)), level)[:, :, 0]  # [x, y]
    cell = dag.voxel_size * (1 << (dag.depth - level))
    x0, y0, z0 = dag.origin
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.imshow(cells.T, origin="lower", cmap="Greys", interpolation="nearest",
              extent=(x0, x0 + n * cell, y0, y0 + n * cell))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"{dag.source}: z = {z0 + (z + 0.5) * cell:.4g}, {n}³ cells, {int(cells.sum())} occupied")
    fig.savefig(args.output, dpi=120, bbox_inches="tight")
    print(f"{args.output}: slice {z} of {n} at level {level}")


if __name__ == "__main__":
    main()
