"""The package's version is the project's, as pip reads it (pyproject.toml), and the
module refuses a numpy it would read wrongly."""

import os
import re
import subprocess
import sys
import tomllib

import svodag


def test_the_version_pip_reads_is_the_modules():
    python = os.path.join(os.environ["SVODAG_SOURCE_DIR"], "python")
    with open(os.path.join(python, "pyproject.toml"), "rb") as f:
        rule = tomllib.load(f)["tool"]["scikit-build"]["metadata"]["version"]
    with open(os.path.join(python, rule["input"])) as f:
        version = re.search(rule["regex"], f.read()).group("value")
    assert version == svodag.__version__


def test_numpy_2_with_a_pybind11_before_2_12_is_refused_at_import():
    # Such a module read numpy 2's arrays wrongly, with no error (contains() was True
    # everywhere): the tree's build has Debian's pybind11 2.10, pip's has 2.12 or later.
    code = """
import sys
import numpy
numpy.__version__ = sys.argv[1]
try:
    import svodag
    print("imported")
except ImportError as e:
    print(e)
print(*sys.modules["svodag._svodag"].pybind11_version)
"""
    for numpy_version in ("2.0.0", "1.26.4"):
        answer = subprocess.run([sys.executable, "-c", code, numpy_version], capture_output=True, text=True,
                                env=os.environ, check=True)
        said, pybind11 = answer.stdout.splitlines()
        major, minor = map(int, pybind11.split())
        if (major, minor) < (2, 12) and numpy_version.startswith("2"):
            assert said.startswith("svodag: this build of the module (") and said.endswith(
                f") uses pybind11 {major}.{minor}, which does not read numpy 2.0.0's arrays correctly: use "
                "numpy 1 with it (Debian's python3-numpy), or install the package with pip install ./python, "
                "which builds it with pybind11 2.12 or later"), said
        else:
            assert said == "imported", (pybind11, numpy_version, said)
