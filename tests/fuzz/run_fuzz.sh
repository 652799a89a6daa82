#!/usr/bin/env bash
# Runs the .svdag reader fuzzer for a bounded time from the seed corpus:
#   run_fuzz.sh <fuzzer binary> <seed corpus dir> [artifact dir]
# The seeds are copied to a fresh temporary directory first, so the run never
# adds files to tests/. SVODAG_FUZZ_SECONDS sets the time (default 60).
# Exits non-zero when the fuzzer finds a crash, a sanitizer report, a leak, a
# timeout or an out-of-memory input; the input is kept in the artifact dir
# (default ./fuzz-artifacts) and the command to reproduce it is printed.
set -euo pipefail

if [ $# -lt 2 ] || [ $# -gt 3 ]; then
  echo "usage: run_fuzz.sh <fuzzer binary> <seed corpus dir> [artifact dir]" >&2
  exit 2
fi
fuzzer=$1
seeds=$2
artifacts=${3:-$PWD/fuzz-artifacts}
seconds=${SVODAG_FUZZ_SECONDS:-60}

if [ ! -x "$fuzzer" ]; then
  echo "run_fuzz: the fuzzer $fuzzer is missing or not executable (build it: ninja svdag_fuzzer)" >&2
  exit 1
fi
if ! [[ $seconds =~ ^[0-9]+$ ]] || [ "$seconds" -eq 0 ]; then
  echo "run_fuzz: SVODAG_FUZZ_SECONDS must be a positive whole number of seconds, not '$seconds'" >&2
  exit 2
fi
shopt -s nullglob
seed_files=("$seeds"/*)
if [ ${#seed_files[@]} -eq 0 ]; then
  echo "run_fuzz: no seed files in $seeds" >&2
  exit 1
fi

work=$(mktemp -d "${TMPDIR:-/tmp}/svdag-fuzz.XXXXXX")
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
