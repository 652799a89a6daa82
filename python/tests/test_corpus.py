"""The reader's corpus of hostile .svdag files (tests/corpus/svdag, made by
tests/fuzz/make_corpus.cpp): svodag.open and a full load refuse each bad
one with the fault EXPECTED.tsv names, in the words `svodag verify` uses,
and accept the good ones."""

import os
import subprocess

import pytest

import svodag

CORPUS = os.path.join(os.environ.get("SVODAG_SOURCE_DIR", ""), "tests", "corpus", "svdag")


def cases():
    with open(os.path.join(CORPUS, "EXPECTED.tsv")) as f:
        rows = [line.rstrip("\n").split("\t", 1) for line in f if line.strip() and not line.startswith("#")]
    return [(name, fault[0] if fault else "") for name, *fault in rows]


@pytest.mark.parametrize("name, fault", cases(), ids=[name for name, _ in cases()])
def test_the_corpus(cli, name, fault):
    path = os.path.join(CORPUS, name)
    # Versions 1 and 2 (compact levels) alike: the one prefix validator
    # (formats/svdag_prefix.h) that svodag verify runs too.
    try:
        svodag.open(path).load()
        got = None
    except svodag.Error as e:
        got = str(e)
        assert e.exit_code == 4
    if not fault:
        assert got is None
        return
    assert got is not None and fault in got
    verify = subprocess.run([cli, "verify", path], capture_output=True, text=True)
    assert got == verify.stderr.strip().removeprefix("svodag: error: ")
