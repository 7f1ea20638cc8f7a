#!/usr/bin/env python3
"""This engine against the authors' PyTorch model and ONNX Runtime, same run, interleaved
(issue 19's comparison).

    PYTHONPATH=/path/to/their/ATPPNet python -m tools.bench_three --preset kitti \
        [--atppnet target/release/atppnet] [--rounds 2] [--iters 3] [--threads 2] [--json]

The authors' model comes from their checkout, which must be on PYTHONPATH (its root: the
folder holding atppnet/ and config/), as the reference tools take it (never a sys.path
edit). Their loss module imports a CUDA Chamfer extension at import time; no loss runs
here, so a stand-in module is registered under that name first (atppnet_wgpu.torch's
ChamferDistance when the Python package is installed, else one that refuses to be
called). The model is built as their train.py builds it, from their
config/parameters.yml (nuScenes: nuscenes_parameters.yml) with the preset's height and
width, deterministic random weights (speed does not depend on the values), eval mode,
on the CPU with --threads intra-op threads. ONNX Runtime runs that model's
torch.onnx.export (opset 17) with the same thread count. The engine runs `atppnet bench
--preset P --iters N --json` (random weights of the same architecture, the adapter's own
kernel choice: lavapipe where the machine has no GPU). Every round runs the three once,
in turn; the table has each round's medians and the ratios of the medians of rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np
import torch
import yaml

PRESETS = {"kitti": (64, 2048, "parameters.yml"), "nuscenes": (32, 1024, "nuscenes_parameters.yml")}


def chamfer_stand_in():
    """Registers `pyTorchChamferDistance.chamfer_distance` before their loss imports it."""
    try:
        from atppnet_wgpu.torch import ChamferDistance
    except ImportError:
        class ChamferDistance(torch.nn.Module):
            def forward(self, *a):
                raise RuntimeError("bench_three runs no loss: no Chamfer distance here")
    pkg = types.ModuleType("pyTorchChamferDistance")
    mod = types.ModuleType("pyTorchChamferDistance.chamfer_distance")
    mod.ChamferDistance = ChamferDistance
    pkg.chamfer_distance = mod
    sys.modules.setdefault("pyTorchChamferDistance", pkg)
    sys.modules.setdefault("pyTorchChamferDistance.chamfer_distance", mod)


def authors_model(preset):
    chamfer_stand_in()
    try:
        import atppnet
        from atppnet.models.atppnet import ATPPNet
    except ImportError as e:
        sys.exit(f"error: the authors' ATPPNet is not importable ({e}); put their checkout "
                 "(the folder holding atppnet/ and config/) on PYTHONPATH")
    h, w, cfg_name = PRESETS[preset]
    cfg_path = Path(atppnet.__file__).resolve().parents[1] / "config" / cfg_name
    cfg = yaml.safe_load(cfg_path.read_text())
    cfg["DATA_CONFIG"]["HEIGHT"], cfg["DATA_CONFIG"]["WIDTH"] = h, w
    torch.manual_seed(4242)
    # As their train.py constructs it (img_size is what train.py passes).
    net = ATPPNet(cfg, num_channels=1, num_kernels=32, kernel_size=(3, 3), padding=(1, 1),
                  activation="relu", img_size=(64, 64), num_layers=3, peep=False)
    return net.eval(), cfg, str(cfg_path)


def past_frames(cfg, h, w):
    m = cfg["MODEL"]["N_PAST_STEPS"]
    rng = np.random.default_rng(7)
    x = rng.uniform(2.0, 60.0, size=(1, m, 1, h, w)).astype(np.float32)
    x[rng.random(x.shape) < 0.1] = -1.0
    return torch.from_numpy(x)


def time_torch(net, x, iters):
    with torch.no_grad():
        net(x)
        t = []
        for _ in range(iters):
            t0 = time.perf_counter()
            net(x)
            t.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(t)


class Outputs(torch.nn.Module):
    """Their forward returns ({"rv", "mask_logits"}, attention maps): the two tensors, for
    the export."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, x):
        out, _ = self.net(x)
        return out["rv"], out["mask_logits"]


def onnx_session(net, x, threads, path):
    import onnxruntime as ort
    with torch.no_grad():
        # The TorchScript exporter (dynamo=False): the model's Python loops unroll at trace.
        torch.onnx.export(Outputs(net), (x,), path, opset_version=17, input_names=["past"],
                          output_names=["rv", "mask_logits"], dynamo=False)
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"]), ort.__version__


def time_onnx(sess, x, iters):
    feed = {sess.get_inputs()[0].name: x.numpy()}
    sess.run(None, feed)
    t = []
    for _ in range(iters):
        t0 = time.perf_counter()
        sess.run(None, feed)
        t.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(t)


def time_engine(binary, preset, iters):
    out = subprocess.run([binary, "bench", "--preset", preset, "--iters", str(iters), "--json"],
                         capture_output=True, text=True, check=False)
    if out.returncode != 0:
        sys.exit(f"error: {binary} bench failed: {out.stderr.strip()}")
    js = json.loads(out.stdout)
    return js["latency_ms"]["median"], js.get("adapter", "?")


def cpu_name():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "cpu"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", choices=sorted(PRESETS), default="kitti")
    ap.add_argument("--atppnet", default="target/release/atppnet")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--iters", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if not Path(a.atppnet).is_file():
        sys.exit(f"error: no engine binary at {a.atppnet} (cargo build --release)")
    torch.set_num_threads(a.threads)
    net, cfg, cfg_path = authors_model(a.preset)
    h, w, _ = PRESETS[a.preset]
    x = past_frames(cfg, h, w)
    with tempfile.TemporaryDirectory() as d:
        sess, ort_version = onnx_session(net, x, a.threads, os.path.join(d, "atppnet.onnx"))
        rounds = []
        for _ in range(a.rounds):
            eng, adapter = time_engine(a.atppnet, a.preset, a.iters)
            rounds.append({"engine_ms": eng, "pytorch_ms": time_torch(net, x, a.iters),
                           "onnxruntime_ms": time_onnx(sess, x, a.iters)})
    med = {k: statistics.median(r[k] for r in rounds) for k in rounds[0]}
    res = {"preset": a.preset, "height": h, "width": w, "cpu": cpu_name(), "threads": a.threads,
           "adapter": adapter, "torch": torch.__version__, "onnxruntime": ort_version,
           "authors_config": cfg_path, "rounds": rounds, "median_ms": med,
           "engine_over_pytorch": med["engine_ms"] / med["pytorch_ms"],
           "engine_over_onnxruntime": med["engine_ms"] / med["onnxruntime_ms"]}
    if a.json:
        print(json.dumps(res))
        return
    print(f"{a.preset} {h}x{w} batch 1, {res['cpu']}, {a.threads} threads; engine on {adapter}")
    print("| round | this engine | authors' PyTorch (CPU) | ONNX Runtime |")
    print("|---|---|---|---|")
    for i, r in enumerate(rounds):
        print(f"| {i + 1} | {r['engine_ms']:.0f} ms | {r['pytorch_ms']:.0f} ms | {r['onnxruntime_ms']:.0f} ms |")
    print(f"engine / PyTorch {res['engine_over_pytorch']:.2f}x, engine / ONNX Runtime "
          f"{res['engine_over_onnxruntime']:.2f}x (medians of rounds; torch {torch.__version__}, "
          f"onnxruntime {ort_version})")


if __name__ == "__main__":
    main()
