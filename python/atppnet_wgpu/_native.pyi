"""Type stubs of the compiled half (`atppnet_wgpu._native`); see the docstrings."""

from __future__ import annotations

from os import PathLike
from typing import Any, Literal, Optional, Sequence, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = npt.ArrayLike
F32 = npt.NDArray[np.float32]
SensorLike = Union[str, dict[str, Any], None]
Tuning = Literal["auto", "gpu", "cpu", "cpu-nosg"]
Precision = Literal["f32", "f16"]
Winograd = Literal["auto", "off", "f2", "f4"]

class Context:
    """The process's GPU context (one per process)."""
    def __init__(
        self,
        adapter: Optional[str] = None,
        backend: Optional[str] = None,
        limits: Optional[Literal["adapter", "default"]] = None,
    ) -> None: ...
    @property
    def name(self) -> str: ...
    @property
    def backend(self) -> str: ...
    @property
    def device_type(self) -> str: ...
    @property
    def limits(self) -> str: ...
    @property
    def has_f16(self) -> bool: ...

class Model:
    """A loaded ATPPNet checkpoint."""
    @staticmethod
    def load(
        path: Union[str, PathLike[str]], sensor: SensorLike = None, winograd: bool = False
    ) -> Model:
        """winograd=True also packs the Winograd forms' weights (Session(winograd="f2"))."""
    @property
    def arch(self) -> dict[str, Any]: ...
    @property
    def config(self) -> Optional[dict[str, Any]]: ...
    @property
    def sensor(self) -> dict[str, float]: ...
    @property
    def n_past(self) -> int: ...
    @property
    def n_future(self) -> int: ...
    @property
    def path(self) -> str: ...

class Session:
    """A model planned for (batch, height, width); predict(past [b, M, C, H, W])."""
    def __init__(
        self,
        model: Model,
        batch: int,
        height: int,
        width: int,
        *,
        tuning: Tuning = "auto",
        precision: Precision = "f32",
        adapter: Optional[str] = None,
        channels: Optional[int] = None,
        max_chunk: Optional[int] = None,
        winograd: Winograd = "auto",
    ) -> None: ...
    def predict(self, past: ArrayLike) -> tuple[F32, F32]:
        """past [b, M, C, H, W] (1 <= b <= batch) -> (rv, mask_logits), float32 [b, N, H, W]."""
    def close(self) -> None: ...
    def __enter__(self) -> Session: ...
    def __exit__(self, *args: object) -> bool: ...
    @property
    def closed(self) -> bool: ...
    @property
    def input_shape(self) -> list[int]: ...
    @property
    def output_shape(self) -> list[int]: ...
    @property
    def adapter(self) -> str: ...
    @property
    def gpu_bytes(self) -> int: ...
    @property
    def dispatches(self) -> int: ...

class StreamPredictor:
    """One scan in ([n, 4] KITTI or [n, 5] nuScenes), N clouds [k, 3] out once M are in."""
    def __init__(
        self,
        model: Model,
        sensor: SensorLike = None,
        *,
        tuning: Tuning = "auto",
        precision: Precision = "f32",
        adapter: Optional[str] = None,
        winograd: Winograd = "auto",
    ) -> None: ...
    def push(self, scan: ArrayLike, stamp: Optional[int] = None) -> Optional[list[F32]]: ...
    def reset(self) -> None: ...
    def close(self) -> None: ...
    def __len__(self) -> int: ...
    @property
    def sensor(self) -> dict[str, float]: ...

class RobotLog:
    """PointCloud2 scans of an MCAP file or rosbag2 folder; log[i] is float32 [n, 4]."""
    def __init__(self, path: Union[str, PathLike[str]], topic: Optional[str] = None) -> None: ...
    def __len__(self) -> int: ...
    def __getitem__(self, i: int) -> F32: ...
    @property
    def topic(self) -> str: ...
    @property
    def stamps(self) -> list[int]: ...
    @property
    def frame_ids(self) -> list[str]: ...
    @property
    def period_ns(self) -> Optional[int]: ...
    @property
    def scenes(self) -> list[int]: ...
    @property
    def topics(self) -> list[dict[str, Any]]: ...
    @property
    def warnings(self) -> list[str]: ...

class Odometry:
    """KISS-ICP's LiDAR odometry; register(points) -> float64 [4, 4] pose."""
    def __init__(
        self,
        max_range: float = 85.0,
        *,
        voxel: Optional[float] = None,
        min_range: float = 0.0,
        threads: int = 0,
        strict: bool = True,
    ) -> None: ...
    def register(self, points: ArrayLike) -> npt.NDArray[np.float64]: ...
    @property
    def pose(self) -> npt.NDArray[np.float64]: ...
    @property
    def frames(self) -> int: ...
    @property
    def voxel(self) -> float: ...
    def copy(self) -> Odometry: ...

def predict_log(
    stream: StreamPredictor,
    log: RobotLog,
    out: Union[str, PathLike[str]],
    copy_topics: Optional[Sequence[str]] = None,
) -> dict[str, Any]: ...
def simulate(
    out: Union[str, PathLike[str]],
    seed: int = 0,
    frames: int = 150,
    scenario: Literal["city", "highway", "open"] = "city",
    sensor: Literal["kitti", "nuscenes"] = "kitti",
    realism: Literal["real", "ideal"] = "real",
    overwrite: bool = False,
) -> list[int]: ...
def adapters(backend: Optional[str] = None) -> list[dict[str, Any]]: ...
def roofline() -> dict[str, Any]:
    """The adapter's measured multiply-add GFLOP/s (fma() and a*b+c, f32 and f16; one per
    loop-carried write), storage-load rates and copy GB/s (bench --roofline --json's keys)."""
def project(points: ArrayLike, sensor: SensorLike = None) -> F32:
    """[n, 4] or [n, 5] points -> [5, H, W] (range, x, y, z, intensity)."""
def reproject(rv: ArrayLike, mask_logits: Optional[ArrayLike] = None, sensor: SensorLike = None) -> F32:
    """[H, W] range (and mask logits) -> [k, 3] points."""
@overload
def chamfer_distance(a: ArrayLike, b: ArrayLike, per_point: Literal[False] = False) -> float: ...
@overload
def chamfer_distance(a: ArrayLike, b: ArrayLike, per_point: Literal[True]) -> tuple[F32, F32]: ...
def chamfer_distance_batch(list_a: Sequence[ArrayLike], list_b: Sequence[ArrayLike]) -> list[float]: ...
