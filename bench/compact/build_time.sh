#!/usr/bin/env bash
# Build time and peak RSS of `svodag build` with plain and with compact
# levels (--encoding compact, 48 transforms), on the same meshes and grids,
# in turns in one run: CPU seconds (user + system), wall seconds, peak RSS
# and bytes, and compact / plain. Prints a markdown table (docs/compact.md).
#   bench/compact/build_time.sh [BUILD_DIR] [DEPTHS...]      (default: build 12 14)
# MESHES="A B" replaces the meshes (default: data/bunny.ply and
# ../shared/data/armadillo.off); ROUNDS=N builds each N times in turns and
# keeps each encoding's least CPU time and, apart, its least wall time
# (default 1), then lists every round's (ROUNDS=N > 1); THREADS=N passes
# --threads N (default: the build's own).
# BASE=DIR adds a baseline: DIR holds another svodag and its libraries
# (copied out of a build: libsvodag_*.so beside the binary, loaded through
# LD_LIBRARY_PATH, which comes before the binary's RUNPATH), whose compact
# build runs in the same turns ("compact (base)"), its bytes checked
# against this build's (SAME_BYTES=0: not checked, for a BASE that writes
# another layout).
# STAGE_ROUNDS=N (with BASE) also times the compact stage alone
# (bench/compact/stage_time, one thread) on each plain file, N single runs
# of BASE's libraries and of this build's in turns, the least CPU of each:
# the stage's own cost, steadier than the whole build's.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/../.." && pwd)
build=${1:-$top/build}
depths=("${@:2}")
[ ${#depths[@]} -gt 0 ] || depths=(12 14)
svodag="$build/apps/svodag"
[ -x "$svodag" ] || { echo "build_time.sh: $svodag is missing; build first (ninja svodag)" >&2; exit 1; }
read -r -a meshes <<<"${MESHES:-$top/data/bunny.ply $top/../shared/data/armadillo.off}"
rounds=${ROUNDS:-1}
threads=()
[ -z "${THREADS:-}" ] || threads=(--threads "$THREADS")
kinds=(plain compact)
if [ -n "${BASE:-}" ]; then
  [ -x "$BASE/svodag" ] || { echo "build_time.sh: $BASE/svodag is missing" >&2; exit 1; }
  kinds=(plain base compact)
fi
stage_rounds=${STAGE_ROUNDS:-0}
stage_time="$build/bench/stage_time"
if [ "$stage_rounds" -gt 0 ]; then
  [ -n "${BASE:-}" ] || { echo "build_time.sh: STAGE_ROUNDS needs BASE" >&2; exit 1; }
  [ -x "$stage_time" ] || { echo "build_time.sh: $stage_time is missing; build first (ninja stage_time)" >&2; exit 1; }
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
stages=()  # the stage-alone table's rows
rounds_log=()  # every build: mesh depth round kind cpu wall load

echo "load average at the start: $(cut -d' ' -f1-3 /proc/loadavg)"
echo
echo "| mesh | grid | encoding | CPU s | wall s | peak RSS MB | bytes | CPU ÷ plain | wall ÷ plain |"
echo "|---|---|---|---:|---:|---:|---:|---:|---:|"
for mesh in "${meshes[@]}"; do
  name=$(basename "${mesh%.*}")
  for depth in "${depths[@]}"; do
    declare -A cpu=() wall=() rss=() bytes=()
    for ((round = 0; round < rounds; round++)); do
      for kind in "${kinds[@]}"; do
        out="$work/$name-$depth-$kind.svdag"
        rm -f "$out"
        run=("$svodag") env=()
        encoding=$kind
        if [ "$kind" = base ]; then
          run=("$BASE/svodag") env=("LD_LIBRARY_PATH=$BASE") encoding=compact
        fi
        env "${env[@]}" /usr/bin/time -f "%U %S %e %M" -o "$work/time" "${run[@]}" build "$mesh" \
          -o "$out" --depth "$depth" --encoding "$encoding" --progress none "${threads[@]}" \
          2>"$work/log" || { cat "$work/log" >&2; exit 1; }
        read -r user sys elapsed kb <"$work/time"
        c=$(python3 -c "print(f'{$user + $sys:.2f}')")
        if [ -z "${cpu[$kind]:-}" ] || python3 -c "import sys; sys.exit(not $c < ${cpu[$kind]})"; then
          cpu[$kind]=$c rss[$kind]=$((kb / 1024))
        fi
        if [ -z "${wall[$kind]:-}" ] || python3 -c "import sys; sys.exit(not $elapsed < ${wall[$kind]})"; then
          wall[$kind]=$elapsed
        fi
        rounds_log+=("$name $depth $((round + 1)) $kind $c $elapsed $(cut -d' ' -f1 /proc/loadavg)")
        bytes[$kind]=$(stat -c %s "$out")
        if [ "$kind" = compact ] && [ "${SAME_BYTES:-1}" = 1 ] && [ -e "$work/$name-$depth-base.svdag" ]; then
          cmp -s "$out" "$work/$name-$depth-base.svdag" ||
            { echo "build_time.sh: $name at depth $depth: the compact bytes differ from BASE's" >&2; exit 1; }
          rm -f "$work/$name-$depth-base.svdag"
        fi
        if [ "$kind" = plain ] && [ "$stage_rounds" -gt 0 ]; then
          mv "$out" "$work/$name-$depth-stage.svdag"
        fi
        [ "$kind" = base ] || rm -f "$out"
      done
    done
    if [ "$stage_rounds" -gt 0 ]; then
      declare -A stage=()
      for ((round = 0; round < stage_rounds; round++)); do
        for kind in base compact; do
          lib=$build/pipeline:$build/formats:$build/core
          [ "$kind" = base ] && lib=$BASE
          s=$(LD_LIBRARY_PATH=$lib "$stage_time" "$work/$name-$depth-stage.svdag" 1 |
            sed 's/.*least \([0-9.]*\).*/\1/')
          if [ -z "${stage[$kind]:-}" ] || python3 -c "import sys; sys.exit(not $s < ${stage[$kind]})"; then
            stage[$kind]=$s
          fi
        done
      done
      rm -f "$work/$name-$depth-stage.svdag"
      stages+=("| $name | $((1 << depth))³ | ${stage[base]} | ${stage[compact]} | $(python3 -c "print(f'{${stage[compact]} / ${stage[base]}:.2f}')") |")
      unset stage
    fi
    for kind in "${kinds[@]}"; do
      ratio=$(python3 -c "print(f'{${cpu[$kind]} / ${cpu[plain]}:.2f}')")
      wratio=$(python3 -c "print(f'{${wall[$kind]} / ${wall[plain]}:.2f}')")
      label=$kind
      [ "$kind" = base ] && label="compact (base)"
      echo "| $name | $((1 << depth))³ | $label | ${cpu[$kind]} | ${wall[$kind]} | ${rss[$kind]} | ${bytes[$kind]} | $ratio | $wratio |"
    done
    unset cpu wall rss bytes
  done
done
if [ ${#stages[@]} -gt 0 ]; then
  echo
  echo "The compact stage alone, least CPU s of $stage_rounds single runs in turns:"
  echo
  echo "| mesh | grid | stage, base | stage, this build | ÷ base |"
  echo "|---|---|---:|---:|---:|"
  printf '%s\n' "${stages[@]}"
fi
if [ "$rounds" -gt 1 ]; then
  echo
  echo "Every round, in the order run (CPU s, wall s, the 1-minute load as it ended; ÷ the same round's plain build):"
  echo
  echo "| mesh | grid | round | encoding | CPU s | wall s | load | CPU ÷ plain | wall ÷ plain |"
  echo "|---|---|---:|---|---:|---:|---:|---:|---:|"
  printf '%s\n' "${rounds_log[@]}" | python3 -c "
import sys
plain = {}
for line in sys.stdin:
    mesh, depth, rnd, kind, cpu, wall, load = line.split()
    cpu, wall = float(cpu), float(wall)
    if kind == 'plain': plain[(mesh, depth, rnd)] = (cpu, wall)
    p = plain[(mesh, depth, rnd)]
    label = 'compact (base)' if kind == 'base' else kind
    print(f'| {mesh} | {1 << int(depth)}³ | {rnd} | {label} | {cpu:.2f} | {wall:.2f} | {load} | {cpu / p[0]:.2f} | {wall / p[1]:.2f} |')
"
fi
echo
echo "load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
