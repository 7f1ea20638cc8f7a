#!/usr/bin/env python3
"""Train, evaluate and export ATPPNet demo weights on the simulated data set.

Three sub-commands (run with the torch venv, e.g. /work/venv/bin/python):

  prepare  project every KITTI-format scan of a data set once into a compact cache
           (one .npy per sequence, float32 [T, 4, H, W] = range, x, y, z; -1 holes):

      python -m tools.train prepare --data /work/simdata/train --out CACHE/train \
          [--height 16 --width 512]

  train    train the reference network (tools/reference/atppnet_ref.py) on cached
           sequences; writes OUT/last.ckpt (Lightning-style: state_dict +
           hyper_parameters, every --ckpt-every steps and at the end),
           OUT/step_<k>.ckpt snapshots, OUT/log.csv (loss per logged step),
           OUT/val.csv (validation losses), OUT/run.json (settings, timing):

      python -m tools.train train --cache CACHE/train --val-seqs 1016 1017 1018 1019 \
          --out RUN --steps 2400 --batch 2 --lr 1e-3 --seed 43 --threads 1

  eval     held-out evaluation of a checkpoint or safetensors file against the
           copy-the-last-scan baseline (per-step Chamfer distance in m^2 with
           tools/reference/metrics_ref.py, range L1, mask BCE); writes JSON:

      python -m tools.train eval --weights weights/atppnet_sim_16x512.safetensors \
          --cache CACHE/test --stride 1 --json weights/eval_heldout.json

Export for the engine (f16, original key names, config YAML in metadata):

      python -m tools.convert_checkpoint RUN/last.ckpt -o weights/atppnet_sim_16x512.safetensors \
          --dtype f16 --check

Model: KITTI architecture (CHANNELS [16, 32, 64, 128], skips [32, 64], 3D_CHANNELS
[256], M = N = 5, FOV +3 / -25 deg, range 1 .. 85 m) at the chosen resolution.
Inputs are raw ranges with -1 holes (no normalisation). Loss as in the reference:
LOSS_WEIGHT_RANGE_VIEW x L1(rv, target) with pixels whose target is -1 forced to
-1 + LOSS_WEIGHT_MASK x BCE-with-logits(mask, target != -1), plus, with
--cd-weight w > 0, w x a pixel-local Chamfer distance (`local_chamfer`: the metric the
evaluation uses, with each point's nearest neighbour searched in a window of pixels
instead of the whole cloud; the reference has this knob as
LOSS_WEIGHT_CHAMFER_DISTANCE, 0 in its config). --init-from starts a fine-tuning run
from an earlier checkpoint with a fresh schedule. Adam; learning rate:
linear warm-up over --warmup steps, then cosine decay to --lr-min at --steps.
Augmentation (--roll, default on): the same random circular shift of the width
axis for all 10 frames of a sample (a rotation of the scene about the sensor's
vertical axis; the network is circular in width). Reproducible: --seed fixes
weight init, sample order, dropout and augmentation (single-threaded CPU runs
repeat exactly; --max-minutes is only a safety stop and, when it triggers, is
recorded in run.json).
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import math
import os
import random
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

from .reference import atppnet_ref as ar
from .reference import metrics_ref
from .reference.presets import KITTI_DATA, NUSC_DATA, make_cfg


# ----------------------------------------------------------------------------
# data and loss
# ----------------------------------------------------------------------------

def find_sequences(root, wanted=None):
    """{name: sorted list of .bin files}."""
    cands = []
    if os.path.basename(os.path.normpath(root)) == "velodyne":
        cands = [root]
    else:
        cands = sorted(glob.glob(os.path.join(root, "sequences", "*", "velodyne")) +
                       glob.glob(os.path.join(root, "*", "velodyne")))
    seqs = {}
    for v in cands:
        name = os.path.basename(os.path.dirname(os.path.normpath(v)))
        if wanted and name not in wanted and name.lstrip("0") not in [w.lstrip("0") for w in wanted]:
            continue
        files = sorted(glob.glob(os.path.join(v, "*.bin")))
        if files:
            seqs[name] = files
    return seqs


def load_bin(path):
    return np.fromfile(path, dtype=np.float32).reshape(-1, 4)


def loss_fn(rv, mask_logits, future, cfg):
    tgt = future[:, :, 0]
    invalid = tgt == -1.0
    pm = torch.where(invalid, torch.full_like(rv, -1.0), rv)
    l_rv = (pm - tgt).abs().mean()
    l_mask = F.binary_cross_entropy_with_logits(mask_logits, (~invalid).to(mask_logits.dtype))
    t = cfg["TRAIN"]
    loss = t["LOSS_WEIGHT_RANGE_VIEW"] * l_rv + t["LOSS_WEIGHT_MASK"] * l_mask
    return loss, l_rv.detach(), l_mask.detach()


# ----------------------------------------------------------------------------
# prepare: scans -> cached range images
# ----------------------------------------------------------------------------

def data_cfg(preset, height, width):
    d = dict(KITTI_DATA if preset == "kitti" else NUSC_DATA)
    d.update(HEIGHT=height, WIDTH=width)
    return d


def prepare(a):
    dcfg = data_cfg(a.preset, a.height, a.width)
    seqs = find_sequences(a.data, a.sequences)
    if not seqs:
        raise SystemExit(f"no velodyne/*.bin sequences under {a.data}")
    os.makedirs(a.out, exist_ok=True)
    for name, files in sorted(seqs.items()):
        path = os.path.join(a.out, f"{name}.npy")
        if os.path.exists(path) and not a.force:
            print(f"{name}: cached, skipped")
            continue
        t0 = time.time()
        imgs = np.stack([metrics_ref.project_scan(load_bin(f)[:, :3], dcfg) for f in files])
        np.save(path + ".tmp.npy", imgs)
        os.replace(path + ".tmp.npy", path)
        print(f"{name}: {len(files)} scans -> {path} {imgs.shape} "
              f"({(imgs[:, 0] > 0).mean() * 100:.1f}% valid) in {time.time() - t0:.1f} s")
    with open(os.path.join(a.out, "cache.json"), "w") as f:
        json.dump({"data": os.path.abspath(a.data), "preset": a.preset, "height": a.height,
                   "width": a.width, "sequences": sorted(seqs)}, f, indent=1)
    return 0


def load_cache(cache, wanted=None, exclude=()):
    out = {}
    for p in sorted(glob.glob(os.path.join(cache, "*.npy"))):
        name = os.path.basename(p)[:-4]
        if name.endswith(".tmp"):
            continue
        if wanted and name not in wanted:
            continue
        if name in exclude:
            continue
        out[name] = torch.from_numpy(np.load(p))
    if not out:
        raise SystemExit(f"no cached sequences in {cache} (run `prepare` first)")
    return out


class Windows(torch.utils.data.Dataset):
    """Samples = M past + N future consecutive frames of one cached sequence."""

    def __init__(self, frames, m, n, stride=1):
        self.frames, self.m, self.n = frames, m, n
        self.index = [(k, s) for k, x in sorted(frames.items())
                      for s in range(0, x.shape[0] - m - n + 1, stride)]

    def __len__(self):
        return len(self.index)

    def __getitem__(self, i):
        k, s = self.index[i]
        x = self.frames[k][s:s + self.m + self.n]
        return x[:self.m], x[self.m:]


# ----------------------------------------------------------------------------
# train
# ----------------------------------------------------------------------------

def build_cfg(a, height, width):
    data = KITTI_DATA if a.preset == "kitti" else NUSC_DATA
    cfg = make_cfg(data, height, width, a.channels, a.skips, a.ch3d,
                   tks=[2] * max(1, len(a.ch3d) - 1), M=a.m, N=a.m, seed=a.seed)
    cfg["TRAIN"].update(BATCH_SIZE=a.batch, LR=a.lr, MAX_EPOCH=1)
    if getattr(a, "l1_weight", None) is not None:
        cfg["TRAIN"]["LOSS_WEIGHT_RANGE_VIEW"] = a.l1_weight
    if getattr(a, "cd_weight", None):
        cfg["TRAIN"]["LOSS_WEIGHT_CHAMFER_DISTANCE"] = a.cd_weight
    return cfg


def lr_at(step, a):
    if step < a.warmup:
        return a.lr * (step + 1) / a.warmup
    p = min(1.0, (step - a.warmup) / max(1, a.steps - a.warmup))
    return a.lr_min + 0.5 * (a.lr - a.lr_min) * (1.0 + math.cos(math.pi * p))


def ray_dirs(data_cfg, height, width):
    """Unit vectors [3, H, W] of the pixel rays exactly as metrics_ref.range_image_to_points
    re-projects them (integer h, w: pixel corners), so r * dir is the evaluated point."""
    _, down, fov = metrics_ref.fov_from_cfg(data_cfg)
    hh, ww = torch.meshgrid(torch.arange(height, dtype=torch.float64),
                            torch.arange(width, dtype=torch.float64), indexing="ij")
    yaw = math.pi * (1.0 - 2.0 * ww / width)
    pitch = (1.0 - hh / height) * fov - down
    return torch.stack([torch.cos(pitch) * torch.cos(yaw), torch.cos(pitch) * torch.sin(yaw),
                        torch.sin(pitch)]).float()


def local_chamfer(rv, mask_logits, future, dirs, win=(1, 3), huber=3.0):
    """A differentiable, pixel-local stand-in for the evaluated Chamfer distance.

    Exact all-pairs Chamfer costs 8k x 8k distances per frame and its backward on a
    CPU would triple the step time; but in a range image a point's nearest neighbour
    in the other cloud almost always lies within a few pixels, so the nearest one
    within (2 win[0] + 1) x (2 win[1] + 1) pixels (rows clipped, columns circular) is
    used instead. Points are what the evaluation compares: predicted = rv * ray where
    sigmoid(mask) >= 0.5 and rv > 0 (the selection carries no gradient, the ranges do,
    so ranges the mask keeps at pixels the target lacks are trained too); target = the
    scan's own x, y, z. Per point the squared distance is Huber-capped at `huber` metres
    (quadratic below, linear above) so a few far outliers do not swamp the gradient.
    Returns mean_p min_q + mean_q min_p per frame, averaged over frames.
    """
    b, n, h, w = rv.shape
    big = 1e4
    tv = future[:, :, 0] > 0
    txyz = future[:, :, 1:4]
    pv = ((torch.sigmoid(mask_logits) >= 0.5) & (rv > 0)).detach()
    pxyz = rv.unsqueeze(2) * dirs

    def shifted(x, dh, dw, fill):
        x = torch.roll(x, shifts=dw, dims=-1)
        if dh == 0:
            return x
        pad = torch.full_like(x[..., :abs(dh), :], fill)
        return torch.cat([pad, x[..., :-dh, :]], -2) if dh > 0 else torch.cat([x[..., -dh:, :], pad], -2)

    def nn_sq(a, a_ok, bpts, b_ok):
        best = torch.full(a.shape[:2] + a.shape[3:], big, dtype=a.dtype)
        for dh in range(-win[0], win[0] + 1):
            for dw in range(-win[1], win[1] + 1):
                bs = shifted(bpts, dh, dw, 0.0)
                ok = shifted(b_ok, dh, dw, False)
                d = ((a - bs) ** 2).sum(2)
                best = torch.minimum(best, torch.where(ok, d, torch.full_like(d, big)))
        keep = a_ok & (best < big)
        c2 = huber * huber
        rho = torch.where(best <= c2, best, 2.0 * huber * torch.sqrt(best.clamp_min(c2)) - c2)
        cnt = keep.sum(dim=(2, 3)).clamp_min(1)
        return (rho * keep).sum(dim=(2, 3)) / cnt

    return (nn_sq(pxyz, pv, txyz, tv) + nn_sq(txyz, tv, pxyz, pv)).mean()


def save_ckpt(path, net, opt, cfg, step, epoch, extra=None):
    tmp = path + ".tmp"
    torch.save({"epoch": epoch, "global_step": step, "pytorch-lightning_version": "none",
                "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
                "hyper_parameters": cfg,
                "optimizer_states": [opt.state_dict()] if opt is not None else [],
                "train_info": extra or {}}, tmp)
    os.replace(tmp, path)


@torch.no_grad()
def val_losses(net, ds, cfg, batch, a, dirs):
    net.eval()
    tot = np.zeros(4)
    n = 0
    for i in range(0, len(ds), batch):
        items = [ds[j] for j in range(i, min(len(ds), i + batch))]
        past = torch.stack([p for p, _ in items])
        fut = torch.stack([f for _, f in items])
        rv, ml = net(past)
        loss, l1, bce = loss_fn(rv, ml, fut, cfg)
        cdl = local_chamfer(rv, ml, fut, dirs, a.cd_window, a.cd_huber)
        loss = loss + a.cd_weight * cdl
        tot += np.array([loss.item(), l1.item(), bce.item(), cdl.item()]) * len(items)
        n += len(items)
    net.train()
    return tot / n


def train(a):
    torch.manual_seed(a.seed)
    random.seed(a.seed)
    np.random.seed(a.seed)
    torch.set_num_threads(a.threads)
    meta = json.load(open(os.path.join(a.cache, "cache.json")))
    if meta["preset"] != a.preset:
        raise SystemExit(f"cache made with preset {meta['preset']}, not {a.preset}")
    cfg = build_cfg(a, meta["height"], meta["width"])
    frames = load_cache(a.cache, a.train_seqs, exclude=set(a.val_seqs or []))
    ds = Windows(frames, a.m, a.m)
    val_ds = None
    if a.val_seqs:
        vf = load_cache(a.cache, a.val_seqs)
        val_ds = Windows(vf, a.m, a.m, stride=a.val_stride)
    print(f"train: {len(frames)} sequences {sorted(frames)}, {len(ds)} samples; "
          f"val: {len(val_ds) if val_ds else 0} samples; {meta['height']}x{meta['width']}",
          flush=True)
    os.makedirs(a.out, exist_ok=True)
    g = torch.Generator().manual_seed(a.seed)
    net = ar.ATPPNet(cfg)
    opt = torch.optim.Adam(net.parameters(), lr=a.lr)
    step, epoch = 0, 0
    last = os.path.join(a.out, "last.ckpt")
    if a.resume and os.path.exists(last):
        ck = torch.load(last, map_location="cpu", weights_only=False)
        net.load_state_dict(ck["state_dict"])
        if ck.get("optimizer_states"):
            opt.load_state_dict(ck["optimizer_states"][0])
        step, epoch = ck["global_step"], ck["epoch"]
        g.manual_seed(a.seed + 7919 * (step + 1))
        torch.manual_seed(a.seed + 104729 * (step + 1))
        print(f"resumed from {last} at step {step}", flush=True)
    elif a.init_from:
        # fine-tuning: weights (and Adam's moments) of an earlier run, a fresh schedule
        ck = torch.load(a.init_from, map_location="cpu", weights_only=False)
        net.load_state_dict(ck["state_dict"])
        if ck.get("optimizer_states"):
            opt.load_state_dict(ck["optimizer_states"][0])
        print(f"initialised from {a.init_from} (its step {ck['global_step']})", flush=True)
    if a.init_output_bias and step == 0 and not a.init_from:
        # start at the best constant prediction: median valid range, valid fraction
        r = torch.cat([x[::10, 0].reshape(-1) for x in frames.values()])
        valid = r > 0
        lo, hi = float(cfg["DATA_CONFIG"]["MIN_RANGE"]), float(cfg["DATA_CONFIG"]["MAX_RANGE"])
        p_r = float(((r[valid].median() - lo) / (hi - lo)).clamp(0.01, 0.99))
        p_m = float(valid.double().mean().clamp(0.01, 0.99))
        with torch.no_grad():
            b = net.output_layer.conv.bias
            b[0] = math.log(p_r / (1 - p_r))
            b[1] = math.log(p_m / (1 - p_m))
        print(f"output bias init: range {lo + p_r * (hi - lo):.2f} m, mask p {p_m:.3f}", flush=True)
    start_step = step
    dirs = ray_dirs(cfg["DATA_CONFIG"], meta["height"], meta["width"])
    n_par = sum(p.numel() for p in net.parameters())
    info = {"args": vars(a), "start_step": start_step, "cache": meta, "parameters": n_par, "train_samples": len(ds),
            "val_samples": len(val_ds) if val_ds else 0, "torch": str(torch.__version__),
            "host_cpus": os.cpu_count(), "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    log_path = os.path.join(a.out, "log.csv")
    val_path = os.path.join(a.out, "val.csv")
    new_log = not (a.resume and os.path.exists(log_path))
    logf = open(log_path, "w" if new_log else "a", newline="")
    logw = csv.writer(logf)
    if new_log:
        logw.writerow(["step", "epoch", "lr", "loss", "range_l1", "mask_bce", "chamfer_local",
                       "elapsed_s"])
    valf = open(val_path, "w" if new_log else "a", newline="")
    valw = csv.writer(valf)
    if new_log:
        valw.writerow(["step", "loss", "range_l1", "mask_bce", "chamfer_local", "elapsed_s"])
    t0 = time.time()
    stopped = "steps"
    acc = np.zeros(4)
    nacc = 0
    net.train()
    while step < a.steps:
        perm = torch.randperm(len(ds), generator=g).tolist()
        for b0 in range(0, len(perm) - a.batch + 1, a.batch):
            items = [ds[j] for j in perm[b0:b0 + a.batch]]
            past = torch.stack([p for p, _ in items])
            fut = torch.stack([f for _, f in items])
            if a.roll:
                sh = int(torch.randint(0, past.shape[-1], (1,), generator=g))
                past, fut = past.roll(sh, dims=-1), fut.roll(sh, dims=-1)
                if sh and a.cd_weight > 0:
                    # rolling by sh columns turns the scene by -2 pi sh / W about z: turn
                    # the target's x, y with it (only the range channel enters the network)
                    ang = -2.0 * math.pi * sh / past.shape[-1]
                    c, s_ = math.cos(ang), math.sin(ang)
                    x, y = fut[:, :, 1].clone(), fut[:, :, 2].clone()
                    hole = fut[:, :, 0] <= 0
                    fut[:, :, 1] = torch.where(hole, x, c * x - s_ * y)
                    fut[:, :, 2] = torch.where(hole, y, s_ * x + c * y)
            lr = lr_at(step, a)
            for pg in opt.param_groups:
                pg["lr"] = lr
            rv, ml = net(past)
            loss, l1, bce = loss_fn(rv, ml, fut, cfg)
            if a.cd_weight > 0:
                cdl = local_chamfer(rv, ml, fut, dirs, a.cd_window, a.cd_huber)
                loss = loss + a.cd_weight * cdl
            else:
                cdl = torch.zeros(())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if a.clip > 0:
                torch.nn.utils.clip_grad_norm_(net.parameters(), a.clip)
            opt.step()
            step += 1
            acc += np.array([loss.item(), l1.item(), bce.item(), cdl.item()])
            nacc += 1
            el = time.time() - t0
            if step % a.log_every == 0 or step == 1:
                m_ = acc / nacc
                logw.writerow([step, epoch, f"{lr:.6g}", f"{m_[0]:.5f}", f"{m_[1]:.5f}",
                               f"{m_[2]:.5f}", f"{m_[3]:.5f}", f"{el:.1f}"])
                logf.flush()
                print(f"step {step}/{a.steps} ep {epoch} lr {lr:.2e}: loss {m_[0]:.4f} "
                      f"(L1 {m_[1]:.3f} m, BCE {m_[2]:.4f}, CD~ {m_[3]:.3f}) {el:.0f} s "
                      f"({el / max(1, step - start_step):.2f} s/step)", flush=True)
                acc[:] = 0
                nacc = 0
            timeout = a.max_minutes > 0 and el > a.max_minutes * 60
            if val_ds is not None and (step % a.val_every == 0 or step == a.steps or timeout):
                v = val_losses(net, val_ds, cfg, a.batch * 2, a, dirs)
                valw.writerow([step, f"{v[0]:.5f}", f"{v[1]:.5f}", f"{v[2]:.5f}", f"{v[3]:.5f}",
                               f"{time.time() - t0:.1f}"])
                valf.flush()
                print(f"  val @ {step}: loss {v[0]:.4f} (L1 {v[1]:.3f} m, BCE {v[2]:.4f}, "
                      f"CD~ {v[3]:.3f})",
                      flush=True)
            if step % a.ckpt_every == 0 or step == a.steps or timeout:
                info.update(steps_done=step, elapsed_s=round(time.time() - t0, 1))
                save_ckpt(last, net, opt, cfg, step, epoch, info)
                if step % a.snapshot_every == 0:
                    save_ckpt(os.path.join(a.out, f"step_{step}.ckpt"), net, None, cfg, step,
                              epoch, info)
            if timeout:
                stopped = f"max-minutes ({a.max_minutes}) at step {step}"
                break
            if step >= a.steps:
                break
        epoch += 1
        if stopped != "steps":
            break
    info.update(steps_done=step, epochs=epoch, elapsed_s=round(time.time() - t0, 1),
                stopped_by=stopped,
                finished=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    save_ckpt(last, net, opt, cfg, step, epoch, info)
    with open(os.path.join(a.out, "run.json"), "w") as f:
        json.dump(info, f, indent=1, default=str)
    print(f"done: {step} steps in {info['elapsed_s']} s ({stopped}); {last}", flush=True)
    return 0


# ----------------------------------------------------------------------------
# eval: model vs copy-the-last-scan on held-out sequences
# ----------------------------------------------------------------------------

def load_model(path):
    if path.endswith(".safetensors"):
        net, cfg = ar.load_safetensors_model(path)
        return net.float().eval(), cfg
    ck = torch.load(path, map_location="cpu", weights_only=False)
    cfg = ck["hyper_parameters"]
    net = ar.ATPPNet(cfg)
    net.load_state_dict(ck["state_dict"])
    return net.eval(), cfg


@torch.no_grad()
def evaluate(a):
    torch.set_num_threads(a.threads)
    net, cfg = load_model(a.weights)
    m, n = cfg["MODEL"]["N_PAST_STEPS"], cfg["MODEL"]["N_FUTURE_STEPS"]
    meta = json.load(open(os.path.join(a.cache, "cache.json")))
    if (meta["height"], meta["width"]) != (cfg["DATA_CONFIG"]["HEIGHT"], cfg["DATA_CONFIG"]["WIDTH"]):
        raise SystemExit("cache resolution differs from the model's config")
    frames = load_cache(a.cache, a.sequences)
    ds = Windows(frames, m, n, stride=a.stride)
    if a.limit:
        ds.index = ds.index[:a.limit]
    keys = ("chamfer_per_step", "range_l1_per_step", "range_l1", "mask_bce")
    sums = {w: {k: 0.0 for k in keys} for w in ("model", "copy_last")}
    per_seq = {}
    t0 = time.time()
    for i in range(0, len(ds), a.batch):
        idx = list(range(i, min(len(ds), i + a.batch)))
        items = [ds[j] for j in idx]
        past = torch.stack([p for p, _ in items])
        fut = torch.stack([f for _, f in items])
        rv, ml = net(past)
        last = past[:, -1, 0]
        base_rv = last[:, None].expand(-1, n, -1, -1).clone()
        base_ml = torch.where(base_rv > 0, 30.0, -30.0)
        for j in range(len(idx)):
            seq = ds.index[idx[j]][0]
            for who, (r_, l_) in (("model", (rv[j:j + 1], ml[j:j + 1])),
                                  ("copy_last", (base_rv[j:j + 1], base_ml[j:j + 1]))):
                met = metrics_ref.metrics(r_, l_, fut[j:j + 1], cfg)
                for k in keys:
                    sums[who][k] = sums[who][k] + met[k]
                ps = per_seq.setdefault(seq, {}).setdefault(who, {"n": 0, "cd": 0.0})
                ps["n"] += 1
                ps["cd"] = ps["cd"] + met["chamfer_per_step"]
        if (i // a.batch) % 10 == 0:
            print(f"  {idx[-1] + 1}/{len(ds)} samples, {time.time() - t0:.0f} s", flush=True)
    cnt = len(ds)
    res = {w: {k: np.round(np.asarray(v) / cnt, 5).tolist() for k, v in s.items()}
           for w, s in sums.items()}
    for w in res:
        res[w]["range_l1"] = res[w]["range_l1"][0]
        res[w]["mask_bce"] = res[w]["mask_bce"][0]
        res[w]["chamfer_mean"] = round(float(np.mean(res[w]["chamfer_per_step"])), 5)
    out = {"weights": os.path.basename(a.weights), "cache": meta, "sequences": sorted(frames),
           "samples": cnt, "window_stride": a.stride,
           "resolution": [cfg["DATA_CONFIG"]["HEIGHT"], cfg["DATA_CONFIG"]["WIDTH"]],
           "chamfer_units": "m^2 (sum of both directions' mean squared nearest-neighbour distance)",
           "range_l1_units": "m (mean over all pixels, invalid target pixels contribute 0)",
           "copy_last": "every future step = the last past range image; mask = its valid pixels",
           **res,
           "model_beats_copy_last_per_step": [bool(x < y) for x, y in zip(
               res["model"]["chamfer_per_step"], res["copy_last"]["chamfer_per_step"])],
           "per_sequence_chamfer_mean": {
               s: {w: round(float(np.mean(v["cd"] / v["n"])), 4) for w, v in d.items()}
               for s, d in sorted(per_seq.items())},
           "eval_seconds": round(time.time() - t0, 1)}
    print("step | CD model | CD copy-last | L1 model | L1 copy-last")
    for s in range(n):
        print(f"{s + 1} | {res['model']['chamfer_per_step'][s]:.4f} | "
              f"{res['copy_last']['chamfer_per_step'][s]:.4f} | "
              f"{res['model']['range_l1_per_step'][s]:.4f} | "
              f"{res['copy_last']['range_l1_per_step'][s]:.4f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
        print(f"wrote {a.json}")
    return 0


# ----------------------------------------------------------------------------

def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("prepare", help="project scans into a range-image cache")
    p.add_argument("--data", required=True, help="KITTI-format root (ROOT/sequences/<id>/velodyne)")
    p.add_argument("--sequences", nargs="*")
    p.add_argument("--out", required=True)
    p.add_argument("--preset", choices=["kitti", "nuscenes"], default="kitti")
    p.add_argument("--height", type=int, default=16)
    p.add_argument("--width", type=int, default=512)
    p.add_argument("--force", action="store_true")

    t = sub.add_parser("train", help="train on a cache")
    t.add_argument("--cache", required=True)
    t.add_argument("--train-seqs", nargs="*", help="default: every cached sequence not in --val-seqs")
    t.add_argument("--val-seqs", nargs="*", default=[])
    t.add_argument("--val-stride", type=int, default=10, help="window stride of the val set")
    t.add_argument("--val-every", type=int, default=500)
    t.add_argument("--out", required=True)
    t.add_argument("--preset", choices=["kitti", "nuscenes"], default="kitti")
    t.add_argument("--channels", type=int, nargs="+", default=[16, 32, 64, 128])
    t.add_argument("--skips", type=int, nargs="*", default=[32, 64])
    t.add_argument("--ch3d", type=int, nargs="+", default=[256])
    t.add_argument("--m", type=int, default=5, help="N_PAST_STEPS = N_FUTURE_STEPS")
    t.add_argument("--steps", type=int, default=2400)
    t.add_argument("--batch", type=int, default=2)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--lr-min", type=float, default=5e-5)
    t.add_argument("--warmup", type=int, default=50)
    t.add_argument("--clip", type=float, default=5.0, help="gradient-norm clip (0: off)")
    t.add_argument("--roll", type=int, default=1, help="random width roll augmentation (1/0)")
    t.add_argument("--seed", type=int, default=43)
    t.add_argument("--threads", type=int, default=1)
    t.add_argument("--log-every", type=int, default=25)
    t.add_argument("--ckpt-every", type=int, default=100)
    t.add_argument("--snapshot-every", type=int, default=500)
    t.add_argument("--max-minutes", type=float, default=0, help="safety stop (0: none)")
    t.add_argument("--init-output-bias", type=int, default=1,
                   help="1: output-layer biases start at the training set's median range and "
                        "valid fraction (0: PyTorch default init)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/last.ckpt")
    t.add_argument("--init-from", help="start from this checkpoint's weights and Adam state "
                   "with a fresh schedule (fine-tuning); ignored when --resume finds OUT/last.ckpt")
    t.add_argument("--l1-weight", type=float, default=1.0,
                   help="LOSS_WEIGHT_RANGE_VIEW (the reference config's 1.0)")
    t.add_argument("--cd-weight", type=float, default=0.0,
                   help="weight of the pixel-local Chamfer term (the reference's "
                        "LOSS_WEIGHT_CHAMFER_DISTANCE; 0: off, as the reference config)")
    t.add_argument("--cd-window", type=int, nargs=2, default=[1, 3], metavar=("DH", "DW"),
                   help="half-size in rows and columns of the neighbourhood searched")
    t.add_argument("--cd-huber", type=float, default=3.0,
                   help="metres beyond which a point's squared distance grows linearly")

    e = sub.add_parser("eval", help="held-out evaluation vs copy-last")
    e.add_argument("--weights", required=True, help=".ckpt or .safetensors")
    e.add_argument("--cache", required=True)
    e.add_argument("--sequences", nargs="*")
    e.add_argument("--stride", type=int, default=1, help="window stride")
    e.add_argument("--limit", type=int, default=0)
    e.add_argument("--batch", type=int, default=8)
    e.add_argument("--threads", type=int, default=1)
    e.add_argument("--json")
    return ap.parse_args(argv)


def main(argv=None):
    a = parse(argv)
    return {"prepare": prepare, "train": train, "eval": evaluate}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
