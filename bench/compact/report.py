#!/usr/bin/env python3
# The tables of bench/compact/run.sh from its results, one JSON object per line:
#   report.py RESULTS.jsonl
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
def bpv(b, v): return f"{8 * b / v:.3f}" if b and v else "-"
def mb(b): return f"{b:,}" if b else "-"
print("| mesh | grid | voxels (svodag / SymVox) | encoding | bytes | bits/voxel | / SymVox SSVDAG |")
print("|---|---|---|---|---:|---:|---:|")
for r in rows:
    v, ss = r["voxels"], r["symvox_ssvdag"]
    grid = f"{2 ** r['depth']}³"
    vox = f"{v:,} / {r['symvox_voxels']:,}" if r["symvox_voxels"] else f"{v:,}"
    for label, b, vv in [("svodag .svdag (plain)", r["svdag_bytes"], v),
                         ("SymVox SVDAG", r["symvox_svdag"], r["symvox_voxels"]),
                         ("SymVox SSVDAG", ss, r["symvox_voxels"]),
                         ("compact, 8 reflections", r["compact_reflections"]["bytes"], v),
                         ("compact, 48 transforms", r["compact_full"]["bytes"], v)]:
        ratio = f"{b / ss:.3f}" if b and ss else "-"
        print(f"| {r['mesh']} | {grid} | {vox} | {label} | {mb(b)} | {bpv(b, vv)} | {ratio} |")
print()
print()
print("CPU seconds (user + system; the conversions are one thread), peak RSS in MB.")
print()
print("| mesh | grid | DAG nodes | nodes, 8 reflections | nodes, 48 | svodag build CPU s / peak MB | plain -> compact CPU s (8 / 48) | compact -> plain CPU s (8 / 48) | validate CPU s (8 / 48) | bench peak MB | SymVox CPU s / peak MB |")
print("|---|---|---:|---:|---:|---|---|---|---|---:|---|")
for r in rows:
    c8, c48 = r["compact_reflections"], r["compact_full"]
    conv = lambda k: f"{c8[k]:.2f} / {c48[k]:.2f}"
    to = f"{c8['reduce_seconds'] + c8['encode_seconds']:.2f} / {c48['reduce_seconds'] + c48['encode_seconds']:.2f}"
    sv = f"{r['symvox_ms'] / 1000:.1f} / {r['symvox_rss_kb'] // 1024}" if r["symvox_ms"] else "-"
    print(f"| {r['mesh']} | {2 ** r['depth']}³ | {r['dag_nodes']:,} | {c8['nodes']:,} | {c48['nodes']:,} | "
          f"{r['build_ms'] / 1000:.1f} / {r['build_rss_kb'] // 1024} | {to} | {conv('expand_seconds')} | {conv('validate_seconds')} | "
          f"{r['bench_rss_kb'] // 1024} | {sv} |")
print()
print("Voxel lookups in place (1 M set voxels drawn at random, a walk from the root, one thread), millions per CPU second.")
print()
print("| mesh | grid | plain DAG | compact, 8 reflections | compact, 48 transforms | 48 / plain |")
print("|---|---|---:|---:|---:|---:|")
for r in rows:
    if "plain_lookups_per_second" not in r:
        continue
    p, c8, c48 = (r[k] / 1e6 for k in ["plain_lookups_per_second", "compact_reflections_lookups_per_second", "compact_full_lookups_per_second"])
    print(f"| {r['mesh']} | {2 ** r['depth']}³ | {p:.2f} | {c8:.2f} | {c48:.2f} | {c48 / p:.2f} |")
