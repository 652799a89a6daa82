"""Fixtures of the svodag package's tests: the tools they compare with, and
.svdag files built by the svodag command line from real meshes.

tests/CMakeLists.txt runs them with PYTHONPATH at build/python and these
in the environment: SVODAG_CLI, SVODAG_SERVE, SVODAG_REFERENCE (the C++
reference of python/tests/reference.cpp) and SVODAG_SOURCE_DIR.
"""

import contextlib
import glob
import os
import re
import subprocess

import pytest


def tool(name):
    path = os.environ.get(name)
    if not path:
        pytest.fail(f"${name} is not set (run the tests through ctest: tests/CMakeLists.txt)")
    return path


@pytest.fixture(scope="session")
def cli():
    return tool("SVODAG_CLI")


@pytest.fixture(scope="session")
def reference():
    return tool("SVODAG_REFERENCE")


@pytest.fixture(scope="session")
def serve():
    return tool("SVODAG_SERVE")


def meshes():
    """data/bunny.ply, and the OFF scans of /work/shared/data where the machine has them."""
    source = tool("SVODAG_SOURCE_DIR")
    return [os.path.join(source, "data", "bunny.ply")] + sorted(glob.glob("/work/shared/data/*.off"))


def run(*args, **kwargs):
    return subprocess.run(args, check=True, capture_output=True, text=True, **kwargs)


@pytest.fixture(scope="session")
def built(cli, tmp_path_factory):
    """built(mesh, depth) -> path of the .svdag the CLI builds, once per session."""
    cache = {}
    folder = tmp_path_factory.mktemp("built")

    def make(mesh, depth):
        key = (mesh, depth)
        if key not in cache:
            out = folder / f"{os.path.splitext(os.path.basename(mesh))[0]}-{depth}.svdag"
            run(cli, "build", mesh, "-o", str(out), "--depth", str(depth), "--progress", "none")
            cache[key] = str(out)
        return cache[key]

    return make


@contextlib.contextmanager
def serving(serve, root):
    """A svodag-serve on a free loopback port serving `root`: yields its base URL."""
    process = subprocess.Popen([serve, "--root", str(root), "--port", "0"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    line = process.stdout.readline()  # printed once it accepts connections
    m = re.search(r"listening on (http://127\.0\.0\.1:\d+)", line)
    if not m:
        process.kill()
        pytest.fail(f"svodag-serve did not start: {line!r} {process.stderr.read()}")
    try:
        yield m.group(1)
    finally:
        process.terminate()
        process.wait(timeout=30)
