"""KISS-ICP (PyPI kiss-icp==1.3.0) on a KITTI-layout scan folder: the reference odometry.

Reads `DIR/velodyne/*.bin` (float32 x y z intensity, e.g. `atppnet simulate` output),
registers every scan with `KissICP(config).register_frame(points_f64, np.array([]))`
(empty timestamps: no deskewing), writes the estimated LiDAR poses relative to the
first scan in KITTI's 12-number layout, and with `--gt` (default: `DIR/poses.txt`,
turned from camera into LiDAR poses as `Tr^-1 P Tr` when `DIR/calib.txt` has a `Tr`;
`atppnet simulate` writes `Tr` = identity: its poses already are LiDAR poses) prints
the errors as JSON:

- `ape_rmse_m`: RMSE over frames of the translation error, no alignment (both start
  at the first scan's frame);
- `distance_m` (driven, from the ground truth), `ape_percent` = 100 ape / distance;
- `rpe_translation_m` / `rpe_rotation_deg`: frame-to-frame relative pose error
  (`inv(inv(G_i) G_i+1) inv(E_i) E_i+1`), median and mean.

Config (KITTI-like, stated in the output): voxel 0.85 m, max range 85 m, min range 0 m,
deskew off, max 20 points per voxel, initial threshold 2.0 m, min motion 0.1 m,
500 ICP iterations, convergence 1e-4, threads 1 (deterministic).

    /work/venv-sim/bin/python -m tools.reference.kiss_icp_poses DIR --output poses.txt [--frames N]
"""

import argparse
import json
import pathlib
import sys

import numpy as np

VOXEL = 0.85
MAX_RANGE = 85.0


def make_config():
    from kiss_icp.config import KISSConfig

    cfg = KISSConfig()
    cfg.data.deskew = False
    cfg.data.max_range = MAX_RANGE
    cfg.data.min_range = 0.0
    cfg.mapping.voxel_size = VOXEL
    cfg.mapping.max_points_per_voxel = 20
    cfg.registration.max_num_threads = 1
    return cfg


def read_poses(path):
    rows = np.loadtxt(path, dtype=np.float64, ndmin=2)
    if rows.shape[1] != 12:
        sys.exit(f"{path}: expected 12 numbers per line, got {rows.shape[1]}")
    out = np.tile(np.eye(4), (rows.shape[0], 1, 1))
    out[:, :3, :4] = rows.reshape(-1, 3, 4)
    return out


def lidar_gt(path, calib):
    poses = read_poses(path)
    if calib.is_file():
        for line in calib.read_text().splitlines():
            if line.startswith("Tr:"):
                tr = np.eye(4)
                tr[:3, :4] = np.array(line.split()[1:], dtype=np.float64).reshape(3, 4)
                poses = np.linalg.inv(tr) @ poses @ tr
    return poses


def errors(est, gt):
    n = min(len(est), len(gt))
    est, gt = est[:n], gt[:n]
    e0, g0 = np.linalg.inv(est[0]), np.linalg.inv(gt[0])
    est = e0 @ est
    gt = g0 @ gt
    d = est[:, :3, 3] - gt[:, :3, 3]
    ape = float(np.sqrt(np.mean(np.sum(d * d, axis=1))))
    steps = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    dist = float(np.sum(steps))
    rt, rr = [], []
    for i in range(n - 1):
        rel_e = np.linalg.inv(est[i]) @ est[i + 1]
        rel_g = np.linalg.inv(gt[i]) @ gt[i + 1]
        err = np.linalg.inv(rel_g) @ rel_e
        rt.append(float(np.linalg.norm(err[:3, 3])))
        c = (np.trace(err[:3, :3]) - 1.0) / 2.0
        rr.append(float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))))
    return {
        "frames": n,
        "ape_rmse_m": ape,
        "distance_m": dist,
        "ape_percent": 100.0 * ape / dist if dist > 0 else None,
        "rpe_translation_m": {"median": float(np.median(rt)), "mean": float(np.mean(rt))},
        "rpe_rotation_deg": {"median": float(np.median(rr)), "mean": float(np.mean(rr))},
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=pathlib.Path)
    ap.add_argument("--output", type=pathlib.Path, required=True)
    ap.add_argument("--gt", type=pathlib.Path)
    ap.add_argument("--frames", type=int)
    args = ap.parse_args()

    import kiss_icp
    from kiss_icp.kiss_icp import KissICP

    scans = sorted((args.dir / "velodyne").glob("*.bin"))
    if args.frames:
        scans = scans[: args.frames]
    if not scans:
        sys.exit(f"{args.dir / 'velodyne'}: no .bin scans")
    odom = KissICP(config=make_config())
    poses = []
    for path in scans:
        pts = np.fromfile(path, dtype=np.float32)
        if pts.size == 0 or pts.size % 4:
            sys.exit(f"{path}: not a float32 x y z intensity scan ({pts.size} floats)")
        xyz = pts.reshape(-1, 4)[:, :3].astype(np.float64)
        odom.register_frame(xyz, np.array([]))
        poses.append(odom.last_pose.copy())
    poses = np.array(poses)
    poses = np.linalg.inv(poses[0]) @ poses
    lines = [" ".join(f"{v:.9e}" for v in p[:3, :4].reshape(-1)) for p in poses]
    args.output.write_text("\n".join(lines) + "\n")
    report = {
        "tool": f"kiss-icp {kiss_icp.__version__}, numpy {np.__version__}",
        "config": {"voxel_size_m": VOXEL, "max_range_m": MAX_RANGE, "min_range_m": 0.0,
                   "deskew": False, "max_points_per_voxel": 20, "threads": 1},
        "scans": len(scans),
    }
    gt = args.gt or (args.dir / "poses.txt")
    if gt.is_file():
        report.update(errors(poses, lidar_gt(gt, args.dir / "calib.txt")))
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
