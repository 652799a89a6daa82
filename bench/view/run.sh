#!/usr/bin/env bash
# The browser viewer's figures -> the "Figures" section of docs/viewing.md
# (and its screenshots): the bunny at depths 10-12 and 14 streamed from
# svodag-serve over loopback into headless Chromium (WebGL2 on SwiftShader,
# the software rasteriser: every figure here is CPU time), unthrottled and
# throttled by the browser to 200 and 20 Mbit/s; frame times at three sizes.
#   bench/view/run.sh [BUILD_DIR]
# Needs chromium, chromium-driver, python3-selenium (deploy/install-deps.sh).
set -euo pipefail
top=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$top/build}
here=$top/bench/view
work=$(mktemp -d)
serve_pid=
cleanup() {
  [ -n "$serve_pid" ] && kill "$serve_pid" 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT

depths="10 11 12 14"  # 14: 206 MB, most of what SwiftShader's largest texture (256 MB) holds
mkdir -p "$work/root"
for depth in $depths; do
  "$build/apps/svodag" build "$top/data/bunny.ply" -o "$work/root/bunny-$depth.svdag" --depth $depth 2>/dev/null
done
"$build/apps/svodag-serve" --root "$work/root" --port 0 >"$work/serve.out" 2>"$work/serve.err" &
serve_pid=$!
for _ in $(seq 100); do
  port=$(sed -n 's/.*127.0.0.1:\([0-9]*\).*/\1/p' "$work/serve.out")
  [ -n "$port" ] && break
  sleep 0.1
done
base=http://127.0.0.1:$port
measure() { /usr/bin/python3 "$here/measure.py" "$@"; }

results=$work/results.jsonl
load_before=$(cut -d' ' -f1 /proc/loadavg)
for depth in $depths; do
  for mbit in 0 200 20; do
    echo "bench/view: bunny-$depth, ${mbit} Mbit/s" >&2
    printf '{"depth": %d, "mbit": %s, "size": "640x360", "run": %s}\n' $depth $mbit \
      "$(measure "$base/view/bunny-$depth" 640 360 "$mbit" 0)" >>"$results"
  done
  for size in "256 256" "640 360" "1280 720"; do
    set -- $size
    echo "bench/view: bunny-$depth, frames at $1x$2" >&2
    printf '{"depth": %d, "mbit": 0, "size": "%sx%s", "frames": true, "run": %s}\n' $depth $1 $2 \
      "$(measure "$base/view/bunny-$depth" $1 $2 0 5)" >>"$results"
  done
done
measure "$base/view/bunny-12" 640 360 0 0 "$top/docs/viewing-bunny-12.png" >/dev/null
measure "$base/view/bunny-12?budget=1" 640 360 0 0 "$top/docs/viewing-budget.png" >/dev/null

commit=$(git -C "$top" rev-parse --short HEAD)
load="$load_before to $(cut -d' ' -f1 /proc/loadavg)"
cores=$(nproc)
/usr/bin/python3 - "$results" "$top/docs/viewing.md" "$commit" "$cores" "$work/root" "$load" <<'PY'
import json, os, sys
results, doc, commit, cores, root, load = sys.argv[1:7]
runs = [json.loads(line) for line in open(results)]
mb = lambda n: f"{n / 2**20:.2f}"
out = [f"## Figures\n",
       f"Made by `bench/view/run.sh` (commit {commit}, {cores} cores shared with other work): svodag-serve and Debian's "
       "headless Chromium on one machine, over loopback, the page's WebGL2 on **SwiftShader, the software rasteriser** "
       "(no GPU: the times are CPU times, a GPU is orders of magnitude faster), and the machine's load average was "
       f"{load} while it ran: take the times as an order of magnitude. Times are from the navigation's start (which "
       "includes about 1 s of WebGL context creation and shader compilation on SwiftShader); a picture counts when the "
       "page hands it to the GPU, and is on screen one frame time (the last table) later.\n",
       "### Streaming (640×360, network throttled by the browser)\n",
       "| bunny | file MB | network | first picture | its levels | its KB | all levels in | full resolution | MB fetched |",
       "|---|---|---|---|---|---|---|---|---|"]
for r in runs:
    if r.get("frames"):
        continue
    x = r["run"]
    size = os.path.getsize(f"{root}/bunny-{r['depth']}.svdag")
    net = "loopback" if r["mbit"] == 0 else f"{r['mbit']} Mbit/s"
    out.append(f"| {2 ** r['depth']}³ | {mb(size)} | {net} | {x['first_ms'] / 1000:.2f} s | {x['first_levels']} of {x['level_count']} | "
               f"{x['first_bytes'] / 1024:.1f} | {x['all_in_ms'] / 1000:.2f} s | {x['full_ms'] / 1000:.2f} s | {mb(x['bytes'])} |")
out += ["", "### Bytes per level (fetched root first)\n"]
depths = sorted({r["depth"] for r in runs})
levels = {r["depth"]: r["run"]["arrivals"] for r in runs if not r.get("frames") and r["mbit"] == 0}
out.append("| level | " + " | ".join(f"{2 ** d}³ KB" for d in depths) + " |")
out.append("|---|" + "---|" * len(depths))
for l in range(max(len(v) for v in levels.values())):
    cells = [f"{levels[d][l]['bytes'] / 1024:.1f}" if l < len(levels[d]) else "" for d in depths]
    out.append(f"| {l} | " + " | ".join(cells) + " |")
out += ["", "### Frame time (median of 5 redraws after orbiting, every level in, level of detail 1 pixel)\n",
        "| bunny | 256×256 | 640×360 | 1280×720 |", "|---|---|---|---|"]
for d in depths:
    cells = [next((f"{r['run']['frame_ms']:.0f} ms" for r in runs if r.get("frames") and r["depth"] == d and r["size"] == s), "")
             for s in ("256x256", "640x360", "1280x720")]
    out.append(f"| {2 ** d}³ | " + " | ".join(cells) + " |")
out += ["", "![the bunny at 4096³ in the viewer](viewing-bunny-12.png)", "",
        "With `?budget=1` (1 MB of GPU memory) the stream stops at the deepest level that fits and says so:", "",
        "![the same with a budget of 1 MB](viewing-budget.png)", ""]
text = open(doc).read()
head = text[: text.index("## Figures")] if "## Figures" in text else text.rstrip() + "\n\n"
open(doc, "w").write(head + "\n".join(out))
PY
echo "bench/view: wrote docs/viewing.md" >&2
