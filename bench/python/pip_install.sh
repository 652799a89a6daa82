#!/usr/bin/env bash
# `pip install ./python` end to end, as a user does it (docs/python.md,
# "Checked end to end"): a fresh clone of the committed HEAD, a fresh venv,
# the install timed, then from a directory outside the clone the installed
# package opens, reads, casts rays through, builds (with the package's own
# svodag command, nothing on PATH) and reads compact, coloured and served
# files; then python/tests run against it. Not a ctest: the install compiles
# the whole C++ library (minutes under ccache, far longer cold).
#   bench/python/pip_install.sh [BUILD_DIR] [WORK_DIR]
# BUILD_DIR: a CMake build of this tree, for the tools the tests compare
# with (svodag-serve, python/svodag_python_reference; default build/).
# WORK_DIR (default a new /tmp/svodag-pip.XXXXXX) holds the clone and the
# venv; it is kept, so a second run reuses the clone's build folder and
# ccache (under ccache's base_dir a fresh clone there hit the cache).
# Environment: PYTHON, the interpreter the venv is made from (default
# python3), VENV_ARGS (e.g. --system-site-packages, docs/python.md's
# route with /usr/bin/python3: Debian's numpy 1 and pyopenvdb, where a
# bare venv gets numpy 2 from PyPI and has no pyopenvdb, so test_read.py's
# OpenVDB checks skip), CMAKE_BUILD_PARALLEL_LEVEL (default 2), PIP_ARGS.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
build=$(cd "${1:-$root/build}" && pwd)
work=${2:-$(mktemp -d /tmp/svodag-pip.XXXXXX)}
mkdir -p "$work"
work=$(cd "$work" && pwd)
for tool in apps/svodag-serve python/svodag_python_reference; do
  [ -x "$build/$tool" ] || { echo "pip_install.sh: $build/$tool is missing: build it (ninja -C $build svodag-serve svodag_python_reference)" >&2; exit 2; }
done
say() { echo "pip_install.sh: $*"; }

# The clone: what is committed, as a user gets it.
rm -rf "$work/clone" "$work/venv" "$work/outside"
git clone -q "$root" "$work/clone"
say "clone of $(git -C "$work/clone" log -1 --format='%h %s')"
# shellcheck disable=SC2086
"${PYTHON:-python3}" -m venv ${VENV_ARGS:-} "$work/venv"
venv=$work/venv/bin
"$venv/pip" install -q --upgrade pip >/dev/null

export CMAKE_BUILD_PARALLEL_LEVEL=${CMAKE_BUILD_PARALLEL_LEVEL:-2}
if command -v ccache >/dev/null; then
  export CMAKE_CXX_COMPILER_LAUNCHER=ccache CMAKE_C_COMPILER_LAUNCHER=ccache
fi
start=$(date +%s)
# shellcheck disable=SC2086
(cd "$work/clone" && nice "$venv/pip" install -v ${PIP_ARGS:-} "./python[test,plot]") >"$work/pip.log" 2>&1 ||
  { tail -40 "$work/pip.log"; say "pip install failed (log: $work/pip.log)"; exit 1; }
seconds=$(($(date +%s) - start))
wheel=$(grep -o 'Created wheel for svodag: filename=[^ ]* size=[0-9]*' "$work/pip.log" | sed 's/.*filename=//')
package=$("$venv/python" -c 'import os, svodag; print(os.path.dirname(svodag.__file__))' 2>/dev/null || true)
[ -n "$package" ] || { say "the installed package does not import"; exit 1; }
say "$("$venv/python" --version), numpy $("$venv/python" -c 'import numpy; print(numpy.__version__)'), $(grep -o 'pybind11-[0-9.]*[0-9]' "$work/pip.log" | head -1)"
say "installed in $seconds s (load $(cut -d' ' -f1-3 /proc/loadavg)); wheel $wheel; package $(du -sk "$package" | cut -f1) KiB at $package"
say "the package's files: $(cd "$package" && find . -type f ! -name '*.py' ! -name '*.pyi' ! -path './__pycache__/*' | sort | tr '\n' ' ')"

