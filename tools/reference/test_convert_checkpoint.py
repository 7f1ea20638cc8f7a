"""Self-test of tools/convert_checkpoint.py on fake Lightning checkpoints.

    /work/venv/bin/python -m tools.reference.test_convert_checkpoint

Builds the golden m3 model, saves Lightning-style .ckpt files (with and without
a `model.` prefix, config in `hyper_parameters` or in a separate hparams.yaml),
converts them to f32/f16/bf16 and checks names, dtypes, values and outputs.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

import torch
import yaml
from safetensors import safe_open
from safetensors.torch import load_file

HERE = os.path.dirname(os.path.abspath(__file__))
from . import atppnet_ref as ar

ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
# Run as the users do: `python -m tools.convert_checkpoint` from the repository root.
CONVERT = ["-m", "tools.convert_checkpoint"]


def main():
    torch.set_num_threads(1)
    net, cfg = ar.load_safetensors_model(os.path.join(ROOT, "tests/golden/net/m3.weights.safetensors"))
    sd = net.state_dict()
    io = load_file(os.path.join(ROOT, "tests/golden/net/m3.io.safetensors"))
    with tempfile.TemporaryDirectory() as d:
        ck1 = os.path.join(d, "prefixed.ckpt")
        torch.save({"epoch": 3, "global_step": 1200, "pytorch-lightning_version": "2.1.0",
                    "state_dict": {"model." + k: v for k, v in sd.items()},
                    "hyper_parameters": cfg}, ck1)
        ck2 = os.path.join(d, "plain.ckpt")
        torch.save({"epoch": 3, "state_dict": dict(sd)}, ck2)
        hp = os.path.join(d, "hparams.yaml")
        with open(hp, "w") as f:
            yaml.safe_dump(cfg, f)
        runs = [(ck1, [], "f32"), (ck2, ["--hparams", hp], "f32"),
                (ck1, [], "f16"), (ck2, ["--hparams", hp], "bf16")]
        for ck, extra, dt in runs:
            out = os.path.join(d, f"{os.path.basename(ck)}.{dt}.safetensors")
            subprocess.run([sys.executable, *CONVERT, ck, "-o", out, "--dtype", dt, "--check"] + extra,
                           check=True, cwd=ROOT)
            got = load_file(out)
            assert set(got) == set(sd), "key names differ"
            want = {"f32": torch.float32, "f16": torch.float16, "bf16": torch.bfloat16}[dt]
            for k, v in got.items():
                if k.endswith("num_batches_tracked"):
                    assert v.dtype == torch.int64 and torch.equal(v, sd[k]), k
                else:
                    assert v.dtype == want, (k, v.dtype)
                    assert torch.equal(v, sd[k].to(want)), k
            with safe_open(out, "pt") as f:
                assert yaml.safe_load(f.metadata()["config"]) == cfg
            net2, _ = ar.load_safetensors_model(out)
            with torch.no_grad():
                rv, _ = net2(io["past"])
            err = (rv - io["rv"]).abs().max().item()
            print(f"{os.path.basename(ck)} {dt}: rv max abs vs golden {err:.3g} m")
            if dt == "f32":
                assert err == 0.0
        # a checkpoint needing arbitrary unpickling is refused without --trust-pickle
        ck3 = os.path.join(d, "pickled.ckpt")
        import argparse
        torch.save({"state_dict": dict(sd), "hyper_parameters": argparse.Namespace(**cfg)}, ck3)
        r = subprocess.run([sys.executable, *CONVERT, ck3, "-o", os.path.join(d, "x.safetensors")],
                           capture_output=True, text=True, cwd=ROOT)
        assert r.returncode != 0 and "trust-pickle" in (r.stderr + r.stdout), r
        print("refuses unsafe pickle without --trust-pickle: OK")
        r = subprocess.run([sys.executable, *CONVERT, ck3, "-o", os.path.join(d, "x.safetensors"),
                            "--trust-pickle"], capture_output=True, text=True, cwd=ROOT)
        assert r.returncode == 0, r
        print("converts it with --trust-pickle: OK")
    print("OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
