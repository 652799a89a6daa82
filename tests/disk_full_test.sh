#!/usr/bin/env bash
# A full disk mid-build: a clear error that names the file, no output, and
# no finished work lost: with space freed, the same command resumes (tiles
# kept) and writes the bytes of a build that never ran out.
#   tests/disk_full_test.sh SVODAG_BINARY MESH
# Needs a small file system of its own: a tmpfs, which needs mount rights;
# without them the test says so and is skipped (exit 77).
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
dir=$work
disk="$dir/disk"
mkdir -p "$disk"
if ! mount -t tmpfs -o size=10m tmpfs "$disk" 2>/dev/null; then
  echo "disk_full_test: SKIP: cannot mount a tmpfs here (needs root)"
  exit 77
fi
at_exit 'umount "$disk" 2>/dev/null'
args=(build "$mesh" --depth 10 --tile-depth 6 --threads 2 --progress none)

"$svodag" "${args[@]}" -o "$dir/reference.svdag" 2>/dev/null

# 10 MB: the triangle bins (8.3 MB) fit, the tiles do not.
set +e
"$svodag" "${args[@]}" -o "$disk/out.svdag" --work "$disk/work" 2>"$dir/err"; code=$?
set -e
[ $code -eq 5 ] || { cat "$dir/err" >&2; fail "a full disk exited $code, not 5 (I/O)"; }
# Either a write found the disk full (naming the file), or the check before
# a tile saw too little room for it (naming the file system).
if ! grep -q "bytes left on the file system of $disk/work, the build needs about [0-9]* more for building tile" "$dir/err"; then
  grep -q "the disk is full" "$dir/err" || fail "the error does not say the disk is full: $(cat "$dir/err")"
  grep -q "$disk/work/tiles/" "$dir/err" || fail "the error does not name the file: $(cat "$dir/err")"
fi
[ -e "$disk/out.svdag" ] && fail "an output exists after the failure"
kept=$(grep -c '^tile ' "$disk/work/journal" || true)
[ "$kept" -gt 0 ] || fail "no tile was finished before the disk filled"

# Before a stage starts: a disk too small for the bins is refused up front
# (2 MB free: the manifest fits, 8 MB of bins would not).
used=$(df --output=used -B1 "$disk" | tail -1)
mount -o remount,size=$((used + 2 * 1024 * 1024)) "$disk"
set +e
"$svodag" "${args[@]}" -o "$disk/other.svdag" --work "$disk/work2" 2>"$dir/err2"; code=$?
set -e
[ $code -eq 5 ] || fail "an up-front refusal exited $code"
grep -q "the build needs about [0-9]* more for partitioning the triangles" "$dir/err2" || fail "no up-front message: $(cat "$dir/err2")"
rm -rf "$disk/work2"

# Space freed: the same command resumes and finishes.
mount -o remount,size=64m "$disk"
"$svodag" "${args[@]}" -o "$disk/out.svdag" --work "$disk/work" 2>"$dir/err" || fail "the resumed build failed: $(cat "$dir/err")"
reused=$(sed -n 's/.*(\([0-9]*\) reused).*/\1/p' "$dir/err")
[ "$reused" -ge "$kept" ] || fail "only $reused of the $kept finished tiles were kept"
cmp -s "$disk/out.svdag" "$dir/reference.svdag" || fail "the resumed build differs from the reference"
echo "disk_full_test: the disk filled after $kept tiles; the resumed build kept $reused and matches"
