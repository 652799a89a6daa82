# Type stubs of the svodag package (docs/python.md).
import os
from typing import Any, Callable, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

Box = Tuple[Sequence[int], Sequence[int]]
PathLike = Union[str, os.PathLike]

class Error(Exception):
    exit_code: int

class RayHits(Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    @property
    def distance(self) -> npt.NDArray[np.float64]: ...
    @property
    def hit(self) -> npt.NDArray[np.bool_]: ...
    @property
    def voxel(self) -> npt.NDArray[np.int32]: ...
    @property
    def normal(self) -> npt.NDArray[np.int8]: ...

class Dag:
    source: str
    @property
    def depth(self) -> int: ...
    @property
    def resolution(self) -> int: ...
    @property
    def origin(self) -> npt.NDArray[np.float64]: ...
    @property
    def voxel_size(self) -> float: ...
    @property
    def voxel_to_world(self) -> npt.NDArray[np.float64]: ...
    @property
    def world_to_voxel(self) -> npt.NDArray[np.float64]: ...
    @property
    def nodes_per_level(self) -> list[int]: ...
    @property
    def voxel_count(self) -> int: ...
    @property
    def file_bytes(self) -> int: ...
    @property
    def metadata(self) -> dict[str, Any]: ...
    @property
    def attributes(self) -> dict[str, Any]: ...
    @property
    def bytes_fetched(self) -> int: ...
    def to_world(self, voxels: npt.ArrayLike, level: Optional[int] = None) -> npt.NDArray[np.float64]: ...
    def to_voxel(self, points: npt.ArrayLike, level: Optional[int] = None) -> npt.NDArray[np.int64]: ...
    def voxels(self, level: Optional[int] = None, box: Optional[Box] = None) -> npt.NDArray[np.int32]: ...
    def dense(self, box: Box, level: Optional[int] = None) -> npt.NDArray[np.bool_]: ...
    def contains(self, points: npt.ArrayLike, level: Optional[int] = None) -> npt.NDArray[np.bool_]: ...
    def raycast(
        self,
        origins: npt.ArrayLike,
        directions: npt.ArrayLike,
        t_max: Optional[float] = None,
        threads: Optional[int] = None,
    ) -> RayHits: ...
    def load(self, level: Optional[int] = None) -> None: ...

def open(path_or_url: Union[PathLike, bytes], timeout: float = 60.0) -> Dag: ...
def build(
    inputs: Union[PathLike, Sequence[PathLike]],
    output: PathLike,
    depth: Optional[int] = None,
    voxel_size: Optional[float] = None,
    mode: str = "conservative",
    fill: str = "surface",
    memory: Union[int, str, None] = None,
    work: Optional[PathLike] = None,
    threads: Optional[int] = None,
    force: bool = False,
    skip_bad: bool = False,
    strict: bool = False,
    keep_work: bool = False,
    max_voxels: Optional[int] = None,
    max_disk: Union[int, str, None] = None,
    progress: Optional[Callable[[dict[str, Any]], None]] = None,
) -> dict[str, Any]: ...
