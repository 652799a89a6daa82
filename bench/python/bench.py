#!/usr/bin/env python3
"""The Python module against the same work in C++, in one run (docs/python.md):

    bench/python/run.sh [BUILD_DIR] [DEPTH]

voxels(): every voxel of a .svdag as (N, 3) int32 rows, against decodeDag
(decodeCompactDag for a compact file) and the same rows in C++
(svodag_python_reference time-voxels).
raycast(): the same rays on the same threads, against makeFileTracer's
traceMany, in place for either version (svodag_python_reference
time-trace). Prints one table row each; LABEL (optional) follows the
method's name.

    bench.py FILE REFERENCE THREADS [LABEL]
"""

import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import svodag


def best(seconds_of, repeat=3):
    return min(seconds_of() for _ in range(repeat))


def timed(f):
    start = time.perf_counter()
    f()
    return time.perf_counter() - start


def rays(dag, count, seed=1):
    """Rays from a sphere around the grid toward points inside it (python/tests/test_read.py)."""
    rng = np.random.default_rng(seed)
    size = dag.resolution * dag.voxel_size
    centre = dag.origin + size / 2
    start = rng.normal(size=(count, 3))
    start = centre + size * start / np.linalg.norm(start, axis=1, keepdims=True)
    target = dag.origin + rng.uniform(0.2, 0.8, size=(count, 3)) * size
    return start, target - start


def cpp(reference, *args):
    out = subprocess.run([reference, *args], check=True, capture_output=True, text=True).stdout.split()
    return dict(zip(out[::2], out[1::2]))


def main():
    path, reference, threads = sys.argv[1], sys.argv[2], int(sys.argv[3])
    label = sys.argv[4] if len(sys.argv) > 4 else ""
    dag = svodag.open(path)
    dag.load()
    count = dag.voxel_count
    py_voxels = best(lambda: timed(dag.voxels))
    cpp_voxels = min(float(cpp(reference, "time-voxels", path)["seconds"]) for _ in range(3))
    print(f"| voxels(){label} | {count} voxels | {count / py_voxels / 1e6:.1f} M voxels/s | {count / cpp_voxels / 1e6:.1f} M voxels/s |")
    origins, directions = rays(dag, 1_000_000)
    with tempfile.TemporaryDirectory() as folder:
        file = os.path.join(folder, "rays")
        np.concatenate([origins, directions], axis=1).tofile(file)
        py_rays = best(lambda: timed(lambda: dag.raycast(origins, directions, threads=threads)))
        cpp_rays = min(float(cpp(reference, "time-trace", path, file, str(threads))["seconds"]) for _ in range(3))
    n = len(origins)
    print(f"| raycast(){label}, {threads} threads | {n} rays | {n / py_rays / 1e6:.2f} Mrays/s | {n / cpp_rays / 1e6:.2f} Mrays/s |")


if __name__ == "__main__":
    main()
