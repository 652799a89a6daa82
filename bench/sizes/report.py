"""Turns the JSON lines of bench/sizes/run.sh into docs/sizes.md."""
import json
import platform
import subprocess
import sys

rows = [json.loads(line) for line in open(sys.argv[1])]
depths = sys.argv[2]
keys = [
    ("pointer_svo", "pointer SVO"),
    ("mask_pointer_svo", "mask-pointer SVO"),
    ("breadth_first_svo", "breadth-first SVO"),
    ("mask_pointer_dag", "mask-pointer DAG"),
    ("openvdb_memory", "OpenVDB MaskGrid, memory"),
    ("openvdb_file", "OpenVDB .vdb file"),
    ("svdag_file", ".svdag file"),
]


def mib(n):
    return f"{n / 2**20:,.2f}"


commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
print("# Sizes: the seed's encodings and OpenVDB on the same voxels\n")
print(f"Made by `bench/sizes/run.sh build {depths}` (commit {commit}, {platform.machine()}, "
      "conservative surface voxelization, grid fitted to the mesh's largest extent).")
print("Every size is the byte count of a real encoding of the file's voxels "
      "(`svodag stats --json`); leaves are 4³ bricks as 64-bit masks in all four encodings. "
      "OpenVDB is a `MaskGrid` (topology only): `memUsage()` and the file `io::File::write` makes.\n")
print("For reference, other builders report about 0.93 M DAG nodes for the bunny at 4096³ "
      "(depth 12) with about 57.4 M surface voxels.\n")
for scan in dict.fromkeys(r["scan"] for r in rows):
    print(f"## {scan}\n")
    mine = [r for r in rows if r["scan"] == scan]
    print("| | " + " | ".join(f"depth {r['depth']} ({r['resolution']}³)" for r in mine) + " |")
    print("|---|" + "---:|" * len(mine))
    print("| voxels | " + " | ".join(f"{r['voxels']:,}" for r in mine) + " |")
    print("| SVO nodes | " + " | ".join(f"{r['svo_nodes']:,}" for r in mine) + " |")
    print("| DAG nodes | " + " | ".join(f"{r['dag_nodes']:,}" for r in mine) + " |")
    print("| SVO / DAG nodes | " + " | ".join(f"{r['svo_nodes'] / r['dag_nodes']:.2f}" for r in mine) + " |")
    print("| build time, s | " + " | ".join(f"{r['build_seconds']:.1f}" for r in mine) + " |")
    print("| build peak RSS, MiB | " + " | ".join(f"{r['build_peak_rss_kb'] / 1024:,.0f}" for r in mine) + " |")
    print()
    print("| encoding | " + " | ".join(f"depth {r['depth']}: MiB" for r in mine) + " | "
          + " | ".join(f"depth {r['depth']}: bits/voxel" for r in mine) + " |")
    print("|---|" + "---:|" * (2 * len(mine)))
    for key, label in keys:
        print(f"| {label} | " + " | ".join(mib(r["sizes"][key]["bytes"]) for r in mine) + " | "
              + " | ".join(f"{r['sizes'][key]['bits_per_voxel']:.3f}" for r in mine) + " |")
    print()
    deepest = mine[-1]
    print(f"Nodes per level at depth {deepest['depth']}:\n")
    print("| level | SVO nodes | DAG nodes | SVO / DAG |")
    print("|---:|---:|---:|---:|")
    for level in deepest["levels"]:
        print(f"| {level['level']} | {level['svo_nodes']:,} | {level['dag_nodes']:,} | "
              f"{level['svo_nodes'] / level['dag_nodes']:.2f} |")
    print()
