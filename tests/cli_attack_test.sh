#!/usr/bin/env bash
# Hostile command lines and meshes tiny in bytes but huge in voxels: each is
# refused at once, naming the value or the figures, never run without bound.
#   tests/cli_attack_test.sh SVODAG_BINARY
set -euo pipefail
svodag=$1
source "$(dirname "$0")/test_lib.sh"

# expect CODE PATTERN ARGS...: svodag exits CODE and its stderr matches PATTERN.
# The timeout only turns a hang (the defect) into a failure; every case ends in
# well under a second.
expect() {
  local want=$1 pattern=$2 code=0
  shift 2
  timeout 120 "$svodag" "$@" 2>"$work/err" >/dev/null || code=$?
  [ "$code" -eq "$want" ] || fail "svodag $*: exit $code, want $want: $(head -c 600 "$work/err")"
  grep -Eq -- "$pattern" "$work/err" || fail "svodag $*: the message does not match '$pattern': $(head -c 600 "$work/err")"
}

cat >"$work/cube.obj" <<'OBJ'
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 2 3 7
f 2 7 6
f 3 4 8
f 3 8 7
f 4 1 5
f 4 5 8
OBJ
printf 'v 0 0 0\nv 1 0 0\nv 0 1 1\nf 1 2 3\n' >"$work/tri.obj"
# One triangle on the grid's floor, its normal up (+z).
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$work/floor.obj"

# A closed cube filling a grid of 2^21: tiles of 2^14 voxels are full, 2^36
# bricks each. Refused at the first tile that outgrows its share of --memory.
expect 2 "cube.obj: tile 0 \(16384\^3 voxels\) needs more than [0-9]+ ray crossings of solid fill, more than its 32 MiB of the 64 MiB --memory on 1 thread" \
  build "$work/cube.obj" -o "$work/solid.svdag" --depth 21 --fill solid --memory 64M --threads 2
[ ! -e "$work/solid.svdag" ] || fail "a refused build wrote its output"
# Its scan is finished work: the work directory stays for a rerun with more memory.
[ -d "$work/solid.svdag.work" ] || fail "the refused build's work directory is gone"
# One triangle over half the floor: 2^40 voxels.
expect 2 "floor.obj: tile 0 \(32768\^3 voxels\) needs more than 524288 bricks of 4\^3 voxels, more than its 32 MiB of the 64 MiB --memory" \
  build "$work/floor.obj" -o "$work/floor.svdag" --depth 21 --memory 64M --threads 2
# thin and sample put that face's voxels behind it, below the grid: nothing
# to set, and its 2^40 columns are not walked to find that out.
for mode in thin sample; do
  expect 3 "floor.obj: no voxels" build "$work/floor.obj" -o "$work/$mode.svdag" --depth 21 --mode $mode --memory 64M
done

# --voxel-size that is not a size: named as given (not "--depth 0").
for size in -1 nan -inf; do
  expect 2 "^svodag: error: --voxel-size $size: must be a positive finite number" build "$work/cube.obj" -o "$work/v.svdag" --voxel-size $size
done
# Too fine: the value and the count it needs, not a rounded "0.000000".
expect 2 "--voxel-size 1.0000000000000001e-09 needs more than 2\^21 voxels per axis \(1e\+09 along the longest extent\)" \
  build "$work/cube.obj" -o "$work/v.svdag" --voxel-size 1e-9
# --voxel-size finer than the doubles at the mesh's coordinates is refused
# as --depth is (here 1000 against a spacing of 16384 near 1e20).
printf 'v 1e20 0 0\nv 1.0000000000001e20 0 0\nv 1e20 1e5 1e5\nf 1 2 3\n' >"$work/far.obj"
expect 3 "far.obj: the voxel size 1000 is finer than the spacing of doubles" build "$work/far.obj" -o "$work/far.svdag" --voxel-size 1000
expect 3 "far.obj: the voxel size 1000 is finer than the spacing of doubles" plan "$work/far.obj" --work "$work/far.plan" --voxel-size 1000

