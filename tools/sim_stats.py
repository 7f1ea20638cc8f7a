"""Range-image statistics of simulated (or any KITTI-layout) sequences, as weights/README.md
states them: each scan projected with the reference projection (`metrics_ref.project_scan`,
64 x 2048, FOV +3 / -25 deg, range < 85 m), then over valid pixels the mean and std of
(range, x, y, z), the valid-pixel fraction, and per-row valid fraction and mean range.

    python -m tools.sim_stats SEQ_DIR [SEQ_DIR ...] [--frames 10] [--json]
"""

import argparse
import json
import pathlib

import numpy as np

from tools.reference.metrics_ref import load_kitti_bin, project_scan

CFG = {"HEIGHT": 64, "WIDTH": 2048, "FOV_UP": 3.0, "FOV_DOWN": -25.0, "MAX_RANGE": 85.0}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="+", type=pathlib.Path)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    vals, valid, rows_valid, rows_range, pts = [], [], [], [], []
    for d in args.dirs:
        for f in sorted((d / "velodyne").glob("*.bin"))[: args.frames]:
            scan = load_kitti_bin(f)
            pts.append(len(scan))
            img = project_scan(scan, CFG)
            ok = img[0] > 0
            valid.append(ok.mean())
            vals.append(img[:, ok].T)
            rows_valid.append(ok.mean(axis=1))
            r = np.where(ok, img[0], np.nan)
            rows_range.append(np.nanmean(np.where(ok.any(axis=1)[:, None], r, 0.0), axis=1))
    v = np.concatenate(vals)
    out = {
        "scans": len(valid),
        "points_per_scan": float(np.mean(pts)),
        "valid_fraction": float(np.mean(valid)),
        "mean": [round(float(x), 3) for x in v.mean(axis=0)],
        "std": [round(float(x), 3) for x in v.std(axis=0)],
        "row_valid_fraction": [round(float(x), 3) for x in np.mean(rows_valid, axis=0)],
        "row_mean_range": [round(float(x), 2) for x in np.nanmean(rows_range, axis=0)],
    }
    if args.json:
        print(json.dumps(out))
    else:
        for k, x in out.items():
            print(f"{k}: {x}")


if __name__ == "__main__":
    main()
