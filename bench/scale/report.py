"""docs/scaling.md and its plot from bench/scale/run.sh's results.tsv."""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

FIELDS = ["sweep", "mesh", "triangles", "depth", "memory", "seconds", "build_peak", "maxrss", "work_bytes", "voxels",
          "svo_nodes", "dag_nodes", "file_bytes", "tile_depth", "tiles"]


def load(path):
    rows = []
    for line in open(path):
        values = line.rstrip("\n").split("\t")
        row = dict(zip(FIELDS, values))
        for k in FIELDS[2:]:
            if k != "memory":
                row[k] = float(row[k])
        rows.append(row)
    return rows


def mb(b):
    return f"{b / 1e6:,.0f}"


def table(rows):
    out = ["| mesh | triangles | depth | --memory | tile depth, tiles | time | build's peak RSS | time -v max RSS | work dir | voxels | SVO nodes | DAG nodes | file | ns/voxel | µs/triangle |",
           "|---|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r['mesh']} | {r['triangles']:,.0f} | {r['depth']:.0f} | {r['memory']} | {r['tile_depth']:.0f}, {r['tiles']:,.0f} | "
                   f"{r['seconds']:.1f} s | {mb(r['build_peak'])} MB | {mb(r['maxrss'])} MB | {mb(r['work_bytes'])} MB | "
                   f"{r['voxels']:,.0f} | {r['svo_nodes']:,.0f} | {r['dag_nodes']:,.0f} | {mb(r['file_bytes'])} MB | "
                   f"{r['seconds'] * 1e9 / r['voxels']:.1f} | {r['seconds'] * 1e6 / r['triangles']:.2f} |")
    return "\n".join(out)


def main():
    rows = load(sys.argv[1])
    png = sys.argv[2]
    tri = [r for r in rows if r["sweep"] == "triangles"]
    dep = [r for r in rows if r["sweep"] == "depth"]
    bunny = [r for r in rows if r["sweep"] == "bunny"]

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))

    def panel(ax, rows, x, xlabel, title, log):
        if not rows:
            return
        ax.plot(x, [r["seconds"] * 1e9 / r["voxels"] for r in rows], "o-", label="ns per voxel")
        ax.plot(x, [r["maxrss"] / 1e7 for r in rows], "s-", label="peak RSS (10 MB)")
        if log:
            ax.set_xscale("log")
        ax.set_xlabel(xlabel)
        ax.set_title(title)
        ax.legend()

    panel(axes[0], tri, [r["triangles"] for r in tri], "triangles (depth 16)", "more triangles, same grid", True)
    panel(axes[1], dep, [r["depth"] for r in dep], "depth (bunny, 75 k triangles)", "finer grid, same mesh", False)
    fig.tight_layout()
    fig.savefig(png, dpi=110)

    print("# How the out-of-core build scales\n")
    print("Made by `bench/scale/run.sh` (2 threads, every build under `/usr/bin/time -v`); the plot is "
          "[scaling.png](scaling.png). *build's peak RSS* is what the build reports (VmHWM), *time -v max RSS* "
          "what `/usr/bin/time` measured from outside; *work dir* is the work directory at its largest (triangle "
          "bins, tile DAGs, merged levels).\n")
    if tri:
        print("## More triangles at depth 16\n")
        print("The bunny scan Loop-subdivided with CGAL (`bench/scale/subdivide`), built at 65536³.\n")
        print(table(tri) + "\n")
    if dep:
        print("## Finer grids on a fixed mesh\n")
        print(table(dep) + "\n")
    if bunny:
        print("## The bunny end to end\n")
        print("Default memory budget. Reference: the fastest research builder tried here, about 20 s and 395 MB at "
              "4096³ and 68 s and 1.15 GB at 8192³; the goal is 10× faster at a quarter of the memory.\n")
        print(table(bunny) + "\n")
    print("![scaling](scaling.png)")


main()
