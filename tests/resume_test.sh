#!/usr/bin/env bash
# Kill -9 the build at 20+ points spread over every stage; each time the
# rerun must finish with the bytes of an uninterrupted build, and the output
# must never exist half-written.
#   tests/resume_test.sh SVODAG_BINARY MESH
# Points are named in the code with crashPoint() (core/crash_point.h):
# SVODAG_CRASH_AT=NAME:N raises SIGKILL at the N-th pass through NAME.
set -euo pipefail
exec 2> >(grep -v ' Killed ' >&2)  # bash's notice for each killed child is expected noise
svodag=$1
mesh=$2
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
fail() { echo "resume_test: FAIL: $*" >&2; exit 1; }
args=(build "$mesh" --depth 10 --tile-depth 6 --threads 2 --memory 64M --progress none)

"$svodag" "${args[@]}" -o "$dir/reference.svdag" 2>/dev/null
"$svodag" verify "$dir/reference.svdag" >/dev/null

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
    tile-journaled:*) [ "$reused" -ge "${point#*:}" ] || fail "$point: only $reused tiles reused" ;;
    merge-level:*|write-section:*) [ "$reused" -ge 805 ] || fail "$point: only $reused tiles reused (805 hold voxels)" ;;
  esac
  ls "$dir" "$work" 2>/dev/null | grep -q 'tmp-' && fail "$point: a temporary file was left behind"
  killed=$((killed + 1))
done

# Kills from outside at arbitrary moments, as a user or a scheduler does.
for delay in 0.03 0.08 0.15 0.25; do
  out="$dir/out.svdag"
  work="$dir/work"
  rm -rf "$out" "$work"
  set +e
  timeout -s KILL "$delay" "$svodag" "${args[@]}" -o "$out" --work "$work" 2>/dev/null
  set -e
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
printf 'x' >>"$dir/mesh.ply"
"$svodag" build "$dir/mesh.ply" --depth 10 --tile-depth 6 -o "$dir/out.svdag" --work "$dir/work" 2>"$dir/err"; code=$?
set -e
[ $code -eq 2 ] || fail "a changed input: exited $code"
grep -q 'inputs\[0\].bytes' "$dir/err" || { cat "$dir/err" >&2; fail "the refusal does not say the input's size changed"; }

echo "resume_test: $killed interrupted builds resumed to identical bytes"
