"""Reference metrics and range-image (re-)projection, from ATPPNET_SPEC.md.

All functions take torch tensors or numpy arrays; metrics are computed in
float64 internally and returned as numpy float arrays.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from . import metrics_np


def _fov(data_cfg):
    up = abs(float(data_cfg["FOV_UP"])) * math.pi / 180.0
    down = abs(float(data_cfg["FOV_DOWN"])) * math.pi / 180.0
    return up, down, up + down


def project_scan(points: np.ndarray, data_cfg: dict, height=None, width=None) -> np.ndarray:
    """Points [P, 3] (x, y, z) -> range image [4, H, W] (range, x, y, z), -1 empty.

    Reference preprocessing: drop depth <= 0 or >= MAX_RANGE; yaw = -atan2(y, x);
    pitch = asin(z / depth); u = floor(0.5 (yaw/pi + 1) W); v = floor((1 - (pitch +
    |fov_down|)/fov) H), both clamped; nearest point wins each pixel."""
    H = int(height or data_cfg["HEIGHT"])
    W = int(width or data_cfg["WIDTH"])
    _, down, fov = _fov(data_cfg)
    pts = np.asarray(points, dtype=np.float64)[:, :3]
    depth = np.linalg.norm(pts, axis=1)
    keep = (depth > 0) & (depth < float(data_cfg["MAX_RANGE"]))
    pts, depth = pts[keep], depth[keep]
    yaw = -np.arctan2(pts[:, 1], pts[:, 0])
    pitch = np.arcsin(pts[:, 2] / depth)
    u = np.floor(0.5 * (yaw / np.pi + 1.0) * W)
    v = np.floor((1.0 - (pitch + down) / fov) * H)
    u = np.clip(u, 0, W - 1).astype(np.int64)
    v = np.clip(v, 0, H - 1).astype(np.int64)
    img = np.full((4, H, W), -1.0, dtype=np.float32)
    # nearest first; keep the first occurrence of each pixel
    order = np.argsort(depth, kind="stable")
    lin = (v * W + u)[order]
    _, first = np.unique(lin, return_index=True)
    sel = order[first]
    img[0, v[sel], u[sel]] = depth[sel]
    img[1, v[sel], u[sel]] = pts[sel, 0]
    img[2, v[sel], u[sel]] = pts[sel, 1]
    img[3, v[sel], u[sel]] = pts[sel, 2]
    return img


def range_image_to_points(rng, data_cfg: dict) -> np.ndarray:
    """Range image [H, W] -> points [P, 3] for pixels with r > 0.

    Pixel (h, w): yaw = pi (1 - 2w/W), pitch = (1 - h/H) fov - |fov_down|
    (integer h, w: pixel corners)."""
    r = np.asarray(rng.detach().cpu().numpy() if torch.is_tensor(rng) else rng, dtype=np.float64)
    H, W = r.shape
    _, down, fov = _fov(data_cfg)
    hh, ww = np.meshgrid(np.arange(H, dtype=np.float64), np.arange(W, dtype=np.float64),
                         indexing="ij")
    yaw = np.pi * (1.0 - 2.0 * ww / W)
    pitch = (1.0 - hh / H) * fov - down
    sel = r > 0
    rr, yaw, pitch = r[sel], yaw[sel], pitch[sel]
    return np.stack([rr * np.cos(pitch) * np.cos(yaw),
                     rr * np.cos(pitch) * np.sin(yaw),
                     rr * np.sin(pitch)], axis=1)


def masked_range(rv, mask_logits, threshold=0.5):
    """Reference get_masked_range_view: rv where sigmoid(logit) < threshold -> -1."""
    rv = torch.as_tensor(rv).double()
    prob = torch.sigmoid(torch.as_tensor(mask_logits).double())
    out = rv.clone()
    out[prob < threshold] = -1.0
    return out


def chamfer(p: np.ndarray, q: np.ndarray) -> float:
    """mean_p min_q |p-q|^2 + mean_q min_p |q-p|^2 (squared metres), NaN when a cloud
    is empty. The nearest-neighbour search is metrics_np's (one Chamfer reference)."""
    if len(p) == 0 or len(q) == 0:
        return float("nan")
    pq, qp = metrics_np.chamfer(p, q)
    return float(pq + qp)


def metrics(rv, mask_logits, future, cfg: dict) -> dict:
    """rv, mask_logits [B, N, H, W]; future [B, N, 4, H, W] (range, x, y, z).

    Returns numpy arrays: chamfer_per_step [N], range_l1_per_step [N],
    range_l1 [1], mask_bce [1]."""
    rv = torch.as_tensor(rv).double()
    ml = torch.as_tensor(mask_logits).double()
    fut = torch.as_tensor(future).double()
    tgt = fut[:, :, 0]
    b, n = rv.shape[:2]
    # range L1 with invalid target pixels forced to -1 (they contribute 0)
    pm = rv.clone()
    pm[tgt == -1.0] = -1.0
    err = (pm - tgt).abs()
    l1_step = err.mean(dim=(0, 2, 3)).numpy()
    l1 = np.array([err.mean().item()])
    # mask BCE
    bce = np.array([F.binary_cross_entropy_with_logits(ml, (tgt != -1.0).double()).item()])
    # Chamfer
    thr = float(cfg["MODEL"].get("MASK_THRESHOLD", 0.5))
    mr = masked_range(rv, ml, thr)
    cd = np.zeros(n)
    for s in range(n):
        acc = 0.0
        for i in range(b):
            pred = range_image_to_points(mr[i, s], cfg["DATA_CONFIG"])
            sel = (fut[i, s, 0] > 0).numpy()
            targ = fut[i, s, 1:4].permute(1, 2, 0).numpy()[sel]
            acc += chamfer(pred, targ)
        cd[s] = acc / b
    return {"chamfer_per_step": cd, "range_l1_per_step": l1_step,
            "range_l1": l1, "mask_bce": bce}
