"""svodag.build: the command line's build and its errors, progress, and
Ctrl-C, after which the same call continues in the work directory."""

import os
import signal
import subprocess
import sys
import time

import pytest

import svodag
from conftest import meshes, run


def test_build_writes_the_bytes_the_cli_writes(cli, built, tmp_path):
    mesh = meshes()[0]
    events = []
    out = tmp_path / "py.svdag"
    summary = svodag.build(mesh, out, depth=8, memory="256M", progress=events.append)
    with open(built(mesh, 8), "rb") as f:
        assert out.read_bytes() == f.read()
    assert summary["voxels"] == svodag.open(out).voxel_count and summary["depth"] == 8
    assert events and all("stage" in e for e in events)
    assert not os.path.exists(str(out) + ".work")  # the default work directory is removed


def test_errors_are_the_cli_messages(cli, tmp_path):
    missing = tmp_path / "missing.ply"
    answer = subprocess.run([cli, "build", str(missing), "-o", str(tmp_path / "x.svdag"), "--depth", "6"],
                            capture_output=True, text=True)
    with pytest.raises(svodag.Error) as e:
        svodag.build(missing, tmp_path / "x.svdag", depth=6)
    assert answer.returncode != 0 and e.value.exit_code == answer.returncode
    assert str(e.value) == answer.stderr.strip().removeprefix("svodag: error: ")
    with pytest.raises(svodag.Error, match="--memory") as e:
        svodag.build(meshes()[0], tmp_path / "x.svdag", depth=6, memory="1K")
    assert e.value.exit_code == 2
    out = tmp_path / "exists.svdag"
    out.write_bytes(b"x")
    with pytest.raises(svodag.Error, match="exists already; give --force to replace it"):
        svodag.build(meshes()[0], out, depth=6)


CTRL_C_SCRIPT = """
import sys, svodag
try:
    svodag.build(sys.argv[1], sys.argv[2], depth=9, work=sys.argv[3], threads=1)
except KeyboardInterrupt:
    print("interrupted")
"""


def children(pid):
    out = subprocess.run(["ps", "-o", "pid=,stat=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [line.split() for line in out.splitlines()]


def test_without_the_command_the_error_says_where_it_looked_and_what_to_do(tmp_path, monkeypatch):
    # The package's own bin/svodag missing (a package copied without it) and none on PATH.
    import svodag._build
    monkeypatch.delenv("SVODAG_CLI", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setattr(svodag._build, "_HERE", str(tmp_path / "svodag"))
    with pytest.raises(svodag.Error) as e:
        svodag.build(meshes()[0], tmp_path / "x.svdag", depth=6)
    assert e.value.exit_code == 2
    assert str(e.value) == (f"svodag.build: the svodag command is neither at {tmp_path}/svodag/bin/svodag "
                            "(pip install ./python puts it there) nor on PATH: install the package again "
                            "with pip, or set $SVODAG_CLI to the svodag command (build/apps/svodag of a "
                            "CMake build)")
    # $SVODAG_CLI, where set, is the one taken: a wrong one is named, not passed over.
    monkeypatch.setenv("SVODAG_CLI", str(tmp_path / "nothing"))
    with pytest.raises(svodag.Error, match=r"\$SVODAG_CLI is '.*/nothing', which is not an executable file") as e:
        svodag.build(meshes()[0], tmp_path / "x.svdag", depth=6)
    assert e.value.exit_code == 2
    assert not (tmp_path / "x.svdag").exists()


def test_ctrl_c_stops_the_build_and_the_same_call_continues(built, tmp_path):
    mesh = meshes()[0]
    out, work = tmp_path / "out.svdag", tmp_path / "work"
    script = tmp_path / "ctrl_c.py"
    script.write_text(CTRL_C_SCRIPT)
    # The build stops itself (SIGSTOP) after its third tile: a known point.
    env = dict(os.environ, SVODAG_CRASH_AT="tile-journaled:3:stop")
    python = subprocess.Popen([sys.executable, str(script), mesh, str(out), str(work)], env=env,
                              stdout=subprocess.PIPE, text=True)
    for _ in range(600):
        if any(stat.startswith("T") for _, stat in children(python.pid)):
            break
        time.sleep(0.1)
    else:
        python.kill()
        pytest.fail("the build never stopped at its crash point")
    build_pid = int(children(python.pid)[0][0])
    python.send_signal(signal.SIGINT)  # what the terminal sends on Ctrl-C
    assert python.communicate(timeout=60)[0].strip() == "interrupted"
    assert python.returncode == 0
    try:
        os.kill(build_pid, signal.SIGKILL)  # the build is gone; if not, it must not outlive the test
        pytest.fail("the build still runs after Ctrl-C")
    except ProcessLookupError:
        pass
    assert not out.exists() and work.is_dir()
    summary = svodag.build(mesh, out, depth=9, work=work, threads=1)
    assert summary["tiles_reused"] >= 3
    with open(built(mesh, 9), "rb") as f:
        assert out.read_bytes() == f.read()
