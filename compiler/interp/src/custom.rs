//! The two ops of the `ai.gapc` domain, PatchCorr and BundleAdjust, exactly
//! as docs/custom-ops.md and the NumPy reference `models/gapc_models/refops.py`
//! define them.
//!
//! PatchCorr computes in f32 (dot products accumulated in channel order);
//! BundleAdjust computes in f64 like the reference and rounds its outputs to
//! f32, because its Schur/Cholesky solve amplifies rounding noise.

use crate::util::{bail, f32_data, tensor, OpResult};
use gapc_ir::{DType, Data, Tensor};

/// Edges whose point lands closer than this to the target camera plane are
/// skipped (the reference's `Zc < 1e-2`).
const MIN_DEPTH: f64 = 1e-2;
/// Inverse depths are clamped from below to this after each update.
const MIN_INV_DEPTH: f64 = 1e-3;

/// Checks `t` has exactly `want` dims (`None` = any size on that axis) and
/// returns them.
fn dims_of<'a>(
    op: &str,
    what: &str,
    t: &'a Tensor,
    want: &[Option<usize>],
) -> OpResult<&'a [usize]> {
    let d = t.dims();
    let ok = d.len() == want.len() && d.iter().zip(want).all(|(&g, w)| w.is_none_or(|w| w == g));
    if !ok {
        let pattern: Vec<String> = want
            .iter()
            .map(|w| w.map_or("_".to_string(), |w| w.to_string()))
            .collect();
        bail!(
            "{op} input '{what}' must have shape [{}], got {d:?}",
            pattern.join(", ")
        );
    }
    Ok(d)
}

/// An index vector (int64 or int32) with every entry in `0..bound`.
fn index_vec(
    op: &str,
    what: &str,
    t: &Tensor,
    len: usize,
    bound: usize,
    of: &str,
) -> OpResult<Vec<usize>> {
    if !matches!(t.dtype(), DType::I64 | DType::I32) {
        bail!("{op} input '{what}' must be int64, got {}", t.dtype());
    }
    dims_of(op, what, t, &[Some(len)])?;
    let Some(v) = t.data().to_i64_vec() else {
        bail!("{op} input '{what}' must be int64, got {}", t.dtype());
    };
    v.iter()
        .enumerate()
        .map(|(e, &i)| {
            usize::try_from(i)
                .ok()
                .filter(|&u| u < bound)
                .ok_or_else(|| {
                    crate::OpError(format!(
                        "{op} input '{what}'[{e}] = {i} is out of range 0..{bound} ({of})"
                    ))
                })
        })
        .collect()
}

fn finite_f32<'a>(op: &str, what: &str, t: &'a Tensor) -> OpResult<&'a [f32]> {
    let v = f32_data(t, &format!("{op} input '{what}'"))?;
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        bail!(
            "{op} input '{what}' has a non-finite value {} at flat index {i}",
            v[i]
        );
    }
    Ok(v)
}

// ---------------------------------------------------------------- PatchCorr

