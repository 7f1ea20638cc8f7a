"""References for the odometry (`atppnet::odometry`, `atppnet odometry`, `eval --odometry`).

Needs tools/reference/requirements-odometry.txt (kiss-icp 1.3.0, evo 1.38.0), e.g.
`python3 -m venv /work/venv-odometry && /work/venv-odometry/bin/pip install -r
tools/reference/requirements-odometry.txt`; run from the repository root:

    python -m tools.reference.odometry_ref kiss SEQ_DIR [--voxel 0.85 --max-range 85 --out poses.txt]
        KISS-ICP over SEQ_DIR/velodyne/*.bin (or SEQ_DIR/*.bin), deskew off; prints JSON:
        frames, seconds, fps and, with SEQ_DIR/poses.txt, its errors (the same definitions
        as atppnet::odometry::metrics: both trajectories from their first pose, no alignment).
    python -m tools.reference.odometry_ref evo-fixture
        writes tests/fixtures/odometry/evo_pose_error.json: seeded random trajectories and
        evo's APE (translation, projected to XY, per pose), its 3D APE RMSE and RPE
        (frame to frame, translation and rotation in degrees). Byte-identical on rerun.
"""

import argparse
import glob
import json
import os
import time

import numpy as np

FIXTURE = "tests/fixtures/odometry/evo_pose_error.json"


def read_poses(path):
    rows = np.loadtxt(path, dtype=np.float64).reshape(-1, 12)
    out = []
    for r in rows:
        m = np.eye(4)
        m[:3, :] = r.reshape(3, 4)
        out.append(m)
    return out


def errors(est, gt):
    """APE RMSE (3D translation), RPE frame to frame (median, mean): rebased, no alignment."""
    est = [np.linalg.inv(est[0]) @ p for p in est]
    gt = [np.linalg.inv(gt[0]) @ p for p in gt]
    ape = np.sqrt(np.mean([np.sum((a[:3, 3] - b[:3, 3]) ** 2) for a, b in zip(est, gt)]))
    rt, rr, dist = [], [], 0.0
    for i in range(len(est) - 1):
        de = np.linalg.inv(est[i]) @ est[i + 1]
        dg = np.linalg.inv(gt[i]) @ gt[i + 1]
        e = np.linalg.inv(dg) @ de
        rt.append(np.linalg.norm(e[:3, 3]))
        c = np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1)
        rr.append(np.degrees(np.arccos(c)))
        dist += np.linalg.norm(dg[:3, 3])
    return {
        "ape_rmse_m": float(ape),
        "ape_percent_of_distance": float(100 * ape / dist) if dist > 0 else None,
        "distance_m": float(dist),
        "rpe_translation_m": {"median": float(np.median(rt)), "mean": float(np.mean(rt))},
        "rpe_rotation_deg": {"median": float(np.median(rr)), "mean": float(np.mean(rr))},
    }


def run_kiss(args):
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    cfg = KISSConfig()
    cfg.data.deskew = False
    cfg.data.max_range = args.max_range
    cfg.data.min_range = 0.0
    cfg.mapping.voxel_size = args.voxel
    velo = os.path.join(args.seq, "velodyne")
    files = sorted(glob.glob(os.path.join(velo if os.path.isdir(velo) else args.seq, "*.bin")))
    if args.frames:
        files = files[: args.frames]
    clouds = [np.fromfile(f, dtype=np.float32).reshape(-1, 4)[:, :3].astype(np.float64) for f in files]
    odo = KissICP(cfg)
    poses = []
    t0 = time.perf_counter()
    for c in clouds:
        odo.register_frame(c, np.array([]))
        poses.append(odo.last_pose.copy())
    secs = time.perf_counter() - t0
    out = {"tool": "kiss-icp 1.3.0", "frames": len(poses), "seconds": secs, "fps": len(poses) / secs}
    gt_path = os.path.join(args.seq, "poses.txt")
    if os.path.exists(gt_path):
        gt = read_poses(gt_path)[: len(poses)]
        out.update(errors(poses, gt))
    if args.out:
        with open(args.out, "w") as f:
            for p in poses:
                f.write(" ".join(f"{v:.12e}" for v in p[:3, :].reshape(-1)) + "\n")
    print(json.dumps(out, indent=1))


