//! BundleAdjust in f32 (docs/custom-ops.md for the math, docs/numerics.md
//! "BundleAdjust" for this contract): every operation one rounded f32
//! operation in the order written here, IEEE division, no sqrt (rsqrt_f32
//! normalises quaternions, LDLᵀ replaces Cholesky), and the contract's own
//! sin/cos ([`sincos_f32`]). runtime-c `gapc_bundle_adjust_f32` and gapc-rt
//! `bundle_adjust_f32` are line-for-line copies.

use crate::approx::rsqrt_f32;
use crate::float::round_half_even_f32;

/// `(sin x, cos x)`: `k = rhe(x·2/π)` (|x| ≤ 2^20, else NaN), `r = (x − k·C1) − k·C2`
/// (Cody-Waite, C1 = 0x3FC90000, C2 = 0x39FDAA22), odd/even Taylor
/// polynomials on |r| ≤ π/4 in Horner form, quadrant `k & 3`.
pub fn sincos_f32(x: f32) -> (f32, f32) {
    if x.is_nan() || !(-1_048_576.0..=1_048_576.0).contains(&x) {
        return (f32::NAN, f32::NAN);
    }
    let k = round_half_even_f32(x * f32::from_bits(0x3F22_F983)); // 2/π
    let kf = k as f32;
    let r = (x - kf * f32::from_bits(0x3FC9_0000)) - kf * f32::from_bits(0x39FD_AA22);
    let r2 = r * r;
    // sin r = r·(1 + r²·(−1/6 + r²·(1/120 + r²·(−1/5040 + r²·1/362880))))
    let mut s = f32::from_bits(0x3638_EF1D); // 1/362880
    s = s * r2 + f32::from_bits(0xB950_0D01); // −1/5040
    s = s * r2 + f32::from_bits(0x3C08_8889); // 1/120
    s = s * r2 + f32::from_bits(0xBE2A_AAAB); // −1/6
    s = s * r2 + 1.0;
    let s = s * r;
    // cos r = 1 + r²·(−1/2 + r²·(1/24 + r²·(−1/720 + r²·1/40320)))
    let mut c = f32::from_bits(0x37D0_0D01); // 1/40320
    c = c * r2 + f32::from_bits(0xBAB6_0B61); // −1/720
    c = c * r2 + f32::from_bits(0x3D2A_AAAB); // 1/24
    c = c * r2 - 0.5;
    c = c * r2 + 1.0;
    match k & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

type V3 = [f32; 3];
type M3 = [[f32; 3]; 3];

fn mat_vec(m: &M3, v: &V3) -> V3 {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

fn mat_mul(a: &M3, b: &M3) -> M3 {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c]))
}

