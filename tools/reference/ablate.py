"""Break one semantic rule at a time and report how far rv moves.

    /work/venv/bin/python -m tools.reference.ablate [--case kitti_16x128] [--write]

Runs the golden case's weights and input through atppnet_ref with each
ablation of atppnet_ref.ABLATIONS and compares with the golden rv (metres) and
mask logits. --write saves the table into tests/golden/ABLATIONS.md. Also
runs the shared golden (authors' code) when it is present.
"""

from __future__ import annotations

import argparse
import os
import sys

import torch
from safetensors.torch import load_file

HERE = os.path.dirname(os.path.abspath(__file__))
from . import atppnet_ref as ar

ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
SHARED = os.environ.get("ATPPNET_SHARED_GOLDEN", "/work/shared/reference/golden")

DESCR = {
    "zero_pad": "circular width padding -> zero padding",
    "no_relu6_in": "no ReLU6 on Conv-LSTM cell inputs",
    "no_dilation": "spatial-gate 3x3 conv without dilation (dil 1, pad 1)",
    "permute3d": "3D branch: permute instead of memory view",
    "skip_norm": "shared time-axis BatchNorm3d `norm` skipped",
    "swap_concat": "decoder input concat(g, ctx) instead of concat(ctx, g)",
    "no_chan_in": "channel gate without its normalisation across channels",
}


def run(wpath, iopath):
    io = load_file(iopath)
    rows = []
    for abl in (None,) + ar.ABLATIONS:
        net, _ = ar.load_safetensors_model(wpath, ablate=abl)
        with torch.no_grad():
            rv, ml = net(io["past"])
        d = (rv - io["rv"]).abs()
        dm = (ml - io["mask_logits"]).abs()
        rows.append((abl or "(none)", d.max().item(), d.mean().item(), dm.max().item(),
                     dm.mean().item()))
    return rows


def table(rows):
    out = ["| ablation | what is broken | rv max abs (m) | rv mean abs (m) | mask logit max abs | mask logit mean abs |",
           "|---|---|---:|---:|---:|---:|"]
    for name, a, b, c, d in rows:
        out.append(f"| `{name}` | {DESCR.get(name, 'reference as specified')} | {a:.4g} | {b:.4g} | {c:.4g} | {d:.4g} |")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="kitti_16x128")
    ap.add_argument("--write", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(1)
    net_dir = os.path.join(ROOT, "tests", "golden", "net")
    rows = run(os.path.join(net_dir, f"{a.case}.weights.safetensors"),
               os.path.join(net_dir, f"{a.case}.io.safetensors"))
    t1 = table(rows)
    print(f"case {a.case}\n{t1}")
    t2 = None
    sw = os.path.join(SHARED, "kitti_full.weights.safetensors")
    if os.path.exists(sw):
        t2 = table(run(sw, os.path.join(SHARED, "kitti_full_16x128_b1.io.safetensors")))
        print(f"\nshared golden (authors' code)\n{t2}")
    if a.write:
        weak = [r[0] for r in rows[1:] if r[1] <= 0.05]
        text = [
            "# Ablations: how far one broken rule moves the outputs",
            "",
            "Made by `/work/venv/bin/python -m tools.reference.ablate --write`: the reference",
            "(`tools/reference/atppnet_ref.py`) with exactly one semantic rule of ATPPNET_SPEC.md",
            "broken, compared with the golden outputs (float32, eval mode). A correct engine must",
            "stay within the fp64-vs-fp32 floor (see README.md); each row shows the error an",
            "engine with that one bug would show.",
            "",
            f"## `tests/golden/net/{a.case}` (these golden weights)",
            "",
            t1,
            "",
            "Every ablation moves rv far beyond 0.05 m max." if not weak
            else f"Ablations at or below 0.05 m max: {', '.join(weak)}.",
        ]
        if t2:
            text += ["", "## The shared golden `kitti_full` (authors' code, 16x128, for comparison)", "", t2]
        with open(os.path.join(ROOT, "tests", "golden", "ABLATIONS.md"), "w") as f:
            f.write("\n".join(text) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
