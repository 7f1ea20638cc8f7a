#!/usr/bin/env python3
"""Time the PyTorch reference forward pass (the baseline for the engine).

    python -m tools.bench_pytorch --device cpu --threads 2 --preset kitti --batch 1 \
        --iters 3 --warmup 1 [--weights model.safetensors] [--dtype f32] [--json]
    python -m tools.bench_pytorch --device cuda --tf32 off|on ...

On CUDA, `--tf32 off` is strict fp32 (cuDNN and cuBLAS TF32 disabled) and `--tf32 on`
allows TF32 tensor cores (PyTorch's default for convolutions, cudnn.allow_tf32 = True).

Presets: kitti 64x2048 (FOV 3/-25, 1..85 m), nuscenes 32x1024 (FOV 10/-30, 1..70 m),
M = N = 5. Without --weights the KITTI architecture (CHANNELS 16/32/64/128,
skips 32/64, 3D 256) gets deterministic random weights (gen_weights stream).
gflop_per_sample = 2 x multiply-accumulates of all convolutions (counted by
torch.utils.flop_counter on the first warm-up run). stages = per-stage ms from
one extra instrumented run (not part of the latency numbers).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import numpy as np
import torch

from .reference import atppnet_ref as ar

PRESETS = {
    "kitti": dict(H=64, W=2048, data=dict(FOV_UP=3.0, FOV_DOWN=-25.0, MIN_RANGE=1.0, MAX_RANGE=85.0)),
    "nuscenes": dict(H=32, W=1024, data=dict(FOV_UP=10.0, FOV_DOWN=-30.0, MIN_RANGE=1.0, MAX_RANGE=70.0)),
}
DTYPES = {"f32": torch.float32, "f16": torch.float16, "bf16": torch.bfloat16}


def kitti_arch_cfg(preset):
    p = PRESETS[preset]
    d = dict(p["data"], HEIGHT=p["H"], WIDTH=p["W"], MEAN=[0.0] * 5, STD=[1.0] * 5)
    return {"DATA_CONFIG": d, "MODEL": {
        "CHANNELS": [16, 32, 64, 128], "SKIP_IF_CHANNEL_SIZE": [32, 64], "3D_CHANNELS": [256],
        "SKIP_IF_3D_CHANNEL_SIZE": [], "TEMPORAL_KERNEL_SIZE": [2], "N_PAST_STEPS": 5,
        "N_FUTURE_STEPS": 5, "CIRCULAR_PADDING": True, "NORM": "batch", "MASK_THRESHOLD": 0.5}}


def build(args):
    if args.weights:
        net, cfg = ar.load_safetensors_model(args.weights)
    else:
        from .reference.make_goldens import init_weights
        cfg = kitti_arch_cfg(args.preset)
        net = ar.ATPPNet(cfg).eval()
        init_weights(net, 4242)
    return net.eval(), cfg


def adapter_name(device):
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "cpu"


def sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def stage_times(net, past, device):
    """ms per stage from one run with synchronising hooks."""
    groups = {"input_and_down": ["input_layer", "DownLayers"], "cnn3d": ["CNN3D_block"],
              "convlstm_encoder": ["encoder"], "convlstm_decoder": ["decoder"],
              "attention": ["attention"], "up_and_output": ["conv_skip", "UpLayers", "output_layer"]}
    acc = {k: 0.0 for k in groups}
    hooks = []
    for g, names in groups.items():
        for n in names:
            mod = getattr(net, n)
            subs = list(mod) if isinstance(mod, torch.nn.ModuleList) else [mod]
            for sm in subs:
                st = {}

                def pre(m, i, st=st):
                    sync(device)
                    st["t"] = time.perf_counter()

                def post(m, i, o, st=st, g=g):
                    sync(device)
                    acc[g] += (time.perf_counter() - st["t"]) * 1e3
                hooks += [sm.register_forward_pre_hook(pre), sm.register_forward_hook(post)]
    with torch.no_grad():
        sync(device)
        t0 = time.perf_counter()
        net(past)
        sync(device)
        total = (time.perf_counter() - t0) * 1e3
    for h in hooks:
        h.remove()
    acc = {k: round(v, 3) for k, v in acc.items()}
    acc["other"] = round(total - sum(acc.values()), 3)
    return acc


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    ap.add_argument("--threads", type=int, default=0, help="torch intra-op threads (0: default)")
    ap.add_argument("--preset", choices=sorted(PRESETS), default="kitti")
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--iters", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--weights")
    ap.add_argument("--dtype", choices=sorted(DTYPES), default="f32")
    ap.add_argument("--tf32", choices=["off", "on"], default="on",
                    help="CUDA: allow TF32 in cuDNN convolutions and cuBLAS matmuls (PyTorch's conv default: on)")
    ap.add_argument("--no-stages", action="store_true")
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    a = ap.parse_args()
    if a.threads > 0:
        torch.set_num_threads(a.threads)
    device = torch.device(a.device)
    if device.type == "cuda":
        torch.backends.cudnn.benchmark = True
        torch.backends.cudnn.allow_tf32 = a.tf32 == "on"
        torch.backends.cuda.matmul.allow_tf32 = a.tf32 == "on"
    net, cfg = build(a)
    net = net.to(device=device, dtype=DTYPES[a.dtype])
    p = PRESETS[a.preset]
    g = torch.Generator().manual_seed(0)
    m = cfg["MODEL"]["N_PAST_STEPS"]
    past = torch.rand(a.batch, m, 1, p["H"], p["W"], generator=g) * 60.0 + 1.0
    past[torch.rand(past.shape, generator=g) < 0.1] = -1.0
    past = past.to(device=device, dtype=DTYPES[a.dtype])

    from torch.utils.flop_counter import FlopCounterMode
    flops = None
    with torch.no_grad():
        for i in range(max(a.warmup, 1)):
            if i == 0:
                with FlopCounterMode(display=False) as fc:
                    net(past)
                flops = fc.get_total_flops()
            else:
                net(past)
        sync(device)
        if device.type == "cuda":
            torch.cuda.reset_peak_memory_stats(device)
        times = []
        for _ in range(a.iters):
            sync(device)
            t0 = time.perf_counter()
            net(past)
            sync(device)
            times.append((time.perf_counter() - t0) * 1e3)
    mem = torch.cuda.max_memory_allocated(device) if device.type == "cuda" else 0
    stages = {} if a.no_stages else stage_times(net, past, device)
    med = float(np.median(times))
    gps = flops / a.batch / 1e9
    out = {
        "adapter": adapter_name(device),
        "backend": f"pytorch-{device.type}",
        "preset": a.preset,
        "height": p["H"], "width": p["W"],
        "batch": a.batch,
        "dtype": a.dtype,
        "tf32": a.tf32 if device.type == "cuda" else None,
        "threads": torch.get_num_threads() if device.type == "cpu" else None,
        "iters": a.iters, "warmup": a.warmup,
        "latency_ms": {"median": round(med, 3), "p95": round(float(np.percentile(times, 95)), 3),
                       "min": round(min(times), 3)},
        "gflop_per_sample": round(gps, 4),
        "gflops": round(gps * a.batch / (med / 1e3), 3),
        "gpu_memory_bytes": int(mem),
        "stages": stages,
        "torch": torch.__version__,
        "weights": a.weights or "random-kitti-architecture",
    }
    if not a.json:
        print(f"{out['backend']} {out['adapter']}: {a.preset} B={a.batch} median {med:.1f} ms, "
              f"{gps:.2f} GFLOP/sample, {out['gflops']:.2f} GFLOP/s", file=sys.stderr)
    print(json.dumps(out, indent=None if a.json else 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