/// corr[e, dy, dx, py, px]: the bilinear sample at (x+dx−R, y+dy−R) of the
/// dot-product map between patch pixel (py, px) of `gmap[kk[e]]` and
/// `fmap[jj[e]]`, taps outside the map reading 0.
pub(crate) fn patch_corr(
    radius: usize,
    gmap: &Tensor,
    fmap: &Tensor,
    coords: &Tensor,
    kk: &Tensor,
    jj: &Tensor,
) -> OpResult<Tensor> {
    const OP: &str = "PatchCorr";
    let gd = dims_of(OP, "gmap", gmap, &[None, None, Some(3), Some(3)])?;
    let (patches, ch) = (gd[0], gd[1]);
    let fd = dims_of(OP, "fmap", fmap, &[None, Some(ch), None, None])?;
    let (frames, height, width) = (fd[0], fd[2], fd[3]);
    let edges = dims_of(OP, "coords", coords, &[None, Some(2), Some(3), Some(3)])?[0];
    let kk = index_vec(OP, "kk", kk, edges, patches, "patches in gmap")?;
    let jj = index_vec(OP, "jj", jj, edges, frames, "frames in fmap")?;
    let g = f32_data(gmap, "PatchCorr input 'gmap'")?;
    let f = f32_data(fmap, "PatchCorr input 'fmap'")?;
    let c = finite_f32(OP, "coords", coords)?;
    if radius > 1024 {
        bail!("{OP} radius {radius} is unreasonably large (max 1024)");
    }
    let r = radius as i64;
    let n = 2 * radius + 1; // output offsets per axis
    let taps = n + 1; // integer taps per axis: floor(c) + (−R ..= R+1)
    let out_len = crate::util::numel(&[edges, n, n, 9])?;
    let mut out = vec![0f32; out_len];
    let plane = height * width;
    let mut raw = vec![0f32; taps * taps];
    for e in 0..edges {
        let fbase = jj[e] * ch * plane;
        for pix in 0..9 {
            let x = c[(e * 2) * 9 + pix];
            let y = c[(e * 2 + 1) * 9 + pix];
            let (xf, yf) = (x.floor(), y.floor());
            let (ax, ay) = (x - xf, y - yf);
            // Saturating float→int casts keep absurd coordinates in range;
            // their taps are all outside the map and read 0.
            let (x0, y0) = (xf as i64, yf as i64);
            let gvec = |cc: usize| g[(kk[e] * ch + cc) * 9 + pix];
            for b in 0..taps {
                let yy = y0.saturating_add(b as i64 - r);
                for a in 0..taps {
                    let xx = x0.saturating_add(a as i64 - r);
                    let inside =
                        (0..height as i64).contains(&yy) && (0..width as i64).contains(&xx);
                    raw[b * taps + a] = if inside {
                        let off = fbase + yy as usize * width + xx as usize;
                        let mut acc = 0f32;
                        for cc in 0..ch {
                            acc += gvec(cc) * f[off + cc * plane];
                        }
                        acc
                    } else {
                        0.0
                    };
                }
            }
            let (w00, w01) = ((1.0 - ay) * (1.0 - ax), (1.0 - ay) * ax);
            let (w10, w11) = (ay * (1.0 - ax), ay * ax);
            for dy in 0..n {
                for dx in 0..n {
                    let t = dy * taps + dx;
                    out[((e * n + dy) * n + dx) * 9 + pix] = w00 * raw[t]
                        + w01 * raw[t + 1]
                        + w10 * raw[t + taps]
                        + w11 * raw[t + taps + 1];
                }
            }
        }
    }
    tensor(vec![edges, n, n, 3, 3], Data::F32(out))
}

// ------------------------------------------------------------- BundleAdjust

type V3 = [f64; 3];
type M3 = [[f64; 3]; 3];

fn mat_vec(m: &M3, v: &V3) -> V3 {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

fn mat_mul(a: &M3, b: &M3) -> M3 {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c]))
}

fn transpose(m: &M3) -> M3 {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| m[c][r]))
}

