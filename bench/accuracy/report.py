"""JSON lines of accuracy_bench -> docs/accuracy.md (stdout) and a PNG plot."""
import json
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

rows = [json.loads(line) for line in open(sys.argv[1])]
depths, png = sys.argv[2], sys.argv[3]
modes = ["exact", "conservative", "thin", "sample"]
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()

print("# What accuracy costs in time\n")
print(f"Made by `bench/accuracy/run.sh build {depths}` (commit {commit}, 2 threads, voxelization only). "
      "Every mode against `exact` (CGAL's exact triangle/cube test on every candidate): voxels it misses and "
      "voxels it adds, and the largest distance from the mesh to the nearest set voxel, in voxels, over points "
      "every quarter voxel on a random sample of triangles (`sample_triangles` below; 0 means every sampled point "
      "of the surface lies in a set voxel). Exact fallbacks: triangle/voxel pairs that `conservative` sent to the "
      "exact test out of all it decided.\n")
print("How to choose: `conservative` is the exact answer at a fraction of `exact`'s time; `thin` keeps about "
      "60 % of the voxels and still no 6-connected gap (its few extra voxels are cells the plane crosses at a column centre "
      "just outside the triangle); `sample` is fastest but misses voxels the surface "
      "touches and leaves points of the surface up to the distance shown away from any voxel.\n")
print("![time and missed voxels per mode](accuracy.png)\n")
for scan in dict.fromkeys(r["scan"] for r in rows):
    print(f"## {scan}\n")
    print("| depth | mode | time, s | voxels | missed | extra | largest distance, voxels | exact fallbacks |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        if r["scan"] != scan:
            continue
        fallbacks = f"{r['exact_tests']:,} of {r['candidate_pairs']:,}" if r["mode"] == "conservative" else ""
        print(f"| {r['depth']} | {r['mode']} | {r['seconds']:.3f} | {r['voxels']:,} | {r['missed']:,} | {r['extra']:,} | "
              f"{r['largest_distance_voxels']:.3f} | {fallbacks} |")
    print(f"\n(largest distance over {rows[0]['sample_triangles']} random triangles)\n")

scans = list(dict.fromkeys(r["scan"] for r in rows))
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
for scan, style in zip(scans, ["-", "--"]):
    for mode in modes:
        mine = [r for r in rows if r["scan"] == scan and r["mode"] == mode]
        d = [r["depth"] for r in mine]
        axes[0].plot(d, [r["seconds"] for r in mine], style, marker="o", label=f"{scan} {mode}")
        axes[1].plot(d, [100.0 * r["missed"] / max(1, r["voxels"] + r["missed"] - r["extra"]) for r in mine], style,
                     marker="o", label=f"{scan} {mode}")
axes[0].set_yscale("log")
axes[0].set_xlabel("depth")
axes[0].set_ylabel("voxelization time, s (2 threads)")
axes[1].set_xlabel("depth")
axes[1].set_ylabel("voxels missed vs exact, %")
axes[0].legend(fontsize=7)
axes[0].grid(alpha=0.3)
axes[1].grid(alpha=0.3)
fig.tight_layout()
fig.savefig(png, dpi=110)
