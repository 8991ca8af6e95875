"""PyTorch definitions of the patchifier (two encoders + score network) and of the update block
in edge-list form, written to export to plain ONNX (no Unique, no ScatterND, no GatherElements)."""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from .config import ModelConfig

LN_EPS = 1e-3
NEG_BIG = -1e30  # initial value of the per-group max buffer (never read for an existing group)


def make_norm(kind: str, ch: int) -> nn.Module:
    if kind == "none":
        return nn.Identity()
    if kind == "instance":
        return nn.InstanceNorm2d(ch, affine=False, track_running_stats=False)
    if kind == "batch":
        return nn.BatchNorm2d(ch)
    raise ValueError(kind)


class ResBlock(nn.Module):
    """y = ReLU(n2(c2(ReLU(n1(c1 x))))); with by-pass: ReLU(x + y) (x through 1x1 conv + norm when the shape
    changes); without by-pass: y (same convolutions, no add, no 1x1 conv)."""

    def __init__(self, cin, cout, stride, norm, bypass):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1)
        self.norm1 = make_norm(norm, cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1)
        self.norm2 = make_norm(norm, cout)
        self.bypass = bypass
        self.down = None
        if bypass and (stride != 1 or cin != cout):
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride), make_norm(norm, cout))

    def forward(self, x):
        y = F.relu(self.norm1(self.conv1(x)))
        y = F.relu(self.norm2(self.conv2(y)))
        if not self.bypass:
            return y
        if self.down is not None:
            x = self.down(x)
        return F.relu(x + y)


class Encoder(nn.Module):
    """BasicEncoder4Evs(bins=5, dim=32, out=C): 1/4 resolution features, output divided by 4."""

    def __init__(self, out_ch, norm, bypass, bins=5, dim=32):
        super().__init__()
        self.conv1 = nn.Conv2d(bins, dim, 7, 2, 3)
        self.norm1 = make_norm(norm, dim)
        self.layer1 = nn.Sequential(ResBlock(dim, dim, 1, norm, bypass), ResBlock(dim, dim, 1, norm, bypass))
        self.layer2 = nn.Sequential(ResBlock(dim, 2 * dim, 2, norm, bypass), ResBlock(2 * dim, 2 * dim, 1, norm, bypass))
        self.conv2 = nn.Conv2d(2 * dim, out_ch, 1)

    def forward(self, x):
        x = F.relu(self.norm1(self.conv1(x)))
        x = self.layer2(self.layer1(x))
        return self.conv2(x) / 4.0


class ScoreNet(nn.Module):
    """DEVO patch scorer: 3x3 valid convs 5->8->16->32->1 (ReLU between), max-pool 4, sigmoid."""

    def __init__(self, bins=5):
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(bins, 8, 3), nn.ReLU(), nn.Conv2d(8, 16, 3), nn.ReLU(),
                                 nn.Conv2d(16, 32, 3), nn.ReLU(), nn.Conv2d(32, 1, 3), nn.MaxPool2d(4, 4))

    def forward(self, x):
        return torch.sigmoid(self.net(x))


