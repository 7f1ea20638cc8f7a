"""Train the reference ATPPNet on KITTI-format LiDAR sequences (skeleton).

    /work/venv/bin/python tools/reference/train.py --data ROOT [--sequences 00 01] \
        [--preset kitti|nuscenes] [--height 16 --width 128] [--channels 8 16 32] \
        [--skips 16] [--ch3d 32] [--steps 1000] [--batch 2] [--lr 3e-4] \
        --out run_dir
    /work/venv/bin/python tools/reference/train.py --selftest

Data: ROOT/sequences/<NN>/velodyne/*.bin (or ROOT/<NN>/velodyne, or a velodyne
folder itself): float32 x, y, z, intensity per point, frames in file-name order.
Each scan is projected with the spec's projection (loss_ref.project_scan) at the
chosen (reduced) resolution into range/x/y/z images; a sample is M consecutive
past frames (oldest first) and the N following ones, as in the reference loader.
Loss as in the reference: L1 of rv (pixels with target -1 forced to -1) +
BCE-with-logits of the mask (target range != -1), weights from TRAIN.*; Adam
with StepLR. Saves a Lightning-style checkpoint (state_dict + hyper_parameters)
and converts it with tools/convert_checkpoint.py to <out>/model.safetensors.
"""

from __future__ import annotations

import argparse
import glob
import os
import random
import sys
import tempfile
import time

import numpy as np
import torch
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))
import atppnet_ref as ar  # noqa: E402
import loss_ref  # noqa: E402
from make_goldens import KITTI_DATA, NUSC_DATA, make_cfg  # noqa: E402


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


class RangeSequences(torch.utils.data.Dataset):
    def __init__(self, seqs, cfg):
        m, n = cfg["MODEL"]["N_PAST_STEPS"], cfg["MODEL"]["N_FUTURE_STEPS"]
        self.m, self.n = m, n
        self.frames = {}
        self.index = []
        for name, files in seqs.items():
            imgs = [loss_ref.project_scan(load_bin(f)[:, :3], cfg["DATA_CONFIG"]) for f in files]
            self.frames[name] = torch.from_numpy(np.stack(imgs))
            for s in range(len(files) - m - n + 1):
                self.index.append((name, s))

    def __len__(self):
        return len(self.index)

    def __getitem__(self, i):
        name, s = self.index[i]
        x = self.frames[name]
        return x[s:s + self.m], x[s + self.m:s + self.m + self.n]


def loss_fn(rv, mask_logits, future, cfg):
    tgt = future[:, :, 0]
    invalid = tgt == -1.0
    pm = torch.where(invalid, torch.full_like(rv, -1.0), rv)
    l_rv = (pm - tgt).abs().mean()
    l_mask = F.binary_cross_entropy_with_logits(mask_logits, (~invalid).to(mask_logits.dtype))
    t = cfg["TRAIN"]
    loss = t["LOSS_WEIGHT_RANGE_VIEW"] * l_rv + t["LOSS_WEIGHT_MASK"] * l_mask
    return loss, l_rv.detach(), l_mask.detach()


