"""Reload every golden from tests/golden/ the way a consumer would and recheck it.

    /work/venv/bin/python -m tools.reference.verify_goldens

Net cases: weights rebuilt from the file plus metadata `generated` (gen_weights),
loaded strictly, run in float32; rv / mask_logits compared with the io file and
metrics recomputed. Ops cases: recomputed from their inputs. Exit 1 on mismatch.
"""

from __future__ import annotations

import glob
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F
from safetensors import safe_open
from safetensors.torch import load_file

HERE = os.path.dirname(os.path.abspath(__file__))
from . import atppnet_ref as ar
from . import metrics_ref

ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
G = os.path.join(ROOT, "tests", "golden")


def _meta(path):
    with safe_open(path, "pt") as f:
        return f.metadata() or {}


def _ints(s):
    return tuple(int(v) for v in s.split(","))


def check_ops():
    worst = 0.0
    for path in sorted(glob.glob(os.path.join(G, "ops", "*.safetensors"))):
        name = os.path.basename(path)[: -len(".safetensors")]
        t, m = load_file(path), _meta(path)
        if name.startswith("conv2d_"):
            x = t.get("x")
            if x is None:  # two sources, b through ReLU6 where the metadata says so
                xb = F.relu6(t["xb"]) if m.get("relu6_b") == "true" else t["xb"]
                x = torch.cat([t["xa"], xb], 1)
            y = ar.conv2d_ref(x, t["weight"], t.get("bias"), _ints(m["stride"]),
                              _ints(m["padding"]), _ints(m["dilation"]), m["circular"] == "true")
            if m["act"] == "leaky_relu":
                y = ar.lrelu(y)
            err = (y - t["y"]).abs().max().item()
        elif name.startswith("convt2d_"):
            y = F.conv_transpose2d(t["x"], t["weight"], t.get("bias"), stride=_ints(m["stride"]))
            err = (y - t["y"]).abs().max().item()
        elif name.startswith("convt3d_"):
            err = (F.conv_transpose3d(t["x"], t["weight"], stride=_ints(m["stride"])) - t["y"]).abs().max().item()
        elif name.startswith("conv3d_"):
            y = ar.conv3d_ref(t["x"], t["weight"], None, _ints(m["stride"]), _ints(m["padding"]),
                              m["circular"] == "true")
            err = (y - t["y"]).abs().max().item()
        elif name.startswith("lstm_"):
            cx, c = t["x"].shape[1], t["h"].shape[1]
            cell = ar.ConvLSTMCell(cx, c)
            cell.load_state_dict({"conv.weight": t["weight"], "conv.bias": t["bias"]})
            with torch.no_grad():
                h, cc = cell(F.relu6(t["x"]), t["h"], t["c"])
            err = max((h - t["h_out"]).abs().max().item(), (cc - t["c_out"]).abs().max().item())
        elif name.startswith("attention_"):
            blk = ar.AttentionBlock(t["g"].shape[1], None)
            blk.load_state_dict({k: v for k, v in t.items() if k not in ("l", "g", "context")})
            with torch.no_grad():
                err = (blk(t["l"], t["g"]) - t["context"]).abs().max().item()
        elif name.startswith("view3d_"):
            e = t["e"]
            b, mm, c, h, w = e.shape
            v = e.reshape(b, c, mm, h, w)
            v = F.conv3d(F.conv3d(v, t["in_w"], t["in_b"]), t["out_w"], t["out_b"])
            err = (v.reshape(b * mm, c, h, w) - t["t3"]).abs().max().item()
        else:
            print("unknown op case", name)
            return False
        print(f"ops/{name:22s} max abs err {err:.3g}")
        worst = max(worst, err)
    return worst <= 1e-5


def check_net():
    ok = True
    for wpath in sorted(glob.glob(os.path.join(G, "net", "*.weights.safetensors"))):
        name = os.path.basename(wpath)[: -len(".weights.safetensors")]
        iopath = os.path.join(G, "net", f"{name}.io.safetensors")
        io = load_file(iopath)
        net, cfg = ar.load_safetensors_model(wpath)
        with torch.no_grad():
            rv, ml = net(io["past"])
        erv = (rv - io["rv"]).abs().max().item()
        eml = (ml - io["mask_logits"]).abs().max().item()
        met = metrics_ref.metrics(rv, ml, io["future"], cfg)
        rel = max(float(np.max(np.abs(v - io[k].double().numpy()) /
                               np.maximum(np.abs(io[k].double().numpy()), 1e-12)))
                  for k, v in met.items())
        floor = _meta(iopath).get("fp64_max_abs_rv")
        print(f"net/{name:16s} rv err {erv:.3g} m, mask err {eml:.3g}, metric rel err {rel:.3g} "
              f"(fp64 floor {floor} m)")
        ok &= erv <= 1e-4 and eml <= 1e-4 and rel <= 1e-5
    return ok


def main():
    torch.set_num_threads(1)
    ok = check_net() & check_ops()
    print("OK" if ok else "MISMATCH")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
