#!/usr/bin/env bash
# The README's two commands: the main job builds only the executable it runs
# (the tests, fuzzers and benchmarks took most of its 9 minutes on a fresh
# machine), and CI runs exactly the README's test command.
#   tests/readme_commands_test.sh SOURCE_DIR
set -euo pipefail
source "$(dirname "$0")/test_lib.sh"
cd "$1"
main=$(grep -m1 -- '-o bunny.svdag' README.md) || fail "README.md has no main-job command"
tests=$(grep -m1 -- 'ctest --test-dir build' README.md) || fail "README.md has no test command"
case $main in
  *"ninja -C build svodag && "*) ;;
  *) fail "the main job does not build only svodag: $main" ;;
esac
case $tests in
  *"ninja -C build && "*) ;;
  *) fail "the test command does not build everything: $tests" ;;
esac
[ "$(tail -n1 .ci/run)" = "$tests" ] || fail ".ci/run differs from the README's test command: $(tail -n1 .ci/run)"
echo "readme_commands_test: the main job builds svodag only; .ci/run is the README's test command"
