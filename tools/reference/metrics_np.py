#!/usr/bin/env python3
"""Independent numpy/scipy reference for atppnet's data side and metrics.

Written from the contract in ATPPNET_SPEC.md ("Range projection and re-projection",
"Metrics") and the authors' preprocessing semantics, so that the Rust tests compare
against numbers this engine did not produce. Only numpy, scipy and safetensors are
needed (no torch).

Precision notes (they decide which pixels can differ from the Rust port):
- The authors' KITTI preprocessing works in float32: the scan is a float32 array and
  every Python-float constant is applied to float32 arrays, so depth, yaw, pitch and
  the pixel coordinates are float32. We do the same here.
- Their nuScenes preprocessing multiplies the scan by an integer axis-swap matrix,
  which upcasts to float64; `project(..., dtype=np.float64)` reproduces that.
"""
import numpy as np
from scipy.spatial import cKDTree


def load_kitti_bin(path):
    """KITTI velodyne scan: float32 (x, y, z, intensity) per point."""
    raw = np.fromfile(path, dtype=np.float32)
    if raw.size % 4:
        raise ValueError(f"{path}: {raw.size * 4} bytes is not a multiple of 16")
    return raw.reshape(-1, 4)


def load_nuscenes_bin(path):
    """nuScenes .pcd.bin: float32 (x, y, z, intensity, ring) per point."""
    raw = np.fromfile(path, dtype=np.float32)
    if raw.size % 5:
        raise ValueError(f"{path}: {raw.size * 4} bytes is not a multiple of 20")
    return raw.reshape(-1, 5)


def nuscenes_to_scan(raw5):
    """The authors' nuScenes convention: keep 4 columns and swap x and y (float64)."""
    swap = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    return raw5[:, :4] @ swap


def project(points, height, width, fov_up_deg, fov_down_deg, max_range, dtype=np.float32):
    """Scan [N,4] -> (range [H,W], xyz [H,W,4] with (x,y,z,1), intensity [H,W], idx [H,W]).

    Empty pixels hold -1 (idx: -1). Points with depth <= 0 or >= max_range are dropped,
    and points are written in decreasing depth so the nearest one wins its pixel.
    """
    pts = np.asarray(points).astype(dtype, copy=False)
    fov_up = fov_up_deg / 180.0 * np.pi
    fov_down = fov_down_deg / 180.0 * np.pi
    fov = abs(fov_down) + abs(fov_up)
    depth = np.linalg.norm(pts[:, :3], 2, axis=1)
    keep = (depth > 0) & (depth < max_range)
    src_idx = np.nonzero(keep)[0]
    pts = pts[keep]
    depth = depth[keep]
    x, y, z, inten = pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3]
    yaw = -np.arctan2(y, x)
    pitch = np.arcsin(z / depth)
    u = 0.5 * (yaw / np.pi + 1.0) * width
    v = (1.0 - (pitch + abs(fov_down)) / fov) * height
    u = np.maximum(0, np.minimum(width - 1, np.floor(u))).astype(np.int32)
    v = np.maximum(0, np.minimum(height - 1, np.floor(v))).astype(np.int32)
    # Stable sort on -depth keeps equal-depth points in input order, so the *last*
    # of several equal-depth points sharing a pixel wins; the authors' argsort is not
    # stable, so such exact ties are the only pixels that may legitimately differ.
    order = np.argsort(-depth, kind="stable")
    rng = np.full((height, width), -1, dtype=np.float32)
    xyz = np.full((height, width, 4), -1, dtype=np.float32)
    inten_img = np.full((height, width), -1, dtype=np.float32)
    idx = np.full((height, width), -1, dtype=np.int64)
    vo, uo = v[order], u[order]
    rng[vo, uo] = depth[order]
    xyz[vo, uo] = np.stack([x[order], y[order], z[order], np.ones(len(order))], axis=1)
    inten_img[vo, uo] = inten[order]
    idx[vo, uo] = src_idx[order]
    return rng, xyz, inten_img, idx


