"""Write the golden files of tests/golden/ (deterministic, seeded).

    /work/venv/bin/python -m tools.reference.make_goldens [--only CASE ...] [--no-ops]

Full-network cases: tests/golden/net/<case>.weights.safetensors (state dict with
the reference's key names, metadata `config` = YAML, `generated` = tensors left
out of the file and rebuilt with gen_weights.gen_tensor) and
tests/golden/net/<case>.io.safetensors (past, future, rv, mask_logits, metrics).
Per-kernel cases: tests/golden/ops/<name>.safetensors.

Weights: every tensor comes from the gen_weights stream (seed, scale), scaled
~gain*sqrt(3/fan_in); batch-norm statistics (incl. the shared time-axis `norm`)
are then calibrated on the case's own input, and the output layer is rescaled so
rv spans the range and the mask logits have both signs.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
from . import atppnet_ref as ar
from . import metrics_ref
from . import scene
from .gen_weights import gen_tensor, f32_repr
from .presets import KITTI_DATA, NUSC_DATA, make_cfg
from .st_io import save as save_file

ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
OUT = os.path.join(ROOT, "tests", "golden")
GEN_THRESHOLD = 4096          # tensors with more elements may be left out

# --------------------------------------------------------------------------
# configs
# --------------------------------------------------------------------------

SMALL = dict(channels=[8, 16, 32], skips=[16], ch3d=[32])

CASES = {
    "kitti_16x128": dict(seed=101, B=1, cfg=make_cfg(KITTI_DATA, 16, 128, [16, 32, 64, 128], [32, 64], [256])),
    "nuscenes_16x128": dict(seed=102, B=1, cfg=make_cfg(NUSC_DATA, 16, 128, [8, 16, 32, 64], [16, 32], [64])),
    "m3": dict(seed=103, B=1, cfg=make_cfg(KITTI_DATA, 16, 128, M=3, N=3, **SMALL)),
    "m7": dict(seed=104, B=1, cfg=make_cfg(KITTI_DATA, 16, 128, M=7, N=7, **SMALL)),
    "b2": dict(seed=105, B=2, cfg=make_cfg(KITTI_DATA, 16, 128, **SMALL)),
    "skip1": dict(seed=106, B=1, cfg=make_cfg(KITTI_DATA, 16, 128, [8, 16, 32, 64], [32], [64])),
    "cnn3d2": dict(seed=107, B=1, cfg=make_cfg(KITTI_DATA, 16, 256, [8, 16, 32], [16], [24, 32], tks=[2])),
    "f16": dict(seed=108, B=1, f16=True, cfg=make_cfg(KITTI_DATA, 16, 128, [4, 8, 16], [8], [16])),
}

# --------------------------------------------------------------------------
# weights
# --------------------------------------------------------------------------

LSTM_GAIN = 2.5
ATT_GAIN = 2.0
BIAS_SCALE = 0.3
BN_JITTER = 0.25


def _fan_in(name, shape):
    if len(shape) < 2:
        return 1
    if name.endswith("conv0.weight") and name.startswith(("UpLayers", "CNN3D_block.UpLayers")):
        # ConvTranspose [in, out, (kt,) kh, kw] with stride == kernel in h, w:
        # each output gets one tap per input channel (and kt taps in time)
        return shape[0] * (shape[2] if len(shape) == 5 else 1)
    return int(np.prod(shape[1:]))


def _gain(name):
    if ".cell_list." in name:
        return LSTM_GAIN
    if name.startswith("attention."):
        return 2.0 if "gate_s_conv_final" in name else ATT_GAIN
    return 1.0


def init_weights(net, case_seed):
    """Fill every tensor from the generator stream. Returns {name: (seed, scale)}
    for tensors that are pure generator output (candidates for `generated`)."""
    sd = net.state_dict()
    pure = {}
    bn_prefixes = {n[: -len("running_mean")] for n in sd if n.endswith("running_mean")}
    with torch.no_grad():
        for idx, (name, t) in enumerate(sd.items()):
            seed = (case_seed << 32) + idx
            prefix = name[: name.rfind(".") + 1]
            leaf = name[len(prefix):]
            if leaf == "num_batches_tracked":
                t.fill_(1000 + idx)
                continue
            if name in ("mean", "std"):
                continue
            if prefix in bn_prefixes:
                if leaf == "weight":
                    t.copy_(1.0 + torch.from_numpy(gen_tensor(seed, BN_JITTER, t.shape)))
                elif leaf == "bias":
                    t.copy_(torch.from_numpy(gen_tensor(seed, BN_JITTER, t.shape)))
                elif leaf == "running_mean":
                    t.zero_()
                else:
                    t.fill_(1.0)
                continue
            if leaf == "bias":
                scale = f32_repr(BIAS_SCALE)
            else:
                scale = f32_repr(_gain(name) * math.sqrt(3.0 / _fan_in(name, list(t.shape))))
            t.copy_(torch.from_numpy(gen_tensor(seed, scale, t.shape)))
            pure[name] = (seed, scale)
    return pure


def calibrate(net, past, out_targets=None):
    """Set BN running stats to the statistics of their inputs on `past`
    (eval-mode forward), then rescale the output layer."""
    bns = [m for m in net.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    frozen = set()
    pool = {}

    def hook(mod, inp):
        if mod in frozen:
            return
        x = inp[0].double()
        dims = [0] + list(range(2, x.dim()))
        cnt = x.numel() / x.shape[1]
        s1, s2 = x.sum(dims), (x * x).sum(dims)
        if mod is net.norm:           # shared by all levels: pool their statistics
            p = pool.setdefault("norm", [0.0, 0.0, 0.0])
            p[0] += cnt
            p[1] = p[1] + s1
            p[2] = p[2] + s2
            cnt, s1, s2 = p
        mean = s1 / cnt
        var = (s2 / cnt - mean * mean).clamp_min(1e-6)
        mod.running_mean.copy_(mean.float())
        mod.running_var.copy_(var.float())

    hs = [m.register_forward_pre_hook(hook) for m in bns]
    net.eval()
    with torch.no_grad():
        net(past)                      # pass 1: everything, `norm` pooled over levels
        frozen.add(net.norm)
        net(past)                      # pass 2: downstream of `norm` now consistent
    for h in hs:
        h.remove()

    # output layer: channel 0 ~ logit of a plausible range fraction, channel 1 mixed signs
    feats = {}
    hk = net.output_layer.register_forward_pre_hook(lambda m, i: feats.__setitem__("x", i[0]))
    with torch.no_grad():
        net(past)
    hk.remove()
    x = feats["x"].double()
    w = net.output_layer.conv.weight.double()
    y = F.conv2d(x, w)
    mu, sd = y.mean(dim=(0, 2, 3)), y.std(dim=(0, 2, 3))
    tgt_mean = torch.tensor(out_targets or [-1.2, 0.6], dtype=torch.float64)
    tgt_std = torch.tensor([1.6, 2.2], dtype=torch.float64)
    k = tgt_std / sd
    with torch.no_grad():
        net.output_layer.conv.weight.copy_((w * k.view(2, 1, 1, 1)).float())
        net.output_layer.conv.bias.copy_((tgt_mean - mu * k).float())


def act_stats(net, past):
    """Print a few activation statistics (for tuning; --stats)."""
    rows = []

    def mk(name):
        def f(m, i, o):
            o = o[0] if isinstance(o, tuple) else o
            rows.append((name, o.mean().item(), o.std().item(), o.abs().max().item()))
        return f
    hs = []
    for name, m in net.named_modules():
        if isinstance(m, (ar.ConvLSTMCell, ar.AttentionBlock, ar.DownBlock, ar.UpBlock, ar.CNN3DBlock)):
            hs.append(m.register_forward_hook(mk(name)))
    with torch.no_grad():
        net(past)
    for h in hs:
        h.remove()
    seen = set()
    for r in rows:
        if r[0] in seen:
            continue
        seen.add(r[0])
        print(f"  {r[0]:32s} mean {r[1]:8.3f} std {r[2]:7.3f} max|.| {r[3]:7.3f}")


# --------------------------------------------------------------------------
# full-network cases
# --------------------------------------------------------------------------

def case_inputs(cfg, B, seed):
    m = cfg["MODEL"]
    past, fut = [], []
    for b in range(B):
        p, f = scene.sequence(cfg["DATA_CONFIG"], m["N_PAST_STEPS"], m["N_FUTURE_STEPS"],
                              seed * 100 + b, ego_speed=1.0 + 0.3 * b)
        past.append(p)
        fut.append(f)
    return torch.from_numpy(np.stack(past)), torch.from_numpy(np.stack(fut))


def build_case(name, spec, stats=False):
    cfg = copy.deepcopy(spec["cfg"])
    torch.manual_seed(spec["seed"])
    past, fut = case_inputs(cfg, spec["B"], spec["seed"])
    net = ar.ATPPNet(cfg).eval()
    pure = init_weights(net, spec["seed"])
    calibrate(net, past)
    for k in ("output_layer.conv.weight", "output_layer.conv.bias"):
        pure.pop(k)                    # rescaled by the calibration
    f16 = spec.get("f16", False)
    sd = net.state_dict()
    if f16:
        sd = {k: (v.half() if v.is_floating_point() else v) for k, v in sd.items()}
        net.load_state_dict({k: (v.float() if v.is_floating_point() else v) for k, v in sd.items()})
    # check the pure tensors really are generator output (calibration touched only BN/output)
    for k, (seed, scale) in pure.items():
        if not f16:
            assert torch.equal(sd[k], torch.from_numpy(gen_tensor(seed, scale, sd[k].shape))), k
    if stats:
        act_stats(net, past)
    with torch.no_grad():
        rv, ml = net(past)
        net64 = copy.deepcopy(net).double()
        rv64, ml64 = net64(past.double())
    met = metrics_ref.metrics(rv, ml, fut, cfg)
    fp64_rv = (rv.double() - rv64).abs().max().item()
    fp64_ml = (ml.double() - ml64).abs().max().item()

    cfg_text = yaml.safe_dump(cfg, sort_keys=True)
    generated = {}
    tensors = {}
    for k, v in sd.items():
        if not f16 and k in pure and v.numel() > GEN_THRESHOLD:
            seed, scale = pure[k]
            generated[k] = {"shape": list(v.shape), "seed": int(seed), "scale": scale}
        else:
            tensors[k] = v.contiguous()
    os.makedirs(os.path.join(OUT, "net"), exist_ok=True)
    wmeta = {"config": cfg_text, "format": "atppnet-golden-weights-v1"}
    if generated:
        wmeta["generated"] = json.dumps(generated, sort_keys=True)
    save_file(tensors, os.path.join(OUT, "net", f"{name}.weights.safetensors"), metadata=wmeta)
    io = {"past": past.contiguous(), "future": fut.contiguous(),
          "rv": rv.contiguous(), "mask_logits": ml.contiguous()}
    for k, v in met.items():
        io[k] = torch.from_numpy(np.asarray(v, dtype=np.float32))
    iometa = {"config": cfg_text, "case": name, "seed": str(spec["seed"]),
              "fp64_max_abs_rv": f"{fp64_rv:.6g}", "fp64_max_abs_mask_logits": f"{fp64_ml:.6g}",
              "mask_logits_min_abs": f"{ml.abs().min().item():.6g}",
              "weights_dtype": "F16" if f16 else "F32"}
    save_file(io, os.path.join(OUT, "net", f"{name}.io.safetensors"), metadata=iometa)
    info = dict(case=name, B=spec["B"], fp64_rv=fp64_rv, fp64_ml=fp64_ml,
                rv_min=rv.min().item(), rv_max=rv.max().item(), rv_std=rv.std().item(),
                mask_pos=(ml >= 0).float().mean().item(), n_generated=len(generated),
                n_tensors=len(sd), params=sum(v.numel() for v in sd.values()),
                cd=met["chamfer_per_step"].tolist(), l1=met["range_l1"].item(),
                bce=met["mask_bce"].item(), min_abs_logit=ml.abs().min().item(),
                H=cfg["DATA_CONFIG"]["HEIGHT"], W=cfg["DATA_CONFIG"]["WIDTH"],
                M=cfg["MODEL"]["N_PAST_STEPS"], channels=cfg["MODEL"]["CHANNELS"],
                skips=cfg["MODEL"]["SKIP_IF_CHANNEL_SIZE"], ch3d=cfg["MODEL"]["3D_CHANNELS"])
    print(f"{name}: rv {info['rv_min']:.2f}..{info['rv_max']:.2f} std {info['rv_std']:.2f}, "
          f"mask>=0 {info['mask_pos']:.2f}, fp64 floor rv {fp64_rv:.3g} m ml {fp64_ml:.3g}, "
          f"CD {np.round(info['cd'], 2).tolist()}, L1 {info['l1']:.3f}, BCE {info['bce']:.3f}, "
          f"{len(generated)}/{len(sd)} tensors generated")
    return info


# --------------------------------------------------------------------------
# per-kernel cases
# --------------------------------------------------------------------------

def _save_op(name, tensors, meta, half=()):
    os.makedirs(os.path.join(OUT, "ops"), exist_ok=True)
    t = {k: (v.detach().half() if k in half else v.detach().float()).contiguous()
         for k, v in tensors.items()}
    save_file(t, os.path.join(OUT, "ops", f"{name}.safetensors"),
              metadata={k: str(v) for k, v in meta.items()})


def _rand(rng, shape, lo=-1.0, hi=1.0):
    return torch.from_numpy(rng.uniform(lo, hi, size=shape).astype(np.float32))


def _s(t):
    return ",".join(str(int(v)) for v in t)


def make_ops():
    rng = np.random.default_rng(20240601)
    names = []

    def conv2d(name, N, Cin, Cout, H, W, k, stride=(1, 1), pad=(0, 0), dil=(1, 1),
               circ=False, act="none", bias=False, g=None):
        g = rng if g is None else g
        x = _rand(g, (N, Cin, H, W), -2, 2)
        fan = Cin * k[0] * k[1]
        w = _rand(g, (Cout, Cin) + tuple(k)) * math.sqrt(3.0 / fan)
        b = _rand(g, (Cout,), -0.5, 0.5) if bias else None
        y = ar.conv2d_ref(x, w, b, stride, pad, dil, circ)
        if act == "leaky_relu":
            y = ar.lrelu(y)
        t = {"x": x, "weight": w, "y": y}
        if bias:
            t["bias"] = b
        _save_op(name, t, {"stride": _s(stride), "padding": _s(pad), "dilation": _s(dil),
                           "circular": "true" if circ else "false", "act": act})
        names.append(name)

    conv2d("conv2d_circ3x3", 2, 3, 5, 3, 6, (3, 3), pad=(1, 1), circ=True, act="leaky_relu")
    conv2d("conv2d_circ3x3_1x1", 2, 3, 5, 1, 1, (3, 3), pad=(1, 1), circ=True, act="leaky_relu")
    conv2d("conv2d_dil4", 1, 2, 3, 5, 7, (3, 3), pad=(4, 4), dil=(4, 4), bias=True)
    # Widths a multiple of 4 (the subgroup row kernel conv_sg4): circular with the wrap
    # inside one invocation's row, and zero-padded with a partial channel block (9 of
    # 16); their own generators, so the cases after them keep their draws.
    conv2d("conv2d_circ3x3_w8", 2, 5, 6, 3, 8, (3, 3), pad=(1, 1), circ=True, act="leaky_relu",
           g=np.random.default_rng(20261218))
    conv2d("conv2d_zero3x3_w12", 1, 7, 9, 4, 12, (3, 3), pad=(1, 1), bias=True,
           g=np.random.default_rng(20261219))
    conv2d("conv2d_down", 2, 3, 6, 4, 8, (2, 4), stride=(2, 4))
    # The down blocks' strided conv on output widths a multiple of 4 (the subgroup form
    # conv_down_sg4): 20 output channels = a block of 16 and a partial one, 3 x 12 output
    # pixels a frame (a partial workgroup); its own generator.
    conv2d("conv2d_down_w12", 2, 5, 20, 6, 48, (2, 4), stride=(2, 4), act="leaky_relu",
           bias=True, g=np.random.default_rng(20261225))
    conv2d("conv2d_1x1_bias", 1, 1, 5, 3, 5, (1, 1), bias=True)
    # 1x1 on 16 pixels (the subgroup kernel, conv1_sg8): 20 output channels = one block
    # of 16 and a partial second; its own generator.
    conv2d("conv2d_1x1_w8", 2, 6, 20, 2, 8, (1, 1), bias=True, g=np.random.default_rng(20261221))
    # Dilated 3x3 "same" convs on widths a multiple of 4 d (conv_sg4, pixels d apart): the
    # spatial gate's d = 4 zero-padded with a partial row block (9 rows, 2 x 4 a tile),
    # circular with the wrap inside a tile, and d = 2; their own generators.
    conv2d("conv2d_dil4_w32", 2, 8, 8, 9, 32, (3, 3), pad=(4, 4), dil=(4, 4), bias=True,
           g=np.random.default_rng(20261223))
    conv2d("conv2d_dil4_circ_w16", 1, 3, 5, 4, 16, (3, 3), pad=(4, 4), dil=(4, 4), circ=True,
           act="leaky_relu", g=np.random.default_rng(20261224))
    conv2d("conv2d_dil2_w8", 1, 4, 6, 7, 8, (3, 3), pad=(2, 2), dil=(2, 2), bias=True,
           g=np.random.default_rng(20261225))

    # transposed conv 2d
    x = _rand(rng, (2, 3, 1, 3), -2, 2)
    w = _rand(rng, (3, 5, 2, 4)) * math.sqrt(3.0 / 3)
    y = F.conv_transpose2d(x, w, stride=(2, 4))
    _save_op("convt2d_basic", {"x": x, "weight": w, "y": y}, {"stride": "2,4", "padding": "0,0"})
    names.append("convt2d_basic")

    # conv-LSTM cells
    def lstm(name, N, C, Cx, H, W, g=None, f16=False):
        g = rng if g is None else g
        x = _rand(g, (N, Cx, H, W), -3.0, 9.0)      # negatives and > 6
        h = _rand(g, (N, C, H, W), 0.0, 1.5)
        c = _rand(g, (N, C, H, W), -3.0, 3.0)
        w = _rand(g, (4 * C, Cx + C, 3, 3)) * (1.2 * math.sqrt(3.0 / ((Cx + C) * 9)))
        b = _rand(g, (4 * C,), -0.5, 0.5)
        if f16:
            # Halves the file: x and the weights are rounded to f16 first, so the stored
            # f16 values are exactly what the reference computed with.
            x, w = x.half().float(), w.half().float()
        cell = ar.ConvLSTMCell(Cx, C)
        with torch.no_grad():
            cell.conv.weight.copy_(w)
            cell.conv.bias.copy_(b)
            ho, co = cell(F.relu6(x), h, c)
        t = {"x": x, "h": h, "c": c, "weight": w, "bias": b, "h_out": ho, "c_out": co}
        _save_op(name, t, {"relu6_input": "true", "gate_order": "i,f,g,o", "padding": "1,1"},
                 half=("x", "weight") if f16 else ())
        names.append(name)

    lstm("lstm_c5", 2, 5, 3, 3, 6)
    lstm("lstm_1x1", 1, 3, 6, 1, 1)
    # Enough pixels (>= the engine's SMALL_PIXELS = 256) for the uniform-window kernels,
    # a pixel count that is not a multiple of 4 (259: the 4-pixel kernel's partial last
    # invocation), 5 hidden channels (a partial second block); its own generator, so the
    # cases after it keep their draws.
    lstm("lstm_7x37", 1, 5, 3, 7, 37, g=np.random.default_rng(20261213))
    # The subgroup kernels (lstm_sg_w*, 4 pixels of one row): widths a multiple of 4, both
    # image edges inside one invocation's row; 4 hidden channels per block with a
    # partial second block (6 = 4 + 2), and 3 per block (116 input channels fill the
    # 64 KiB window at 3; 4 = 3 + 1).
    lstm("lstm_8x36", 1, 6, 5, 8, 36, g=np.random.default_rng(20261215))
    lstm("lstm_4x64_hb3", 1, 4, 112, 4, 64, g=np.random.default_rng(20261216))
    # A small image (2 frames of 2x8: below SMALL_PIXELS) on the subgroup kernels.
    lstm("lstm_2x8_small", 2, 6, 3, 2, 8, g=np.random.default_rng(20261222))
    # One block (3 hidden channels): the single-window subgroup kernel, lstm_sg_w1.
    lstm("lstm_8x32_c3", 1, 3, 4, 8, 32, g=np.random.default_rng(20261220))
    # 159 input channels: 2 hidden channels per window, eight windows per dispatch
    # (lstm_sg_w8), 17 = 16 + 1 hidden channels.
    lstm("lstm_4x64_hb2", 1, 17, 142, 4, 64, g=np.random.default_rng(20261223), f16=True)
    # 17 hidden channels in blocks of 4: four windows per dispatch (lstm_sg_w4).
    lstm("lstm_4x64_c17", 1, 17, 20, 4, 64, g=np.random.default_rng(20261224))
    # 228 input channels: one hidden channel per window, eight windows per dispatch
    # (lstm_sg_w8), 9 = 8 + 1 hidden channels.
    lstm("lstm_4x64_hb1", 1, 9, 219, 4, 64, g=np.random.default_rng(20261217), f16=True)

    # attention blocks
    def attention(name, N, M, C, h, w):
        blk = ar.AttentionBlock(C, None)
        t = {}
        with torch.no_grad():
            for k, p in blk.state_dict().items():
                if k.endswith("bias"):
                    v = _rand(rng, tuple(p.shape), -0.3, 0.3)
                else:
                    fan = int(np.prod(p.shape[1:]))
                    g = 2.0 if "final" in k else 1.3
                    v = _rand(rng, tuple(p.shape)) * (g * math.sqrt(3.0 / fan))
                p.copy_(v)
                t[k] = v
            l = torch.from_numpy(rng.normal(0, 1, (N, M, C, h, w)).astype(np.float32))
            g = torch.from_numpy(rng.normal(0, 1, (N, C, h, w)).astype(np.float32))
            ctx = blk(l, g)
        t.update({"l": l, "g": g, "context": ctx})
        _save_op(name, t, {"M": M, "C": C})
        names.append(name)

    attention("attention_c8", 2, 5, 8, 2, 6)
    attention("attention_c24", 1, 3, 24, 3, 5)
    attention("attention_1x1", 1, 3, 16, 1, 1)

    # 3-D convs
    def conv3d(name, N, Cin, Cout, T, H, W, k, stride, pad, circ):
        x = _rand(rng, (N, Cin, T, H, W), -2, 2)
        w = _rand(rng, (Cout, Cin) + tuple(k)) * math.sqrt(3.0 / (Cin * int(np.prod(k))))
        y = ar.conv3d_ref(x, w, None, stride, pad, circ)
        _save_op(name, {"x": x, "weight": w, "y": y},
                 {"stride": _s(stride), "padding": _s(pad), "circular": "true" if circ else "false"})
        names.append(name)

    conv3d("conv3d_3x3x3", 2, 3, 4, 5, 2, 6, (3, 3, 3), (1, 1, 1), (1, 1, 1), True)
    conv3d("conv3d_down", 1, 3, 5, 5, 2, 8, (2, 2, 4), (1, 2, 4), (0, 0, 0), False)

    x = _rand(rng, (1, 3, 4, 1, 3), -2, 2)
    w = _rand(rng, (3, 2, 2, 2, 4)) * math.sqrt(3.0 / 6)
    y = F.conv_transpose3d(x, w, stride=(1, 2, 4))
    _save_op("convt3d_basic", {"x": x, "weight": w, "y": y}, {"stride": "1,2,4", "padding": "0,0,0"})
    names.append("convt3d_basic")

    # The GEMM form's tiles (conv_gemm): two channel-concatenated sources, b read
    # through ReLU6 (as the Conv-LSTM stack's inputs are), into 70 channels = two
    # column tiles of 64 (the second partial); K = 44 x 9 = 396 (25 chunks of 16, the
    # last partial); two frames of 95 pixels, the first tile of 128 rows spanning the
    # frame boundary; bias. Its own generator.
    g = np.random.default_rng(20261222)
    xa = _rand(g, (2, 24, 5, 19), -2, 2)
    xb = _rand(g, (2, 20, 5, 19), -3, 9)
    w = _rand(g, (70, 44, 3, 3)) * math.sqrt(3.0 / (44 * 9))
    b = _rand(g, (70,), -0.5, 0.5)
    xab = torch.cat([xa, F.relu6(xb)], 1)
    y = ar.lrelu(ar.conv2d_ref(xab, w, b, (1, 1), (1, 1), (1, 1), True))
    _save_op("conv2d_two_src", {"xa": xa, "xb": xb, "weight": w, "bias": b, "y": y},
             {"stride": "1,1", "padding": "1,1", "dilation": "1,1", "circular": "true",
              "act": "leaky_relu", "relu6_b": "true"})
    names.append("conv2d_two_src")
    # Transposed convs (kernel = stride = (2, 4)) with bias, each its own generator.
    def convt2d(name, seed, N, Cin, Cout, H, W):
        g = np.random.default_rng(seed)
        x = _rand(g, (N, Cin, H, W), -2, 2)
        w = _rand(g, (Cin, Cout, 2, 4)) * math.sqrt(3.0 / Cin)
        b = _rand(g, (Cout,), -0.5, 0.5)
        y = F.conv_transpose2d(x, w, b, stride=(2, 4))
        _save_op(name, {"x": x, "weight": w, "bias": b, "y": y},
                 {"stride": "2,4", "padding": "0,0"})
        names.append(name)

    # convt_gemm's column tiles: 12 channels x 8 taps = 96 columns (64 + 32), K = 20
    # (16 + a partial 4).
    convt2d("convt2d_wide", 20261223, 2, 20, 12, 3, 5)
    # Three output-channel blocks of the windowed forms (37 = 16 + 16 + 5, the last
    # vec4 partial), 7 input channels, 2x9 input pixels (18 pairs: a partial last
    # 4-pair invocation), two frames.
    convt2d("convt2d_blocks", 20261224, 2, 7, 37, 2, 9)

    # 3-D branch memory reinterpretation with the two 1x1x1 convs
    B, M, C, D, h, w_ = 2, 5, 6, 4, 2, 3
    e = torch.from_numpy(rng.normal(0, 1, (B, M, C, h, w_)).astype(np.float32))
    in_w = _rand(rng, (D, C, 1, 1, 1)) * math.sqrt(3.0 / C)
    in_b = _rand(rng, (D,), -0.3, 0.3)
    out_w = _rand(rng, (C, D, 1, 1, 1)) * math.sqrt(3.0 / D)
    out_b = _rand(rng, (C,), -0.3, 0.3)
    v = e.contiguous().view(B, C, M, h, w_)
    v = F.conv3d(F.conv3d(v, in_w, in_b), out_w, out_b)
    t3 = v.contiguous().view(B * M, C, h, w_)
    _save_op("view3d_basic", {"e": e, "in_w": in_w, "in_b": in_b, "out_w": out_w, "out_b": out_b,
                              "t3": t3}, {"B": B, "M": M, "C": C, "D": D})
    names.append("view3d_basic")
    print("ops:", ", ".join(names))
    return names


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--no-ops", action="store_true")
    ap.add_argument("--stats", action="store_true")
    ap.add_argument("--ops-only", action="store_true", help="only the per-kernel goldens")
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.ops_only:
        make_ops()
        return 0
    infos = []
    for name, spec in CASES.items():
        if a.only is not None and name not in a.only:
            continue
        infos.append(build_case(name, spec, stats=a.stats))
    if a.only is None:
        with open(os.path.join(OUT, "net", "cases.json"), "w") as f:
            json.dump(infos, f, indent=1)
            f.write("\n")
    if not a.no_ops and a.only is None:
        make_ops()
    return 0


if __name__ == "__main__":
    sys.exit(main())