def train(args):
    torch.manual_seed(args.seed)
    random.seed(args.seed)
    np.random.seed(args.seed)
    if args.threads:
        torch.set_num_threads(args.threads)
    data = KITTI_DATA if args.preset == "kitti" else NUSC_DATA
    cfg = make_cfg(data, args.height, args.width, args.channels, args.skips, args.ch3d,
                   tks=[2] * max(1, len(args.ch3d) - 1), M=args.m, N=args.m, seed=args.seed)
    cfg["TRAIN"].update(BATCH_SIZE=args.batch, LR=args.lr, MAX_EPOCH=args.epochs)
    seqs = find_sequences(args.data, args.sequences)
    if not seqs:
        raise SystemExit(f"no velodyne/*.bin sequences under {args.data}")
    ds = RangeSequences(seqs, cfg)
    if len(ds) == 0:
        raise SystemExit("sequences too short for M + N frames")
    print(f"{len(seqs)} sequences, {len(ds)} samples at {args.height}x{args.width}")
    dl = torch.utils.data.DataLoader(ds, batch_size=args.batch, shuffle=True, drop_last=False)
    device = torch.device(args.device)
    net = ar.ATPPNet(cfg).to(device)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=1, gamma=cfg["TRAIN"]["LR_DECAY"])
    step, epoch, t0 = 0, 0, time.time()
    while step < args.steps and epoch < args.epochs:
        net.train()
        for past, fut in dl:
            past, fut = past.to(device), fut.to(device)
            rv, ml = net(past)
            loss, l_rv, l_mask = loss_fn(rv, ml, fut, cfg)
            opt.zero_grad()
            loss.backward()
            opt.step()
            step += 1
            if step % args.log_every == 0 or step == 1:
                print(f"epoch {epoch} step {step}: loss {loss.item():.4f} (L1 {l_rv.item():.3f} m, "
                      f"BCE {l_mask.item():.4f}) {time.time() - t0:.1f} s")
            if step >= args.steps:
                break
        sched.step()
        epoch += 1
    os.makedirs(args.out, exist_ok=True)
    ckpt = os.path.join(args.out, "model.ckpt")
    torch.save({"epoch": epoch, "global_step": step, "pytorch-lightning_version": "none",
                "state_dict": {k: v.cpu() for k, v in net.state_dict().items()},
                "hyper_parameters": cfg}, ckpt)
    from convert_checkpoint import convert
    out = os.path.join(args.out, "model.safetensors")
    convert(ckpt, out, dtype="f32")
    # eval-mode metrics on the first sample
    net.eval()
    past, fut = ds[0]
    with torch.no_grad():
        rv, ml = net(past[None].to(device))
    met = loss_ref.metrics(rv.cpu(), ml.cpu(), fut[None], cfg)
    print(f"saved {ckpt} and {out}; sample 0: L1 {met['range_l1'][0]:.3f} m, "
          f"BCE {met['mask_bce'][0]:.4f}, CD {np.round(met['chamfer_per_step'], 2).tolist()}")
    return out


def selftest():
    """Tiny synthetic KITTI-format sequence, a few steps, checkpoint + conversion."""
    import scene
    with tempfile.TemporaryDirectory() as d:
        vdir = os.path.join(d, "sequences", "00", "velodyne")
        os.makedirs(vdir)
        dcfg = dict(KITTI_DATA, HEIGHT=32, WIDTH=256)
        rng = np.random.default_rng(0)
        world = scene.make_world(rng)
        for f in range(14):
            pts = scene.scan(world, f, dcfg, rng)
            np.concatenate([pts, np.zeros((len(pts), 1))], axis=1).astype(np.float32).tofile(
                os.path.join(vdir, f"{f:06d}.bin"))
        args = parse([f"--data={d}", f"--out={d}/run", "--steps=4", "--batch=2", "--height=16",
                      "--width=128", "--channels", "8", "16", "32", "--skips", "16", "--ch3d", "32",
                      "--log-every=1", "--threads=1"])
        out = train(args)
        net, _ = ar.load_safetensors_model(out)
        print("selftest OK: converted model loads strictly,", sum(p.numel() for p in net.parameters()),
              "parameters")


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data")
    ap.add_argument("--sequences", nargs="*")
    ap.add_argument("--out", default="runs/atppnet")
    ap.add_argument("--preset", choices=["kitti", "nuscenes"], default="kitti")
    ap.add_argument("--height", type=int, default=32)
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--channels", type=int, nargs="+", default=[16, 32, 64, 128])
    ap.add_argument("--skips", type=int, nargs="*", default=[32, 64])
    ap.add_argument("--ch3d", type=int, nargs="+", default=[256])
    ap.add_argument("--m", type=int, default=5, help="N_PAST_STEPS = N_FUTURE_STEPS")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--epochs", type=int, default=50)
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--seed", type=int, default=43)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--log-every", type=int, default=20)
    ap.add_argument("--selftest", action="store_true")
    return ap.parse_args(argv)


def main():
    a = parse()
    if a.selftest:
        selftest()
        return 0
    if not a.data:
        raise SystemExit("--data is required (or --selftest)")
    train(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
