#!/usr/bin/env python3
"""Golden for the stats file: the reference's on_test_epoch_end computation and dump
(torch.mean / torch.std / torch.quantile over dim 1 of a [steps, samples] tensor, then
yaml.dump(..., default_flow_style=False)), on fixed per-sample Chamfer distances.

The reference keeps the distances in a float32 tensor; here they are float64 so the
golden checks the formulas (Bessel's correction, linear quantiles) and the layout to
1e-12, not float32 rounding. Writes tests/golden/stats/{many,one}.yml (deterministic).

    /work/venv/bin/python -m tools.reference.make_stats_golden
"""
import os

import torch
import yaml

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests", "golden", "stats")


def stats(cd):
    # As the reference's BasePredictionModel.on_test_epoch_end, dtype aside.
    t = torch.tensor(cd, dtype=torch.float64)
    mean = torch.mean(t, dim=1)
    std = torch.std(t, dim=1)
    q = torch.tensor([0.25, 0.5, 0.75], dtype=torch.float64)
    quantile = torch.quantile(t, q, dim=1)
    return {
        "mean": mean.tolist(),
        "std": std.tolist(),
        "quantile": quantile.tolist(),
        "chamfer_distances": [t[s, :].tolist() for s in range(t.shape[0])],
    }


def main():
    os.makedirs(OUT, exist_ok=True)
    g = torch.Generator().manual_seed(13)
    # 3 steps x 7 samples: values from 1e-5 (exponent form in YAML) to 1e3, two equal.
    cd = (torch.rand(3, 7, generator=g, dtype=torch.float64) * 4 - 2).exp().mul(10).tolist()
    cd[0][0] = 1.25e-05
    cd[1][3] = 1234.5
    cd[2][5] = cd[2][6]
    for name, data in [("many", cd), ("one", [[0.5], [0.75]])]:
        with open(os.path.join(OUT, name + ".yml"), "w") as f:
            yaml.dump(stats(data), f, default_flow_style=False)
    print("wrote", sorted(os.listdir(OUT)), "to", os.path.normpath(OUT))


if __name__ == "__main__":
    main()
