#!/usr/bin/env bash
# Every C++ file in the repository is as clang-format (.clang-format at the
# root) writes it, so a diff shows only what changed. Fix with
#   git ls-files '*.cpp' '*.h' | xargs clang-format -i
set -euo pipefail
src=${1:?usage: format_check.sh SOURCE_DIR}
source "$(dirname "$0")/test_lib.sh"
cd "$src"
command -v clang-format >/dev/null || { echo "format_check: clang-format is missing (deploy/install-deps.sh)"; exit 1; }
mapfile -t files < <(git ls-files '*.cpp' '*.h' '*.hpp' '*.cc')
[ ${#files[@]} -gt 0 ] || { echo "format_check: no C++ files found under $src"; exit 1; }
if ! clang-format --dry-run -Werror "${files[@]}" 2>"$work/clang-format.err"; then
  grep -o '^[^:]*:[0-9]*' "$work/clang-format.err" | sort -u | head -20
  echo "format_check: the files above are not formatted (run clang-format -i on them)"
  exit 1
fi
echo "format_check: ${#files[@]} files formatted"
