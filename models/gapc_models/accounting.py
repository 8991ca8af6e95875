"""Per-frame parameter / MAC / softmax-element accounting from a ModelConfig (pure arithmetic, no torch).

Assumptions (the ones that reproduce the paper; REFERENCE.md §1):
 * one new frame per step: both encoders + the score network run once on the H x W voxel grid;
 * correlation = N_edges x 9 patch pixels x (8 x 8 integer taps) x Ch_MF dot products, per pyramid level
   (the 2x2 bilinear blend to 7 x 7 is not counted);
 * the update block runs once over all N_edges (paper eq. 1, no pruning); Linear = in*out MACs per edge;
   SoftAgg counts F, G and H per edge (H is evaluated per group but the paper counts it per edge);
 * norms, activations, pooling, softmax, gathers/scatters, residual adds: 0 MACs;
 * e_sigma = 2 * N_edges * Ch_CF when SA is on (two softmax aggregations over D channels per edge), else 0;
 * params exclude the score network (the paper's 3.39 M / 0.62 M); biases included, norms with affine
   parameters included (LayerNorm 2*D, BatchNorm 2*C; InstanceNorm without affine has none).
"""
from __future__ import annotations

from .config import ModelConfig, n_edges


def conv_out(n, k, s, p):
    return (n + 2 * p - k) // s + 1


def _sizes(h, w):
    h2, w2 = conv_out(h, 7, 2, 3), conv_out(w, 7, 2, 3)
    h4, w4 = conv_out(h2, 3, 2, 1), conv_out(w2, 3, 2, 1)
    return h2 * w2, h4 * w4


def encoder_macs(cfg: ModelConfig, out_ch: int) -> int:
    a2, a4 = _sizes(cfg.height, cfg.width)
    m = 5 * 32 * 49 * a2 + 4 * 32 * 32 * 9 * a2
    m += (32 * 64 * 9 + 64 * 64 * 9 + 2 * 64 * 64 * 9) * a4
    if cfg.bypass:
        m += 32 * 64 * a4
    return m + 64 * out_ch * a4


def encoder_params(out_ch: int, bypass: bool, norm: str) -> int:
    p = 5 * 32 * 49 + 32 + 4 * (32 * 32 * 9 + 32)
    p += (32 * 64 * 9 + 64) + 3 * (64 * 64 * 9 + 64) + (64 * out_ch + out_ch)
    if bypass:
        p += 32 * 64 + 64
    if norm == "batch":
        p += 2 * (32 + 4 * 32 + 4 * 64 + (64 if bypass else 0))
    return p


def score_macs(cfg: ModelConfig) -> int:
    h, w = cfg.height, cfg.width
    return sum(ci * co * 9 * (h - 2 * i) * (w - 2 * i) for i, (ci, co) in enumerate([(5, 8), (8, 16), (16, 32), (32, 1)], 1))


def update_linear_per_edge(cfg: ModelConfig) -> int:
    d = cfg.ch_cf
    m = cfg.corr_dim * d + 2 * d * d
    if cfg.tc:
        m += 4 * d * d
    if cfg.sa:
        m += 6 * d * d
    m += {"gated": 6, "light": 4, "off": 0}[cfg.gru] * d * d
    return m + 2 * 2 * d


def update_params(cfg: ModelConfig) -> int:
    d = cfg.ch_cf
    lin = lambda i, o: i * o + o
    p = lin(cfg.corr_dim, d) + 2 * lin(d, d) + 2 * d + 2 * d
    if cfg.tc:
        p += 4 * lin(d, d)
    if cfg.sa:
        p += 6 * lin(d, d)
    if cfg.gru == "gated":
        p += 6 * lin(d, d) + 4 * d
    elif cfg.gru == "light":
        p += 4 * lin(d, d) + 4 * d
    return p + 2 * lin(d, 2)


def account(cfg: ModelConfig) -> dict:
    e = n_edges(cfg.n_patches, cfg.r_w, cfg.p_lt)
    patch = encoder_macs(cfg, cfg.ch_mf) + encoder_macs(cfg, cfg.ch_cf) + score_macs(cfg)
    corr = e * 9 * 64 * cfg.ch_mf * cfg.levels
    upd = e * update_linear_per_edge(cfg)
    params = (encoder_params(cfg.ch_mf, cfg.bypass, cfg.fnorm) + encoder_params(cfg.ch_cf, cfg.bypass, "none")
              + update_params(cfg))
    return dict(edges=e, params=params, macs=patch + corr + upd, macs_patchifier=patch, macs_corr=corr,
                macs_update=upd, esigma=2 * e * cfg.ch_cf if cfg.sa else 0)
