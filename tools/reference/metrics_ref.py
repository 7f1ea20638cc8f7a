#!/usr/bin/env python3
"""The one metric reference for atppnet: range projection, re-projection, masked range,
range L1, mask BCE, Chamfer (scipy cKDTree) and quartiles, each written once.

Written from the contract in ATPPNET_SPEC.md ("Range projection and re-projection",
"Metrics") and the authors' preprocessing semantics, so that the Rust tests compare
against numbers this engine did not produce. numpy and scipy (torch only for `engine="torch"`, below): torch
tensors given to `metrics` / `range_image_to_points` are converted first.

Precision is a parameter (`dtype`) where the uses differ:
- np.float32 (the default of `project`, `reproject`, `masked_rv`): the authors' KITTI
  preprocessing works in float32 (a float32 scan, Python-float constants applied to
  float32 arrays), and their re-projection uses float32 torch tensors.
  `make_metric_fixtures` writes tests/fixtures/ with it.
- np.float64: the exact reference. Their nuScenes preprocessing multiplies the scan by an
  integer axis-swap matrix, which upcasts to float64; and `metrics` / `project_scan` /
  `range_image_to_points` (the goldens of tests/golden/) compute everything in float64.
Range L1 and mask BCE are always accumulated in float64; Chamfer's squared distances too.
Their means take `engine`: "numpy" (the fixtures) or "torch" (`metrics`, the goldens: the
reference loss module's torch.mean and F.binary_cross_entropy_with_logits, whose summation
order and vectorised exp/log1p set the last float64 bit; torch is imported only then).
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


def fov_rad(fov_up_deg, fov_down_deg):
    """(|fov_up|, |fov_down|, fov) in radians, as Python floats."""
    fov_up = fov_up_deg / 180.0 * np.pi
    fov_down = fov_down_deg / 180.0 * np.pi
    return abs(fov_up), abs(fov_down), abs(fov_down) + abs(fov_up)


def fov_from_cfg(data_cfg):
    """fov_rad of a DATA_CONFIG section (FOV_UP, FOV_DOWN in degrees)."""
    return fov_rad(float(data_cfg["FOV_UP"]), float(data_cfg["FOV_DOWN"]))


def project(points, height, width, fov_up_deg, fov_down_deg, max_range, dtype=np.float32):
    """Scan [N,4] -> (range [H,W], xyz [H,W,4] with (x,y,z,1), intensity [H,W], idx [H,W]).

    Empty pixels hold -1 (idx: -1). Points with depth <= 0 or >= max_range are dropped,
    and points are written in decreasing depth so the nearest one wins its pixel.
    The images are float32; depth, angles and pixel coordinates are computed in `dtype`.
    """
    pts = np.asarray(points).astype(dtype, copy=False)
    _, fov_down, fov = fov_rad(fov_up_deg, fov_down_deg)
    depth = np.linalg.norm(pts[:, :3], 2, axis=1)
    keep = (depth > 0) & (depth < max_range)
    src_idx = np.nonzero(keep)[0]
    pts = pts[keep]
    depth = depth[keep]
    x, y, z, inten = pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3]
    yaw = -np.arctan2(y, x)
    pitch = np.arcsin(z / depth)
    u = 0.5 * (yaw / np.pi + 1.0) * width
    v = (1.0 - (pitch + fov_down) / fov) * height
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


def project_scan(points, data_cfg, height=None, width=None):
    """Points [P, >=3] (x, y, z, ...) -> range image [4, H, W] (range, x, y, z), -1 empty:
    `project` in float64 with the DATA_CONFIG's FOV and MAX_RANGE (the goldens' inputs)."""
    h_ = int(height or data_cfg["HEIGHT"])
    w_ = int(width or data_cfg["WIDTH"])
    pts = np.asarray(points, dtype=np.float64)[:, :3]
    pts = np.concatenate([pts, np.zeros((len(pts), 1))], axis=1)  # intensity unused
    rng, xyz, _, _ = project(pts, h_, w_, float(data_cfg["FOV_UP"]), float(data_cfg["FOV_DOWN"]),
                             float(data_cfg["MAX_RANGE"]), dtype=np.float64)
    return np.concatenate([rng[None], np.moveaxis(xyz[:, :, :3], -1, 0)], axis=0)


def reproject(range_img, fov_up_deg, fov_down_deg, dtype=np.float32):
    """Range image [H,W] -> points [K,3] (`dtype`) of pixels with r > 0, row-major order.

    Pixel (h, w) uses the corner angles yaw = pi (1 - 2w/W), pitch = (1 - h/H) fov - |fov_down|,
    evaluated in `dtype` (float32: the authors' torch float32 tensors).
    """
    c = dtype
    r = np.asarray(range_img, dtype=c)
    h_, w_ = r.shape
    _, fov_down, fov = fov_rad(fov_up_deg, fov_down_deg)
    ww = np.arange(w_, dtype=c)[None, :]
    hh = np.arange(h_, dtype=c)[:, None]
    yaw = c(np.pi) * (c(1.0) - c(2.0) * ww / c(w_))
    pitch = (c(1.0) - hh / c(h_)) * c(fov) - c(fov_down)
    yaw = np.broadcast_to(yaw, r.shape)
    pitch = np.broadcast_to(pitch, r.shape)
    x = r * np.cos(pitch) * np.cos(yaw)
    y = r * np.cos(pitch) * np.sin(yaw)
    z = r * np.sin(pitch)
    keep = r > 0
    return np.stack([x[keep], y[keep], z[keep]], axis=1).astype(c)


def _numpy(x):
    """torch tensor (any device) or array-like -> numpy array."""
    if hasattr(x, "detach"):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def range_image_to_points(rng, data_cfg):
    """Range image [H, W] -> float64 points [P, 3]: `reproject` in float64."""
    return reproject(_numpy(rng), float(data_cfg["FOV_UP"]), float(data_cfg["FOV_DOWN"]),
                     dtype=np.float64)


def sigmoid(x, dtype=np.float32):
    x = np.asarray(x, dtype=dtype)
    return (dtype(1.0) / (dtype(1.0) + np.exp(-x))).astype(dtype)


def masked_rv(rv, mask_logits, threshold=0.5, dtype=np.float32):
    """Predicted range (`dtype`) with pixels whose sigmoid(mask) < threshold set to -1."""
    out = np.array(rv, dtype=dtype, copy=True)
    out[sigmoid(mask_logits, dtype) < threshold] = -1.0
    return out


def range_abs_error(rv, target_range):
    """|rv' - t| in float64 with rv' = -1 where t == -1 (invalid target pixels add 0)."""
    rv = np.asarray(rv, dtype=np.float64)
    t = np.asarray(target_range, dtype=np.float64)
    return np.abs(np.where(t == -1.0, -1.0, rv) - t)


def _mean(a, axis=None, engine="numpy"):
    """Mean of a float64 array with numpy's or torch's reduction (see the module notes)."""
    if engine == "torch":
        import torch

        t = torch.from_numpy(np.ascontiguousarray(a))
        return t.mean() if axis is None else t.mean(dim=axis)
    return a.mean(axis=axis)


def range_l1_per_step(rv, target_range, engine="numpy"):
    """rv, target [B,N,H,W] -> [N]: mean range_abs_error over B*H*W."""
    return np.asarray(_mean(range_abs_error(rv, target_range), (0, 2, 3), engine))


def mask_bce(mask_logits, target_range, engine="numpy"):
    """Mean BCE-with-logits of mask_logits against (target != -1), over everything (float64)."""
    x = np.asarray(mask_logits, dtype=np.float64)
    y = (np.asarray(target_range) != -1.0).astype(np.float64)
    if engine == "torch":
        import torch
        import torch.nn.functional as F

        return F.binary_cross_entropy_with_logits(torch.from_numpy(x), torch.from_numpy(y)).item()
    return float(np.mean(np.maximum(x, 0) - x * y + np.log1p(np.exp(-np.abs(x)))))


def chamfer(a, b):
    """(mean_a min_b |a-b|^2, mean_b min_a |b-a|^2) with scipy cKDTree, float64;
    (NaN, NaN) when a cloud is empty."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        return float("nan"), float("nan")
    da, _ = cKDTree(b).query(a, k=1)
    db, _ = cKDTree(a).query(b, k=1)
    return float(np.mean(da**2)), float(np.mean(db**2))


def chamfer_per_sample(rv, mask_logits, future, fov_up, fov_down, threshold=0.5,
                       dtype=np.float32):
    """future [B,N,4,H,W] (range,x,y,z) -> CD [B,N] exactly as the spec's Metrics section;
    masking and re-projection in `dtype`."""
    rvm = masked_rv(rv, mask_logits, threshold, dtype)
    future = np.asarray(future)
    b_, n_ = rvm.shape[:2]
    out = np.zeros((b_, n_))
    for b in range(b_):
        for s in range(n_):
            pred = reproject(rvm[b, s], fov_up, fov_down, dtype)
            tr = future[b, s, 0]
            tgt = np.moveaxis(future[b, s, 1:4], 0, -1)[tr > 0.0]
            ab, ba = chamfer(pred, tgt)
            out[b, s] = ab + ba
    return out


def quartiles(values, axis=0):
    """numpy's default (linear) 25/50/75 percentiles."""
    return np.percentile(values, [25, 50, 75], axis=axis)


def metrics(rv, mask_logits, future, cfg, engine="torch"):
    """The exact (float64) reference metrics of the goldens.

    rv, mask_logits [B, N, H, W]; future [B, N, 4, H, W] (range, x, y, z); torch or numpy.
    Returns numpy arrays: chamfer_per_step [N] (mean over B), range_l1_per_step [N],
    range_l1 [1], mask_bce [1]."""
    rv = _numpy(rv).astype(np.float64)
    ml = _numpy(mask_logits).astype(np.float64)
    fut = _numpy(future).astype(np.float64)
    tgt = fut[:, :, 0]
    err = range_abs_error(rv, tgt)
    dcfg = cfg["DATA_CONFIG"]
    thr = float(cfg["MODEL"].get("MASK_THRESHOLD", 0.5))
    cd = chamfer_per_sample(rv, ml, fut, float(dcfg["FOV_UP"]), float(dcfg["FOV_DOWN"]), thr,
                            dtype=np.float64)
    return {"chamfer_per_step": cd.mean(axis=0),
            "range_l1_per_step": np.asarray(_mean(err, (0, 2, 3), engine)),
            "range_l1": np.array([float(_mean(err, None, engine))]),
            "mask_bce": np.array([mask_bce(ml, tgt, engine)])}
