#!/usr/bin/env python3
"""Compares two stats_<time>.yml files (the authors' test.py and `atppnet eval
--stats-dir`, or two runs of their test.py): the same four keys, the same shapes, every
number within --rtol relative (default 1e-4: engine forward vs their forward; 1e-6 for
two Chamfer modules on the same forward). Prints the largest relative difference and
where it is.

    python -m tools.reference.compare_stats THEIRS.yml OURS.yml [--rtol 1e-6]
"""
import argparse
import math

import yaml

ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("a")
ap.add_argument("b")
ap.add_argument("--rtol", type=float, default=1e-4)
args = ap.parse_args()
a = yaml.safe_load(open(args.a))
b = yaml.safe_load(open(args.b))
keys = ["chamfer_distances", "mean", "quantile", "std"]
assert sorted(a) == keys, sorted(a)
assert sorted(b) == keys, sorted(b)
worst, where, equal, total = 0.0, "-", 0, 0


def walk(x, y, path):
    global worst, where, equal, total
    if isinstance(x, list):
        assert isinstance(y, list) and len(x) == len(y), (path, len(x), len(y))
        for i, (u, v) in enumerate(zip(x, y)):
            walk(u, v, f"{path}[{i}]")
        return
    total += 1
    if (math.isnan(x) and math.isnan(y)) or x == y:
        equal += 1
        return
    r = abs(x - y) / max(abs(x), abs(y), 1e-30)
    if r > worst:
        worst, where = r, f"{path}: {x!r} vs {y!r}"
    assert r < args.rtol, (path, x, y, r)


for k in keys:
    walk(a[k], b[k], k)
print(f"same keys and shapes; max relative difference {worst:.3g} ({where}) over",
      sum(len(r) for r in a["chamfer_distances"]), f"per-sample CDs; {equal} of {total} numbers equal;"
      f" all within {args.rtol:g}")
