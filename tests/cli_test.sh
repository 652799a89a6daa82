#!/usr/bin/env bash
# End to end through the command line, as a user runs it:
#   tests/cli_test.sh SVODAG_BINARY MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"

# build, and the same build again gives the same bytes
"$svodag" build "$mesh" -o "$work/a.svdag" --depth 8
"$svodag" build "$mesh" -o "$work/b.svdag" --depth 8
cmp "$work/a.svdag" "$work/b.svdag" || fail "two builds of the same mesh differ"
ls "$work" | grep -q tmp && fail "a temporary file was left behind"

# an existing output is not replaced without --force (usage error, exit 2)
set +e
"$svodag" build "$mesh" -o "$work/a.svdag" --depth 8 2>"$work/err"; code=$?
set -e
[ $code -eq 2 ] || fail "replacing without --force exited $code"
grep -q -- "--force" "$work/err" || fail "the refusal does not mention --force"
"$svodag" build "$mesh" -o "$work/a.svdag" --depth 8 --force

"$svodag" verify "$work/a.svdag" | grep -q "valid" || fail "verify"
"$svodag" info "$work/a.svdag" >"$work/info"
grep -q "^depth       8 (256^3 voxels)" "$work/info" || fail "info shows no depth"
[ "$(grep -c '^level' "$work/info")" -eq 7 ] || fail "info does not list 7 levels"

# stats: the four encodings, OpenVDB, and a voxel count that matches info
"$svodag" stats "$work/a.svdag" --json >"$work/stats.json"
python3 - "$work/stats.json" "$work/info" <<'PY' || fail "stats --json"
import json, sys
stats = json.load(open(sys.argv[1]))
info = dict(line.split(None, 1) for line in open(sys.argv[2]) if line.strip() and not line.startswith("level"))
assert stats["voxels"] == int(info["voxels"]), (stats["voxels"], info["voxels"])
for key in ["pointer_svo", "mask_pointer_svo", "breadth_first_svo", "mask_pointer_dag", "openvdb_memory", "openvdb_file"]:
    assert stats["sizes"][key]["bytes"] > 0, key
assert stats["sizes"]["pointer_svo"]["bytes"] > stats["sizes"]["mask_pointer_svo"]["bytes"] > stats["sizes"]["breadth_first_svo"]["bytes"]
assert sum(l["dag_nodes"] for l in stats["levels"]) == stats["dag_nodes"]
PY
"$svodag" stats "$work/a.svdag" | grep -q "mask-pointer DAG" || fail "stats table"

# OpenVDB round trip: same voxels, same level sections (same checksums)
"$svodag" export --vdb "$work/a.svdag" "$work/a.vdb"
if command -v vdb_print >/dev/null; then
  vdb_print "$work/a.vdb" | grep -q "svodag" || fail "vdb_print does not show the grid"
fi
"$svodag" import --vdb "$work/a.vdb" -o "$work/back.svdag"
"$svodag" verify "$work/back.svdag" >/dev/null
diff <(grep -E '^(level|voxels|depth|origin|voxel size)' "$work/info") \
     <("$svodag" info "$work/back.svdag" | grep -E '^(level|voxels|depth|origin|voxel size)') || fail "the OpenVDB round trip changed the voxels"

# a corrupt file is a format error (exit 4) that names the file and the section
cp "$work/a.svdag" "$work/bad.svdag"
size=$(stat -c %s "$work/bad.svdag")
printf '\x55' | dd of="$work/bad.svdag" bs=1 seek=$((size - 300)) conv=notrunc status=none
set +e
"$svodag" verify "$work/bad.svdag" 2>"$work/err"; code=$?
set -e
[ $code -eq 4 ] || fail "verify of a corrupt file exited $code"
grep -q "bad.svdag: section .*checksum mismatch" "$work/err" || fail "unclear corruption error: $(cat "$work/err")"

