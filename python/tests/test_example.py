"""The example of docs/python.md runs: python/examples/plot_slice.py."""

import os
import subprocess
import sys

from conftest import meshes


def test_plot_slice_writes_a_picture(built, tmp_path):
    script = os.path.join(os.environ["SVODAG_SOURCE_DIR"], "python", "examples", "plot_slice.py")
    out = tmp_path / "slice.png"
    answer = subprocess.run([sys.executable, script, built(meshes()[0], 8), str(out), "--level", "7"],
                            capture_output=True, text=True, env=os.environ)
    assert answer.returncode == 0, answer.stderr
    assert "slice 64 of 128 at level 7" in answer.stdout
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
