#!/usr/bin/env bash
# Kill -9 the build at 20+ points spread over every stage; each time the
# rerun must finish with the bytes of an uninterrupted build, and the output
# must never exist half-written.
#   tests/resume_test.sh SVODAG_BINARY MESH
# Points are named in the code with crashPoint() (core/crash_point.h):
# SVODAG_CRASH_AT=NAME:N raises SIGKILL at the N-th pass through NAME.
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
dir=$work
hide_kill_notices
args=(build "$mesh" --depth 10 --tile-depth 6 --threads 2 --memory 64M --progress none)

"$svodag" "${args[@]}" -o "$dir/reference.svdag" --work "$dir/reference.work" --keep-work 2>/dev/null
"$svodag" verify "$dir/reference.svdag" >/dev/null
# The report counts the tiles that hold voxels (and the reused among them);
# a few tiles get triangles but no voxels.
empty=$(awk '$1 == "tile" && $3 == 0' "$dir/reference.work/journal" | wc -l)
rm -rf "$dir/reference.work"

# 805 tiles, 9 merged levels below the root and 10 file sections for this mesh.
points=(
  scan-batch:1 scan-batch:2
  partition-batch:1 partition-batch:2 partition-done:1
  tile-built:1 tile-built:17 tile-built:200 tile-built:640 tile-built:805
  tile-journaled:1 tile-journaled:90 tile-journaled:400 tile-journaled:804
  merge-level:1 merge-level:2 merge-level:4 merge-level:5
  write-section:1 write-section:5 write-section:10
)
killed=0
for point in "${points[@]}"; do
  out="$dir/out.svdag"
  work="$dir/work"
  rm -rf "$out" "$work"
  set +e
  SVODAG_CRASH_AT=$point "$svodag" "${args[@]}" -o "$out" --work "$work" 2>/dev/null; code=$?
  set -e
  [ $code -eq 137 ] || fail "$point: expected the build to be killed (137), it exited $code"
  [ -e "$out" ] && fail "$point: the output exists after the kill"
  # A second kill in the resumed run, at the same point, before it finishes.
  case $point in
    tile-built:17|merge-level:2|write-section:5)
      set +e
      SVODAG_CRASH_AT=$point "$svodag" "${args[@]}" -o "$out" --work "$work" 2>/dev/null; code=$?
      set -e
      [ $code -eq 137 ] || fail "$point (second kill): exited $code"
      [ -e "$out" ] && fail "$point (second kill): the output exists"
      ;;
  esac
  "$svodag" "${args[@]}" -o "$out" --work "$work" 2>"$dir/err" || { cat "$dir/err" >&2; fail "$point: the rerun failed"; }
  cmp -s "$out" "$dir/reference.svdag" || fail "$point: the resumed build differs from the uninterrupted one"
  # It resumed, rather than starting over: finished tiles were kept.
  reused=$(sed -n 's/.*(\([0-9]*\) reused).*/\1/p' "$dir/err")
  case $point in
    tile-journaled:*) [ "$reused" -ge $((${point#*:} - empty)) ] || fail "$point: only $reused tiles reused ($empty tiles are empty)" ;;
    merge-level:*|write-section:*) [ "$reused" -ge 805 ] || fail "$point: only $reused tiles reused (805 hold voxels)" ;;
  esac
  ls "$dir" "$work" 2>/dev/null | grep -q 'tmp-' && fail "$point: a temporary file was left behind"
  killed=$((killed + 1))
done

# Kills from outside at arbitrary moments, as a user or a scheduler does.
lock_free() { [ ! -e "$1" ] || flock -n "$1" true; }
for delay in 0.03 0.08 0.15 0.25; do
  out="$dir/out.svdag"
  work="$dir/work"
  rm -rf "$out" "$work"
  set +e
  timeout -s KILL "$delay" "$svodag" "${args[@]}" -o "$out" --work "$work" 2>/dev/null
  set -e
  # timeout can return before the killed build has exited and let go of the
  # work directory's lock (on a loaded machine): wait for the lock, not a time.
  wait_until "the killed build never let go of $work/lock" lock_free "$work/lock"
  if [ -e "$out" ]; then
    cmp -s "$out" "$dir/reference.svdag" || fail "kill after ${delay}s: a finished output differs"
    continue
  fi
  "$svodag" "${args[@]}" -o "$out" --work "$work" 2>/dev/null || fail "kill after ${delay}s: the rerun failed"
  cmp -s "$out" "$dir/reference.svdag" || fail "kill after ${delay}s: the resumed build differs"
  killed=$((killed + 1))
done

# A changed input in the same work directory is refused, naming what changed.
rm -rf "$dir/out.svdag" "$dir/work"
cp "$mesh" "$dir/mesh.ply"
set +e
SVODAG_CRASH_AT=tile-built:3 "$svodag" build "$dir/mesh.ply" --depth 10 --tile-depth 6 -o "$dir/out.svdag" --work "$dir/work" 2>/dev/null
# One bit of the first vertex's x flipped: the mesh stays valid, its bytes differ.
python3 -c 'import sys; f = open(sys.argv[1], "r+b"); d = f.read(); i = d.index(b"end_header\n") + 11; f.seek(i); f.write(bytes([d[i] ^ 1]))' "$dir/mesh.ply"
"$svodag" build "$dir/mesh.ply" --depth 10 --tile-depth 6 -o "$dir/out.svdag" --work "$dir/work" 2>"$dir/err"; code=$?
set -e
[ $code -eq 2 ] || fail "a changed input: exited $code"
grep -q 'inputs\[0\].xxh3' "$dir/err" || { cat "$dir/err" >&2; fail "the refusal does not say the input's bytes changed"; }

# Killed after the output is renamed into place, before the clean-up: the
# same command again finds the journal's "done" and an output that matches
# it (header checksum and size), cleans up and exits 0; with the default
# work directory and with a named one.
out="$dir/renamed.svdag"
for work in "" "$dir/renamed.work"; do
  rm -rf "$out" "$out.work" "$dir/renamed.work"
  workArgs=()
  [ -n "$work" ] && workArgs=(--work "$work")
  set +e
  SVODAG_CRASH_AT=output-renamed:1 "$svodag" "${args[@]}" -o "$out" "${workArgs[@]}" 2>/dev/null; code=$?
  set -e
  [ $code -eq 137 ] && cmp -s "$out" "$dir/reference.svdag" || fail "output-renamed (work '$work'): exit $code, or the output is not whole"
  "$svodag" "${args[@]}" -o "$out" "${workArgs[@]}" 2>"$dir/err" || { cat "$dir/err" >&2; fail "output-renamed (work '$work'): the rerun failed"; }
  grep -q "renamed.svdag: written already by this build" "$dir/err" || fail "output-renamed: the rerun says: $(cat "$dir/err")"
  cmp -s "$out" "$dir/reference.svdag" || fail "output-renamed: the output changed"
  if [ -z "$work" ]; then
    [ ! -e "$out.work" ] || fail "output-renamed: the default work directory is still there"
  else
    [ -z "$(find "$work/bins" "$work/tiles" "$work/levels" -type f)" ] || fail "output-renamed: bins, tiles or levels are still in $work"
  fi
done
# Another build whose output is there is still refused.
set +e
"$svodag" build "$mesh" --depth 9 --progress none -o "$out" --work "$dir/renamed.work" 2>"$dir/err"; code=$?
set -e
[ $code -eq 2 ] && grep -q "exists already; give --force" "$dir/err" || fail "another build over an existing output: exit $code, $(cat "$dir/err")"

# An input saved over during the build, by a rename (as editors and
# exporters save) or in place, fails the build before anything is written,
# naming the file; the work directory stays. The build is held (SIGSTOP)
# at a known point between the scan and the partition while the file changes.
held() {  # COMMAND...: builds held.ply, held at scan-done while COMMAND runs
  rm -rf "$dir/held.svdag" "$dir/held.svdag.work"
  cp "$mesh" "$dir/held.ply"
  touch -d 2001-01-01 "$dir/held.ply"  # any write now moves its mtime
  SVODAG_CRASH_AT=scan-done:1:stop "$svodag" build "$dir/held.ply" --depth 10 --tile-depth 6 --threads 2 --progress none \
    -o "$dir/held.svdag" 2>"$dir/err" &
  local pid=$!
  wait_stopped "$pid" "held: the build" "$dir/err"
  "$@"
  kill -CONT "$pid"
  set +e
  wait "$pid"; code=$?
  set -e
}
replace() { cp "$(dirname "$0")/corpus/mesh/valid-binary-le.ply" "$dir/new.ply" && mv "$dir/new.ply" "$dir/held.ply"; }
header=$(grep -abo end_header "$mesh" | head -1 | cut -d: -f1)
overwrite() { printf 'B' | dd of="$dir/held.ply" bs=1 seek=$((header + 11 + 3)) conv=notrunc status=none; }  # a vertex's x
overwriteKeepingTime() { overwrite && touch -d 2001-01-01 "$dir/held.ply"; }
for change in "replace|it was replaced: its path names another file now" "overwrite|it was modified" \
              "overwriteKeepingTime|its bytes changed: XXH3 "; do
  held "${change%%|*}"
  [ $code -eq 3 ] && grep -qF "held.ply: changed during the build (${change#*|}" "$dir/err" && grep -q "; nothing was written" "$dir/err" ||
    fail "${change%%|*} during the build: exit $code, $(cat "$dir/err")"
  [ ! -e "$dir/held.svdag" ] || fail "${change%%|*} during the build: an output was written"
  [ -s "$dir/held.svdag.work/journal" ] || fail "${change%%|*} during the build: the work directory is gone"
done
# The same command again refuses the work directory made for the old file;
# --force builds the file as it is now.
set +e
"$svodag" build "$dir/held.ply" --depth 10 --tile-depth 6 --progress none -o "$dir/held.svdag" 2>"$dir/err"; code=$?
set -e
[ $code -eq 2 ] && grep -q "inputs\[0\]" "$dir/err" || fail "the rerun after a change: exit $code, $(cat "$dir/err")"
"$svodag" build "$dir/held.ply" --depth 10 --tile-depth 6 --progress none -o "$dir/held.svdag" --force 2>/dev/null
"$svodag" verify "$dir/held.svdag" >/dev/null

echo "resume_test: $killed interrupted builds resumed to identical bytes"
