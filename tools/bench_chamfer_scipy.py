#!/usr/bin/env python3
"""Time scipy's cKDTree Chamfer distance (build + query both ways) on the clouds that
`cargo bench --bench chamfer` writes to target/chamfer_bench/{a,b}.bin (KITTI .bin).

Usage: python -m tools.bench_chamfer_scipy [DIR] [--workers N]
Prints the median of 5 runs after one warm-up, for workers=1 (scipy's default) and,
with --workers, for that many threads as well (-1: all cores).
"""
import argparse
import os
import time

import numpy as np
from scipy.spatial import cKDTree


def load(path):
    return np.fromfile(path, dtype=np.float32).reshape(-1, 4)[:, :3]


def chamfer(a, b, workers):
    da, _ = cKDTree(b).query(a, k=1, workers=workers)
    db, _ = cKDTree(a).query(b, k=1, workers=workers)
    return float(np.mean(da**2) + np.mean(db**2))


def bench(a, b, workers, runs=5):
    cd = chamfer(a, b, workers)
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        chamfer(a, b, workers)
        times.append(time.perf_counter() - t)
    times.sort()
    return cd, times[len(times) // 2], times[0]


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("dir", nargs="?", default=os.path.join(here, "..", "target", "chamfer_bench"))
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    a = load(os.path.join(args.dir, "a.bin")).astype(np.float64)
    b = load(os.path.join(args.dir, "b.bin")).astype(np.float64)
    for w in [1] + ([args.workers] if args.workers not in (None, 1) else []):
        cd, med, best = bench(a, b, w)
        print(f"scipy cKDTree {len(a)} x {len(b)} workers={w}: median {med:.4f} s, min {best:.4f} s, CD = {cd:.6f} m^2")


if __name__ == "__main__":
    main()
