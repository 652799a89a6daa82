#!/usr/bin/env bash
# The colour attribute through the command line (docs/colour.md, "In the
# file"): verify, info, stats and convert on the corpus's colour files.
#   tests/colour_file_test.sh SVODAG_BINARY CORPUS_DIR
set -euo pipefail
svodag=$1
corpus=$2
source "$(dirname "$0")/test_lib.sh"
lossless=$corpus/valid-colour-lossless.svdag
bounded=$corpus/valid-colour-bounded.svdag

# verify reads every colour byte and says what it found
[ "$("$svodag" verify "$lossless")" = "$lossless: valid (26 voxels, minimal DAG, colour lossless in 393 bytes)" ] ||
  fail "verify lossless"
[ "$("$svodag" verify "$bounded")" = "$bounded: valid (26 voxels, minimal DAG, colour within 3 in 341 bytes)" ] ||
  fail "verify bounded"
# a count that the DAG does not give: a format error naming the level, exit 4
[ "$(exit_of "$svodag" verify "$corpus/bad-colour-counts-value.svdag")" = 4 ] || fail "verify bad counts: exit"
grep -q "bad-colour-counts-value.svdag: colour counts of level 1: node 0: count of level 3 cells is 0, the levels hold 1" "$work/err" ||
  fail "verify bad counts: $(cat "$work/err")"

"$svodag" info "$bounded" | grep -qx "colour      each channel within 3, 341 bytes (104.92 bits/voxel)" || fail "info"

# stats: the colour bytes, and the error against the lossless file
"$svodag" stats "$bounded" --colour-reference "$lossless" >"$work/stats"
grep -qx "colour (each channel within 3): 341 bytes, 104.9231 bits/voxel (counts 38 bytes)" "$work/stats" ||
  fail "stats colour line: $(tail -3 "$work/stats")"
grep -qx "colour against the lossless file: max error 3, PSNR 46.65 dB" "$work/stats" || fail "stats error line"
"$svodag" stats "$bounded" --json | grep -q '"max_error_bound": 3' || fail "stats --json"
[ "$(exit_of "$svodag" stats "$lossless" --colour-reference "$bounded")" = 2 ] || fail "a lossy reference is refused"
grep -q "has no lossless colour to compare with" "$work/err" || fail "lossy reference: $(cat "$work/err")"
# a file without colour prints as before: no colour line
"$svodag" stats "$corpus/valid-small.svdag" | grep -q colour && fail "stats of a file without colour names colour"

# convert keeps the colour bytes, plain and compact, both ways (docs/format.md, section 16)
"$svodag" convert "$lossless" -o "$work/again.svdag" --encoding plain
cmp "$work/again.svdag" "$lossless" || fail "convert plain changed a lossless colour file"
for file in "$lossless" "$bounded"; do
  for group in 8 48; do
    "$svodag" convert "$file" -o "$work/c$group.svdag" --encoding compact --symmetry $group -f
    "$svodag" convert "$work/c$group.svdag" -o "$work/back.svdag" --encoding plain -f
    cmp "$work/back.svdag" "$file" || fail "plain -> compact ($group) -> plain changed $file"
  done
done
# verify, info and stats of a compact colour file say what the plain one's say
"$svodag" convert "$bounded" -o "$work/cb.svdag" --encoding compact
"$svodag" convert "$lossless" -o "$work/cl.svdag" --encoding compact
"$svodag" verify "$work/cb.svdag" | grep -q "minimal under 48 cube transforms, colour within 3 in [0-9]* bytes)$" ||
  fail "verify compact: $("$svodag" verify "$work/cb.svdag")"
"$svodag" info "$work/cb.svdag" | grep -q "^colour      each channel within 3, " || fail "info compact"
"$svodag" stats "$work/cb.svdag" --colour-reference "$work/cl.svdag" >"$work/stats"
grep -qx "colour against the lossless file: max error 3, PSNR 46.65 dB" "$work/stats" ||
  fail "stats compact against compact: $(tail -3 "$work/stats")"
"$svodag" stats "$work/cb.svdag" --colour-reference "$lossless" | grep -qx "colour against the lossless file: max error 3, PSNR 46.65 dB" ||
  fail "stats compact against plain"
# OpenVDB: export writes the colours as a Vec3 grid beside the mask, import
# reads them back (docs/format.md, section 10); a second trip gives the
# first's bytes; --colour-error and --no-colour are honoured.
mkdir -p "$work/one" "$work/two"
"$svodag" export --vdb "$lossless" "$work/one/c.vdb"
"$svodag" import --vdb "$work/one/c.vdb" -o "$work/one/c.svdag" 2>"$work/err"
grep -q "coloured by grid 'colour'" "$work/err" || fail "import --vdb: $(cat "$work/err")"
"$svodag" verify "$work/one/c.svdag" | grep -q "colour lossless" || fail "import --vdb: no colour"
"$svodag" export --vdb "$work/one/c.svdag" "$work/two/c.vdb"
"$svodag" import --vdb "$work/two/c.vdb" -o "$work/two/c.svdag" 2>/dev/null
cmp "$work/one/c.svdag" "$work/two/c.svdag" || fail "a second VDB round trip changed the file"
"$svodag" import --vdb "$work/one/c.vdb" --colour-error 3 -o "$work/c3.svdag" 2>/dev/null
"$svodag" verify "$work/c3.svdag" | grep -q "colour within 3" || fail "import --vdb --colour-error 3"
"$svodag" import --vdb "$work/one/c.vdb" --no-colour -o "$work/plain.svdag" 2>/dev/null
"$svodag" export --vdb --no-colour "$lossless" "$work/plain.vdb"
"$svodag" import --vdb "$work/plain.vdb" -o "$work/plain2.svdag" 2>/dev/null
for f in plain plain2; do
  [ "$("$svodag" verify "$work/$f.svdag")" = "$work/$f.svdag: valid (26 voxels, minimal DAG)" ] ||
    fail "$f: colour without a colour grid"
done
echo "colour_file_test: ok"
