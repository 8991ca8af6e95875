"""NumPy reference implementations of the two custom ops of the `ai.gapc` domain (see docs/custom-ops.md).
Both compute in float64 and return float32."""
from __future__ import annotations

import numpy as np


# ----------------------------------------------------------------------------------------------- PatchCorr
def patch_corr(gmap, fmap, coords, kk, jj, radius=3):
    """gmap [P,C,3,3], fmap [F,C,H,W], coords [E,2,3,3] (x,y in fmap pixels), kk/jj [E] int64.
    Returns corr [E, 2r+1, 2r+1, 3, 3] float32: corr[e,dy,dx,py,px] is the bilinear sample at
    (x+dx-r, y+dy-r) of the dot-product map between patch pixel (py,px) of gmap[kk[e]] and fmap[jj[e]],
    taps outside the map count as 0."""
    gmap = np.asarray(gmap, np.float64); fmap = np.asarray(fmap, np.float64)
    coords = np.asarray(coords, np.float64)
    E = coords.shape[0]
    _, C, H, W = fmap.shape
    n = 2 * radius + 2                                      # integer taps floor(c) + (-r .. r+1)
    taps = np.arange(-radius, radius + 2)
    out = np.zeros((E, 2 * radius + 1, 2 * radius + 1, 3, 3), np.float64)
    fpad = np.zeros((fmap.shape[0], C, H + 2 * n, W + 2 * n))  # zero border so out-of-range taps read 0
    fpad[:, :, n:n + H, n:n + W] = fmap
    for e in range(E):
        f = fpad[jj[e]]
        for py in range(3):
            for px in range(3):
                x, y = coords[e, 0, py, px], coords[e, 1, py, px]
                x0, y0 = np.floor(x), np.floor(y)
                ax, ay = x - x0, y - y0
                xs, ys = (x0 + taps).astype(np.int64), (y0 + taps).astype(np.int64)
                inx = (xs >= 0) & (xs < W); iny = (ys >= 0) & (ys < H)
                xs_c = np.clip(xs, -n, W + n - 1) + n; ys_c = np.clip(ys, -n, H + n - 1) + n
                win = f[:, ys_c][:, :, xs_c]                   # [C, n, n]
                raw = np.einsum("c,cab->ab", gmap[kk[e], :, py, px], win)
                raw = raw * iny[:, None] * inx[None, :]
                out[e, :, :, py, px] = ((1 - ay) * (1 - ax) * raw[:-1, :-1] + (1 - ay) * ax * raw[:-1, 1:]
                                        + ay * (1 - ax) * raw[1:, :-1] + ay * ax * raw[1:, 1:])
    return out.astype(np.float32)


# -------------------------------------------------------------------------------------------- BundleAdjust
def quat_to_rot(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def quat_mul(a, b):
    ax, ay, az, aw = a; bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def se3_exp(xi):
    """xi = (tau, phi) -> (t [3], q [4] xyzw)."""
    tau, phi = xi[:3], xi[3:]
    th = np.linalg.norm(phi)
    K = skew(phi)
    if th < 1e-8:
        V = np.eye(3) + 0.5 * K
        q = np.array([0.5 * phi[0], 0.5 * phi[1], 0.5 * phi[2], 1.0])
    else:
        V = np.eye(3) + (1 - np.cos(th)) / th ** 2 * K + (th - np.sin(th)) / th ** 3 * K @ K
        q = np.concatenate([np.sin(th / 2) * phi / th, [np.cos(th / 2)]])
    return V @ tau, q / np.linalg.norm(q)


def bundle_adjust(poses, patches, intrinsics, target, weight, ii, jj, kk, t0=1, iterations=2,
                  lmbda=1e-4, ep=1e-4):
    """poses [N,7] world->camera (tx,ty,tz,qx,qy,qz,qw); patches [P,3] (u, v, inverse depth) of each patch
    centre in its source frame ii; intrinsics [4] (fx,fy,cx,cy); target/weight [E,2]; ii/jj/kk [E].
    Poses t0..N-1 are optimised, poses < t0 fixed. Returns (poses_out [N,7], patches_out [P,3])."""
    T = np.asarray(poses, np.float64).copy()
    X = np.asarray(patches, np.float64).copy()
    fx, fy, cx, cy = np.asarray(intrinsics, np.float64)
    target = np.asarray(target, np.float64); weight = np.asarray(weight, np.float64)
    N, P, E = T.shape[0], X.shape[0], target.shape[0]
    nv = N - t0
    for _ in range(iterations):
        B = np.zeros((6 * nv, 6 * nv)); Ep = np.zeros((6 * nv, P)); C = np.zeros(P)
        v = np.zeros(6 * nv); w = np.zeros(P)
        for e in range(E):
            i, j, k = int(ii[e]), int(jj[e]), int(kk[e])
            Ri, ti = quat_to_rot(T[i, 3:]), T[i, :3]
            Rj, tj = quat_to_rot(T[j, 3:]), T[j, :3]
            Rij = Rj @ Ri.T
            tij = tj - Rij @ ti
            p = np.array([(X[k, 0] - cx) / fx, (X[k, 1] - cy) / fy, 1.0])
            d = X[k, 2]
            Pj = Rij @ p + tij * d                     # homogeneous point (X,Y,Z) with 4th coordinate d
            Xc, Yc, Zc = Pj
            if Zc < 1e-2:                              # behind / too close to the camera: edge skipped
                continue
            r = target[e] - np.array([fx * Xc / Zc + cx, fy * Yc / Zc + cy])
            Jp = np.array([[fx / Zc, 0, -fx * Xc / Zc ** 2], [0, fy / Zc, -fy * Yc / Zc ** 2]])
            Jj = Jp @ np.hstack([d * np.eye(3), -skew(Pj)])                  # left perturbation of T_j
            Ji = -Jp @ Rij @ np.hstack([d * np.eye(3), -skew(p)])             # left perturbation of T_i
            Jz = Jp @ tij
            Wd = np.diag(weight[e])
            for a, Ja in ((i, Ji), (j, Jj)):
                if a < t0:
                    continue
                sa = slice(6 * (a - t0), 6 * (a - t0) + 6)
                v[sa] += Ja.T @ Wd @ r
                Ep[sa, k] += Ja.T @ Wd @ Jz
                for b, Jb in ((i, Ji), (j, Jj)):
                    if b < t0:
                        continue
                    sb = slice(6 * (b - t0), 6 * (b - t0) + 6)
                    B[sa, sb] += Ja.T @ Wd @ Jb
            C[k] += Jz @ Wd @ Jz
            w[k] += Jz @ Wd @ r
        Q = 1.0 / (C + lmbda)
        S = B - (Ep * Q) @ Ep.T
        y = v - Ep @ (Q * w)
        S = S + np.diag(ep + lmbda * np.diag(S))
        L = np.linalg.cholesky(S)
        dx = np.linalg.solve(L.T, np.linalg.solve(L, y))
        dz = Q * (w - Ep.T @ dx)
        for a in range(nv):
            dt, dq = se3_exp(dx[6 * a:6 * a + 6])
            R = quat_to_rot(dq)
            n = t0 + a
            T[n, :3] = R @ T[n, :3] + dt
            q = quat_mul(dq, T[n, 3:])
            T[n, 3:] = q / np.linalg.norm(q)
        X[:, 2] = np.maximum(X[:, 2] + dz, 1e-3)
    return T.astype(np.float32), X.astype(np.float32)
