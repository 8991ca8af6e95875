"""A small deterministic event-camera simulator.

Scene: a tilted textured plane (analytic log-intensity texture: sinusoids + Gaussian blobs, fixed seed).
Camera: smooth 6-DoF motion. Each frame interval is split into sub-steps; at each sub-step every pixel's
log intensity is compared with its reference level and floor(|dL|/C) events of the sign of dL are emitted
(reference moved by that many C), plus seeded sparse noise events. Events are accumulated into 5-bin
voxel grids with bilinear weights in time and normalised per grid over its non-zero entries:
x' = [x!=0](x-mean)/std (REFERENCE.md §1). Everything is float64 NumPy with fixed seeds: no threads,
no dependence on the machine.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BINS = 5


@dataclass
class Sequence:
    voxels: np.ndarray      # [T,5,H,W] float32, normalised
    poses: np.ndarray       # [T,7] world->camera (tx,ty,tz,qx,qy,qz,qw) at the end of each frame interval
    intrinsics: np.ndarray  # [4] fx,fy,cx,cy at full resolution
    plane: tuple            # (normal [3], offset) with normal . X = offset in world coordinates

    def inverse_depth(self, frame: int, u, v):
        """Inverse depth (1/z in camera frame) of full-resolution pixels (u,v) in `frame`."""
        R, c = _cam(self.poses[frame])
        fx, fy, cx, cy = self.intrinsics
        d = np.stack([(np.asarray(u, float) - cx) / fx, (np.asarray(v, float) - cy) / fy, np.ones_like(u, float)], -1)
        dw = d @ R  # R^T d  (camera->world rotation applied to the ray)
        n, off = self.plane
        lam = (off - n @ c) / (dw @ n)
        return 1.0 / lam


def _rot(rx, ry, rz):
    cx_, sx = np.cos(rx), np.sin(rx); cy_, sy = np.cos(ry), np.sin(ry); cz, sz = np.cos(rz), np.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx_, -sx], [0, sx, cx_]])
    Ry = np.array([[cy_, 0, sy], [0, 1, 0], [-sy, 0, cy_]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _rot_to_quat(R):
    w = np.sqrt(max(1e-12, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    return np.array([(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w])


def _quat_to_rot(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _cam(pose):
    """world->camera pose -> (R_wc as world->camera rotation, camera centre in world)."""
    R = _quat_to_rot(pose[3:])
    return R, -R.T @ pose[:3]


def camera_pose(t):
    """world->camera pose at time t (seconds)."""
    c = np.array([0.25 * np.sin(0.9 * t), 0.18 * np.sin(1.3 * t + 0.5), 0.15 * np.sin(0.7 * t + 1.0)])
    R_cw = _rot(0.04 * np.sin(1.1 * t), 0.05 * np.sin(0.8 * t + 0.3), 0.06 * np.sin(0.6 * t + 0.7))  # cam->world
    R = R_cw.T
    return np.concatenate([-R @ c, _rot_to_quat(R)])


class Texture:
    def __init__(self, seed):
        rng = np.random.default_rng(seed)
        self.freq = rng.uniform(2.0, 14.0, size=(10, 1)) * np.stack([np.cos(a := rng.uniform(0, np.pi, 10)), np.sin(a)], -1)
        self.phase = rng.uniform(0, 2 * np.pi, 10)
        self.amp = rng.uniform(0.1, 0.35, 10)
        self.blob_c = rng.uniform(-2.5, 2.5, size=(40, 2))
        self.blob_s = rng.uniform(0.05, 0.3, 40)
        self.blob_a = rng.uniform(-1.0, 1.0, 40)

    def __call__(self, s, t):
        L = np.zeros_like(s)
        for f, p, a in zip(self.freq, self.phase, self.amp):
            L += a * np.sin(f[0] * s + f[1] * t + p)
        for c, sg, a in zip(self.blob_c, self.blob_s, self.blob_a):
            L += a * np.exp(-((s - c[0]) ** 2 + (t - c[1]) ** 2) / (2 * sg * sg))
        return L  # log intensity


def simulate(height, width, n_frames, seed=0, dt=0.15, substeps=12, threshold=0.2, noise=2e-5) -> Sequence:
    rng = np.random.default_rng(seed + 7)
    tex = Texture(seed)
    fx = fy = 0.75 * width
    cx, cy = (width - 1) / 2, (height - 1) / 2
    n = np.array([0.12, -0.18, 1.0]); n /= np.linalg.norm(n)
    off = 2.5
    e1 = np.cross(n, [0, 1.0, 0]); e1 /= np.linalg.norm(e1); e2 = np.cross(n, e1)
    vv, uu = np.mgrid[0:height, 0:width].astype(np.float64)
    rays = np.stack([(uu - cx) / fx, (vv - cy) / fy, np.ones_like(uu)], -1)

    def render(t):
        pose = camera_pose(t)
        R, c = _cam(pose)
        dw = rays @ R
        lam = (off - n @ c) / (dw @ n)
        X = c + lam[..., None] * dw
        return tex(X @ e1, X @ e2)

    t_start = -dt
    Lref = render(t_start)
    voxels = np.zeros((n_frames, BINS, height, width))
    poses = np.zeros((n_frames, 7))
    for k in range(n_frames):
        t0 = t_start + k * dt
        for s in range(1, substeps + 1):
            t = t0 + dt * s / substeps
            L = render(t)
            diff = L - Lref
            cnt = np.floor(np.abs(diff) / threshold)
            pol = np.sign(diff) * cnt
            Lref += pol * threshold
            nz = rng.random((height, width)) < noise
            pol = pol + nz * np.where(rng.random((height, width)) < 0.5, -1.0, 1.0)
            b = (BINS - 1) * s / substeps
            lo = int(np.floor(b)); fr = b - lo
            voxels[k, lo] += pol * (1 - fr)
            if lo + 1 < BINS:
                voxels[k, lo + 1] += pol * fr
        poses[k] = camera_pose(t0 + dt)
    return Sequence(np.stack([normalise(v) for v in voxels]).astype(np.float32), poses,
                    np.array([fx, fy, cx, cy]), (n, off))


def normalise(v):
    m = v != 0
    if not m.any():
        return v
    mean = v[m].mean()
    std = v[m].std()
    std = std if std > 0 else 1.0
    return np.where(m, (v - mean) / std, 0.0)
