"""Runs the PyTorch pipeline on a simulated sequence to produce real update-block inputs:
patchifier -> patch selection (top score) -> gmap/imap -> reprojection with the simulator's poses and depths
-> PatchCorr (NumPy reference) per level -> one update pass from net=0 gives the hidden state `net`."""
from __future__ import annotations

import numpy as np
import torch

from . import patchgraph, refops
from .config import ModelConfig
from .nets import build_patchifier, build_update


@torch.no_grad()
def run_patchifier(cfg: ModelConfig, voxels: np.ndarray):
    p = build_patchifier(cfg)
    outs = [p(torch.from_numpy(v[None])) for v in voxels]
    names = p.output_names()
    return {n: np.concatenate([o[i].numpy() for o in outs]) for i, n in enumerate(names)}


def select_patches(score, n_patches, h4, w4):
    """Top-n cells of the score map (stable order); score cell (i, j) -> 1/4-res pixel (j+1, i+1), kept
    one pixel inside the map so that the 3x3 patch is complete."""
    s = score.reshape(-1)
    order = np.argsort(-s, kind="stable")[:n_patches]
    ws = score.shape[-1]
    x = np.clip(order % ws + 1, 1, w4 - 2)
    y = np.clip(order // ws + 1, 1, h4 - 2)
    return np.stack([x, y], -1).astype(np.int64)


def _project(seq, pose_i, pose_j, uv4, invd, K4):
    fx, fy, cx, cy = K4
    Ri, ti = refops.quat_to_rot(pose_i[3:]), pose_i[:3]
    Rj, tj = refops.quat_to_rot(pose_j[3:]), pose_j[:3]
    Rij = Rj @ Ri.T
    tij = tj - Rij @ ti
    p = np.stack([(uv4[..., 0] - cx) / fx, (uv4[..., 1] - cy) / fy, np.ones(uv4.shape[:-1])], -1)
    P = p @ Rij.T + tij * invd[..., None]
    return np.stack([fx * P[..., 0] / P[..., 2] + cx, fy * P[..., 1] / P[..., 2] + cy], -1)


def update_sample(cfg: ModelConfig, seq, feats, first_frame, n_patches, r_w, p_lt, net_model_cfg=None):
    """One sample of update-block inputs for the window of frames first_frame .. first_frame+R_w+P_LT-1."""
    g = patchgraph.steady_state(n_patches, r_w, p_lt)
    idx = g.update_indices()
    nf = g.n_frames
    frames = range(first_frame, first_frame + nf)
    fmap = feats["fmap"][first_frame:first_frame + nf]
    imap = feats["imap"][first_frame:first_frame + nf]
    h4, w4 = fmap.shape[2:]
    K4 = seq.intrinsics / 4.0
    centres, invd = [], []
    for f in frames:
        c = select_patches(feats["score"][f], n_patches, h4, w4)
        centres.append(c)
        invd.append(seq.inverse_depth(f, 4.0 * c[:, 0], 4.0 * c[:, 1]))
    centres = np.concatenate(centres); invd = np.concatenate(invd)           # [nf*n_patches]
    P = centres.shape[0]
    pf = np.repeat(np.arange(nf), n_patches)
    gmap = np.stack([fmap[pf[k], :, centres[k, 1] - 1:centres[k, 1] + 2, centres[k, 0] - 1:centres[k, 0] + 2]
                     for k in range(P)])                                     # [P,C,3,3]
    inp = np.stack([imap[pf[k], :, centres[k, 1], centres[k, 0]] for k in range(P)])  # [P,Ccf]
    off = np.stack(np.meshgrid(np.arange(-1, 2), np.arange(-1, 2), indexing="xy"), -1)  # [3,3,(dx,dy)]
    coords = np.zeros((g.edges, 2, 3, 3))
    for e in range(g.edges):
        k, i, j = g.kk[e], g.ii[e], g.jj[e]
        uv = centres[k][None, None, :] + off
        xy = _project(seq, seq.poses[first_frame + i], seq.poses[first_frame + j], uv.astype(np.float64),
                      np.full((3, 3), invd[k]), K4)
        coords[e] = xy.transpose(2, 0, 1)
    corr = [refops.patch_corr(gmap, fmap, coords, g.kk, g.jj, 3)]
    if cfg.pyr:
        corr.append(refops.patch_corr(gmap, feats["pyramid"][first_frame:first_frame + nf], coords / 4.0, g.kk, g.jj, 3))
    corr = np.stack(corr, -1).reshape(1, g.edges, -1).astype(np.float32)
    inputs = dict(inp=inp[g.kk][None].astype(np.float32), corr=corr,
                  nbr_prev=idx["nbr_prev"], nbr_next=idx["nbr_next"],
                  grp_patch=idx["grp_patch"], grp_pair=idx["grp_pair"])
    u = build_update(net_model_cfg or cfg)
    with torch.no_grad():
        t = {k: torch.from_numpy(v) for k, v in inputs.items()}
        net1 = u(torch.zeros_like(t["inp"]), t["inp"], t["corr"], t["nbr_prev"], t["nbr_next"],
                 t["grp_patch"], t["grp_pair"])[0]
    inputs["net"] = net1.numpy().astype(np.float32)
    extra = dict(gmap=gmap, fmap=fmap, coords=coords.astype(np.float32), kk=g.kk, jj=g.jj, ii=g.ii,
                 centres=centres, invd=invd)
    return inputs, idx["dims"], extra