def reproject(range_img, fov_up_deg, fov_down_deg):
    """Range image [H,W] -> points [K,3] of pixels with r > 0, row-major pixel order.

    Pixel (h, w) uses the corner angles yaw = pi (1 - 2w/W), pitch = (1 - h/H) fov - |fov_down|,
    evaluated in float32 like the reference (torch float32 tensors).
    """
    r = np.asarray(range_img, dtype=np.float32)
    h_, w_ = r.shape
    fov_up = fov_up_deg / 180.0 * np.pi
    fov_down = fov_down_deg / 180.0 * np.pi
    fov = abs(fov_down) + abs(fov_up)
    ww = np.arange(w_, dtype=np.float32)[None, :]
    hh = np.arange(h_, dtype=np.float32)[:, None]
    yaw = np.float32(np.pi) * (np.float32(1.0) - np.float32(2.0) * ww / np.float32(w_))
    pitch = (np.float32(1.0) - hh / np.float32(h_)) * np.float32(fov) - np.float32(abs(fov_down))
    yaw = np.broadcast_to(yaw, r.shape)
    pitch = np.broadcast_to(pitch, r.shape)
    x = r * np.cos(pitch) * np.cos(yaw)
    y = r * np.cos(pitch) * np.sin(yaw)
    z = r * np.sin(pitch)
    keep = r > 0
    return np.stack([x[keep], y[keep], z[keep]], axis=1).astype(np.float32)


def sigmoid32(x):
    x = np.asarray(x, dtype=np.float32)
    return (np.float32(1.0) / (np.float32(1.0) + np.exp(-x))).astype(np.float32)


def masked_rv(rv, mask_logits, threshold=0.5):
    """Predicted range with pixels whose sigmoid(mask) < threshold set to -1."""
    out = np.array(rv, dtype=np.float32, copy=True)
    out[sigmoid32(mask_logits) < threshold] = -1.0
    return out


def range_l1_per_step(rv, target_range):
    """rv, target [B,N,H,W] -> [N]: mean |rv' - t| over B*H*W with rv' = -1 where t == -1."""
    rv = np.asarray(rv, dtype=np.float64)
    t = np.asarray(target_range, dtype=np.float64)
    masked = np.where(t == -1.0, -1.0, rv)
    return np.abs(masked - t).mean(axis=(0, 2, 3))


def mask_bce(mask_logits, target_range):
    """Mean BCE-with-logits of mask_logits against (target != -1), over everything."""
    x = np.asarray(mask_logits, dtype=np.float64)
    y = (np.asarray(target_range) != -1.0).astype(np.float64)
    return float(np.mean(np.maximum(x, 0) - x * y + np.log1p(np.exp(-np.abs(x)))))


def chamfer(a, b):
    """(mean_a min_b |a-b|^2, mean_b min_a |b-a|^2) with scipy cKDTree, float64."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    da, _ = cKDTree(b).query(a, k=1)
    db, _ = cKDTree(a).query(b, k=1)
    return float(np.mean(da**2)), float(np.mean(db**2))


def chamfer_per_sample(rv, mask_logits, future, fov_up, fov_down, threshold=0.5):
    """future [B,N,4,H,W] (range,x,y,z) -> CD [B,N] exactly as the spec's Metrics section."""
    rvm = masked_rv(rv, mask_logits, threshold)
    b_, n_ = rvm.shape[:2]
    out = np.zeros((b_, n_))
    for b in range(b_):
        for s in range(n_):
            pred = reproject(rvm[b, s], fov_up, fov_down)
            tr = future[b, s, 0]
            tgt = np.moveaxis(future[b, s, 1:4], 0, -1)[tr > 0.0]
            ab, ba = chamfer(pred, tgt)
            out[b, s] = ab + ba
    return out


def quartiles(values, axis=0):
    """numpy's default (linear) 25/50/75 percentiles."""
    return np.percentile(values, [25, 50, 75], axis=axis)
