#!/usr/bin/env python3
"""Convert an ATPPNet Lightning checkpoint to safetensors for the engine.

    python -m tools.convert_checkpoint model.ckpt -o model.safetensors \
        [--hparams hparams.yaml] [--dtype f32|f16|bf16] [--check] [--trust-pickle]

- reads `state_dict` of the .ckpt (a bare state dict also works) and strips a
  leading `model.` from the keys if every key has it;
- keeps the reference's key names; floating tensors are cast to --dtype,
  integer tensors (`num_batches_tracked`) stay int64;
- metadata `config` = the YAML config: from --hparams (Lightning's
  hparams.yaml), else the checkpoint's `hyper_parameters`;
- --check loads the result strictly into tools/reference/atppnet_ref.ATPPNet
  and runs one small forward pass.

torch.load runs with weights_only=True; a checkpoint that needs arbitrary
unpickling is refused unless --trust-pickle is given (only for files you trust).
"""

from __future__ import annotations

import argparse
import os
import sys

import torch
import yaml

from .reference.st_io import save

CAST = {"f32": torch.float32, "f16": torch.float16, "bf16": torch.bfloat16}
CFG_KEYS = ("DATA_CONFIG", "MODEL")


def _plain(obj):
    """AttributeDict / OrderedDict / tuples -> plain YAML-safe python."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, torch.Tensor):
        return obj.tolist()
    if hasattr(obj, "__dict__") and not isinstance(obj, (str, int, float, bool)):
        return _plain(vars(obj))      # argparse.Namespace and the like
    return obj


def load_checkpoint(path, trust_pickle=False):
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001
        if not trust_pickle:
            raise SystemExit(f"{path}: cannot be loaded with weights_only=True ({e}); "
                             "pass --trust-pickle if you trust this file")
        ck = torch.load(path, map_location="cpu", weights_only=False)
    if isinstance(ck, dict) and "state_dict" in ck:
        sd, hp = ck["state_dict"], ck.get("hyper_parameters")
    elif isinstance(ck, dict) and all(isinstance(v, torch.Tensor) for v in ck.values()):
        sd, hp = ck, None
    else:
        raise SystemExit(f"{path}: no state_dict found")
    sd = {k: v for k, v in sd.items() if isinstance(v, torch.Tensor)}
    if sd and all(k.startswith("model.") for k in sd):
        sd = {k[len("model."):]: v for k, v in sd.items()}
    return sd, hp


def find_config(hp):
    """The reference config dict inside Lightning's hyper-parameters."""
    if hp is None:
        return None
    hp = _plain(hp)
    if not isinstance(hp, dict):
        return None
    if all(k in hp for k in CFG_KEYS):
        return hp
    for v in hp.values():              # e.g. save_hyperparameters() of a `cfg` argument
        if isinstance(v, dict) and all(k in v for k in CFG_KEYS):
            return v
    return None


def convert(ckpt, out, hparams=None, dtype="f32", trust_pickle=False):
    sd, hp = load_checkpoint(ckpt, trust_pickle)
    if hparams:
        with open(hparams) as f:
            cfg = find_config(yaml.safe_load(f))
        if cfg is None:
            raise SystemExit(f"{hparams}: no DATA_CONFIG/MODEL config inside")
    else:
        cfg = find_config(hp)
        if cfg is None:
            raise SystemExit("no config in the checkpoint's hyper_parameters; pass --hparams")
    peep = [k for k in sd if k.rsplit(".", 1)[-1] in ("W_ci", "W_cf", "W_co")]
    if peep:
        raise SystemExit(f"peephole Conv-LSTM weights present ({peep[0]}...): not supported")
    tensors = {}
    for k, v in sd.items():
        v = v.detach().cpu()
        tensors[k] = v.to(CAST[dtype]) if v.is_floating_point() else v.to(torch.int64)
    meta = {"config": yaml.safe_dump(cfg, sort_keys=True), "source": os.path.basename(ckpt),
            "dtype": dtype}
    save(tensors, out, meta)
    return tensors, cfg


def check(out):
    from .reference import atppnet_ref as ar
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


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("ckpt")
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--hparams")
    ap.add_argument("--dtype", choices=sorted(CAST), default="f32")
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--trust-pickle", action="store_true")
    a = ap.parse_args()
    tensors, _ = convert(a.ckpt, a.out, a.hparams, a.dtype, a.trust_pickle)
    n = sum(t.numel() for t in tensors.values())
    print(f"wrote {a.out}: {len(tensors)} tensors, {n} values, dtype {a.dtype}")
    if a.check:
        check(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
