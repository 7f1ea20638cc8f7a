"""Convert an ATPPNet Lightning checkpoint to safetensors for the engine.

    atppnet-convert model.ckpt -o model.safetensors \\
        [--hparams hparams.yaml] [--dtype f32|f16|bf16] [--check] [--trust-pickle]

(also `python tools/convert_checkpoint.py ...` / `python -m tools.convert_checkpoint ...`
from a checkout of the engine's repository: the same code.)

- reads `state_dict` of the .ckpt (a bare state dict also works) and strips a
  leading `model.` from the keys if every key has it;
- keeps the reference's key names; floating tensors are cast to --dtype,
  integer tensors (`num_batches_tracked`) stay int64;
- metadata `config` = the YAML config: from --hparams (Lightning's
  hparams.yaml), else the checkpoint's `hyper_parameters`;
- --check loads the result into the engine (atppnet_wgpu.Model) and runs one
  small forward pass (the repository's tools/convert_checkpoint.py checks with its
  PyTorch reference instead).

torch.load runs with weights_only=True; a checkpoint that needs arbitrary
unpickling is refused unless --trust-pickle is given (only for files you trust).
Needs torch and PyYAML: `pip install "atppnet-wgpu[torch]"`.

This module imports nothing of the package, so the repository's tools load it by
file path without the compiled extension.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

CAST_NAMES = ("bf16", "f16", "f32")
CFG_KEYS = ("DATA_CONFIG", "MODEL")


def _torch():
    try:
        import torch
        import yaml  # noqa: F401
    except ImportError as e:  # pragma: no cover - depends on the install
        raise SystemExit(f"the converter needs torch and PyYAML ({e}); "
                         "pip install 'atppnet-wgpu[torch]'")
    return torch


def _cast(dtype):
    torch = _torch()
    return {"f32": torch.float32, "f16": torch.float16, "bf16": torch.bfloat16}[dtype]


def save(tensors: dict, path: str, metadata: dict | None = None) -> None:
    """Byte-deterministic safetensors writer (sorted metadata and tensor names; the
    safetensors package orders `__metadata__` arbitrarily). Same argument order as
    safetensors.torch.save_file; the files are ordinary safetensors."""
    torch = _torch()
    dtypes = {
        torch.float64: "F64", torch.float32: "F32", torch.float16: "F16", torch.bfloat16: "BF16",
        torch.int64: "I64", torch.int32: "I32", torch.int16: "I16", torch.int8: "I8",
        torch.uint8: "U8", torch.bool: "BOOL",
    }
    header = {}
    if metadata:
        header["__metadata__"] = {str(k): str(metadata[k]) for k in sorted(metadata)}
    blobs = []
    off = 0
    for name in sorted(tensors):
        t = tensors[name].detach().cpu().contiguous()
        raw = t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b""
        header[name] = {"dtype": dtypes[t.dtype], "shape": list(t.shape),
                        "data_offsets": [off, off + len(raw)]}
        blobs.append(raw)
        off += len(raw)
    h = json.dumps(header, separators=(",", ":")).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    with open(path, "wb") as f:
        f.write(len(h).to_bytes(8, "little"))
        f.write(h)
        for b in blobs:
            f.write(b)


def _plain(obj):
    """AttributeDict / OrderedDict / tuples -> plain YAML-safe python."""
    torch = _torch()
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
    torch = _torch()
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
    torch = _torch()
    import yaml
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
    cast = _cast(dtype)
    for k, v in sd.items():
        v = v.detach().cpu()
        tensors[k] = v.to(cast) if v.is_floating_point() else v.to(torch.int64)
    meta = {"config": yaml.safe_dump(cfg, sort_keys=True), "source": os.path.basename(ckpt),
            "dtype": dtype}
    save(tensors, out, meta)
    return tensors, cfg


def engine_check(out):
    """Loads `out` into the engine and runs one forward at the smallest image size."""
    import numpy as np

    import atppnet_wgpu as aw

    model = aw.Model.load(out)
    a = model.arch
    k = len(a["channels"]) - 1 + len(a["channels_3d"]) - 1
    h, w = 2 ** k, 4 ** k
    past = np.random.default_rng(0).uniform(1.0, 30.0, (1, a["n_past"], a["in_channels"], h, w))
    rv, _ = aw.Session(model, 1, h, w).predict(past)
    print(f"check: engine load OK, forward {past.shape} -> rv {rv.shape} "
          f"({rv.min():.2f}..{rv.max():.2f} m)")


def main(argv=None, check=None):
    """The command line; `check` replaces the engine check behind --check."""
    ap = argparse.ArgumentParser(prog="atppnet-convert", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("ckpt")
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--hparams")
    ap.add_argument("--dtype", choices=CAST_NAMES, default="f32")
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--trust-pickle", action="store_true")
    a = ap.parse_args(argv)
    tensors, _ = convert(a.ckpt, a.out, a.hparams, a.dtype, a.trust_pickle)
    n = sum(t.numel() for t in tensors.values())
    print(f"wrote {a.out}: {len(tensors)} tensors, {n} values, dtype {a.dtype}")
    if a.check:
        (check or engine_check)(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
