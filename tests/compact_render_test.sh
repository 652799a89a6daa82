#!/usr/bin/env bash
# `svodag render` of a compact file traces it in place and gives the plain
# file's picture, byte for byte (docs/compact.md, "Tracing in place"):
#   tests/compact_render_test.sh SVODAG_BINARY MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"

"$svodag" build "$mesh" -o "$work/plain.svdag" --depth 8
cat >"$work/scene.json" <<'JSON'
{"dag": "DAG", "width": 120, "height": 90, "effects": {"shading": "lambert", "shadows": {"sun": [0.3, 1, 0.2]}}}
JSON
render() {  # DAG PICTURE [OPTIONS]: the scene with shadows, then the default view
  local dag=$1 picture=$2
  shift 2
  sed "s|DAG|$dag|" "$work/scene.json" >"$work/$picture.json"
  "$svodag" render "$work/$picture.json" -o "$work/$picture-shadows.png" "$@" 2>"$work/err" || fail "render $dag: $(cat "$work/err")"
  "$svodag" render "$dag" -o "$work/$picture.png" --width 100 --height 70 "$@" 2>"$work/err" || fail "render $dag: $(cat "$work/err")"
}
render "$work/plain.svdag" plain
for symmetry in 8 48; do
  "$svodag" convert "$work/plain.svdag" -o "$work/c$symmetry.svdag" --encoding compact --symmetry $symmetry
  render "$work/c$symmetry.svdag" c$symmetry
  grep -q "c$symmetry.svdag: compact levels ($symmetry transforms) traced in place" "$work/err" || fail "compact $symmetry was not traced in place: $(cat "$work/err")"
  render "$work/c$symmetry.svdag" t$symmetry --layout tracing
  for kind in "" -shadows; do
    cmp "$work/plain$kind.png" "$work/c$symmetry$kind.png" || fail "compact $symmetry in place: a different picture ($kind)"
  done
  cmp "$work/plain.png" "$work/t$symmetry.png" || fail "compact $symmetry, tracing layout: a different picture"
done

# The corpus's compact files of every layout (docs/format.md, section 14): the
# writer's (1 and 2 per level), layout 1 on every level and layout 0 (the
# files of before): each verifies, converts to plain and back, and traces in
# place the plain file's picture.
corpus=$(dirname "$0")/corpus/svdag
for name in valid-compact-48:"1 2" valid-compact-48-layout1:1 valid-compact-48-layout0:0; do
  file=$corpus/${name%%:*}.svdag
  layouts=$(python3 "$(dirname "$0")/support/compact_layouts.py" "$file")
  [ "$layouts" = "${name#*:}" ] || fail "$file: layouts '$layouts', not '${name#*:}'"
  "$svodag" verify "$file" >/dev/null 2>"$work/err" || fail "verify $file: $(cat "$work/err")"
  "$svodag" convert "$file" -o "$work/corpus-plain.svdag" --encoding plain 2>"$work/err" ||
    fail "convert $file to plain: $(cat "$work/err")"
  "$svodag" convert "$work/corpus-plain.svdag" -o "$work/corpus-again.svdag" --encoding compact --symmetry 48
  cmp -s "$work/corpus-again.svdag" "$corpus/valid-compact-48.svdag" ||
    fail "$file converted to plain and back is not the writer's file"
  render "$work/corpus-plain.svdag" corpus-plain
  render "$file" corpus-compact
  for kind in "" -shadows; do
    cmp "$work/corpus-plain$kind.png" "$work/corpus-compact$kind.png" || fail "$file in place: a different picture ($kind)"
  done
  rm -f "$work"/corpus-*
done

# a damaged compact file is refused before anything is traced: exit 4, named
python3 - "$work/c48.svdag" "$work/bad.svdag" <<'PY'
import sys
data = bytearray(open(sys.argv[1], "rb").read())
data[len(data) // 2] ^= 0x10
open(sys.argv[2], "wb").write(data)
PY
[ "$(exit_of "$svodag" render "$work/bad.svdag" -o "$work/bad.png")" -eq 4 ] || fail "a damaged compact file was rendered"
grep -q "bad.svdag: " "$work/err" || fail "the error does not name the file"
[ ! -e "$work/bad.png" ] || fail "a damaged input left a picture"
echo "compact_render_test: ok"
