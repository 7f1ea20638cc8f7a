"""Speed of the Python package, printed (README "In Python" quotes a run).

    python python/bench/bench.py [--cli target/release/atppnet] [--points 120000]
        [--rounds 3] [--iters 3] [--sizes 16x512 64x2048] [--skip-chamfer] [--skip-session]

1. chamfer_distance on two consecutive simulated KITTI-size scans (HDL-64, `atppnet
   simulate`), cut to --points each, against scipy.spatial.cKDTree (a tree on each
   cloud, both directions, build included; workers=1 and all cores) and chunked
   torch.cdist on the CPU (4096-row chunks, both directions), where those are installed.
2. Session.predict against the Rust Session (`atppnet bench --json`, which times
   Session::predict_timed in the same way) at the same size, weights, adapter and
   forms, in interleaved rounds: the overhead of the binding (argument conversion,
   result arrays) is the ratio of the medians minus 1; on a loaded machine that ratio
   carries the noise between rounds, so the binding's own work (conversion and result
   arrays) is also timed alone and printed as a share of the Rust median.

Build the package with the release profile (`pip install ./python`) and the CLI with
`cargo build --release` before measuring; state the machine load (`uptime`).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import atppnet_wgpu as aw

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
WEIGHTS = os.path.join(ROOT, "weights", "atppnet_sim_16x512.safetensors")


def median_time(fn, reps):
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def scan_pair(cli, n):
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([cli, "simulate", "--out", d, "--seed", "9100", "--frames", "2"], check=True,
                       capture_output=True)
        scans = sorted(glob.glob(os.path.join(d, "velodyne", "*.bin")))
        a, b = (np.fromfile(p, np.float32).reshape(-1, 4)[:, :3] for p in scans)
    r = np.random.default_rng(0)
    pick = lambda c: c[np.sort(r.choice(len(c), min(n, len(c)), replace=False))]  # noqa: E731
    return pick(a), pick(b)


def bench_chamfer(cli, n, reps):
    a, b = scan_pair(cli, n)
    print(f"chamfer: two consecutive simulated HDL-64 scans, {len(a)} and {len(b)} points")
    aw.chamfer_distance(a, b)  # pipelines compiled, context open
    cd = aw.chamfer_distance(a, b)
    t = median_time(lambda: aw.chamfer_distance(a, b), reps)
    print(f"  atppnet_wgpu.chamfer_distance   {t * 1e3:9.1f} ms  CD {cd:.6f} m^2  ({aw.Context().name})")
    try:
        from scipy.spatial import cKDTree
    except ImportError:
        print("  scipy not installed: no cKDTree row")
    else:
        def kd(workers):
            da, _ = cKDTree(b).query(a, workers=workers)
            db, _ = cKDTree(a).query(b, workers=workers)
            return np.mean(da.astype(np.float64) ** 2) + np.mean(db.astype(np.float64) ** 2)
        ref = kd(1)
        for w in (1, -1):
            t = median_time(lambda: kd(w), reps)
            print(f"  scipy cKDTree (workers={w:2d})     {t * 1e3:9.1f} ms  CD {ref:.6f} (rel. diff {abs(cd - ref) / ref:.1e})")
    try:
        import torch
    except ImportError:
        print("  torch not installed: no torch.cdist row")
        return
    ta, tb = torch.from_numpy(a), torch.from_numpy(b)

    def cdist():
        def near(q, t):
            return torch.cat([torch.cdist(q[i:i + 4096], t).min(1).values ** 2
                              for i in range(0, len(q), 4096)])
        return (near(ta, tb).double().mean() + near(tb, ta).double().mean()).item()
    t = time.perf_counter()
    cd_torch = cdist()  # one run: minutes on a 2-core CPU (1.4e10 pairs)
    tc = time.perf_counter() - t
    print(f"  torch.cdist, 4096-row chunks     {tc * 1e3:9.1f} ms  CD {cd_torch:.6f} "
          f"(rel. diff {abs(cd - cd_torch) / cd_torch:.1e}; torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads, one run)")


def bench_frames(frames, h, w):
    """The very input `atppnet bench` times (`random_frames` in src/cli/bench.rs: SplitMix64
    from seed 1; 10% no-return pixels at -1, the rest 2..60 m, in float32 arithmetic), so
    both sides run the same values (a CPU adapter's time can depend on them: denormals)."""
    k = np.arange(1, frames * h * w + 1, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = np.uint64(1) + k * np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    r = z ^ (z >> np.uint64(31))
    v = np.float32(2.0) + (r >> np.uint64(40)).astype(np.float32) / np.float32(1 << 24) * np.float32(58.0)
    return np.where(r % np.uint64(10) == 0, np.float32(-1.0), v).astype(np.float32)


def rust_forward_ms(cli, h, w, iters):
    out = subprocess.run([cli, "bench", "--preset", "kitti", "--height", str(h), "--width", str(w),
                          "--weights", WEIGHTS, "--iters", str(iters), "--json"],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)["latency_ms"]["all"]


def bench_session(cli, sizes, rounds, iters):
    model = aw.Model.load(WEIGHTS)
    for h, w in sizes:
        s = aw.Session(model, 1, h, w)
        past = bench_frames(model.n_past, h, w).reshape(1, model.n_past, 1, h, w)
        s.predict(past)  # warm-up, as `atppnet bench` (--warmup 1)
        py, rs, per_round = [], [], []
        for _ in range(rounds):
            for _ in range(iters):
                t = time.perf_counter()
                s.predict(past)
                py.append((time.perf_counter() - t) * 1e3)
            rs.extend(rust_forward_ms(cli, h, w, iters))
            per_round.append(f"{statistics.median(py[-iters:]):.0f}/{statistics.median(rs[-iters:]):.0f}")
        mp, mr = statistics.median(py), statistics.median(rs)
        print(f"Session.predict {h}x{w} b1 ({s.adapter}): Python median {mp:.1f} ms, "
              f"Rust Session median {mr:.1f} ms ({len(py)} forwards each, {rounds} interleaved rounds), "
              f"overhead {100 * (mp / mr - 1):+.2f}% (of the minima {100 * (min(py) / min(rs) - 1):+.2f}%); per round Python/Rust ms: {' '.join(per_round)}")
        conv = binding_work_ms(s, past, model)
        print(f"  the binding's own work per call, load-independent: {conv:.2f} ms "
              f"= {100 * conv / mr:.3f}% of the Rust median")
        s.close()


def binding_work_ms(s, past, model):
    """What predict does beyond the Rust Session, timed alone: the input's conversion
    (a call refused right after it: the same element count with H and W swapped) plus
    the two result arrays (an upper bound: copying them; the binding wraps its vectors)."""
    swapped = np.ascontiguousarray(np.swapaxes(past, 3, 4))

    def refused():
        try:
            s.predict(swapped)
        except ValueError:
            return
        raise AssertionError("the swapped input was accepted")
    n = model.n_future
    rv = np.zeros((past.shape[0], n, past.shape[3], past.shape[4]), np.float32)
    return 1e3 * (median_time(refused, 21) + 2 * median_time(lambda: rv.copy(), 21))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cli", default=os.path.join(ROOT, "target", "release", "atppnet"))
    ap.add_argument("--points", type=int, default=120_000)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--iters", type=int, default=3)
    ap.add_argument("--sizes", nargs="*", default=["16x512", "64x2048"])
    ap.add_argument("--skip-chamfer", action="store_true")
    ap.add_argument("--skip-session", action="store_true")
    a = ap.parse_args()
    print("load:", os.getloadavg(), "cores:", os.cpu_count())
    if not a.skip_chamfer:
        bench_chamfer(a.cli, a.points, a.reps)
    if not a.skip_session:
        sizes = [tuple(int(x) for x in s.split("x")) for s in a.sizes]
        bench_session(a.cli, sizes, a.rounds, a.iters)
    print("load at the end:", os.getloadavg())
    return 0


if __name__ == "__main__":
    sys.exit(main())
