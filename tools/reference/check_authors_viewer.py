#!/usr/bin/env python3
"""Reads what `atppnet eval --save DIR` wrote with the authors' own viewer loader
(atppnet/utils/visualization.py of their repository, checked out at AUTHORS: first_file,
last_file, Visualization.get_gt_and_predictions with real Open3D) for every predicted
frame and step 1..5; each cloud must load with points. Needs `pip install open3d-cpu`.

    PYTHONPATH=AUTHORS:. python -m tools.reference.check_authors_viewer DIR

AUTHORS (their checkout, e.g. /work/atppnet-ref) comes through PYTHONPATH, not sys.path
edits, like every tool of this package.
"""
import os
import sys

from atppnet.utils.visualization import Visualization, first_file, last_file

path = os.path.join(sys.argv[1], "point_clouds")
n = 0
for seq in sorted(os.listdir(path)):
    gt = os.path.join(path, seq, "gt/")
    start, end = first_file(gt), last_file(gt)
    for frame in sorted(int(f) for f in os.listdir(os.path.join(path, seq, "pred"))):
        for step in range(1, 6):
            g, p = Visualization.get_gt_and_predictions(None, path, seq, frame, step)
            assert len(g.points) > 0 and len(p.points) > 0, (seq, frame, step)
            n += 1
    print(f"sequence {seq}: gt frames {start}..{end}, {n} (frame, step) pairs read so far")
print("OK", n)
