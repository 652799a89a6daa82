#!/usr/bin/env bash
# Runs a libFuzzer target (fuzz_svdag_reader, fuzz_mesh_readers) for a
# bounded time from its seed corpus:
#   run_fuzz.sh <fuzzer binary> <seed corpus dir> [artifact dir [libFuzzer option...]]
# e.g. run_fuzz.sh build/tests/fuzz/fuzz_mesh_readers tests/corpus/mesh /tmp/art -dict=tests/fuzz/mesh.dict
# The seeds (every file in the directory but EXPECTED.tsv) are copied to a
# fresh temporary directory first, so the run never adds files to tests/.
# SVODAG_FUZZ_SECONDS sets the time (default 60). Options after the artifact
# dir go to the fuzzer after the defaults below, so they may override them.
# Exits non-zero when the fuzzer finds a crash, a sanitizer report, a leak, a
# timeout or an out-of-memory input; the input is kept in the artifact dir
# (default ./fuzz-artifacts) and the command to reproduce it is printed.
set -euo pipefail

if [ $# -lt 2 ]; then
  echo "usage: run_fuzz.sh <fuzzer binary> <seed corpus dir> [artifact dir [libFuzzer option...]]" >&2
  exit 2
fi
fuzzer=$1
seeds=$2
artifacts=${3:-$PWD/fuzz-artifacts}
shift $(($# < 3 ? $# : 3))
extra_options=("$@")
seconds=${SVODAG_FUZZ_SECONDS:-60}
name=$(basename -- "$fuzzer")

if [ ! -x "$fuzzer" ]; then
  echo "run_fuzz: the fuzzer $fuzzer is missing or not executable (build it with ninja; it needs clang++)" >&2
  exit 1
fi
if ! [[ $seconds =~ ^[0-9]+$ ]] || [ "$seconds" -eq 0 ]; then
  echo "run_fuzz: SVODAG_FUZZ_SECONDS must be a positive whole number of seconds, not '$seconds'" >&2
  exit 2
fi
shopt -s nullglob
seed_files=()
for f in "$seeds"/*; do
  if [ -f "$f" ] && [ "$(basename -- "$f")" != EXPECTED.tsv ]; then seed_files+=("$f"); fi
done
if [ ${#seed_files[@]} -eq 0 ]; then
  echo "run_fuzz: no seed files in $seeds" >&2
  exit 1
fi

work=$(mktemp -d "${TMPDIR:-/tmp}/$name.XXXXXX")
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/corpus" "$artifacts"
cp -- "${seed_files[@]}" "$work/corpus/"
touch "$work/started"

# UBSan is compiled with -fno-sanitize-recover, so a report aborts the input.
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1}

echo "run_fuzz: $fuzzer for ${seconds}s from ${#seed_files[@]} seeds (copied to $work/corpus)"
set +e
"$fuzzer" \
  -max_total_time="$seconds" \
  -timeout=10 \
  -rss_limit_mb=2048 \
  -malloc_limit_mb=2048 \
  -max_len=65536 \
  -print_final_stats=1 \
  -artifact_prefix="$artifacts/" \
  ${extra_options[@]+"${extra_options[@]}"} \
  "$work/corpus"
rc=$?
set -e

if [ $rc -ne 0 ]; then
  echo "run_fuzz: the fuzzer failed (exit $rc)" >&2
  found=0
  for f in "$artifacts"/*; do
    if [ "$f" -nt "$work/started" ]; then
      echo "run_fuzz: failing input kept at $f; reproduce with: $fuzzer $f" >&2
      found=1
    fi
  done
  [ $found -eq 1 ] || echo "run_fuzz: no failing input was written to $artifacts" >&2
  exit 1
fi
echo "run_fuzz: no failures in ${seconds}s"