# Every library the installed module and commands load is found: in the package or the system's.
for binary in "$package"/_svodag*.so "$package"/bin/*; do
  if ldd "$binary" | grep -q 'not found'; then
    ldd "$binary" | grep 'not found' >&2
    say "$binary: a library is not found"
    exit 1
  fi
done

# From outside the clone, the commands on PATH removed: what a user's script sees.
mkdir -p "$work/outside"
cd "$work/outside"
env -u SVODAG_CLI PATH=/usr/bin:/bin SVODAG_SOURCE_DIR="$work/clone" "$venv/python" - <<'PY'
import json, os, shutil, subprocess, sys
import numpy as np
import svodag

source = os.environ["SVODAG_SOURCE_DIR"]
here = os.path.dirname(svodag.__file__)
assert here.startswith(sys.prefix) and not here.startswith(source), f"svodag imported from {here}"
assert shutil.which("svodag") is None, "an svodag on PATH"
print("svodag", svodag.__version__, "from", here)

# svodag.build runs the package's own bin/svodag.
summary = svodag.build(os.path.join(source, "data", "bunny.ply"), "bunny.svdag", depth=8)
dag = svodag.open("bunny.svdag")
assert dag.voxel_count == summary["voxels"] and dag.depth == 8 and dag.encoding == "plain"
xyz = dag.voxels()
assert xyz.shape == (dag.voxel_count, 3) and xyz.dtype == np.int32
assert dag.voxels(level=4).shape[0] == len(np.unique(xyz >> 4, axis=0))
assert dag.contains(dag.to_world(xyz[:100], level=8) + dag.voxel_size / 2).all()
centre = np.asarray(dag.origin) + dag.voxel_size * dag.resolution / 2
# Rays down through the middle of the grid, 8 cells apart: the bunny is there.
offsets = np.stack(np.meshgrid(np.arange(-4, 4), np.arange(-4, 4)), -1).reshape(-1, 2) * 8 * dag.voxel_size
origins = np.tile(centre + np.array([0.0, 0.0, 2.0]), (64, 1))
origins[:, :2] += offsets
directions = np.tile(np.array([0.0, 0.0, -1.0]), (64, 1))
hits = dag.raycast(origins, directions)
assert hits.hit.any(), "no ray hits the bunny"
assert dag.contains(dag.to_world(hits.voxel[hits.hit], level=8) + dag.voxel_size / 2).all()
print("plain: ", dag.voxel_count, "voxels;", int(hits.hit.sum()), "of 64 rays hit")

# A compact file, written by the package's svodag, read in place: the same voxels.
cli = os.path.join(here, "bin", "svodag")
subprocess.run([cli, "convert", "bunny.svdag", "-o", "compact.svdag", "--encoding", "compact"], check=True)
compact = svodag.open("compact.svdag")
assert compact.encoding == "compact" and compact.symmetry_group == 48
assert np.array_equal(compact.voxels(), xyz)
traced = compact.raycast(origins, directions)
assert np.array_equal(traced.hit, hits.hit) and np.array_equal(traced.voxel, hits.voxel)
print("compact:", compact.voxel_count, "voxels, the plain file's")

# The package's svodag is the whole command line: what it runs lies beside it.
stats = subprocess.run([cli, "stats", "bunny.svdag", "--json"], check=True, capture_output=True, text=True)
assert json.loads(stats.stdout)["voxels"] == dag.voxel_count
subprocess.run([cli, "export", "--vdb", "compact.svdag", "bunny.vdb"], check=True)
subprocess.run([cli, "render", "compact.svdag", "-o", "bunny.png", "--width", "32", "--height", "32"], check=True,
               capture_output=True)
assert open("bunny.png", "rb").read(8) == b"\x89PNG\r\n\x1a\n"
print("commands: stats, export --vdb and render run from", os.path.join(here, "bin"))

# A textured mesh: the package's texture reader, beside its svodag.
avocado = os.path.join(source, "data", "colour", "avocado", "Avocado_lite.obj")
svodag.build(avocado, "avocado.svdag", depth=7)
coloured = svodag.open("avocado.svdag")
assert coloured.has_colour and coloured.colours(level=7).shape == (coloured.voxels(level=7).shape[0], 3)
print("colour: ", coloured.voxel_count, "voxels with colour")

# Without the package's command, and with none on PATH: the error says what to do.
import svodag._build
svodag._build._HERE = os.path.join(os.getcwd(), "elsewhere")
try:
    svodag.build(os.path.join(source, "data", "bunny.ply"), "x.svdag", depth=6)
    sys.exit("svodag.build ran without a command")
except svodag.Error as e:
    assert e.exit_code == 2 and "SVODAG_CLI" in str(e) and "pip" in str(e), str(e)
    print("no command:", e)
PY
say "the installed package reads, traces, builds, converts and colours"

# python/tests against the installed package: the package's svodag as the
# CLI, svodag-serve and the C++ reference from BUILD_DIR.
env -u PYTHONPATH SVODAG_CLI="$package/bin/svodag" SVODAG_SERVE="$build/apps/svodag-serve" \
  SVODAG_REFERENCE="$build/python/svodag_python_reference" SVODAG_SOURCE_DIR="$work/clone" \
  "$venv/python" -m pytest -q -rs -p no:cacheprovider "$work/clone/python/tests" 2>&1 | tail -15
say "ok ($work)"
