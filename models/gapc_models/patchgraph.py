"""Patch-graph bookkeeping of DPVO/DEVO (worst case: no keyframe pruning), pure NumPy.

Frame n (0-based) adds N_patches patches. When frame n arrives:
  forward edges : every patch of frames max(n-P_LT+1, 0) .. n-1  ->  target frame n
  backward edges: every patch of frame n  ->  target frames max(n-P_LT+1, 0) .. n
then edges whose source frame is older than n - R_w are removed (the removal window keeps R_w+1 source frames).
After at least R_w + P_LT frames the count is the paper's eq. (1) exactly.
Edge order = insertion order (as DPVO's append/remove keeps it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PatchGraph:
    n_frames: int
    n_patches: int
    ii: np.ndarray   # [E] source frame of the edge's patch
    jj: np.ndarray   # [E] target frame
    kk: np.ndarray   # [E] global patch index (frame * n_patches + p)

    @property
    def edges(self) -> int:
        return int(self.ii.shape[0])

    def neighbours(self):
        """nbr_prev[e] / nbr_next[e]: the edge of the same patch whose target frame is jj-1 / jj+1;
        a missing neighbour points at row E (an appended zero row)."""
        e = self.edges
        lut = {(int(k), int(j)): i for i, (k, j) in enumerate(zip(self.kk, self.jj))}
        prev = np.array([lut.get((int(k), int(j) - 1), e) for k, j in zip(self.kk, self.jj)], dtype=np.int64)
        nxt = np.array([lut.get((int(k), int(j) + 1), e) for k, j in zip(self.kk, self.jj)], dtype=np.int64)
        return prev, nxt

    @staticmethod
    def _dense_ids(keys):
        """Group ids 0..G-1 in order of first appearance (what torch.unique(return_inverse) replaces)."""
        ids, out = {}, np.empty(len(keys), dtype=np.int64)
        for i, k in enumerate(keys):
            out[i] = ids.setdefault(k, len(ids))
        return out, len(ids)

    def groups(self):
        gp, n_gp = self._dense_ids([int(k) for k in self.kk])
        gq, n_gq = self._dense_ids([(int(i), int(j)) for i, j in zip(self.ii, self.jj)])
        return gp, n_gp, gq, n_gq

    def update_indices(self) -> dict:
        prev, nxt = self.neighbours()
        gp, n_gp, gq, n_gq = self.groups()
        return dict(nbr_prev=prev, nbr_next=nxt, grp_patch=gp, grp_pair=gq,
                    dims=dict(edges=self.edges, patch_groups=n_gp, pair_groups=n_gq))


def build(n_frames: int, n_patches: int, r_w: int, p_lt: int) -> PatchGraph:
    ii, jj, kk = [], [], []
    for n in range(n_frames):
        lo = max(n - p_lt + 1, 0)
        for f in range(lo, n):                      # forward: old patches -> new frame
            for p in range(n_patches):
                ii.append(f); jj.append(n); kk.append(f * n_patches + p)
        for p in range(n_patches):                  # backward: new patches -> recent frames
            for t in range(lo, n + 1):
                ii.append(n); jj.append(t); kk.append(n * n_patches + p)
        keep = [i for i in range(len(ii)) if ii[i] >= n - r_w]
        ii = [ii[i] for i in keep]; jj = [jj[i] for i in keep]; kk = [kk[i] for i in keep]
    a = lambda v: np.asarray(v, dtype=np.int64)
    return PatchGraph(n_frames, n_patches, a(ii), a(jj), a(kk))


def steady_state(n_patches: int, r_w: int, p_lt: int) -> PatchGraph:
    return build(r_w + p_lt, n_patches, r_w, p_lt)
