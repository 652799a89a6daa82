#!/usr/bin/env bash
# svodag-serve with hostile DAGs in its root: files whose metadata is valid
# JSON nested 100 000 deep (it once overflowed a request thread's stack on
# the first listing, at every restart), or has bytes after a NUL, invalid
# UTF-8 or two JSON values. They come from the seed corpus (make_corpus).
# The server must start, list and serve the good DAG beside them, refuse
# each bad id naming the metadata section, and still be alive after; the CLI
# refuses them the same way.
#   tests/serve_hostile_dag_test.sh SVODAG SVODAG_SERVE CORPUS_DIR
set -euo pipefail
svodag=$1
serve=$2
corpus=$3
source "$(dirname "$0")/test_lib.sh"

root=$work/root
mkdir -p "$root"
cp "$corpus/valid-depth-8.svdag" "$root/good.svdag"
declare -A fault=(
  [deep]="section 4 (metadata): metadata is nested deeper than 64 objects and arrays"
  [nul]="section 4 (metadata): metadata byte 12 is NUL"
  [notutf8]="section 4 (metadata): metadata byte 9 is not UTF-8"
  [twovalues]="section 4 (metadata): metadata is not one JSON object: text follows it at byte 12"
)
cp "$corpus/bad-metadata-deep.svdag" "$root/deep.svdag"
cp "$corpus/bad-metadata-nul.svdag" "$root/nul.svdag"
cp "$corpus/bad-metadata-not-utf8.svdag" "$root/notutf8.svdag"
cp "$corpus/bad-metadata-two-values.svdag" "$root/twovalues.svdag"

# The CLI: verify and info refuse each file (exit 4, invalid input), naming the section.
for id in "${!fault[@]}"; do
  for command in verify info; do
    code=0
    "$svodag" "$command" "$root/$id.svdag" >"$work/out" 2>"$work/err" || code=$?
    [ "$code" = 4 ] || fail "svodag $command $id.svdag: exit $code, expected 4: $(cat "$work/out" "$work/err")"
    grep -qF "$root/$id.svdag: ${fault[$id]}" "$work/err" || fail "svodag $command $id.svdag: $(cat "$work/err")"
  done
done

alive() {
  kill -0 "$pid" 2>/dev/null || fail "the server died ($1)"
  expect 200 GET /healthz
}

# Twice: the crash came back at every restart.
for run in 1 2; do
  start_server --root "$root"
  wait_validated
  grep -q '"id":"good"' "$work/body" || fail "run $run: the good DAG is not listed: $(cat "$work/body")"
  for id in "${!fault[@]}"; do
    grep -q "\"id\":\"$id\"" "$work/body" && fail "run $run: the bad DAG $id is listed"
  done
  alive "run $run, after the listing"
  expect 200 GET /v1/dags/good/meta
  grep -q '"source":"make_corpus"' "$work/body" || fail "run $run: the good DAG's metadata: $(cat "$work/body")"
  expect 200 GET /v1/dags/good
  cmp -s "$work/body" "$root/good.svdag" || fail "run $run: GET gave other bytes"
  for id in "${!fault[@]}"; do
    for path in "/v1/dags/$id" "/v1/dags/$id/meta"; do
      expect 500 GET "$path"
      grep -qF "is not valid" "$work/body" && grep -qF "${fault[$id]}" "$work/body" ||
        fail "run $run: GET $path: the error does not name the fault: $(cat "$work/body")"
    done
  done
  expect 200 GET /v1/dags
  alive "run $run, after the bad ids"
  kill "$pid"
  wait "$pid" 2>/dev/null || true
  pid=
done
echo "serve_hostile_dag_test: ok"
