"""Sparse voxel DAGs (.svdag files) as numpy arrays.

    >>> import svodag
    >>> dag = svodag.open("bunny.svdag")            # or "http://host:8080/dags/bunny.svdag"
    >>> dag.depth, dag.voxel_count
    >>> xyz = dag.voxels(level=8)                    # (N, 3) int32, a 256^3 grid
    >>> distance, hit, voxel, normal = dag.raycast(origins, directions)

See docs/python.md.
"""

from __future__ import annotations

import json
import operator
import os
from typing import Any, Callable, Optional, Sequence, Tuple, Union

import numpy as np

from . import _svodag
from ._build import build
from ._errors import USAGE, error
from ._http import HttpRanges

# pybind11 before 2.12 does not support numpy 2 (2.12 added it): the results
# come back garbled (contains() was True everywhere), never an error.
# The tree's build uses Debian's pybind11 (2.10) with Debian's numpy 1;
# pip install ./python builds with pybind11 2.12 or later (pyproject.toml).
if tuple(_svodag.pybind11_version) < (2, 12) and int(np.__version__.split(".")[0]) >= 2:
    raise ImportError(
        f"svodag: this build of the module ({os.path.dirname(__file__)}) uses pybind11 "
        f"{'.'.join(map(str, _svodag.pybind11_version))}, which does not read numpy {np.__version__}'s "
        "arrays correctly: use numpy 1 with it (Debian's python3-numpy), or install the package "
        "with pip install ./python, which builds it with pybind11 2.12 or later")

__all__ = ["Dag", "Error", "RayHits", "build", "open", "__version__"]
__version__: str = _svodag.__version__

Error = _svodag.Error
Error.__doc__ = """A svodag failure, with the message the svodag command line gives for it
(the file, the place and the fault). ``exit_code`` is the command line's
exit code for it: 2 usage, 3 input, 4 format, 5 I/O, 6 inputs left out,
7 limit, 8 cancelled, 9 busy (a work directory in use), 70 internal."""

Box = Tuple[Sequence[int], Sequence[int]]


class RayHits(tuple):
    """What :meth:`Dag.raycast` returns: ``(distance, hit, voxel, normal)``."""

    __slots__ = ()

    def __new__(cls, distance, hit, voxel, normal):
        return super().__new__(cls, (distance, hit, voxel, normal))

    distance = property(lambda self: self[0], doc="(N,) float64: t of the hit (origin + t * direction); inf on a miss")
    hit = property(lambda self: self[1], doc="(N,) bool: the ray hit a voxel within t_max")
    voxel = property(lambda self: self[2], doc="(N, 3) int32: the voxel hit; -1 on a miss")
    normal = property(
        lambda self: self[3],
        doc="(N, 3) int8: the outward normal of the face entered (one of +-x, +-y, +-z); 0 on a miss or from inside",
    )