# truncated and missing files
head -c 1000 "$work/a.svdag" >"$work/short.svdag"
set +e
"$svodag" info "$work/short.svdag" 2>"$work/err"; code=$?
"$svodag" info "$work/missing.svdag" 2>/dev/null; code2=$?
set -e
[ $code -eq 4 ] && grep -q "short.svdag: .*truncated" "$work/err" || fail "truncated file: exit $code, $(cat "$work/err")"
[ $code2 -eq 5 ] || fail "missing file exited $code2"

# a malformed mesh is an input error (exit 3) naming the file and the line
printf 'OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n' >"$work/bad.off"
set +e
"$svodag" build "$work/bad.off" -o "$work/x.svdag" --depth 5 2>"$work/err"; code=$?
set -e
[ $code -eq 3 ] || fail "bad mesh exited $code"
grep -q "bad.off:6: face 0: vertex index 9 out of range (3 vertices)" "$work/err" || fail "unclear mesh error: $(cat "$work/err")"
[ ! -e "$work/x.svdag" ] || fail "a failed build left an output"
[ ! -e "$work/x.svdag.work" ] || fail "a failed build left its default work directory: $(ls -R "$work/x.svdag.work")"
# the same with a --work directory the user named: that one stays
set +e
"$svodag" build "$work/bad.off" -o "$work/x.svdag" --depth 5 --work "$work/named.work" 2>/dev/null; code=$?
set -e
[ $code -eq 3 ] && [ -d "$work/named.work" ] && [ ! -e "$work/x.svdag" ] || fail "a failed build with --work: exit $code, $(ls "$work")"
# a refused option (found only once the bounds are known) leaves nothing either
set +e
"$svodag" build "$mesh" -o "$work/x.svdag" --depth 5 --tile-depth 7 2>"$work/err"; code=$?
set -e
[ $code -eq 2 ] && grep -q -- "--tile-depth 7: must lie in" "$work/err" || fail "--tile-depth deeper than the grid: exit $code, $(cat "$work/err")"
[ ! -e "$work/x.svdag" ] && [ ! -e "$work/x.svdag.work" ] || fail "a refused option left debris: $(ls "$work")"
# --skip-bad drops the bad triangle, says so, and builds the rest
printf 'OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 9\n' >"$work/one-bad.off"
"$svodag" build "$work/one-bad.off" -o "$work/skipped.svdag" --depth 5 --skip-bad 2>"$work/err" || fail "--skip-bad build failed: $(cat "$work/err")"
grep -q "skipped 1 bad triangles" "$work/err" || fail "--skip-bad did not report the count: $(cat "$work/err")"
"$svodag" info "$work/skipped.svdag" | grep -q '"skipped_triangles":1' || fail "metadata lacks the skipped count"

# modes and fills: thin has fewer voxels than conservative; solid fills a closed box
"$svodag" build "$mesh" -o "$work/thin.svdag" --depth 8 --mode thin
thin=$("$svodag" info "$work/thin.svdag" | awk '/^voxels/ {print $2}')
conservative=$("$svodag" info "$work/a.svdag" | awk '/^voxels/ {print $2}')
[ "$thin" -lt "$conservative" ] || fail "thin ($thin) is not smaller than conservative ($conservative)"
printf 'OFF\n8 12 0\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n0 0 1\n1 0 1\n0 1 1\n1 1 1\n3 0 2 3\n3 0 3 1\n3 4 5 7\n3 4 7 6\n3 0 1 5\n3 0 5 4\n3 2 6 7\n3 2 7 3\n3 0 4 6\n3 0 6 2\n3 1 3 7\n3 1 7 5\n' >"$work/cube.off"
"$svodag" build "$work/cube.off" -o "$work/cube.svdag" --depth 4 --fill solid
[ "$("$svodag" info "$work/cube.svdag" | awk '/^voxels/ {print $2}')" -eq 4096 ] || fail "a solid unit cube at depth 4 is not 16^3 voxels"
set +e
"$svodag" build "$mesh" -o "$work/x.svdag" --depth 5 --mode fastest 2>"$work/err"; code=$?
set -e
[ $code -eq 2 ] && grep -q "expected conservative, thin, sample or exact" "$work/err" || fail "a bad --mode: exit $code, $(cat "$work/err")"