# An output that is a directory is refused before the build, --force or not
# (it used to be found by the rename, after the whole build).
mkdir "$work/out.svdag"
expect 2 "out.svdag: is a directory; give the path of the file to write" build "$work/cube.obj" -o "$work/out.svdag" --depth 5 --force
expect 2 "out.svdag: is a directory" convert "$work/cube.obj" -o "$work/out.svdag" --force
[ ! -e "$work/out.svdag.work" ] || fail "the refused directory output left a work directory"

# An output folder the build cannot write in is refused before the scan (it
# used to fail at the write, after every tile). Root ignores modes: the
# case runs as nobody where it can.
mkdir -p "$work/ro" "$work/w"
chmod 555 "$work/ro"
chmod 755 "$work"
chmod 777 "$work/w"
as=()
[ "$(id -u)" -eq 0 ] && command -v setpriv >/dev/null && as=(setpriv --reuid=65534 --regid=65534 --clear-groups)
if [ "$(id -u)" -ne 0 ] || [ ${#as[@]} -gt 0 ]; then
  code=0
  timeout 120 "${as[@]}" "$svodag" build "$work/cube.obj" -o "$work/ro/x.svdag" --depth 6 --work "$work/w/work" 2>"$work/err" || code=$?
  [ $code -eq 5 ] && grep -q "ro: cannot write $work/ro/x.svdag in it: Permission denied" "$work/err" ||
    fail "read-only output folder: exit $code, $(cat "$work/err")"
  [ ! -s "$work/w/work/journal" ] || fail "the refused build did work first: $(cat "$work/w/work/journal")"
fi

# A shard run again counts what it finds as it counted what it built (the
# plan's jobs, empty tiles included): the small triangle comes within the
# bins' margin of two tiles it sets no voxel in.
printf 'v 0 0 0\nv 30.5 0 0\nv 0 30.5 0\nv 256 256 256\nv 255 256 256\nv 256 255 256\nf 1 2 3\nf 4 5 6\n' >"$work/two.obj"
timeout 120 "$svodag" plan "$work/two.obj" --work "$work/plan" --depth 8 --tile-depth 5 >"$work/out" || fail "plan"
grep -qx "4 tile jobs" "$work/out" || fail "plan: $(cat "$work/out")"
expect 0 "shard 0/2: 2 tiles built \(0 of the plan's tiles were there already\)" tile --work "$work/plan" --shard 0/2
expect 0 "shard 0/2: 0 tiles built \(2 of the plan's tiles were there already\)" tile --work "$work/plan" --shard 0/2

# A planned manifest edited by hand: a tile depth or grid the plan did not
# make is a format error naming the manifest (it reached the voxelizer:
# "voxelizer window outside the grid", exit 70).
cp "$work/plan/manifest.json" "$work/manifest.good"
for edit in 's/"tile_depth": 5/"tile_depth": 30/' 's/"tile_depth": 5/"tile_depth": -5/' 's/"depth": 8/"depth": 40/'; do
  sed "$edit" "$work/manifest.good" >"$work/plan/manifest.json"
  cmp -s "$work/plan/manifest.json" "$work/manifest.good" && fail "the edit $edit changed nothing"
  expect 4 "plan/manifest.json: (tile_depth -?[0-9]+: must lie in \[3, 8\]|parameters depth 40, voxel_size 0: not a grid svodag plans)" tile --work "$work/plan" --shard 1/2
  expect 4 "plan/manifest.json: (tile_depth|parameters depth)" merge --work "$work/plan" -o "$work/plan.svdag"
done
cp "$work/manifest.good" "$work/plan/manifest.json"
expect 0 "shard 1/2: 2 tiles built" tile --work "$work/plan" --shard 1/2
expect 0 "plan.svdag: 2 tiles -> 499 voxels" merge --work "$work/plan" -o "$work/plan.svdag"

# --work naming a folder of the user's: without a manifest its bins/,
# tiles/ and levels/ were emptied and its journal removed, files of any
# name. Now it is refused unless it holds only what svodag makes.
mkdir -p "$work/mine/tiles" "$work/mine2"
echo precious >"$work/mine/tiles/notes.txt"
echo precious >"$work/mine2/journal.txt"
expect 2 "mine: not a work directory of svodag \(it holds tiles/notes.txt and no manifest.json\)" build "$work/tri.obj" -o "$work/mine.svdag" --depth 6 --work "$work/mine"
expect 2 "mine2: not a work directory of svodag \(it holds journal.txt" plan "$work/tri.obj" --work "$work/mine2" --depth 6
[ "$(cat "$work/mine/tiles/notes.txt" "$work/mine2/journal.txt")" = "$(printf 'precious\nprecious')" ] || fail "a refused --work lost the user's files"
# The default work directory too, and the refusal leaves it as it was.
mkdir -p "$work/d.svdag.work/levels"
echo precious >"$work/d.svdag.work/levels/keep"
expect 2 "d.svdag.work: not a work directory of svodag" build "$work/tri.obj" -o "$work/d.svdag" --depth 6
[ -f "$work/d.svdag.work/levels/keep" ] || fail "the refused default work directory was removed"
# svodag's own debris without a manifest (killed in the merge, manifest lost) is still cleared and rebuilt.
code=0
{ SVODAG_CRASH_AT=merge-level:1 "$svodag" build "$work/tri.obj" -o "$work/k.svdag" --depth 8 --tile-depth 5 --work "$work/k" || code=$?; } 2>/dev/null
[ $code -eq 137 ] || fail "the crash point did not kill the build: exit $code"
rm "$work/k/manifest.json"
ls "$work/k/tiles" | grep -q '^0000000000000000.svdag$' || fail "the killed build left no tiles"
expect 0 "k.svdag: 1 triangles -> 98941 voxels" build "$work/tri.obj" -o "$work/k.svdag" --depth 8 --tile-depth 5 --work "$work/k"

# A segment along the grid's diagonal crosses 64 of the 64^3 tiles its
# bounding box covers: it is binned into the tiles it comes near (442 at
# depth 18, tiles of 2^12), not all 262144 (82 s for its 1.8 M voxels; at
# depth 21, without end).
printf 'v 0 0 0\nv 1 1 1\nf 1 2 2\n' >"$work/segment.obj"
timeout 120 "$svodag" plan "$work/segment.obj" --work "$work/segment" --depth 18 --tile-depth 12 >"$work/out" || fail "plan segment"
grep -qx "442 tile jobs" "$work/out" || fail "the diagonal segment: $(cat "$work/out") (want 442)"
# Binning by the triangle, not its box, keeps every voxel: tiles of 2^4
# give the bytes of one tile, in every surface mode and solid fill.
python3 - "$work/soup.obj" <<'PY'
import random, sys
random.seed(7)
v, f = [], []
for i in range(300):
    for j in range(3):
        v.append("v %r %r %r" % (random.uniform(0, 1), random.uniform(0, 1), random.uniform(0, 1)))
    f.append("f %d %d %d" % (3 * i + 1, 3 * i + 2, 3 * i + 3))
v += ["v 0 0 0", "v 1 1 0.5", "v 0.5 0 0.5", "v 0.5 1 0.5"]
f += ["f 901 902 902", "f 903 904 904", "f 903 903 903"]  # segments and a point
open(sys.argv[1], "w").write("\n".join(v + f) + "\n")
PY
for mode in conservative thin sample; do
  "$svodag" build "$work/soup.obj" -o "$work/whole-$mode.svdag" --depth 7 --tile-depth 7 --mode $mode 2>/dev/null || fail "soup $mode"
  "$svodag" build "$work/soup.obj" -o "$work/tiled-$mode.svdag" --depth 7 --tile-depth 4 --mode $mode 2>/dev/null || fail "soup $mode tiled"
  cmp -s "$work/whole-$mode.svdag" "$work/tiled-$mode.svdag" || fail "the tiled soup differs in $mode"
done
printf 'v 0.1 0.2 0.05\nv 0.95 0.3 0.2\nv 0.4 0.9 0.1\nv 0.5 0.45 0.97\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n' >"$work/tet.obj"
"$svodag" build "$work/tet.obj" -o "$work/whole-solid.svdag" --depth 7 --tile-depth 7 --fill solid 2>/dev/null || fail "tet solid"
"$svodag" build "$work/tet.obj" -o "$work/tiled-solid.svdag" --depth 7 --tile-depth 4 --fill solid 2>/dev/null || fail "tet solid tiled"
cmp -s "$work/whole-solid.svdag" "$work/tiled-solid.svdag" || fail "the tiled solid tetrahedron differs"

# A write past `ulimit -f` is an I/O error naming the file (exit 5), not
# SIGXFSZ killing svodag without a word (exit 153); the rerun finishes.
code=0
( ulimit -f 4; exec "$svodag" build "$work/soup.obj" -o "$work/limited.svdag" --depth 7 ) 2>"$work/err" || code=$?
[ $code -eq 5 ] && grep -q "limited.svdag.work/bins/triangles.bin: write failed at byte 4096: File too large" "$work/err" ||
  fail "ulimit -f 4: exit $code, $(cat "$work/err")"
expect 0 "limited.svdag: 303 triangles" build "$work/soup.obj" -o "$work/limited.svdag" --depth 7

# Two builds of one output with their own work directories: the one that
# finishes second does not replace what the first wrote (it used to, after
# both had checked at their start that the output did not exist).
SVODAG_CRASH_AT=scan-done:1:stop "$svodag" build "$work/soup.obj" -o "$work/twice.svdag" --depth 6 --work "$work/wa" 2>"$work/held.err" &
pid=$!
wait_stopped "$pid" "the first build" "$work/held.err"
expect 0 "twice.svdag: 303 triangles .* at depth 7" build "$work/soup.obj" -o "$work/twice.svdag" --depth 7 --work "$work/wb"
kill -CONT "$pid"
code=0
wait "$pid" || code=$?
[ $code -eq 2 ] && grep -q "twice.svdag: exists already (written while this build ran); give --force to replace it" "$work/held.err" ||
  fail "the held build: exit $code, $(cat "$work/held.err")"
"$svodag" info "$work/twice.svdag" | grep -q "^depth       7 " || fail "the second build's output was replaced"
ls "$work" | grep -q "twice.svdag.tmp" && fail "the refused write left its temporary file"
expect 0 "twice.svdag: 303 triangles .* at depth 6" build "$work/soup.obj" -o "$work/twice.svdag" --depth 6 --work "$work/wa" --force

# A file name is bytes, not UTF-8: the build's metadata, manifest and progress
# lines carry it with U+FFFD in place of bytes that are not UTF-8 (an
# exception from the JSON writer before: exit 70).
odd="$work/bad$(printf '\x80')name.obj"
cp "$work/cube.obj" "$odd"
expect 0 "odd.svdag: 12 triangles" build "$odd" -o "$work/odd.svdag" --depth 5
"$svodag" info "$work/odd.svdag" | grep -q "bad$(printf '\xef\xbf\xbd')name.obj" || fail "the metadata does not name the input with U+FFFD"
expect 0 "odd2.svdag: 12 triangles" build "$odd" -o "$work/odd2.svdag" --depth 5 --work "$work/odd.work" --progress json

# render's camera and level of detail: finite and in the ranges a scene file
# has (NaN passed a plain range check and rendered nothing, exit 0).
"$svodag" build "$work/cube.obj" -o "$work/r.svdag" --depth 5 2>/dev/null
for bad in "--lod nan" "--lod -1" "--lod inf" "--azimuth nan" "--azimuth 1e9" "--elevation inf" "--elevation 91"; do
  # shellcheck disable=SC2086  # the option and its value
  expect 2 "^${bad%% *}: a number in .* expected, not ${bad#* }" render "$work/r.svdag" -o "$work/r.png" $bad
done
[ ! -e "$work/r.png" ] || fail "a refused render wrote its picture"

# An output path through a symlink loop: an error naming it, not the
# filesystem_error of a throwing status check (exit 70 before).
ln -s loop "$work/loop"
expect 5 "loop/x.svdag: cannot read its status: Too many levels of symbolic links" build "$work/cube.obj" -o "$work/loop/x.svdag" --depth 5
expect 5 "loop/x.png: cannot read its status" render "$work/r.svdag" -o "$work/loop/x.png"

# A mesh whose only primitives are points or lines (glTF-Asset-Generator's
# Mesh_PrimitiveMode_00 to _03, _07 to _10): "no triangles" says why, with the
# reader's warnings, which a failed build printed nowhere.
python3 - "$work/points.gltf" <<'PY'
import base64, json, struct, sys
data = base64.b64encode(struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)).decode()
json.dump({"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 0}]}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
           "bufferViews": [{"buffer": 0, "byteLength": 36}],
           "buffers": [{"byteLength": 36, "uri": "data:application/octet-stream;base64," + data}]},
          open(sys.argv[1], "w"))
PY
expect 3 "points.gltf: no triangles \(.*points.gltf: mesh 0 primitive 0: points or lines \(mode 0\) have no surface; skipped\)$" \
  build "$work/points.gltf" -o "$work/points.svdag" --depth 5

# Standard output that cannot be written: the command's result is lost, so
# it failed (exit 5, the error on stderr, a full disk's failure-kind line),
# where it exited 0. A full device (/dev/full), and a pipe whose reader has
# gone with SIGPIPE ignored (its read end closed before svodag starts).
"$svodag" build "$work/cube.obj" -o "$work/cube.svdag" --depth 5 --progress none 2>/dev/null
for command in "info $work/cube.svdag" "verify $work/cube.svdag" "stats $work/cube.svdag --json"; do
  code=0
  # shellcheck disable=SC2086  # the command's words
  "$svodag" $command >/dev/full 2>"$work/err" || code=$?
  [ "$code" = 5 ] || fail "svodag $command >/dev/full: exit $code: $(cat "$work/err")"
  grep -q "^svodag: error: standard output: cannot write: No space left on device (the disk is full)$" "$work/err" ||
    fail "svodag $command >/dev/full: $(cat "$work/err")"
  [ "$(tail -1 "$work/err")" = "svodag: failure-kind: disk-full" ] || fail "svodag $command >/dev/full: no failure-kind line"
done
# More output than stdio's buffer (a file whose metadata holds 100 kB,
# resealed): a write before the last failed, and that is said.
python3 - "$work/cube.svdag" "$work/wordy.svdag" <<'PY2'
import ctypes, ctypes.util, json, struct, sys
xxh3 = ctypes.CDLL(ctypes.util.find_library("xxhash")).XXH3_64bits
xxh3.restype, xxh3.argtypes = ctypes.c_uint64, [ctypes.c_char_p, ctypes.c_size_t]
data = bytearray(open(sys.argv[1], "rb").read())
count = struct.unpack_from("<I", data, 16)[0]
kind, level, offset, length, items, _ = struct.unpack_from("<IIQQQQ", data, 80 + 40 * (count - 1))
assert offset + length + 7 >= len(data), "the metadata is the last section"
metadata = json.loads(bytes(data[offset:offset + length]))
metadata["pad"] = "x" * 100000
text = json.dumps(metadata).encode()
data = data[:offset] + text  # the last section ends the file
struct.pack_into("<IIQQQQ", data, 80 + 40 * (count - 1), kind, level, offset, len(text), len(text),
                 xxh3(text, len(text)))
struct.pack_into("<Q", data, 64, xxh3(bytes(data[80:80 + 40 * count]), 40 * count))
struct.pack_into("<Q", data, 72, xxh3(bytes(data[:72]), 72))
open(sys.argv[2], "wb").write(data)
PY2
[ "$("$svodag" info "$work/wordy.svdag" | wc -c)" -gt 100000 ] || fail "the wordy file's info"
code=0
"$svodag" info "$work/wordy.svdag" >/dev/full 2>"$work/err" || code=$?
[ "$code" = 5 ] || fail "info of 100 kB >/dev/full: exit $code: $(cat "$work/err")"
[ "$(cat "$work/err")" = "svodag: error: standard output: cannot write: an earlier write failed" ] ||
  fail "info of 100 kB >/dev/full: $(cat "$work/err")"
python3 - "$svodag" "$work/cube.svdag" <<'PY2' || fail "info into a closed pipe"
import os, signal, subprocess, sys
read, write = os.pipe()
os.close(read)
run = subprocess.run([sys.argv[1], "info", sys.argv[2]], stdout=write, stderr=subprocess.PIPE,
                     preexec_fn=lambda: signal.signal(signal.SIGPIPE, signal.SIG_IGN))
assert run.returncode == 5, (run.returncode, run.stderr)
assert run.stderr == b"svodag: error: standard output: cannot write: Broken pipe\n", run.stderr
PY2

echo "cli_attack_test: ok"