fn skew(v: &V3) -> M3 {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

/// `q·rsqrt_f32(x² + y² + z² + w²)` (summed in that order).
fn normalised(q: [f32; 4]) -> [f32; 4] {
    let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    let inv = rsqrt_f32(n2);
    q.map(|v| v * inv)
}

/// Rotation of the normalised quaternion (x, y, z, w).
fn quat_to_rot(q: &[f32; 4]) -> M3 {
    let [x, y, z, w] = normalised(*q);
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

fn quat_mul(a: &[f32; 4], b: &[f32; 4]) -> [f32; 4] {
    let [ax, ay, az, aw] = *a;
    let [bx, by, bz, bw] = *b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

/// exp of ξ = (τ, φ): (Δt = V·τ, Δq normalised). θ² = φ·φ; θ² < 1e-12: V = I + ½[φ]×,
/// Δq = (φ/2, 1). Else θ = θ²·rsqrt(θ²), (s, c) = sincos(θ/2),
/// A = 2s²/θ² (= (1−cos θ)/θ²), B = θ < 0.5 ? 1/6 − θ²/120 + θ⁴/5040 − θ⁶/362880
/// (Horner in θ²) : (θ − 2sc)/θ³, V = I + A[φ]× + B[φ]×², Δq = (s/θ·φ, c).
fn se3_exp(xi: &[f32]) -> (V3, [f32; 4]) {
    let tau = [xi[0], xi[1], xi[2]];
    let phi = [xi[3], xi[4], xi[5]];
    let th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2];
    let k = skew(&phi);
    let kk = mat_mul(&k, &k);
    let eye = |r: usize, c: usize| if r == c { 1.0 } else { 0.0 };
    let (v, q) = if th2 < 1e-12 {
        let v = [0, 1, 2].map(|r| [0, 1, 2].map(|c| eye(r, c) + 0.5 * k[r][c]));
        (v, [0.5 * phi[0], 0.5 * phi[1], 0.5 * phi[2], 1.0])
    } else {
        let th = th2 * rsqrt_f32(th2);
        let (s, c) = sincos_f32(0.5 * th);
        let a = (2.0 * (s * s)) / th2;
        let b = if th < 0.5 {
            let mut p = f32::from_bits(0xB638_EF1D); // −1/362880
            p = p * th2 + f32::from_bits(0x3950_0D01); // 1/5040
            p = p * th2 + f32::from_bits(0xBC08_8889); // −1/120
            p * th2 + f32::from_bits(0x3E2A_AAAB) // 1/6
        } else {
            (th - 2.0 * (s * c)) / (th2 * th)
        };
        let v = [0, 1, 2].map(|r| [0, 1, 2].map(|cc| eye(r, cc) + a * k[r][cc] + b * kk[r][cc]));
        let sc = s / th;
        (v, [sc * phi[0], sc * phi[1], sc * phi[2], c])
    };
    (mat_vec(&v, &tau), normalised(q))
}

fn jac_times(jp: &[[f32; 3]; 2], m: &[[f32; 6]; 3]) -> [[f32; 6]; 2] {
    [0, 1].map(|r| {
        [0, 1, 2, 3, 4, 5].map(|c| jp[r][0] * m[0][c] + jp[r][1] * m[1][c] + jp[r][2] * m[2][c])
    })
}

/// [d·I₃, −[v]×] (3×6).
fn pose_factor(d: f32, v: &V3) -> [[f32; 6]; 3] {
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

/// Shapes and attributes of one BundleAdjust call.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BundleDims {
    pub poses: usize,
    pub patches: usize,
    pub edges: usize,
    pub t0: usize,
    pub iterations: usize,
    pub lmbda: f32,
    pub ep: f32,
}

/// Largest optimised pose count (`6·(poses − t0)` unknowns) the kernels take.
pub const BUNDLE_MAX_FREE_POSES: usize = 16;

/// Why a BundleAdjust call cannot run (the kernels report the same cases
/// as a status code).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BundleError {
    #[error("{0}")]
    Shape(String),
    #[error("iteration {iter}: depth system of patch {patch} is singular")]
    SingularDepth { iter: usize, patch: usize },
    #[error("iteration {iter}: the pose system is not positive definite (pivot {col})")]
    NotPositiveDefinite { iter: usize, col: usize },
    #[error("iteration {iter}: the update is not finite")]
    NonFinite { iter: usize },
}

/// Gauss-Newton on poses `t0..N` and all inverse depths, in f32, on flat
/// inputs (`poses [N·7]`, `patches [P·3]`, `intr [4]`, `target`/`weight
/// [E·2]`, indices already checked in range). Returns (poses, patches).
#[allow(clippy::too_many_arguments)]
pub fn bundle_adjust_f32(
    d: &BundleDims,
    poses: &[f32],
    patches: &[f32],
    intr: &[f32],
    target: &[f32],
    weight: &[f32],
    ii: &[usize],
    jj: &[usize],
    kk: &[usize],
) -> Result<(Vec<f32>, Vec<f32>), BundleError> {
    let (n_poses, np, edges) = (d.poses, d.patches, d.edges);
    if d.t0 > n_poses || n_poses - d.t0 > BUNDLE_MAX_FREE_POSES {
        return Err(BundleError::Shape(format!(
            "{} optimised poses (t0 = {}, {n_poses} poses): the kernels take 0..={BUNDLE_MAX_FREE_POSES}",
            n_poses.saturating_sub(d.t0),
            d.t0
        )));
    }
    for (what, got, want) in [
        ("poses", poses.len(), n_poses * 7),
        ("patches", patches.len(), np * 3),
        ("intrinsics", intr.len(), 4),
        ("target", target.len(), edges * 2),
        ("weight", weight.len(), edges * 2),
        ("ii", ii.len(), edges),
        ("jj", jj.len(), edges),
        ("kk", kk.len(), edges),
    ] {
        if got != want {
            return Err(BundleError::Shape(format!(
                "{what} has {got} elements, expected {want}"
            )));
        }
    }
    let mut tp = poses.to_vec();
    let mut xp = patches.to_vec();
    let (fx, fy, cx, cy) = (intr[0], intr[1], intr[2], intr[3]);
    let nv = n_poses - d.t0;
    let dim = 6 * nv;
    let quat = |t: &[f32], n: usize| [t[n * 7 + 3], t[n * 7 + 4], t[n * 7 + 5], t[n * 7 + 6]];
    let trans = |t: &[f32], n: usize| [t[n * 7], t[n * 7 + 1], t[n * 7 + 2]];
    let mut bm = vec![0f32; dim * dim];
    let mut em = vec![0f32; dim * np];
    let mut cv = vec![0f32; np];
    let mut vv = vec![0f32; dim];
    let mut wv = vec![0f32; np];
    let mut q = vec![0f32; np];
    let mut y = vec![0f32; dim];
    let mut dz = vec![0f32; np];
    for iter in 0..d.iterations {
        bm.fill(0.0);
        em.fill(0.0);
        cv.fill(0.0);
        vv.fill(0.0);
        wv.fill(0.0);
        for e in 0..edges {
            let (i, j, k) = (ii[e], jj[e], kk[e]);
            let ri = quat_to_rot(&quat(&tp, i));
            let rj = quat_to_rot(&quat(&tp, j));
            let (ti, tj) = (trans(&tp, i), trans(&tp, j));
            let rit = [0, 1, 2].map(|r| [0, 1, 2].map(|c| ri[c][r]));
            let rij = mat_mul(&rj, &rit);
            let rti = mat_vec(&rij, &ti);
            let tij = [0, 1, 2].map(|r| tj[r] - rti[r]);
            let pv = [(xp[k * 3] - cx) / fx, (xp[k * 3 + 1] - cy) / fy, 1.0];
            let dep = xp[k * 3 + 2];
            let rp = mat_vec(&rij, &pv);
            let pj = [0, 1, 2].map(|r| rp[r] + tij[r] * dep);
            let [xc, yc, zc] = pj;
            if zc.is_nan() || zc < 0.01 {
                continue;
            }
            let res = [
                target[e * 2] - (fx * xc / zc + cx),
                target[e * 2 + 1] - (fy * yc / zc + cy),
            ];
            let jp = [
                [fx / zc, 0.0, -fx * xc / (zc * zc)],
                [0.0, fy / zc, -fy * yc / (zc * zc)],
            ];
            let jjm = jac_times(&jp, &pose_factor(dep, &pj));
            let jpr = [0, 1].map(|r| {
                [0, 1, 2]
                    .map(|c| jp[r][0] * rij[0][c] + jp[r][1] * rij[1][c] + jp[r][2] * rij[2][c])
            });
            let ji = jac_times(&jpr, &pose_factor(dep, &pv)).map(|row| row.map(|v| -v));
            let jz = [0, 1].map(|r| jp[r][0] * tij[0] + jp[r][1] * tij[1] + jp[r][2] * tij[2]);
            let w = [weight[e * 2], weight[e * 2 + 1]];
            let blocks = [(i, &ji), (j, &jjm)];
            for &(a, ja) in &blocks {
                if a < d.t0 {
                    continue;
                }
                let sa = 6 * (a - d.t0);
                for r in 0..6 {
                    vv[sa + r] += ja[0][r] * w[0] * res[0] + ja[1][r] * w[1] * res[1];
                    em[(sa + r) * np + k] += ja[0][r] * w[0] * jz[0] + ja[1][r] * w[1] * jz[1];
                }
                for &(b, jb) in &blocks {
                    if b < d.t0 {
                        continue;
                    }
                    let sb = 6 * (b - d.t0);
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
        for k in 0..np {
            let den = cv[k] + d.lmbda;
            if !(den != 0.0 && den.is_finite()) {
                return Err(BundleError::SingularDepth { iter, patch: k });
            }
            q[k] = 1.0 / den;
        }
        // S = B − E·diag(Q)·Eᵀ (into bm), y = v − E·(Q∘w).
        for a in 0..dim {
            for b in 0..dim {
                let mut acc = 0.0f32;
                for k in 0..np {
                    acc += em[a * np + k] * q[k] * em[b * np + k];
                }
                bm[a * dim + b] -= acc;
            }
            let mut acc = 0.0f32;
            for k in 0..np {
                acc += em[a * np + k] * q[k] * wv[k];
            }
            y[a] = vv[a] - acc;
        }
        for a in 0..dim {
            bm[a * dim + a] += d.ep + d.lmbda * bm[a * dim + a];
        }
        // LDLᵀ in place: strict lower triangle = L, diagonal = D.
        for jc in 0..dim {
            let mut dj = bm[jc * dim + jc];
            for k in 0..jc {
                dj -= bm[jc * dim + k] * bm[jc * dim + k] * bm[k * dim + k];
            }
            if !(dj > 0.0 && dj.is_finite()) {
                return Err(BundleError::NotPositiveDefinite { iter, col: jc });
            }
            bm[jc * dim + jc] = dj;
            for i in jc + 1..dim {
                let mut v = bm[i * dim + jc];
                for k in 0..jc {
                    v -= bm[i * dim + k] * bm[jc * dim + k] * bm[k * dim + k];
                }
                bm[i * dim + jc] = v / dj;
            }
        }
        // L·z = y; z /= D; Lᵀ·x = z (x in y).
        for i in 0..dim {
            for k in 0..i {
                y[i] -= bm[i * dim + k] * y[k];
            }
        }
        for i in 0..dim {
            y[i] /= bm[i * dim + i];
        }
        for i in (0..dim).rev() {
            for k in i + 1..dim {
                y[i] -= bm[k * dim + i] * y[k];
            }
        }
        for k in 0..np {
            let mut acc = 0.0f32;
            for a in 0..dim {
                acc += em[a * np + k] * y[a];
            }
            dz[k] = q[k] * (wv[k] - acc);
        }
        if y.iter().chain(&dz).any(|v| !v.is_finite()) {
            return Err(BundleError::NonFinite { iter });
        }
        for a in 0..nv {
            let (dt, dq) = se3_exp(&y[6 * a..6 * a + 6]);
            let r = quat_to_rot(&dq);
            let n = d.t0 + a;
            let rt = mat_vec(&r, &trans(&tp, n));
            let qn = normalised(quat_mul(&dq, &quat(&tp, n)));
            for c in 0..3 {
                tp[n * 7 + c] = rt[c] + dt[c];
            }
            tp[n * 7 + 3..n * 7 + 7].copy_from_slice(&qn);
        }
        for k in 0..np {
            let v = xp[k * 3 + 2] + dz[k];
            xp[k * 3 + 2] = if v > 0.001 { v } else { 0.001 };
        }
        if tp.iter().chain(&xp).any(|v| !v.is_finite()) {
            return Err(BundleError::NonFinite { iter });
        }
    }
    Ok((tp, xp))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sincos_close_to_f64() {
        let mut worst = 0f64;
        for i in -20000..=20000 {
            let x = i as f32 * 0.000_731;
            let (s, c) = sincos_f32(x);
            let xd = f64::from(x);
            worst = worst
                .max((f64::from(s) - xd.sin()).abs())
                .max((f64::from(c) - xd.cos()).abs());
        }
        assert!(worst < 3e-7, "worst abs error {worst}");
        assert!(sincos_f32(f32::NAN).0.is_nan());
        assert!(sincos_f32(1e30).1.is_nan());
        assert_eq!(sincos_f32(0.0), (0.0, 1.0));
    }

    #[test]
    fn se3_exp_matches_small_angle_limit_and_is_unit() {
        let (t, q) = se3_exp(&[1.0, 2.0, 3.0, 0.0, 0.0, 0.0]);
        assert_eq!(t, [1.0, 2.0, 3.0]);
        assert_eq!(q, [0.0, 0.0, 0.0, 1.0]);
        let (_, q) = se3_exp(&[0.0, 0.0, 0.0, 0.3, -0.2, 0.9]);
        let n = q.iter().map(|v| f64::from(*v) * f64::from(*v)).sum::<f64>();
        assert!((n - 1.0).abs() < 1e-6);
        // Rotation by 0.9 rad about z: q = (0, 0, sin 0.45, cos 0.45).
        let (_, q) = se3_exp(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.9]);
        assert!((f64::from(q[2]) - 0.45f64.sin()).abs() < 1e-6);
        assert!((f64::from(q[3]) - 0.45f64.cos()).abs() < 1e-6);
    }
}
