"""Drop-in for the reference's CUDA Chamfer module (`pyTorchChamferDistance`).

In the reference's `atppnet/models/loss.py`, replace

    from pyTorchChamferDistance.chamfer_distance import ChamferDistance

with

    from atppnet_wgpu.torch import ChamferDistance

and its `test.py` runs without CUDA. Same call and return convention:
`ChamferDistance()(xyz1, xyz2) -> (dist1, dist2)` with `xyz1` `[B, N, 3]` and `xyz2`
`[B, M, 3]` tensors, `dist1` `[B, N]` the squared distance of every point of `xyz1` to
its nearest point of `xyz2` (and `dist2` `[B, M]` the other way), float32, on the
inputs' device. The distances are exact (the engine's GPU Chamfer). Evaluation only: no
gradient flows back (the reference's module is used under `torch.no_grad()` in test).
An empty cloud gives the other side `inf` per point (no neighbour exists).
"""

from __future__ import annotations

import numpy as np
import torch

from ._native import chamfer_distance

__all__ = ["ChamferDistance"]


def _nearest_both(a: np.ndarray, b: np.ndarray):
    if len(a) == 0 or len(b) == 0:
        return np.full(len(a), np.inf, np.float32), np.full(len(b), np.inf, np.float32)
    return chamfer_distance(a, b, per_point=True)


class ChamferDistance(torch.nn.Module):
    """`forward(xyz1 [B, N, 3], xyz2 [B, M, 3]) -> (dist1 [B, N], dist2 [B, M])`."""

    def forward(self, xyz1: torch.Tensor, xyz2: torch.Tensor):
        if xyz1.dim() != 3 or xyz2.dim() != 3 or xyz1.shape[2] != 3 or xyz2.shape[2] != 3:
            raise ValueError(f"ChamferDistance: xyz1 {tuple(xyz1.shape)}, xyz2 {tuple(xyz2.shape)}: "
                             "expected [B, N, 3] and [B, M, 3]")
        if xyz1.shape[0] != xyz2.shape[0]:
            raise ValueError(f"ChamferDistance: batch {xyz1.shape[0]} vs {xyz2.shape[0]}")
        a = xyz1.detach().to("cpu", torch.float32).numpy()
        b = xyz2.detach().to("cpu", torch.float32).numpy()
        pairs = [_nearest_both(a[i], b[i]) for i in range(a.shape[0])]
        d1 = np.stack([p[0] for p in pairs]) if pairs else np.zeros((0, a.shape[1]), np.float32)
        d2 = np.stack([p[1] for p in pairs]) if pairs else np.zeros((0, b.shape[1]), np.float32)
        return (torch.from_numpy(d1).to(xyz1.device), torch.from_numpy(d2).to(xyz2.device))