def random_pose(rng, scale):
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(rng.normal(0, 0.05, 3)).as_matrix()
    m[:3, 3] = rng.normal(0, scale, 3)
    return m


def evo_fixture(_args):
    from evo.core import metrics
    from evo.core.trajectory import Plane, PosePath3D

    rng = np.random.default_rng(20)
    # A reference drive (1 m per step with a turn) and an estimate with its own drift.
    ref, est = [np.eye(4)], [np.eye(4)]
    for _ in range(12):
        step = random_pose(rng, 0.1)
        step[0, 3] += 1.0
        ref.append(ref[-1] @ step)
        est.append(est[-1] @ step @ random_pose(rng, 0.05))
    t_ref, t_est = PosePath3D(poses_se3=ref), PosePath3D(poses_se3=est)
    ape3 = metrics.APE(metrics.PoseRelation.translation_part)
    ape3.process_data((t_ref, t_est))
    rpe_t = metrics.RPE(metrics.PoseRelation.translation_part, 1.0, metrics.Unit.frames, all_pairs=False)
    rpe_t.process_data((t_ref, t_est))
    rpe_r = metrics.RPE(metrics.PoseRelation.rotation_angle_deg, 1.0, metrics.Unit.frames, all_pairs=False)
    rpe_r.process_data((t_ref, t_est))
    # project() changes the poses in place: project copies.
    p_ref = PosePath3D(poses_se3=[m.copy() for m in ref])
    p_est = PosePath3D(poses_se3=[m.copy() for m in est])
    p_ref.project(Plane.XY)
    p_est.project(Plane.XY)
    ape_xy = metrics.APE(metrics.PoseRelation.translation_part)
    ape_xy.process_data((p_ref, p_est))
    row = lambda m: [float(v) for v in m[:3, :].reshape(-1)]
    doc = {
        "generator": "tools/reference/odometry_ref.py evo-fixture (evo 1.38.0, numpy seed 20)",
        "reference": [row(m) for m in ref],
        "estimate": [row(m) for m in est],
        "ape_xy_squared": [float(e) ** 2 for e in ape_xy.error],
        "ape_rmse_m": float(ape3.get_statistic(metrics.StatisticsType.rmse)),
        "rpe_translation_m": {
            "median": float(rpe_t.get_statistic(metrics.StatisticsType.median)),
            "mean": float(rpe_t.get_statistic(metrics.StatisticsType.mean)),
        },
        "rpe_rotation_deg": {
            "median": float(rpe_r.get_statistic(metrics.StatisticsType.median)),
            "mean": float(rpe_r.get_statistic(metrics.StatisticsType.mean)),
        },
    }
    with open(FIXTURE, "w") as f:
        # One key per line, each pose on one line.
        f.write("{\n")
        items = list(doc.items())
        for i, (k, v) in enumerate(items):
            if k in ("reference", "estimate"):
                body = "[\n" + ",\n".join("  " + json.dumps(r) for r in v) + "\n ]"
            else:
                body = json.dumps(v)
            f.write(f" {json.dumps(k)}: {body}" + (",\n" if i + 1 < len(items) else "\n"))
        f.write("}\n")
    print("wrote", FIXTURE)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    k = sub.add_parser("kiss")
    k.add_argument("seq")
    k.add_argument("--voxel", type=float, default=0.85)
    k.add_argument("--max-range", type=float, default=85.0)
    k.add_argument("--frames", type=int, default=0)
    k.add_argument("--out")
    k.set_defaults(fn=run_kiss)
    e = sub.add_parser("evo-fixture")
    e.set_defaults(fn=evo_fixture)
    args = ap.parse_args()
    args.fn(args)


if __name__ == "__main__":
    main()