# Several inputs: one scene; a bad one is named, left out, and exit 6
cp "$mesh" "$work/good.ply"
set +e
"$svodag" build "$work/good.ply" "$work/bad.off" -o "$work/union.svdag" --depth 8 2>"$work/err"; code=$?
set -e
[ $code -eq 6 ] || fail "a union with a bad input exited $code, not 6: $(cat "$work/err")"
grep -q "left out: .*bad.off:6: face 0: vertex index 9" "$work/err" || fail "the left-out input is not named: $(cat "$work/err")"
levels() { "$svodag" info "$1" | grep '^level'; }
[ "$(levels "$work/union.svdag")" = "$(levels "$work/a.svdag")" ] || fail "the union without the bad input has other voxels than the good input's build"
set +e
"$svodag" build "$work/good.ply" "$work/bad.off" -o "$work/strict.svdag" --depth 8 --strict 2>"$work/err"; code=$?
set -e
[ $code -eq 3 ] && [ ! -e "$work/strict.svdag" ] || fail "--strict with a bad input exited $code"

# --each: one DAG per input into a directory; failures reported at the end
set +e
"$svodag" build "$work/good.ply" "$work/bad.off" "$work/cube.off" --each -o "$work/each" --depth 8 2>"$work/err"; code=$?
set -e
[ $code -eq 6 ] || fail "--each with a bad input exited $code"
[ -f "$work/each/good.svdag" ] && [ -f "$work/each/cube.svdag" ] && [ ! -e "$work/each/bad.svdag" ] || fail "--each outputs: $(ls "$work/each")"
tail -2 "$work/err" | grep -q "1 of 3 inputs failed" || fail "--each does not sum up the failures: $(cat "$work/err")"
[ "$(levels "$work/each/good.svdag")" = "$(levels "$work/a.svdag")" ] || fail "--each built a different DAG"

# A rerun that finds every tile finished counts each once: the tiles that
# hold voxels, all of them reused (empty tiles were counted as reused too)
"$svodag" build "$mesh" -o "$work/again.svdag" --depth 8 --work "$work/again.work" --keep-work 2>/dev/null
"$svodag" build "$mesh" -o "$work/again.svdag" --depth 8 --work "$work/again.work" --keep-work --force 2>"$work/err"
counts=$(sed -n 's/.* \([0-9]*\) tiles of depth [0-9]* (\([0-9]*\) reused).*/\1 \2/p' "$work/err")
[ -n "$counts" ] && [ "${counts% *}" = "${counts#* }" ] || fail "a rerun over finished tiles: tiles and reused are '$counts': $(cat "$work/err")"

# --progress json: one JSON object per line, stages in order, a final summary
"$svodag" build "$mesh" -o "$work/p.svdag" --depth 8 --progress json 2>"$work/progress"
/usr/bin/python3 - "$work/progress" <<'PY' || fail "--progress json"
import json, sys
events = [json.loads(l) for l in open(sys.argv[1]) if l.startswith("{")]
stages = [e["stage"] for e in events if e["event"] == "stage_begin"]
assert stages == ["scan", "partition", "tiles", "merge", "write"], stages
done = events[-1]
assert done["event"] == "done" and done["voxels"] > 0 and done["peak_rss_bytes"] > 0, done
PY