class Dag:
    """An open .svdag file or URL. Use :func:`open`."""

    def __init__(self, native: "_svodag.NativeDag", source: str, http: Optional[HttpRanges] = None):
        self._native = native
        self._http = http
        self.source = source
        """The path or URL it was opened from."""

    def __repr__(self) -> str:
        return f"<svodag.Dag {self.source!r} depth {self.depth}, {self.voxel_count} voxels>"

    @property
    def depth(self) -> int:
        """The grid is 2**depth voxels per axis (3 to 21)."""
        return self._native.depth

    @property
    def resolution(self) -> int:
        """Voxels per axis: 2**depth."""
        return 1 << self.depth

    @property
    def origin(self) -> np.ndarray:
        """World coordinates of the grid's minimum corner, (3,) float64."""
        return np.array(self._native.origin, dtype=np.float64)

    @property
    def voxel_size(self) -> float:
        """Edge of one voxel in world units."""
        return self._native.voxel_size

    @property
    def voxel_to_world(self) -> np.ndarray:
        """(4, 4) affine matrix: world = M @ (i, j, k, 1), the voxel's minimum corner."""
        m = np.eye(4)
        m[:3, :3] *= self.voxel_size
        m[:3, 3] = self.origin
        return m

    @property
    def world_to_voxel(self) -> np.ndarray:
        """(4, 4) affine matrix, the inverse of :attr:`voxel_to_world` (floor it for indices)."""
        return np.linalg.inv(self.voxel_to_world)

    def to_world(self, voxels: Any, level: Optional[int] = None) -> np.ndarray:
        """World coordinates of the minimum corners of cells of ``level`` (default: voxels)."""
        scale = self.voxel_size * (1 << (self.depth - self._level(level)))
        return np.asarray(voxels, dtype=np.float64) * scale + self.origin

    def to_voxel(self, points: Any, level: Optional[int] = None) -> np.ndarray:
        """The cells of ``level`` (default: voxels) that hold world points, (N, 3) int64."""
        scale = self.voxel_size * (1 << (self.depth - self._level(level)))
        cells = np.floor((np.asarray(points, dtype=np.float64) - self.origin) / scale)
        if not (np.isfinite(cells).all() and (np.abs(cells) < 2.0**62).all()):  # else astype gives garbage
            raise error("to_voxel: a point is not finite or far outside any grid", USAGE)
        return cells.astype(np.int64)

    @property
    def nodes_per_level(self) -> list:
        """DAG nodes per level as the file's table says, root first, leaves (4x4x4 bricks) last.

        A compact file's are its reduced nodes (one per class under its symmetry group).
        """
        return list(self._native.nodes_per_level)

    @property
    def encoding(self) -> str:
        """"plain" (a version-1 file) or "compact" (version 2: levels reduced under cube symmetries, read in place)."""
        return "compact" if self._native.compact else "plain"

    @property
    def symmetry_group(self) -> int:
        """A compact file's group of cube transforms (8 reflections or all 48); 0 for a plain file."""
        return self._native.symmetry_group

    @property
    def voxel_count(self) -> int:
        """Occupied voxels at full resolution (the header's count; checked once every level is read)."""
        return self._native.voxel_count

    @property
    def file_bytes(self) -> int:
        """Size of the file."""
        return self._native.file_bytes

    @property
    def metadata(self) -> dict:
        """The file's JSON metadata (docs/format.md, section 6): tool, sources, parameters, statistics."""
        return json.loads(self._native.metadata_json.decode("utf-8"))

    @property
    def has_colour(self) -> bool:
        """Whether the file holds the colour attribute (docs/format.md, section 16)."""
        return self._native.has_colour

    @property
    def colour_error(self) -> Optional[int]:
        """The colour's error bound E: every channel within E of its colour (0: lossless); None without colour.

        Reads and validates the whole file, as :meth:`colours` does.
        """
        return self._native.colour_error

    def colours(self, level: Optional[int] = None) -> np.ndarray:
        """The sRGB colours of the cells :meth:`voxels` gives for ``level``, (N, 3) uint8, in the same order.

        A coarser cell's colour is the mean of its voxels' colours in linear
        light (docs/colour.md). Reads and validates the whole file (the
        colour attribute is checked against every level). A file without
        colour raises :class:`Error`.
        """
        return self._native.colours(self._level(level))

    @property
    def attributes(self) -> dict:
        """Per-voxel attributes the file holds, by name. Files without attribute sections hold none: {}."""
        return {}

    @property
    def bytes_fetched(self) -> int:
        """Bytes read over HTTP so far (0 for a local file)."""
        return self._http.bytes_fetched if self._http else 0

    def _level(self, level: Optional[int]) -> int:
        if level is None:
            return self.depth
        try:
            level = operator.index(level)
        except TypeError:
            raise error(f"{self.source}: level {level!r} is not an integer", USAGE) from None
        if not 1 <= level <= self.depth:
            raise error(f"{self.source}: level {level} outside [1, {self.depth}]", USAGE)
        return level

    def voxels(self, level: Optional[int] = None, box: Optional[Box] = None) -> np.ndarray:
        """The occupied cells of the 2**level grid, as an (N, 3) int32 array of (x, y, z), in Morton order.

        ``level`` defaults to ``depth`` (the voxels themselves); a cell of a
        coarser level is occupied when any voxel inside it is. Level L below
        depth-1 reads only the file's first L levels (over HTTP, fetches only
        them). ``box`` = ((x0, y0, z0), (x1, y1, z1)) keeps the cells with
        x0 <= x < x1 (and so on), in that level's cells.
        """
        return self._native.voxels(self._level(level), _box(box))

    def dense(self, box: Box, level: Optional[int] = None) -> np.ndarray:
        """The cells of ``box`` at ``level`` (default: voxels) as a bool array indexed [x - x0, y - y0, z - z0]."""
        return self._native.dense(_box(box), self._level(level))

    def contains(self, points: Any, level: Optional[int] = None) -> np.ndarray:
        """Whether each world point (an (N, 3) array) lies in an occupied cell of ``level`` (default: voxels).

        A point belongs to the cell floor((p - origin) / cell_size): cells are
        half-open, [i, i+1) per axis. Points outside the grid are False.
        """
        return self._native.contains(points, self._level(level))

    def raycast(
        self,
        origins: Any,
        directions: Any,
        t_max: Optional[float] = None,
        threads: Optional[int] = None,
    ) -> RayHits:
        """Casts rays origin + t * direction (world coordinates) through the voxels.

        ``origins`` and ``directions`` are (N, 3) arrays, or one row of 3
        shared by every ray. Only hits with t <= ``t_max`` count. Runs on
        ``threads`` threads (default: one per core; at most four per core) with the GIL released.
        Returns :class:`RayHits` (distance, hit, voxel, normal): distance is t
        (the world distance when directions are unit vectors).
        """
        t = float("inf") if t_max is None else float(t_max)
        return RayHits(*self._native.raycast(origins, directions, t, 0 if threads is None else int(threads)))

    def load(self, level: Optional[int] = None) -> None:
        """Reads and validates what ``level`` needs now (default: the whole file) instead of on first use."""
        level = self._level(level)
        self._native.load(level if level <= self.depth - 2 else self.depth - 1)


