"""svodag.build: the svodag command line's build, run as a child process.

A child, so that Ctrl-C stops it at once and cleanly: the build keeps its
state in a work directory and survives being killed at any point
(docs/robustness.md), so the same call again continues where it stopped.
Its errors are the command line's, word for word.
"""

from __future__ import annotations

import json
import operator
import os
import shutil
import signal
import subprocess
from typing import Callable, Optional, Sequence, Union

from ._errors import INTERNAL, USAGE, error

_HERE = os.path.dirname(os.path.abspath(__file__))


def _command() -> str:
    """The svodag executable: $SVODAG_CLI where set, else the package's own, else svodag on PATH."""
    chosen = os.environ.get("SVODAG_CLI")
    if chosen:
        if os.path.isfile(chosen) and os.access(chosen, os.X_OK):
            return chosen
        raise error(f"svodag.build: $SVODAG_CLI is {chosen!r}, which is not an executable file: "
                    "set it to the svodag command (build/apps/svodag of a CMake build), or unset it", USAGE)
    installed = os.path.join(_HERE, "bin", "svodag")
    for candidate in (installed, shutil.which("svodag")):
        if candidate and os.path.isfile(candidate) and os.access(candidate, os.X_OK):
            return candidate
    raise error(f"svodag.build: the svodag command is neither at {installed} (pip install ./python puts it "
                "there) nor on PATH: install the package again with pip, or set $SVODAG_CLI to the svodag "
                "command (build/apps/svodag of a CMake build)", USAGE)


def _integer(name: str, value) -> str:
    """An integer argument as text; 6.7 is refused, never cut to 6."""
    try:
        return str(operator.index(value))
    except TypeError:
        raise error(f"svodag.build: {name} must be an integer, got {value!r}", USAGE) from None


def _size(value: Union[int, str]) -> str:
    return str(int(value)) if isinstance(value, int) else str(value)


def build(
    inputs: Union[str, os.PathLike, Sequence[Union[str, os.PathLike]]],
    output: Union[str, os.PathLike],
    depth: Optional[int] = None,
    voxel_size: Optional[float] = None,
    mode: str = "conservative",
    fill: str = "surface",
    memory: Union[int, str, None] = None,
    work: Union[str, os.PathLike, None] = None,
    threads: Optional[int] = None,
    force: bool = False,
    skip_bad: bool = False,
    strict: bool = False,
    keep_work: bool = False,
    max_voxels: Optional[int] = None,
    max_disk: Union[int, str, None] = None,
    progress: Optional[Callable[[dict], None]] = None,
) -> dict:
    """Voxelizes meshes into one .svdag file, as ``svodag build`` does (docs/cli.md).

    Give ``depth`` (a 2**depth grid fit to the meshes' bounds) or
    ``voxel_size``. ``mode``: conservative, thin, sample or exact; ``fill``:
    surface or solid. ``memory`` bounds the build's resident memory (bytes,
    or "512M", "4G"); ``work`` is its work directory (default
    OUTPUT.work, removed once the file is written). ``progress`` is called
    about once a second with the command line's JSON progress objects
    (stage, done, total, unit, elapsed, ...).

    Returns the summary of the finished build (output, triangles, voxels,
    depth, ...). Raises :class:`svodag.Error` with the command line's
    message and exit code. On Ctrl-C (KeyboardInterrupt) the build is
    stopped and its work directory kept: the same call again continues.
    """
    if isinstance(inputs, (str, bytes, os.PathLike)):
        inputs = [inputs]
    if progress is not None and not callable(progress):
        raise error(f"svodag.build: progress must be callable, got {progress!r}", USAGE)
    args = [_command(), "build", "-o", os.fspath(output), "--progress", "json"]
    if depth is not None:
        args += ["--depth", _integer("depth", depth)]
    if voxel_size is not None:
        args += ["--voxel-size", repr(float(voxel_size))]
    args += ["--mode", mode, "--fill", fill]
    if memory is not None:
        args += ["--memory", _size(memory)]
    if work is not None:
        args += ["--work", os.fspath(work)]
    if threads is not None:
        args += ["--threads", _integer("threads", threads)]
    if max_voxels is not None:
        args += ["--max-voxels", _integer("max_voxels", max_voxels)]
    if max_disk is not None:
        args += ["--max-disk", _size(max_disk)]
    for flag, on in (("--force", force), ("--skip-bad", skip_bad), ("--strict", strict), ("--keep-work", keep_work)):
        if on:
            args.append(flag)
    # After "--": an input named like an option ("-scan.ply") stays an input.
    args += ["--", *[os.fspath(i) for i in inputs]]
    # Its own session: the terminal's Ctrl-C reaches this process only, which
    # then stops the child itself and raises KeyboardInterrupt.
    child = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             start_new_session=True, text=True, errors="replace")
    messages, summary = [], {}
    try:
        for line in child.stderr:
            event = None
            if line.startswith("{"):
                try:
                    event = json.loads(line)
                except ValueError:
                    pass
            if not isinstance(event, dict):
                messages.append(line.rstrip("\n"))
            elif event.get("event") == "done":
                summary = event
            elif progress is not None:
                progress(event)
        code = child.wait()
    except BaseException:  # KeyboardInterrupt, or an exception from `progress`
        _stop(child)
        raise
    if code != 0:
        errors = [m[len("svodag: error: "):] if m.startswith("svodag: error: ") else m for m in messages]
        text = "\n".join(errors) or f"svodag build exited with status {code}"
        raise error(text, code if code > 0 else INTERNAL)
    summary.pop("event", None)
    summary["messages"] = messages
    return summary


def _stop(child: subprocess.Popen) -> None:
    """Stops the build: SIGTERM (SIGCONT too, in case it is stopped), then SIGKILL after 10 s."""
    if child.poll() is not None:
        return
    for sig in (signal.SIGTERM, signal.SIGCONT):
        try:
            child.send_signal(sig)
        except ProcessLookupError:
            return
    try:
        child.wait(timeout=10)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()
    except BaseException:  # a second Ctrl-C while waiting: no orphan build is left running
        child.kill()
        child.wait()
        raise
