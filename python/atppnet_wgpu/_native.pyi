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
    def load(path: Union[str, PathLike[str]], sensor: SensorLike = None) -> Model: ...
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
    ) -> None: ...
    def push(self, scan: ArrayLike, stamp: Optional[int] = None) -> Optional[list[F32]]: ...
    def reset(self) -> None: ...
    def close(self) -> None: ...
    def __len__(self) -> int: ...
    @property
    def sensor(self) -> dict[str, float]: ...

def adapters(backend: Optional[str] = None) -> list[dict[str, Any]]: ...
def project(points: ArrayLike, sensor: SensorLike = None) -> F32:
    """[n, 4] or [n, 5] points -> [5, H, W] (range, x, y, z, intensity)."""
def reproject(rv: ArrayLike, mask_logits: Optional[ArrayLike] = None, sensor: SensorLike = None) -> F32:
    """[H, W] range (and mask logits) -> [k, 3] points."""
@overload
def chamfer_distance(a: ArrayLike, b: ArrayLike, per_point: Literal[False] = False) -> float: ...
@overload
def chamfer_distance(a: ArrayLike, b: ArrayLike, per_point: Literal[True]) -> tuple[F32, F32]: ...
def chamfer_distance_batch(list_a: Sequence[ArrayLike], list_b: Sequence[ArrayLike]) -> list[float]: ...