_FAR = 1 << 61  # beyond any grid; the native side takes int64


def _box(box: Optional[Box]):
    """((x0, y0, z0), (x1, y1, z1)) of integers (never rounded), clamped to +-2**61."""
    if box is None:
        return None
    try:
        lo, hi = box
        corners = [[min(max(operator.index(v), -_FAR), _FAR) for v in corner] for corner in (lo, hi)]
    except (TypeError, ValueError):
        corners = None
    if corners is None or len(corners[0]) != 3 or len(corners[1]) != 3:
        raise error(f"box: want ((x0, y0, z0), (x1, y1, z1)) of integers, got {box!r}", USAGE)
    return tuple(corners)


def open(path_or_url: Union[str, bytes, os.PathLike], timeout: float = 60.0) -> Dag:
    """Opens a .svdag file (memory-mapped) or an http(s):// URL (read by range requests).

    Version 1 (plain) and version 2 (compact) files alike: a compact file is
    read and traced in place, never expanded to its plain DAG.

    The header, section table and metadata are read and validated now; each
    level is read and validated the first time something needs it, so a
    coarse level of a large file costs only the bytes before it. A file that
    fails validation raises :class:`Error` naming the file, the section and
    the fault, as ``svodag verify`` does. ``timeout``: seconds a URL's
    request may take, whole (a server that stalls or trickles is an Error).
    """
    source = os.fsdecode(path_or_url)
    if "\0" in source:  # the C side would stop at it: another file
        raise error(f"{source!r}: a path with a NUL byte", USAGE)
    if source.startswith(("http://", "https://")):
        http = HttpRanges(source, timeout)
        return Dag(_svodag.NativeDag.open_fetched(source, http.size, http.fetch), source, http)
    return Dag(_svodag.NativeDag.open_file(source), source)
