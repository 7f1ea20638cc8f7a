#!/usr/bin/env python3
"""Compares two stats_<time>.yml files (the authors' test.py and `atppnet eval
--stats-dir`): the same four keys, the same shapes, every number within 1e-4 relative.
Prints the largest relative difference.

    python -m tools.reference.compare_stats THEIRS.yml OURS.yml
"""
import sys, yaml, math
a = yaml.safe_load(open(sys.argv[1])); b = yaml.safe_load(open(sys.argv[2]))
keys = ["chamfer_distances", "mean", "quantile", "std"]
assert sorted(k for k in a) == keys, sorted(a)
worst = 0.0
def walk(x, y, path):
    global worst
    if isinstance(x, list):
        assert isinstance(y, list) and len(x) == len(y), (path, len(x), len(y))
        for i, (u, v) in enumerate(zip(x, y)):
            walk(u, v, f"{path}[{i}]")
    else:
        if math.isnan(x) and math.isnan(y):
            return
        r = abs(x - y) / max(abs(x), abs(y), 1e-30)
        worst = max(worst, r)
        assert r < 1e-4, (path, x, y, r)
for k in keys:
    walk(a[k], b[k], k)
print(f"same keys and shapes; max relative difference {worst:.3g} over", sum(len(r) for r in a["chamfer_distances"]), "per-sample CDs")
