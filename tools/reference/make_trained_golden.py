"""The golden of the shipped trained weights, in fp64 (issue 11's f16 tolerance).

    /work/venv/bin/python -m tools.reference.make_trained_golden

Random-weight goldens (make_goldens.py) are calibrated so their outputs span the whole
range, which makes them hypersensitive to rounding: a relative error of 6e-8 (fp32)
already moves rv by 8e-4 m, so f16's 2.4e-4 moves it by ~0.1 m, whatever the kernels
do. A trained network is far better conditioned, and it is what users run: this case
runs the shipped demo weights (weights/atppnet_sim_16x512.safetensors, trained on
simulated drives) on two scenes of scene.py (numpy, not the engine's simulator) and
writes tests/golden/net/demo_trained.io.safetensors: `past` [2, M, 4, H, W], the fp64
forward's `rv` and `mask_logits` (stored as f32) and, in the metadata, how far the
fp32 forward lies from it (`fp32_*`).
"""

from __future__ import annotations

import os

import numpy as np
import torch

from . import atppnet_ref as ar
from . import scene
from .st_io import save

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
WEIGHTS = os.path.join(ROOT, "weights", "atppnet_sim_16x512.safetensors")
OUT = os.path.join(ROOT, "tests", "golden", "net", "demo_trained.io.safetensors")


def main():
    net64, cfg = ar.load_safetensors_model(WEIGHTS, dtype=torch.float64)
    net32, _ = ar.load_safetensors_model(WEIGHTS, dtype=torch.float32)
    m = cfg["MODEL"]
    past = []
    for b, seed in enumerate((7101, 7102)):
        p, _ = scene.sequence(cfg["DATA_CONFIG"], m["N_PAST_STEPS"], m["N_FUTURE_STEPS"],
                              seed, ego_speed=1.0 + 0.4 * b)
        past.append(p)
    past = torch.from_numpy(np.stack(past))
    with torch.no_grad():
        rv64, ml64 = net64(past.double())
        rv32, ml32 = net32(past)
    meta = {
        "case": "demo_trained",
        "weights": "weights/atppnet_sim_16x512.safetensors",
        "scene_seeds": "7101,7102",
        "fp32_max_abs_rv": f"{(rv32.double() - rv64).abs().max().item():.6g}",
        "fp32_mean_abs_rv": f"{(rv32.double() - rv64).abs().mean().item():.6g}",
        "fp32_max_abs_mask_logits": f"{(ml32.double() - ml64).abs().max().item():.6g}",
        "valid_fraction": f"{(ml64 >= 0).double().mean().item():.4f}",
        "torch": torch.__version__,
    }
    save({"past": past, "rv": rv64.float(), "mask_logits": ml64.float()}, OUT, meta)
    print(OUT, meta)


if __name__ == "__main__":
    main()
