"""Independent PyTorch reference of ATPPNet inference.

Written from /work/shared/reference/ATPPNET_SPEC.md (the contract).  Parameter
and buffer names follow the spec's key table, so a real (or golden) checkpoint
loads with ``load_state_dict(strict=True)``.

Inference semantics are the contract (eval mode: dropout is identity, batch
norms use running statistics); train mode (batch statistics, dropout 0.2 on the
Conv-LSTM inputs as in the reference) exists for tools/train.py.  ``ablate`` switches break one semantic rule at a
time; they exist only for tools/reference/ablate.py.

Usage:
    cfg = yaml.safe_load(text)              # reference YAML structure
    net = ATPPNet(cfg).eval()
    rv, mask_logits = net(past)             # past [B, M, C, H, W], channel 0 used
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

LRELU_SLOPE = 0.01
BN_EPS = 1e-5
IN_EPS = 1e-5

# Names of the semantic rules ablate.py can break (see ATPPNet.__init__).
ABLATIONS = (
    "zero_pad",        # circular width padding replaced by zero padding
    "no_relu6_in",     # no ReLU6 on Conv-LSTM cell inputs
    "no_dilation",     # spatial-gate 3x3 conv with dilation 1 / padding 1
    "permute3d",       # 3D branch uses a permute instead of a memory view
    "skip_norm",       # shared time-axis BatchNorm3d `norm` skipped
    "swap_concat",     # decoder input concat(g, ctx) instead of concat(ctx, g)
    "no_chan_in",      # channel gate without its normalisation over channels
)


# ----------------------------------------------------------------------------
# functional helpers (also used by the per-kernel golden generator)
# ----------------------------------------------------------------------------

def wrap_pad_last(x: torch.Tensor, p: int) -> torch.Tensor:
    """Circular padding of the last axis by p on both sides (any p >= 0)."""
    if p == 0:
        return x
    w = x.shape[-1]
    idx = torch.arange(-p, w + p, device=x.device) % w
    return x.index_select(x.dim() - 1, idx)


def conv2d_ref(x, weight, bias=None, stride=(1, 1), padding=(0, 0),
               dilation=(1, 1), circular=False):
    """2-D conv; circular=True: width padding wraps around, height pads zeros."""
    if circular:
        x = wrap_pad_last(x, padding[1])
        padding = (padding[0], 0)
    return F.conv2d(x, weight, bias, stride=stride, padding=padding,
                    dilation=dilation)


def conv3d_ref(x, weight, bias=None, stride=(1, 1, 1), padding=(0, 0, 0),
               circular=False):
    """3-D conv over [N, C, T, H, W]; circular=True wraps W, zeros in T and H."""
    if circular:
        x = wrap_pad_last(x, padding[2])
        padding = (padding[0], padding[1], 0)
    return F.conv3d(x, weight, bias, stride=stride, padding=padding)


def instance_norm_hw(x: torch.Tensor) -> torch.Tensor:
    """Normalise each (sample, channel) plane over its spatial axes.

    Biased variance, eps 1e-5, no affine, statistics of the input itself.
    A 1x1 plane normalises to 0 (x - mean == 0)."""
    dims = tuple(range(2, x.dim()))
    mean = x.mean(dim=dims, keepdim=True)
    var = ((x - mean) ** 2).mean(dim=dims, keepdim=True)
    return (x - mean) / torch.sqrt(var + IN_EPS)


def norm_over_channels(x: torch.Tensor) -> torch.Tensor:
    """x [B, C, 1]: normalise across the C channels of each sample."""
    mean = x.mean(dim=1, keepdim=True)
    var = ((x - mean) ** 2).mean(dim=1, keepdim=True)
    return (x - mean) / torch.sqrt(var + IN_EPS)


def lrelu(x):
    return F.leaky_relu(x, LRELU_SLOPE)


# ----------------------------------------------------------------------------
# modules (attribute names == state-dict key names of the reference)
# ----------------------------------------------------------------------------

class PadConv2d(nn.Module):
    """Holds `.conv` (nn.Conv2d without built-in padding); pads itself."""

    def __init__(self, cin, cout, k, stride=(1, 1), padding=(0, 0),
                 dilation=(1, 1), bias=False, circular=True, owner=None):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, stride=stride, padding=0,
                              dilation=dilation, bias=bias)
        self.pad = tuple(padding)
        self.circular = circular
        self._owner = [owner]  # list: keep the back-reference out of children

    def forward(self, x):
        owner = self._owner[0]
        circ = self.circular and not (owner is not None and owner.abl("zero_pad"))
        return conv2d_ref(x, self.conv.weight, self.conv.bias, self.conv.stride,
                          self.pad, self.conv.dilation, circ)


class PadConv3d(nn.Module):
    def __init__(self, cin, cout, k, stride=(1, 1, 1), padding=(0, 0, 0),
                 bias=False, circular=True, owner=None):
        super().__init__()
        self.conv = nn.Conv3d(cin, cout, k, stride=stride, padding=0, bias=bias)
        self.pad = tuple(padding)
        self.circular = circular
        self._owner = [owner]

    def forward(self, x):
        owner = self._owner[0]
        circ = self.circular and not (owner is not None and owner.abl("zero_pad"))
        return conv3d_ref(x, self.conv.weight, self.conv.bias, self.conv.stride,
                          self.pad, circ)


class Norm(nn.Module):
    """`.norm` = BatchNorm2d / BatchNorm3d (eval: running statistics)."""

    def __init__(self, n, dims=2):
        super().__init__()
        self.norm = (nn.BatchNorm2d if dims == 2 else nn.BatchNorm3d)(n, eps=BN_EPS)

    def forward(self, x):
        return self.norm(x)


class DownBlock(nn.Module):
    def __init__(self, cin, cout, circ, owner):
        super().__init__()
        self.conv0 = PadConv2d(cin, cin, (3, 3), padding=(1, 1), circular=circ, owner=owner)
        self.norm0 = Norm(cin)
        self.conv1 = PadConv2d(cin, cout, (2, 4), stride=(2, 4), circular=circ, owner=owner)
        self.norm1 = Norm(cout)

    def forward(self, x):
        x = lrelu(self.norm0(self.conv0(x)))
        return lrelu(self.norm1(self.conv1(x)))


class UpBlock(nn.Module):
    def __init__(self, cin, cout, skip, circ, owner):
        super().__init__()
        self.skip = skip
        if skip:
            self.conv_skip = PadConv2d(2 * cin, cin, (3, 3), padding=(1, 1),
                                       circular=circ, owner=owner)
            self.norm_skip = Norm(cin)
        self.conv0 = nn.ConvTranspose2d(cin, cin, (2, 4), stride=(2, 4), bias=False)
        self.norm0 = Norm(cin)
        self.conv1 = PadConv2d(cin, cout, (3, 3), padding=(1, 1), circular=circ, owner=owner)
        self.norm1 = Norm(cout)

    def forward(self, x, skip=None):
        if self.skip:
            x = torch.cat((x, skip), dim=1)
            x = lrelu(self.norm_skip(self.conv_skip(x)))
        x = lrelu(self.norm0(self.conv0(x)))
        return lrelu(self.norm1(self.conv1(x)))


class DownBlock3D(nn.Module):
    def __init__(self, cin, cout, t, circ, owner):
        super().__init__()
        self.conv0 = PadConv3d(cin, cin, (3, 3, 3), padding=(1, 1, 1), circular=circ, owner=owner)
        self.norm0 = Norm(cin, 3)
        self.conv1 = PadConv3d(cin, cout, (t, 2, 4), stride=(1, 2, 4), circular=circ, owner=owner)
        self.norm1 = Norm(cout, 3)

    def forward(self, x):
        x = lrelu(self.norm0(self.conv0(x)))
        return lrelu(self.norm1(self.conv1(x)))


class UpBlock3D(nn.Module):
    def __init__(self, cin, cout, t, circ, owner):
        super().__init__()
        self.conv0 = nn.ConvTranspose3d(cin, cin, (t, 2, 4), stride=(1, 2, 4), bias=False)
        self.norm0 = Norm(cin, 3)
        self.conv1 = PadConv3d(cin, cout, (3, 3, 3), padding=(1, 1, 1), circular=circ, owner=owner)
        self.norm1 = Norm(cout, 3)

    def forward(self, x):
        x = lrelu(self.norm0(self.conv0(x)))
        return lrelu(self.norm1(self.conv1(x)))


class CNN3DBlock(nn.Module):
    def __init__(self, c2d, chans, tks, skips, circ, owner):
        super().__init__()
        if len(skips) != 0:
            raise ValueError("SKIP_IF_3D_CHANNEL_SIZE must be empty (3D skips are "
                             "broken in the reference)")
        self._owner = [owner]
        self.input_layer = PadConv3d(c2d, chans[0], (1, 1, 1), bias=True, circular=circ, owner=owner)
        self.DownLayers = nn.ModuleList(
            DownBlock3D(chans[i], chans[i + 1], tks[i], circ, owner)
            for i in range(len(chans) - 1))
        self.UpLayers = nn.ModuleList(
            UpBlock3D(chans[i + 1], chans[i], tks[i], circ, owner)
            for i in reversed(range(len(chans) - 1)))
        self.output_layer = PadConv3d(chans[0], c2d, (1, 1, 1), bias=True, circular=circ, owner=owner)

    def forward(self, e):
        """e [B, M, C, h, w] contiguous -> [B*M, C, h, w]."""
        b, m, c, h, w = e.shape
        permute = self._owner[0] is not None and self._owner[0].abl("permute3d")
        if permute:
            x = e.permute(0, 2, 1, 3, 4).contiguous()
        else:
            x = e.contiguous().view(b, c, m, h, w)   # memory reinterpretation
        x = self.input_layer(x)
        for l in self.DownLayers:
            x = l(x)
        for l in self.UpLayers:
            x = l(x)
        x = self.output_layer(x)                      # [B, C, M, h, w]
        if permute:
            return x.permute(0, 2, 1, 3, 4).reshape(b * m, c, h, w)
        return x.contiguous().view(b * m, c, h, w)


class ConvLSTMCell(nn.Module):
    def __init__(self, cx, ch):
        super().__init__()
        self.hidden = ch
        self.conv = nn.Conv2d(cx + ch, 4 * ch, 3, padding=1, bias=True)

    def forward(self, x, h, c):
        z = self.conv(torch.cat((x, h), dim=1))
        zi, zf, zg, zo = torch.split(z, self.hidden, dim=1)
        c2 = torch.sigmoid(zf) * c + torch.sigmoid(zi) * F.relu6(zg)
        h2 = torch.sigmoid(zo) * F.relu6(c2)
        return h2, c2


class ConvLSTMStack(nn.Module):
    def __init__(self, cx, ch, owner, layers=3):
        super().__init__()
        self._owner = [owner]
        self.cell_list = nn.ModuleList(
            ConvLSTMCell(cx if k == 0 else ch, ch) for k in range(layers))
        self.dropout = nn.Dropout(p=0.2)   # training only (identity in eval)

    def forward(self, seq, state=None):
        """seq [B, T, Cx, h, w]; state: list of (h, c) per layer or None.
        Returns (last layer's h for all steps [B, T, C, h, w], final states)."""
        b, t, _, hh, ww = seq.shape
        ch = self.cell_list[0].hidden
        if state is None:
            z = seq.new_zeros(b, ch, hh, ww)
            state = [(z, z) for _ in self.cell_list]
        relu6_in = not (self._owner[0] is not None and self._owner[0].abl("no_relu6_in"))
        inputs = [seq[:, i] for i in range(t)]
        new_state = []
        for k, cell in enumerate(self.cell_list):
            h, c = state[k]
            outs = []
            for x in inputs:
                if relu6_in:
                    x = F.relu6(x)
                h, c = cell(self.dropout(x), h, c)
                outs.append(h)
            inputs = outs
            new_state.append((h, c))
        return torch.stack(inputs, dim=1), new_state


class _Holder(nn.Module):
    """Plain container so that submodule names match the reference keys."""


class AttentionBlock(nn.Module):
    def __init__(self, c, owner):
        super().__init__()
        if (2 * c) % 8 != 0:
            raise ValueError("attention needs 2C divisible by 8")
        r = 2 * c // 8
        self._owner = [owner]
        self.W_l = nn.Conv2d(c, c, 1, bias=True)
        self.W_g = nn.Conv2d(c, c, 1, bias=True)
        self.gate_c = _Holder()
        self.gate_c.gate_c_fc_reduce0 = nn.Conv1d(2 * c, c, 1, bias=True)
        self.gate_s = _Holder()
        self.gate_s.gate_s_conv_reduce0 = nn.Conv2d(2 * c, r, 1, bias=True)
        self.gate_s.gate_s_conv_reduce_di_0 = nn.Conv2d(r, r, 3, padding=4, dilation=4, bias=True)
        self.gate_s.gate_s_conv_final = nn.Conv2d(r, 1, 1, bias=True)

    def forward(self, window, g):
        """window [B, T, C, h, w], g [B, C, h, w] -> context [B, C, h, w]."""
        owner = self._owner[0]
        abl = (lambda n: owner is not None and owner.abl(n))
        b, t, c, hh, ww = window.shape
        g_ = self.W_g(g)
        di = self.gate_s.gate_s_conv_reduce_di_0
        ctx = torch.zeros_like(g)
        for tau in range(t):
            l = window[:, tau]
            j = F.relu(torch.cat((self.W_l(l), g_), dim=1))
            # channel gate
            avg = j.mean(dim=(2, 3)).unsqueeze(-1)            # [B, 2C, 1]
            mc = self.gate_c.gate_c_fc_reduce0(avg)           # [B, C, 1]
            if not abl("no_chan_in"):
                mc = norm_over_channels(mc)
            mc = F.relu(mc).view(b, c, 1, 1)
            # spatial gate
            s = F.relu(instance_norm_hw(self.gate_s.gate_s_conv_reduce0(j)))
            if abl("no_dilation"):
                s = F.conv2d(s, di.weight, di.bias, padding=1, dilation=1)
            else:
                s = F.conv2d(s, di.weight, di.bias, padding=4, dilation=4)
            s = F.relu(instance_norm_hw(s))
            ms = self.gate_s.gate_s_conv_final(s)             # [B, 1, h, w]
            ctx = ctx + l * torch.sigmoid(mc * ms)
        return ctx


# ----------------------------------------------------------------------------
# the network
# ----------------------------------------------------------------------------

class ATPPNet(nn.Module):
    def __init__(self, cfg: dict, ablate: str | None = None, n_inputs: int = 1):
        super().__init__()
        if ablate is not None and ablate not in ABLATIONS:
            raise ValueError(f"unknown ablation {ablate}")
        self.ablate = ablate
        m = cfg["MODEL"]
        d = cfg["DATA_CONFIG"]
        self.min_range = float(d["MIN_RANGE"])
        self.max_range = float(d["MAX_RANGE"])
        self.mask_threshold = float(m.get("MASK_THRESHOLD", 0.5))
        self.n_past = int(m["N_PAST_STEPS"])
        self.n_future = int(m["N_FUTURE_STEPS"])
        if self.n_past != self.n_future:
            raise ValueError("N_PAST_STEPS must equal N_FUTURE_STEPS")
        if m.get("NORM", "batch") != "batch":
            raise ValueError("only NORM: batch is supported")
        ch = list(m["CHANNELS"])
        skips = list(m["SKIP_IF_CHANNEL_SIZE"])
        if ch[0] in skips:
            raise ValueError("CHANNELS[0] cannot be a skip size")
        circ = bool(m.get("CIRCULAR_PADDING", True))
        self.channels = ch
        self.skips = skips

        mean = d.get("MEAN", [0.0] * 5)
        std = d.get("STD", [1.0] * 5)
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32))

        self.CNN3D_block = CNN3DBlock(ch[-1], list(m["3D_CHANNELS"]),
                                      list(m.get("TEMPORAL_KERNEL_SIZE", [])),
                                      list(m.get("SKIP_IF_3D_CHANNEL_SIZE", [])),
                                      circ, self)
        self.conv_skip = PadConv2d(2 * ch[-1], ch[-1], (3, 3), padding=(1, 1),
                                   circular=True, owner=self)
        self.input_layer = PadConv2d(n_inputs, ch[0], (1, 1), bias=True,
                                     circular=True, owner=self)
        self.DownLayers = nn.ModuleList(
            DownBlock(ch[i], ch[i + 1], circ, self) for i in range(len(ch) - 1))
        self.level_after_down = [ch[i + 1] in skips for i in range(len(ch) - 1)]
        self.UpLayers = nn.ModuleList(
            UpBlock(ch[i + 1], ch[i], ch[i + 1] in skips, circ, self)
            for i in reversed(range(len(ch) - 1)))
        self.output_layer = PadConv2d(ch[0], 2, (1, 1), bias=True, circular=True, owner=self)

        level_ch = [c for c in ch if c in skips] + [ch[-1]]
        self.level_channels = level_ch
        self.encoder = nn.ModuleList(ConvLSTMStack(c, c, self) for c in level_ch)
        self.decoder = nn.ModuleList(ConvLSTMStack(2 * c, c, self) for c in level_ch)
        self.attention = nn.ModuleList(AttentionBlock(c, self) for c in level_ch)
        self.norm = nn.BatchNorm3d(self.n_past, eps=BN_EPS)

    def abl(self, name: str) -> bool:
        return self.ablate == name

    def forward(self, past: torch.Tensor):
        b, m, _, hgt, wid = past.shape
        n = self.n_future
        if m != self.n_past:
            raise ValueError(f"expected {self.n_past} past frames, got {m}")
        x = past[:, :, 0:1].reshape(b * m, 1, hgt, wid)
        x = self.input_layer(x)
        levels = []
        for blk, is_level in zip(self.DownLayers, self.level_after_down):
            x = blk(x)
            if is_level:
                levels.append(x)
        levels.append(x)

        _, c, h, w = x.shape
        t3 = self.CNN3D_block(x.reshape(b, m, c, h, w))

        dec_out = []
        for s, feat in enumerate(levels):
            _, c, h, w = feat.shape
            seq = feat.reshape(b, m, c, h, w)
            enc, state = self.encoder[s](seq)
            window = enc if self.abl("skip_norm") else self.norm(enc)
            g = window[:, -1]
            outs = []
            for _k in range(n):
                ctx = self.attention[s](window, g)
                inp = torch.cat((g, ctx) if self.abl("swap_concat") else (ctx, g), dim=1)
                y, state = self.decoder[s](inp.unsqueeze(1), state)
                g = y[:, -1]
                outs.append(g)
                window = torch.cat((window[:, 1:], g.unsqueeze(1)), dim=1)
            dec_out.append(torch.stack(outs, dim=1).reshape(b * n, c, h, w))

        x = dec_out.pop()
        x = self.conv_skip(torch.cat((x, t3), dim=1))
        for blk in self.UpLayers:
            x = blk(x, dec_out.pop()) if blk.skip else blk(x)
        y = self.output_layer(x).reshape(b, n, 2, hgt, wid)
        rv = self.min_range + torch.sigmoid(y[:, :, 0]) * (self.max_range - self.min_range)
        return rv, y[:, :, 1]


def load_safetensors_model(path: str, dtype=torch.float32, ablate=None):
    """Build the model from a weights file with metadata `config`; returns (net, cfg)."""
    import yaml
    from safetensors import safe_open
    from safetensors.torch import load_file
    with safe_open(path, "pt") as f:
        meta = f.metadata() or {}
    cfg = yaml.safe_load(meta["config"])
    sd = load_file(path)
    if "generated" in meta:
        import json
        from .gen_weights import gen_tensor
        for name, spec in json.loads(meta["generated"]).items():
            sd[name] = torch.from_numpy(gen_tensor(spec["seed"], spec["scale"], spec["shape"]))
    net = ATPPNet(cfg, ablate=ablate)
    sd = {k: (v.to(torch.float32) if v.is_floating_point() else v) for k, v in sd.items()}
    net.load_state_dict(sd, strict=True)
    net = net.to(dtype).eval()
    return net, cfg
