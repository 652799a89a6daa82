#!/usr/bin/env bash
# docs/openapi.yaml is a valid OpenAPI document (openapi-spec-validator) and
# the real server answers only the statuses it documents (schemathesis,
# status_code_conformance, a bounded run with a fixed seed against a server
# started here). Both tools come from PyPI into .tools/ (deploy/install-deps.sh);
# without them the test is skipped (77) and says so.
#   tests/openapi_test.sh SVODAG_SERVE MESH
set -euo pipefail
serve=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
tools=$top/.tools/bin
spec=$top/docs/openapi.yaml
if [ ! -x "$tools/openapi-spec-validator" ] || [ ! -x "$tools/schemathesis" ]; then
  echo "openapi_test: skipped: no openapi-spec-validator or schemathesis in $tools (bash deploy/install-deps.sh installs them)" >&2
  exit 77
fi

"$tools/openapi-spec-validator" "$spec" || fail "docs/openapi.yaml is not a valid OpenAPI document"

mkdir -p "$work/root" "$work/inputs"
"$(dirname "$serve")/svodag" build "$mesh" -o "$work/root/bunny.svdag" --depth 6 2>/dev/null
cp "$mesh" "$work/inputs/scan.ply"
echo "s3cret-token" >"$work/token"
start_server --root "$work/root" --inputs "$work/inputs" --token-file "$work/token" --build-threads 1

# Bounded: the fuzzing phase, 10 examples per operation (about 10 s; the
# coverage phase would take 10-30 s more); the seed makes a failure
# reproducible.
(cd "$work" && "$tools/schemathesis" run "$spec" --url "$base" --checks status_code_conformance \
  --phases fuzzing --max-examples 10 --seed 1 --workers 1 --request-timeout 20 --no-color \
  -H "Authorization: Bearer s3cret-token") >"$work/schemathesis.log" 2>&1 ||
  { tail -60 "$work/schemathesis.log" >&2; fail "the server answers statuses docs/openapi.yaml does not document"; }
grep -E "in [0-9.]+s|generated" "$work/schemathesis.log"
stop_server
echo "openapi_test: ok"