class Patchifier(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.fnet = Encoder(cfg.ch_mf, cfg.fnorm, cfg.bypass)
        self.inet = Encoder(cfg.ch_cf, "none", cfg.bypass)
        self.scorer = ScoreNet()

    def output_names(self):
        return ["fmap", "imap"] + (["pyramid"] if self.cfg.pyr else []) + ["score"]

    def forward(self, evg):
        fmap = self.fnet(evg)
        imap = self.inet(evg)
        score = self.scorer(evg)
        if self.cfg.pyr:
            return fmap, imap, F.avg_pool2d(fmap, 4, 4), score
        return fmap, imap, score


def mlp(d_in, d_hid, d_out):
    return nn.Sequential(nn.Linear(d_in, d_hid), nn.ReLU(), nn.Linear(d_hid, d_out))


class GatedResidual(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.gate = nn.Linear(d, d)
        self.res = mlp(d, d, d)

    def forward(self, x):
        return x + torch.sigmoid(self.gate(x)) * self.res(x)


def _expand_index(idx, like):
    return idx.view(1, -1, 1).expand_as(like)


class SoftAgg(nn.Module):
    """y_g = sum_{e in g} F(x_e) * softmax_{e in g}(G(x_e)) per channel; out_e = H(y_{g(e)}).
    Groups are given as ids in [0, E) (no Unique); scatter buffers have E slots, so H runs on E slots
    (the paper's 'H per edge' count); slots >= the group count stay unused."""

    def __init__(self, d):
        super().__init__()
        self.f = nn.Linear(d, d)
        self.g = nn.Linear(d, d)
        self.h = nn.Linear(d, d)

    def forward(self, x, grp):
        g = self.g(x)
        idx = _expand_index(grp, g)
        gmax = torch.full_like(g, NEG_BIG).scatter_reduce(1, idx, g, reduce="amax", include_self=True)
        e = torch.exp(g - torch.index_select(gmax, 1, grp))
        den = torch.zeros_like(e).scatter_reduce(1, idx, e, reduce="sum", include_self=True)
        w = e / torch.index_select(den, 1, grp)
        y = torch.zeros_like(e).scatter_reduce(1, idx, self.f(x) * w, reduce="sum", include_self=True)
        return torch.index_select(self.h(y), 1, grp)


class Update(nn.Module):
    """DPVO/DEVO update operator in edge-list form (one pass, batch 1)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.ch_cf
        self.corr = nn.Sequential(nn.Linear(cfg.corr_dim, d), nn.ReLU(), nn.Linear(d, d),
                                  nn.LayerNorm(d, eps=LN_EPS), nn.ReLU(), nn.Linear(d, d))
        self.norm = nn.LayerNorm(d, eps=LN_EPS)
        if cfg.tc:
            self.c1 = mlp(d, d, d)
            self.c2 = mlp(d, d, d)
        if cfg.sa:
            self.agg_kk = SoftAgg(d)
            self.agg_ij = SoftAgg(d)
        if cfg.gru == "gated":
            self.gru = nn.Sequential(nn.LayerNorm(d, eps=LN_EPS), GatedResidual(d),
                                     nn.LayerNorm(d, eps=LN_EPS), GatedResidual(d))
        elif cfg.gru == "light":
            self.gru = nn.Sequential(nn.LayerNorm(d, eps=LN_EPS), mlp(d, d, d),
                                     nn.LayerNorm(d, eps=LN_EPS), mlp(d, d, d))
        else:
            self.gru = nn.Identity()
        self.d = nn.Linear(d, 2)
        self.w = nn.Linear(d, 2)

    input_names = ["net", "inp", "corr", "nbr_prev", "nbr_next", "grp_patch", "grp_pair"]
    output_names = ["net_out", "delta", "weight"]

    def forward(self, net, inp, corr, nbr_prev, nbr_next, grp_patch, grp_pair):
        d = self.cfg.ch_cf
        net = net + inp + self.corr(corr)
        net = self.norm(net)
        if self.cfg.tc:
            zero = torch.zeros(1, 1, d, dtype=net.dtype)
            net = net + self.c1(torch.index_select(torch.cat([net, zero], 1), 1, nbr_prev))
            net = net + self.c2(torch.index_select(torch.cat([net, zero], 1), 1, nbr_next))
        if self.cfg.sa:
            net = net + self.agg_kk(net, grp_patch)
            net = net + self.agg_ij(net, grp_pair)
        net = self.gru(net)
        r = F.relu(net)
        return net, self.d(r), torch.sigmoid(self.w(r))


@torch.no_grad()
def seed_module(m: nn.Module, seed: int) -> nn.Module:
    """Deterministic weights: PyTorch default init under a fixed seed, then non-trivial norm parameters
    (BatchNorm running statistics and affine, LayerNorm affine) so that folding is really exercised."""
    g = torch.Generator().manual_seed(seed)
    for mod in m.modules():
        if isinstance(mod, (nn.Conv2d, nn.Linear)):
            fan_in = mod.weight[0].numel()
            bound = (1.0 / fan_in) ** 0.5
            mod.weight.copy_((torch.rand(mod.weight.shape, generator=g) * 2 - 1) * bound * 3 ** 0.5)
            if mod.bias is not None:
                mod.bias.copy_((torch.rand(mod.bias.shape, generator=g) * 2 - 1) * 0.1)
        elif isinstance(mod, nn.BatchNorm2d):
            n = mod.num_features
            mod.weight.copy_(0.5 + torch.rand(n, generator=g))
            mod.bias.copy_((torch.rand(n, generator=g) * 2 - 1) * 0.2)
            mod.running_mean.copy_((torch.rand(n, generator=g) * 2 - 1) * 0.3)
            mod.running_var.copy_(0.3 + 1.5 * torch.rand(n, generator=g))
        elif isinstance(mod, nn.LayerNorm):
            n = mod.normalized_shape[0]
            mod.weight.copy_(0.75 + 0.5 * torch.rand(n, generator=g))
            mod.bias.copy_((torch.rand(n, generator=g) * 2 - 1) * 0.1)
    return m.eval()


def build_patchifier(cfg: ModelConfig) -> Patchifier:
    return seed_module(Patchifier(cfg), 1000 + cfg.seed)


def build_update(cfg: ModelConfig) -> Update:
    return seed_module(Update(cfg), 2000 + cfg.seed)
