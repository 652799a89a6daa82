"""The package's version is the project's, as pip reads it (pyproject.toml)."""

import os
import re
import tomllib

import svodag


def test_the_version_pip_reads_is_the_modules():
    python = os.path.join(os.environ["SVODAG_SOURCE_DIR"], "python")
    with open(os.path.join(python, "pyproject.toml"), "rb") as f:
        rule = tomllib.load(f)["tool"]["scikit-build"]["metadata"]["version"]
    with open(os.path.join(python, rule["input"])) as f:
        version = re.search(rule["regex"], f.read()).group("value")
    assert version == svodag.__version__
