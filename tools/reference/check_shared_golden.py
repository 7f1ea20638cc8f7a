"""Check this reference against the golden made with the authors' own code.

    /work/venv/bin/python -m tools.reference.check_shared_golden [--dir DIR]

Loads kitti_full.weights.safetensors (+ metadata config) strictly into
atppnet_ref.ATPPNet, runs kitti_full_16x128_b1.io.safetensors' `past` in
float32 and float64, and prints max/mean abs errors of rv and mask_logits and
the relative errors of the metrics (from metrics_ref) against the stored ones.
Exit status 1 when rv differs by more than --tol-rv metres (fp32).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
import torch
from safetensors.torch import load_file

from . import metrics_ref
from .atppnet_ref import load_safetensors_model

DEFAULT_DIR = os.environ.get("ATPPNET_SHARED_GOLDEN", "/work/shared/reference/golden")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", default=DEFAULT_DIR)
    ap.add_argument("--tol-rv", type=float, default=0.02)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    wpath = os.path.join(a.dir, "kitti_full.weights.safetensors")
    iopath = os.path.join(a.dir, "kitti_full_16x128_b1.io.safetensors")
    io = load_file(iopath)
    ok = True
    for dtype in (torch.float32, torch.float64):
        net, cfg = load_safetensors_model(wpath, dtype=dtype)
        with torch.no_grad():
            rv, ml = net(io["past"].to(dtype))
        rv, ml = rv.float(), ml.float()
        erv = (rv - io["rv"]).abs()
        eml = (ml - io["mask_logits"]).abs()
        name = str(dtype).replace("torch.", "")
        print(f"[{name}] rv          max abs {erv.max().item():.6g} m   mean abs {erv.mean().item():.6g} m"
              f"   (rv range {io['rv'].min().item():.3f}..{io['rv'].max().item():.3f}, std {io['rv'].std().item():.3f})")
        print(f"[{name}] mask_logits max abs {eml.max().item():.6g}     mean abs {eml.mean().item():.6g}"
              f"   (logit std {io['mask_logits'].std().item():.3f})")
        met = metrics_ref.metrics(rv, ml, io["future"], cfg)
        for k, v in met.items():
            ref = io[k].double().numpy()
            rel = np.abs(v - ref) / np.maximum(np.abs(ref), 1e-12)
            print(f"[{name}] {k:18s} ours {np.array2string(v, precision=6)}  golden "
                  f"{np.array2string(ref, precision=6)}  max rel err {rel.max():.3g}")
        if dtype == torch.float32 and erv.max().item() > a.tol_rv:
            ok = False
    print("OK" if ok else "MISMATCH")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
