#!/usr/bin/env bash
# The memory bar (docs/memory.md): svodag links neither OpenImageIO nor
# OpenVDB (the commands that need them run in svodag-vdb and svodag-render),
# starts small, builds the bunny at depth 9 in the goal's 40 MB and holds
# --memory 64M at depth 12 to 1.1 times; without its helpers beside it, a
# command that needs one says so. svodag-serve, whose previews are rendered
# by child svodag-render processes, links neither either and starts small.
#   tests/memory_test.sh SVODAG_BINARY MESH SVODAG_SERVE_BINARY
set -euo pipefail
svodag=$1
mesh=$2
serve=$3
source "$(dirname "$0")/test_lib.sh"

. "$(dirname "$0")/memory_bar_lib.sh"

ldd "$svodag" >"$work/ldd"
heavy=$(grep -i -E 'libOpenImageIO|libopenvdb' "$work/ldd" || true)
[ -z "$heavy" ] || fail "svodag links $(echo "$heavy" | awk '{print $1}' | tr '\n' ' ')"
heavy=$(ldd "$serve" | grep -i -E 'libOpenImageIO|libopenvdb' || true)
[ -z "$heavy" ] || fail "svodag-serve links $(echo "$heavy" | awk '{print $1}' | tr '\n' ' ')"

kb=$(peak_kb "$work" "$svodag" --help)
[ "$kb" -lt $((20 * 1024)) ] || fail "svodag --help peaked at $kb kB (bar: 20 MB)"
kb=$(peak_kb "$work" "$serve" --help)
[ "$kb" -lt $((20 * 1024)) ] || fail "svodag-serve --help peaked at $kb kB (bar: 20 MB)"

kb=$(peak_kb "$work" "$svodag" build "$mesh" -o "$work/d9.svdag" --depth 9 --threads 2 --progress none)
[ "$kb" -lt $((40 * 1024)) ] || fail "the depth-9 build peaked at $kb kB (bar: 40 MB)"

kb=$(peak_kb "$work" "$svodag" build "$mesh" -o "$work/d12.svdag" --depth 12 --threads 2 --memory 64M --progress none)
within_bar "$kb" 64 "the depth-12 build with --memory 64M"

# svodag alone, without svodag-vdb and svodag-render beside it: its own
# commands work, the others fail with a usage error naming the helper.
mkdir "$work/alone"
cp "$svodag" "$work/alone/svodag"
"$work/alone/svodag" verify "$work/d9.svdag" >/dev/null || fail "verify without the helpers"
for cmd in "stats $work/d9.svdag:svodag-vdb" "render $work/d9.svdag -o $work/x.png:svodag-render"; do
  set +e
  "$work/alone/svodag" ${cmd%:*} 2>"$work/err"; code=$?
  set -e
  [ $code -eq 2 ] || fail "${cmd%% *} without ${cmd##*:} exited $code: $(cat "$work/err")"
  grep -q "${cmd##*:}: cannot run it" "$work/err" || fail "${cmd%% *} without ${cmd##*:}: $(cat "$work/err")"
done
echo "memory_test: ok"