# Open files do not grow with the number of tiles: 4096 tiles under ulimit -n 32
(ulimit -n 32; "$svodag" build "$mesh" -o "$work/files.svdag" --depth 9 --tile-depth 3 2>"$work/err") || fail "ulimit -n 32: $(cat "$work/err")"
"$svodag" verify "$work/files.svdag" >/dev/null || fail "verify after many tiles"
set +e
(ulimit -n 12; "$svodag" build "$mesh" -o "$work/few.svdag" --depth 6 --threads 2 2>"$work/err"); code=$?
set -e
[ $code -eq 2 ] && grep -q "ulimit -n is 12" "$work/err" || fail "ulimit -n 12: exit $code, $(cat "$work/err")"
# Each input is held open for the whole build: 40 of them under a soft limit
# of 32 raise it (up to the hard limit), under a hard one are refused
mkdir "$work/many"
for i in $(seq 1 40); do printf 'OFF\n3 1 0\n0 0 0\n1 0 0\n0 %d 1\n3 0 1 2\n' "$i" >"$work/many/t$i.off"; done
if [ "$(ulimit -Hn)" = unlimited ] || [ "$(ulimit -Hn)" -ge 128 ]; then
  (ulimit -Sn 32; "$svodag" build "$work"/many/*.off -o "$work/many.svdag" --depth 6 --threads 2 2>"$work/err") || fail "40 inputs under ulimit -Sn 32: $(cat "$work/err")"
fi
set +e
(ulimit -n 32; "$svodag" build "$work"/many/*.off -o "$work/many2.svdag" --depth 6 --threads 2 2>"$work/err"); code=$?
set -e
[ $code -eq 2 ] && grep -q "with 40 inputs (each held open), and ulimit -n is 32" "$work/err" || fail "40 inputs under ulimit -n 32: exit $code, $(cat "$work/err")"

# --memory: refused below the floor a build needs and above the machine's
# memory (or the cgroup's limit), naming the bound; nothing is left behind
set +e
"$svodag" build "$mesh" -o "$work/x.svdag" --depth 6 --memory 1 2>"$work/err"; code=$?
set -e
[ $code -eq 2 ] && grep -q -- "--memory 1: below the 64 MiB a build needs at least" "$work/err" || fail "--memory 1: exit $code, $(cat "$work/err")"
set +e
"$svodag" build "$mesh" -o "$work/x.svdag" --depth 6 --memory 4000T 2>"$work/err"; code=$?
set -e
[ $code -eq 2 ] && grep -Eq -- "--memory 4000T: more than (this machine's memory|the memory limit of this cgroup).*, [0-9]+ MiB" "$work/err" ||
  fail "--memory 4000T: exit $code, $(cat "$work/err")"
[ ! -e "$work/x.svdag" ] && [ ! -e "$work/x.svdag.work" ] || fail "a refused --memory left debris: $(ls "$work")"
"$svodag" build "$mesh" -o "$work/floor.svdag" --depth 6 --memory 64M 2>"$work/err" || fail "--memory 64M (the floor): $(cat "$work/err")"

# Files that are not regular are refused at once by every command that
# reads a file, naming what they are: a FIFO would block in open(), a
# device would be read forever (timeout is only a safety net here)
mkfifo "$work/fifo.ply" "$work/fifo.json"
refused() {  # FILE KIND COMMAND...: exit 5, "FILE: not a regular file (KIND)"
  local file=$1 kind=$2
  shift 2
  set +e
  timeout 60 "$svodag" "$@" 2>"$work/err"; code=$?
  set -e
  [ $code -eq 5 ] && grep -qF "$file: not a regular file ($kind)" "$work/err" || fail "$* (${kind}): exit $code, $(cat "$work/err")"
}
for pair in "$work/fifo.ply|a FIFO" "/dev/zero|a character device" "$work|a directory"; do
  file=${pair%|*} kind=${pair#*|}
  refused "$file" "$kind" build "$file" -o "$work/x.svdag" --depth 5
  refused "$file" "$kind" build "$mesh" "$file" -o "$work/x.svdag" --depth 5
  refused "$file" "$kind" plan "$file" --work "$work/plan.work" --depth 5
  refused "$file" "$kind" info "$file"
  refused "$file" "$kind" verify "$file"
  refused "$file" "$kind" stats "$file"
  refused "$file" "$kind" render "$file" -o "$work/x.png"
  refused "$file" "$kind" export --vdb "$file" "$work/x.vdb"
  refused "$file" "$kind" import --vdb "$file" -o "$work/x.svdag"
  refused "$file" "$kind" convert "$file" -o "$work/x.ply"
done
refused "$work/fifo.json" "a FIFO" render "$work/fifo.json" -o "$work/x.png"
[ ! -e "$work/x.svdag" ] && [ ! -e "$work/x.svdag.work" ] && [ ! -e "$work/x.png" ] || fail "a refused input left debris: $(ls "$work")"
rm -f "$work/fifo.ply" "$work/fifo.json"

# render: a PNG of the file, only primary rays traced
"$svodag" render "$work/a.svdag" -o "$work/a.png" --width 96 --height 64 2>"$work/err" || fail "render: $(cat "$work/err")"
grep -q "96x64, primary 6144 rays" "$work/err" && grep -q "shadow 0 rays" "$work/err" || fail "render's ray counts: $(cat "$work/err")"
[ "$(head -c 8 "$work/a.png" | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ] || fail "render did not write a PNG"
# render a scene: the path of the DAG is relative to the scene; the effects
# it lists, and only those, are traced (one shadow ray per lit hit at most,
# 4 AO rays per hit); EXR gets depth, normal and coverage channels
cat >"$work/scene.json" <<'JSON'
{"dag": "a.svdag", "camera": {"fit": true, "azimuth": 120, "elevation": 30}, "width": 80, "height": 60,
 "effects": {"shading": "lambert", "shadows": {"sun": [0.3, 1, 0.2]}, "ao": {"samples": 4, "radius": 3}}}
JSON
"$svodag" render "$work/scene.json" -o "$work/scene.exr" 2>"$work/err" || fail "render scene: $(cat "$work/err")"
hits=$(sed -n 's/.*primary 4800 rays (\([0-9]*\) hit, [0-9]* beams, [0-9]* empty).*/\1/p' "$work/err")
[ -n "$hits" ] && [ "$hits" -gt 0 ] || fail "scene render's counts: $(cat "$work/err")"
shadow=$(sed -n 's/.*shadow \([0-9]*\) rays.*/\1/p' "$work/err")
[ "$shadow" -gt 0 ] && [ "$shadow" -le "$hits" ] || fail "shadow rays $shadow for $hits hits"
grep -q "ao $((4 * hits)) rays" "$work/err" || fail "AO rays are not 4 per hit: $(cat "$work/err")"
if command -v iinfo >/dev/null; then
  iinfo -v "$work/scene.exr" >"$work/exr" 2>&1
  grep -q "80 x   60, 8 channel, float" "$work/exr" && grep -q "channel list: R, G, B, A, Z, N.x, N.y, N.z" "$work/exr" ||
    fail "EXR channels: $(cat "$work/exr")"
fi
# a scene sets size and camera itself; a bad scene names the file and key
set +e
"$svodag" render "$work/scene.json" -o "$work/x.png" --width 10 2>"$work/err"; code=$?
set -e
[ $code -eq 2 ] && grep -q "scene.json: a scene file sets the image size" "$work/err" || fail "scene with --width: $code $(cat "$work/err")"
echo '{"dag": "a.svdag", "effects": {"ao": {"samples": -1}}}' >"$work/bad.json"
set +e
"$svodag" render "$work/bad.json" -o "$work/x.png" 2>"$work/err"; code=$?
set -e
[ $code -eq 2 ] && grep -q "bad.json: effects.ao.samples: must be in 1 .. 4096" "$work/err" || fail "bad scene: $code $(cat "$work/err")"
[ ! -e "$work/x.png" ] || fail "a failed render left a picture"
echo "cli_test: all checks passed"
