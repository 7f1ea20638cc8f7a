#!/usr/bin/env python3
"""Writes the small fixtures under tests/fixtures/ with the numpy/scipy reference in
metrics_ref.py (never with atppnet itself), so the Rust tests compare against numbers
this engine did not produce.

    /work/venv-np/bin/python -m tools.reference.make_metric_fixtures

Files (all little-endian float32 unless noted):
- scan_kitti.bin                KITTI velodyne scan (x, y, z, intensity), with points
                                beyond MAX_RANGE, at the origin, NaN/inf ones and exact
                                duplicates (ties), ~80 KB
- kitti_16x128_{range,xyz,intensity}.npy   its projection, KITTI FOV, 16 x 128
- kitti_32x256_range.npy        the same scan at 32 x 256
- scan_nuscenes.pcd.bin         nuScenes scan (x, y, z, intensity, ring)
- nuscenes_16x128_{range,xyz}.npy  its projection (axis swap, float64, nuScenes FOV)
- metrics_16x64.safetensors     future [2,3,4,16,64], rv and mask_logits [2,3,16,64],
                                the expected metrics (see below), metadata `config`
"""
import os

import numpy as np
from safetensors.numpy import save_file

from . import metrics_ref as ref

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests", "fixtures")


def scene_scan(rng, n, origin=(0.0, 0.0), fov=(3.0, -25.0), max_range=85.0):
    """A LiDAR-like scan: ground plane and an irregular wall ring, ray-cast analytically."""
    az = rng.uniform(-np.pi, np.pi, n)
    el = np.radians(rng.uniform(fov[1], fov[0], n))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)
    t_ground = np.where(d[:, 2] < 0, -1.73 / np.minimum(d[:, 2], -1e-9), np.inf)
    wall = 12.0 + 6.0 * np.sin(3 * az) + 2.0 * np.cos(7 * az)
    t_wall = wall / np.maximum(np.cos(el), 1e-9)
    t = np.minimum(t_ground, t_wall) + rng.normal(0, 0.02, n)
    pts = d * t[:, None]
    pts[:, 0] += origin[0]
    pts[:, 1] += origin[1]
    inten = rng.uniform(0, 1, n)
    return np.concatenate([pts, inten[:, None]], 1).astype(np.float32)


def kitti_scan(rng):
    pts = scene_scan(rng, 4600)
    far = rng.normal(0, 1, (60, 3))
    far = far / np.linalg.norm(far, axis=1, keepdims=True) * rng.uniform(85.0, 150.0, (60, 1))
    far = np.concatenate([far, rng.uniform(0, 1, (60, 1))], 1).astype(np.float32)
    edge = np.array([[85.0, 0, 0, 0.5], [0, 0, 0, 0.1], [-84.99, 0.0, 0.0, 0.2]], np.float32)
    bad = np.array([[np.nan, 1, 1, 0.3], [1, np.inf, 1, 0.3], [1, 1, -np.inf, 0.3]], np.float32)
    dup = pts[rng.choice(len(pts), 40, replace=False)].copy()
    dup[:, 3] = rng.uniform(2, 3, 40)  # same xyz (tie), other intensity: the later wins
    scan = np.concatenate([pts, far, edge, bad, dup], 0)
    perm = rng.permutation(len(scan) - 40)  # keep the duplicates after their originals
    return np.concatenate([scan[:-40][perm], scan[-40:]], 0)


def write_npy(name, arr):
    np.save(os.path.join(OUT, name), arr)