fn skew(v: &V3) -> M3 {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

/// Rotation of the quaternion (x, y, z, w) after normalising it.
fn quat_to_rot(q: &[f64; 4]) -> M3 {
    let nrm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let [x, y, z, w] = q.map(|v| v / nrm);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Hamilton product a ⊗ b of (x, y, z, w) quaternions.
fn quat_mul(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = *a;
    let [bx, by, bz, bw] = *b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

fn normalised(q: [f64; 4]) -> [f64; 4] {
    let nrm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / nrm)
}

/// exp of ξ = (τ, φ) on SE(3): (Δt, Δq).
fn se3_exp(xi: &[f64]) -> (V3, [f64; 4]) {
    let tau = [xi[0], xi[1], xi[2]];
    let phi = [xi[3], xi[4], xi[5]];
    let th = phi.iter().map(|v| v * v).sum::<f64>().sqrt();
    let k = skew(&phi);
    let kk = mat_mul(&k, &k);
    let eye = |r: usize, c: usize| if r == c { 1.0 } else { 0.0 };
    let (v, q) = if th < 1e-8 {
        let v = [0, 1, 2].map(|r| [0, 1, 2].map(|c| eye(r, c) + 0.5 * k[r][c]));
        (v, [0.5 * phi[0], 0.5 * phi[1], 0.5 * phi[2], 1.0])
    } else {
        let a = (1.0 - th.cos()) / (th * th);
        let b = (th - th.sin()) / (th * th * th);
        let v = [0, 1, 2].map(|r| [0, 1, 2].map(|c| eye(r, c) + a * k[r][c] + b * kk[r][c]));
        let s = (th / 2.0).sin() / th;
        (v, [s * phi[0], s * phi[1], s * phi[2], (th / 2.0).cos()])
    };
    (mat_vec(&v, &tau), normalised(q))
}

/// 2×6 Jacobian J_π·M of the projection with a 3×6 factor M.
fn jac_times(jp: &[[f64; 3]; 2], m: &[[f64; 6]; 3]) -> [[f64; 6]; 2] {
    [0, 1].map(|r| {
        [0, 1, 2, 3, 4, 5].map(|c| jp[r][0] * m[0][c] + jp[r][1] * m[1][c] + jp[r][2] * m[2][c])
    })
}

/// [d·I₃, −[v]×] (3×6).
fn pose_factor(d: f64, v: &V3) -> [[f64; 6]; 3] {
    let s = skew(v);
    [0, 1, 2].map(|r| {
        let mut row = [0.0; 6];
        row[r] = d;
        for c in 0..3 {
            row[3 + c] = -s[r][c];
        }
        row
    })
}

/// In-place Cholesky S = L·Lᵀ of the dense row-major `n`×`n` matrix (lower
/// triangle written into `s`); `Err(col)` names the first non-positive pivot.
fn cholesky(s: &mut [f64], n: usize) -> Result<(), usize> {
    for j in 0..n {
        let mut diag = s[j * n + j];
        for k in 0..j {
            diag -= s[j * n + k] * s[j * n + k];
        }
        if !(diag > 0.0 && diag.is_finite()) {
            return Err(j);
        }
        let ljj = diag.sqrt();
        s[j * n + j] = ljj;
        for i in j + 1..n {
            let mut v = s[i * n + j];
            for k in 0..j {
                v -= s[i * n + k] * s[j * n + k];
            }
            s[i * n + j] = v / ljj;
        }
    }
    Ok(())
}

/// Solves L·Lᵀ·x = y with the factor from [`cholesky`].
fn cholesky_solve(l: &[f64], n: usize, y: &[f64]) -> Vec<f64> {
    let mut z = y.to_vec();
    for i in 0..n {
        for k in 0..i {
            z[i] -= l[i * n + k] * z[k];
        }
        z[i] /= l[i * n + i];
    }
    for i in (0..n).rev() {
        for k in i + 1..n {
            z[i] -= l[k * n + i] * z[k];
        }
        z[i] /= l[i * n + i];
    }
    z
}

/// BundleAdjust's inputs, in order.
pub(crate) const BA_INPUTS: [&str; 8] = [
    "poses",
    "patches",
    "intrinsics",
    "target",
    "weight",
    "ii",
    "jj",
    "kk",
];

/// Attributes of a BundleAdjust node.
pub(crate) struct BaParams {
    pub t0: usize,
    pub iterations: usize,
    pub lmbda: f64,
    pub ep: f64,
}

/// Gauss-Newton over poses `t0..N` and all patch inverse depths; returns
/// (poses_out [N,7], patches_out [P,3]). `inputs` are poses, patches,
/// intrinsics, target, weight, ii, jj, kk.
pub(crate) fn bundle_adjust(p: &BaParams, inputs: &[&Tensor]) -> OpResult<Vec<Tensor>> {
    const OP: &str = "BundleAdjust";
    let &[poses, patches, intrinsics, target, weight, ii, jj, kk] = inputs else {
        bail!("{OP} takes 8 inputs, got {}", inputs.len());
    };
    let n_poses = dims_of(OP, "poses", poses, &[None, Some(7)])?[0];
    let n_patches = dims_of(OP, "patches", patches, &[None, Some(3)])?[0];
    dims_of(OP, "intrinsics", intrinsics, &[Some(4)])?;
    let edges = dims_of(OP, "target", target, &[None, Some(2)])?[0];
    dims_of(OP, "weight", weight, &[Some(edges), Some(2)])?;
    let ii = index_vec(OP, "ii", ii, edges, n_poses, "poses")?;
    let jj = index_vec(OP, "jj", jj, edges, n_poses, "poses")?;
    let kk = index_vec(OP, "kk", kk, edges, n_patches, "patches")?;
    let widen = |what: &str, t: &Tensor| -> OpResult<Vec<f64>> {
        Ok(finite_f32(OP, what, t)?
            .iter()
            .map(|&v| f64::from(v))
            .collect())
    };
    let mut tp = widen("poses", poses)?;
    let mut xp = widen("patches", patches)?;
    let intr = widen("intrinsics", intrinsics)?;
    let tgt = widen("target", target)?;
    let wgt = widen("weight", weight)?;
    let (fx, fy, cx, cy) = (intr[0], intr[1], intr[2], intr[3]);
    if fx == 0.0 || fy == 0.0 {
        bail!("{OP} intrinsics fx, fy must be non-zero, got {fx}, {fy}");
    }
    for n in 0..n_poses {
        let q = &tp[n * 7 + 3..n * 7 + 7];
        if q.iter().all(|&v| v == 0.0) {
            bail!("{OP} input 'poses'[{n}] has a zero quaternion");
        }
    }
    if p.t0 > n_poses {
        bail!("{OP} t0 = {} exceeds the number of poses {n_poses}", p.t0);
    }
    let nv = n_poses - p.t0;
    let dim = 6 * nv;
    let np = n_patches;
    let quat = |t: &[f64], n: usize| [t[n * 7 + 3], t[n * 7 + 4], t[n * 7 + 5], t[n * 7 + 6]];
    let trans = |t: &[f64], n: usize| [t[n * 7], t[n * 7 + 1], t[n * 7 + 2]];
    for iter in 0..p.iterations {
        let mut bm = vec![0f64; dim * dim];
        let mut em = vec![0f64; dim * np]; // E[a, k], row-major
        let mut cv = vec![0f64; np];
        let mut vv = vec![0f64; dim];
        let mut wv = vec![0f64; np];
        for e in 0..edges {
            let (i, j, k) = (ii[e], jj[e], kk[e]);
            let ri = quat_to_rot(&quat(&tp, i));
            let rj = quat_to_rot(&quat(&tp, j));
            let (ti, tj) = (trans(&tp, i), trans(&tp, j));
            let rij = mat_mul(&rj, &transpose(&ri));
            let rti = mat_vec(&rij, &ti);
            let tij = [0, 1, 2].map(|r| tj[r] - rti[r]);
            let pv = [(xp[k * 3] - cx) / fx, (xp[k * 3 + 1] - cy) / fy, 1.0];
            let d = xp[k * 3 + 2];
            let rp = mat_vec(&rij, &pv);
            let pj = [0, 1, 2].map(|r| rp[r] + tij[r] * d);
            let [xc, yc, zc] = pj;
            if zc < MIN_DEPTH {
                continue;
            }
            let res = [
                tgt[e * 2] - (fx * xc / zc + cx),
                tgt[e * 2 + 1] - (fy * yc / zc + cy),
            ];
            let jp = [
                [fx / zc, 0.0, -fx * xc / (zc * zc)],
                [0.0, fy / zc, -fy * yc / (zc * zc)],
            ];
            let jj_ = jac_times(&jp, &pose_factor(d, &pj));
            let jpr = [0, 1]
                .map(|r| [0, 1, 2].map(|c| (0..3).map(|m| jp[r][m] * rij[m][c]).sum::<f64>()));
            let ji = jac_times(&jpr, &pose_factor(d, &pv)).map(|row| row.map(|v| -v));
            let jz = [0, 1].map(|r| jp[r][0] * tij[0] + jp[r][1] * tij[1] + jp[r][2] * tij[2]);
            let w = [wgt[e * 2], wgt[e * 2 + 1]];
            let blocks = [(i, &ji), (j, &jj_)];
            for &(a, ja) in &blocks {
                if a < p.t0 {
                    continue;
                }
                let sa = 6 * (a - p.t0);
                for r in 0..6 {
                    vv[sa + r] += ja[0][r] * w[0] * res[0] + ja[1][r] * w[1] * res[1];
                    em[(sa + r) * np + k] += ja[0][r] * w[0] * jz[0] + ja[1][r] * w[1] * jz[1];
                }
                for &(b, jb) in &blocks {
                    if b < p.t0 {
                        continue;
                    }
                    let sb = 6 * (b - p.t0);
                    for r in 0..6 {
                        for c in 0..6 {
                            bm[(sa + r) * dim + sb + c] +=
                                ja[0][r] * w[0] * jb[0][c] + ja[1][r] * w[1] * jb[1][c];
                        }
                    }
                }
            }
            cv[k] += jz[0] * w[0] * jz[0] + jz[1] * w[1] * jz[1];
            wv[k] += jz[0] * w[0] * res[0] + jz[1] * w[1] * res[1];
        }
        // Schur complement on the (block-diagonal) depth part.
        let q: Vec<f64> = cv.iter().map(|&c| 1.0 / (c + p.lmbda)).collect();
        if let Some(k) = q.iter().position(|v| !v.is_finite()) {
            bail!(
                "{OP} iteration {iter}: depth system of patch {k} is singular (C + lmbda = {})",
                cv[k] + p.lmbda
            );
        }
        let mut s = bm;
        for a in 0..dim {
            for b in 0..dim {
                let mut acc = 0.0;
                for k in 0..np {
                    acc += em[a * np + k] * q[k] * em[b * np + k];
                }
                s[a * dim + b] -= acc;
            }
        }
        let y: Vec<f64> = (0..dim)
            .map(|a| vv[a] - (0..np).map(|k| em[a * np + k] * q[k] * wv[k]).sum::<f64>())
            .collect();
        for a in 0..dim {
            s[a * dim + a] += p.ep + p.lmbda * s[a * dim + a];
        }
        if let Err(col) = cholesky(&mut s, dim) {
            bail!(
                "{OP} iteration {iter}: the pose system is not positive definite \
                 (pivot {col}, pose {} component {})",
                p.t0 + col / 6,
                col % 6
            );
        }
        let dx = cholesky_solve(&s, dim, &y);
        let dz: Vec<f64> = (0..np)
            .map(|k| q[k] * (wv[k] - (0..dim).map(|a| em[a * np + k] * dx[a]).sum::<f64>()))
            .collect();
        // f64::max would swallow a NaN step, so reject it before updating.
        if let Some(i) = dx.iter().chain(&dz).position(|v| !v.is_finite()) {
            bail!("{OP} iteration {iter}: the Gauss-Newton step is non-finite (element {i})");
        }
        for a in 0..nv {
            let (dt, dq) = se3_exp(&dx[6 * a..6 * a + 6]);
            let r = quat_to_rot(&dq);
            let n = p.t0 + a;
            let rt = mat_vec(&r, &trans(&tp, n));
            let qn = normalised(quat_mul(&dq, &quat(&tp, n)));
            for c in 0..3 {
                tp[n * 7 + c] = rt[c] + dt[c];
            }
            tp[n * 7 + 3..n * 7 + 7].copy_from_slice(&qn);
        }
        for k in 0..np {
            xp[k * 3 + 2] = (xp[k * 3 + 2] + dz[k]).max(MIN_INV_DEPTH);
        }
        if let Some(i) = tp.iter().chain(&xp).position(|v| !v.is_finite()) {
            bail!("{OP} iteration {iter}: the update produced a non-finite state (element {i})");
        }
    }
    let round = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    Ok(vec![
        tensor(vec![n_poses, 7], Data::F32(round(&tp)))?,
        tensor(vec![n_patches, 3], Data::F32(round(&xp)))?,
    ])
}
