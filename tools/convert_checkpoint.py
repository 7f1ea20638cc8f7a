#!/usr/bin/env python3
"""Convert an ATPPNet Lightning checkpoint to safetensors for the engine.

    python tools/convert_checkpoint.py model.ckpt -o model.safetensors \
        [--hparams hparams.yaml] [--dtype f32|f16|bf16] [--check] [--trust-pickle]
    python -m tools.convert_checkpoint ...          (the same, as a module)

The converter is the Python package's (`python/atppnet_wgpu/_convert.py`, installed as
`atppnet-convert`); this file runs it from a checkout without installing anything but
torch and PyYAML, and makes --check load the result strictly into this repository's
PyTorch reference (tools/reference/atppnet_ref.ATPPNet) and run one small forward.
Both files are loaded by path, so neither the package's compiled half nor `tools` on
sys.path is needed.
"""

from __future__ import annotations

import importlib.util
import os
import sys

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load(rel, name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(_ROOT, rel))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_conv = _load("python/atppnet_wgpu/_convert.py", "atppnet_wgpu_convert")
convert, load_checkpoint, find_config = _conv.convert, _conv.load_checkpoint, _conv.find_config


def check(out):
    import torch

    ar = _load("tools/reference/atppnet_ref.py", "atppnet_ref")
    net, cfg = ar.load_safetensors_model(out)
    m = cfg["MODEL"]
    depth = len(m["CHANNELS"]) - 1
    h, w = 2 ** depth, 4 ** depth
    if len(m["3D_CHANNELS"]) > 1:
        h, w = h * 2 ** (len(m["3D_CHANNELS"]) - 1), w * 4 ** (len(m["3D_CHANNELS"]) - 1)
    past = torch.rand(1, m["N_PAST_STEPS"], 1, h, w) * 30.0
    with torch.no_grad():
        rv, ml = net(past)
    print(f"check: strict load OK, forward {tuple(past.shape)} -> rv {tuple(rv.shape)} "
          f"({rv.min().item():.2f}..{rv.max().item():.2f} m)")


def main(argv=None):
    return _conv.main(argv, check=check)


if __name__ == "__main__":
    sys.exit(main())