def main():
    os.makedirs(OUT, exist_ok=True)
    rng = np.random.default_rng(20240613)

    scan = kitti_scan(rng)
    scan.tofile(os.path.join(OUT, "scan_kitti.bin"))
    rng_img, xyz, inten, _ = ref.project(scan, 16, 128, 3.0, -25.0, 85.0)
    write_npy("kitti_16x128_range.npy", rng_img)
    write_npy("kitti_16x128_xyz.npy", xyz)
    write_npy("kitti_16x128_intensity.npy", inten)
    r2, _, _, _ = ref.project(scan, 32, 256, 3.0, -25.0, 85.0)
    write_npy("kitti_32x256_range.npy", r2)

    nus = scene_scan(rng, 2500, fov=(10.0, -30.0))
    ring = rng.integers(0, 32, (len(nus), 1)).astype(np.float32)
    nus5 = np.concatenate([nus, ring], 1).astype(np.float32)
    nus5.tofile(os.path.join(OUT, "scan_nuscenes.pcd.bin"))
    r3, xyz3, _, _ = ref.project(ref.nuscenes_to_scan(nus5), 16, 128, 10.0, -30.0, 70.0, dtype=np.float64)
    write_npy("nuscenes_16x128_range.npy", r3)
    write_npy("nuscenes_16x128_xyz.npy", xyz3)

    # Metrics: B=2 samples, N=3 steps at 16 x 64, KITTI FOV.
    B, N, H, W = 2, 3, 16, 64
    future = np.zeros((B, N, 4, H, W), np.float32)
    for b in range(B):
        for s in range(N):
            sc = scene_scan(rng, 1500, origin=(0.4 * (s + 3 * b), 0.0))
            r, x, _, _ = ref.project(sc, H, W, 3.0, -25.0, 85.0)
            future[b, s, 0] = r
            future[b, s, 1:4] = np.moveaxis(x[:, :, :3], -1, 0)
    tr = future[:, :, 0]
    rv = np.where(tr > 0, tr + rng.normal(0, 0.5, tr.shape), rng.uniform(1, 85, tr.shape)).astype(np.float32)
    rv = np.clip(rv, 1.0, 85.0).astype(np.float32)
    logits = (np.where(tr > 0, 1.5, -1.5) + rng.normal(0, 1.5, tr.shape)).astype(np.float32)
    # Logits just below 0 that float32 sigmoid still rounds to 0.5: they count as points.
    logits[0, 0, 0, :4] = np.float32(-3e-8)
    cd = ref.chamfer_per_sample(rv, logits, future, 3.0, -25.0)
    l1 = ref.range_l1_per_step(rv, tr)
    bce = ref.mask_bce(logits, tr)
    per_sample_l1 = np.stack([ref.range_l1_per_step(rv[b : b + 1], tr[b : b + 1]) for b in range(B)])
    q = np.ascontiguousarray(ref.quartiles(cd, axis=0).T)  # [N, 3]
    pred_pts = ref.reproject(ref.masked_rv(rv[0, 0], logits[0, 0]), 3.0, -25.0)
    tensors = {
        "future": future,
        "rv": rv,
        "mask_logits": logits,
        "expected_chamfer": cd.astype(np.float64),
        "expected_range_l1_per_step": l1.astype(np.float64),
        "expected_range_l1_per_sample": per_sample_l1.astype(np.float64),
        "expected_mask_bce": np.array([bce], np.float64),
        "expected_chamfer_std": cd.std(axis=0, ddof=1).astype(np.float64),  # torch.std (Bessel), as the reference
        "expected_chamfer_quartiles": q.astype(np.float64),
        "expected_reprojection_b0s0": pred_pts,
    }
    config = (
        "DATA_CONFIG:\n  HEIGHT: 16\n  WIDTH: 64\n  FOV_UP: 3.0\n  FOV_DOWN: -25.0\n"
        "  MIN_RANGE: 1.0\n  MAX_RANGE: 85.0\nMODEL:\n  N_PAST_STEPS: 3\n  N_FUTURE_STEPS: 3\n"
        "  MASK_THRESHOLD: 0.5\n"
    )
    save_file(tensors, os.path.join(OUT, "metrics_16x64.safetensors"), metadata={"config": config})
    total = sum(os.path.getsize(os.path.join(OUT, f)) for f in os.listdir(OUT))
    print(f"wrote {len(os.listdir(OUT))} files, {total / 1024:.0f} KiB, to {os.path.normpath(OUT)}")
    print("chamfer [B,N]:", cd)


if __name__ == "__main__":
    main()
