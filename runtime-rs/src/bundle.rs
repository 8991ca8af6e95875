//! BundleAdjust in f32 (runtime-c `gapc_bundle_adjust_f32`; the contract is
//! gapc-numerics' `bundle.rs`, copied here line for line): Gauss-Newton on
//! poses `t0..n_poses` and every inverse depth. No allocation: the work
//! arrays and the result live in the caller's scratch bytes.

// Index loops on purpose: the code mirrors runtime-c's line for line.
#![allow(clippy::needless_range_loop)]

use crate::check;
use crate::error::Error;
use crate::le::Le;
use crate::numerics::{round_half_even_f32, rsqrt_f32};
use crate::split::Split;

/// Largest optimised pose count (runtime-c `GAPC_BUNDLE_MAX_FREE_POSES`).
pub const BUNDLE_MAX_FREE_POSES: u32 = 16;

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

/// BundleAdjust arguments (runtime-c `gapc_bundle_adjust_f32_args_t`, with
/// the outputs written to the end of the scratch: `[work][poses N·7][patches P·3]`).
#[derive(Debug, Clone, Copy)]
pub struct BundleAdjustF32<'a> {
    pub poses: &'a [u8],
    pub patches: &'a [u8],
    pub intrinsics: &'a [u8],
    pub target: &'a [u8],
    pub weight: &'a [u8],
    pub ii: &'a [u8],
    pub jj: &'a [u8],
    pub kk: &'a [u8],
    pub n_poses: u32,
    pub n_patches: u32,
    pub edges: u32,
    pub t0: u32,
    pub iterations: u32,
    pub lmbda: f32,
    pub ep: f32,
}

/// f32 words of the scratch: the work arrays, then the poses and patches results.
pub fn bundle_adjust_scratch_words(n_poses: u32, n_patches: u32, t0: u32) -> usize {
    let dim = 6 * n_poses.saturating_sub(t0) as usize;
    let np = n_patches as usize;
    dim * dim + dim * np + 4 * np + 2 * dim + 7 * n_poses as usize + 3 * np
}

/// f32 words of a byte slice.
struct Words<'a>(&'a mut [u8]);
impl Words<'_> {
    fn g(&self, i: usize) -> f32 {
        f32::load(self.0, i).unwrap_or(0.0)
    }
    fn s(&mut self, i: usize, v: f32) {
        let _ = v.store(self.0, i);
    }
    fn fill(&mut self, v: f32) {
        for i in 0..self.0.len() / 4 {
            self.s(i, v);
        }
    }
}

fn cut(b: &mut [u8], words: usize) -> (&mut [u8], &mut [u8]) {
    b.split_at_mut((4 * words).min(b.len()))
}

/// Runs on core 0 of the split (the phases depend on each other); the other
/// cores return at once. Returns the runtime-c status: 0 ok, 1 bad index or
/// shape, 2 singular depth, 3 not positive definite, 4 non-finite update.
pub fn bundle_adjust_f32(
    a: &BundleAdjustF32<'_>,
    scratch: &mut [u8],
    split: Split,
) -> Result<u32, Error> {
    const K: &str = "bundle_adjust_f32";
    let (n_poses, np, edges, t0) = (
        a.n_poses as usize,
        a.n_patches as usize,
        a.edges as usize,
        a.t0 as usize,
    );
    if a.t0 > a.n_poses || a.n_poses - a.t0 > BUNDLE_MAX_FREE_POSES {
        return Err(Error::Shape {
            kernel: K,
            what: "t0 / optimised poses out of range",
        });
    }
    for (what, need, got) in [
        ("poses", 28 * n_poses, a.poses.len()),
        ("patches", 12 * np, a.patches.len()),
        ("intrinsics", 16, a.intrinsics.len()),
        ("target", 8 * edges, a.target.len()),
        ("weight", 8 * edges, a.weight.len()),
        ("ii", 4 * edges, a.ii.len()),
        ("jj", 4 * edges, a.jj.len()),
        ("kk", 4 * edges, a.kk.len()),
    ] {
        check::operand(K, what, need, got)?;
    }
    check::operand(
        K,
        "scratch",
        4 * bundle_adjust_scratch_words(a.n_poses, a.n_patches, a.t0),
        scratch.len(),
    )?;
    if split.core != 0 {
        return Ok(0);
    }
    let idx = |b: &[u8], e: usize, bound: usize| -> Option<usize> {
        let v = i32::load(b, e)?;
        usize::try_from(v).ok().filter(|&u| u < bound)
    };
    for e in 0..edges {
        if idx(a.ii, e, n_poses).is_none()
            || idx(a.jj, e, n_poses).is_none()
            || idx(a.kk, e, np).is_none()
        {
            return Ok(1);
        }
    }
    let fl = |b: &[u8], i: usize| f32::load(b, i).unwrap_or(0.0);
    let nv = n_poses - t0;
    let dim = 6 * nv;
    let (bmb, rest) = cut(scratch, dim * dim);
    let (emb, rest) = cut(rest, dim * np);
    let (cvb, rest) = cut(rest, np);
    let (wvb, rest) = cut(rest, np);
    let (qb, rest) = cut(rest, np);
    let (dzb, rest) = cut(rest, np);
    let (vvb, rest) = cut(rest, dim);
    let (yb, rest) = cut(rest, dim);
    let (tpb, rest) = cut(rest, 7 * n_poses);
    let (xpb, _) = cut(rest, 3 * np);
    let (mut bm, mut em, mut cv, mut wv, mut q, mut dz, mut vv, mut y, mut tp, mut xp) = (
        Words(bmb),
        Words(emb),
        Words(cvb),
        Words(wvb),
        Words(qb),
        Words(dzb),
        Words(vvb),
        Words(yb),
        Words(tpb),
        Words(xpb),
    );
    for i in 0..7 * n_poses {
        tp.s(i, fl(a.poses, i));
    }
    for i in 0..3 * np {
        xp.s(i, fl(a.patches, i));
    }
    let (fx, fy, cx, cy) = (
        fl(a.intrinsics, 0),
        fl(a.intrinsics, 1),
        fl(a.intrinsics, 2),
        fl(a.intrinsics, 3),
    );
    let quat = |t: &Words, n: usize| {
        [
            t.g(n * 7 + 3),
            t.g(n * 7 + 4),
            t.g(n * 7 + 5),
            t.g(n * 7 + 6),
        ]
    };
    let trans = |t: &Words, n: usize| [t.g(n * 7), t.g(n * 7 + 1), t.g(n * 7 + 2)];
    for _iter in 0..a.iterations {
        bm.fill(0.0);
        em.fill(0.0);
        cv.fill(0.0);
        vv.fill(0.0);
        wv.fill(0.0);
        for e in 0..edges {
            let (i, j, k) = (
                idx(a.ii, e, n_poses).unwrap_or(0),
                idx(a.jj, e, n_poses).unwrap_or(0),
                idx(a.kk, e, np).unwrap_or(0),
            );
            let ri = quat_to_rot(&quat(&tp, i));
            let rj = quat_to_rot(&quat(&tp, j));
            let (ti, tj) = (trans(&tp, i), trans(&tp, j));
            let rit = [0, 1, 2].map(|r| [0, 1, 2].map(|c| ri[c][r]));
            let rij = mat_mul(&rj, &rit);
            let rti = mat_vec(&rij, &ti);
            let tij = [0, 1, 2].map(|r| tj[r] - rti[r]);
            let pv = [(xp.g(k * 3) - cx) / fx, (xp.g(k * 3 + 1) - cy) / fy, 1.0];
            let dep = xp.g(k * 3 + 2);
            let rp = mat_vec(&rij, &pv);
            let pj = [0, 1, 2].map(|r| rp[r] + tij[r] * dep);
            let [xc, yc, zc] = pj;
            if zc.is_nan() || zc < 0.01 {
                continue;
            }
            let res = [
                fl(a.target, e * 2) - (fx * xc / zc + cx),
                fl(a.target, e * 2 + 1) - (fy * yc / zc + cy),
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
            let w = [fl(a.weight, e * 2), fl(a.weight, e * 2 + 1)];
            let blocks = [(i, &ji), (j, &jjm)];
            for &(pa, ja) in &blocks {
                if pa < t0 {
                    continue;
                }
                let sa = 6 * (pa - t0);
                for r in 0..6 {
                    let v = vv.g(sa + r) + (ja[0][r] * w[0] * res[0] + ja[1][r] * w[1] * res[1]);
                    vv.s(sa + r, v);
                    let at = (sa + r) * np + k;
                    let v = em.g(at) + (ja[0][r] * w[0] * jz[0] + ja[1][r] * w[1] * jz[1]);
                    em.s(at, v);
                }
                for &(pb, jb) in &blocks {
                    if pb < t0 {
                        continue;
                    }
                    let sb = 6 * (pb - t0);
                    for r in 0..6 {
                        for c in 0..6 {
                            let at = (sa + r) * dim + sb + c;
                            let v = bm.g(at)
                                + (ja[0][r] * w[0] * jb[0][c] + ja[1][r] * w[1] * jb[1][c]);
                            bm.s(at, v);
                        }
                    }
                }
            }
            let v = cv.g(k) + (jz[0] * w[0] * jz[0] + jz[1] * w[1] * jz[1]);
            cv.s(k, v);
            let v = wv.g(k) + (jz[0] * w[0] * res[0] + jz[1] * w[1] * res[1]);
            wv.s(k, v);
        }
        for k in 0..np {
            let den = cv.g(k) + a.lmbda;
            if !(den != 0.0 && den.is_finite()) {
                return Ok(2);
            }
            q.s(k, 1.0 / den);
        }
        for r in 0..dim {
            for c in 0..dim {
                let mut acc = 0.0f32;
                for k in 0..np {
                    acc += em.g(r * np + k) * q.g(k) * em.g(c * np + k);
                }
                let v = bm.g(r * dim + c) - acc;
                bm.s(r * dim + c, v);
            }
            let mut acc = 0.0f32;
            for k in 0..np {
                acc += em.g(r * np + k) * q.g(k) * wv.g(k);
            }
            y.s(r, vv.g(r) - acc);
        }
        for r in 0..dim {
            let v = bm.g(r * dim + r) + (a.ep + a.lmbda * bm.g(r * dim + r));
            bm.s(r * dim + r, v);
        }
        for jc in 0..dim {
            let mut dj = bm.g(jc * dim + jc);
            for k in 0..jc {
                dj -= bm.g(jc * dim + k) * bm.g(jc * dim + k) * bm.g(k * dim + k);
            }
            if !(dj > 0.0 && dj.is_finite()) {
                return Ok(3);
            }
            bm.s(jc * dim + jc, dj);
            for r in jc + 1..dim {
                let mut v = bm.g(r * dim + jc);
                for k in 0..jc {
                    v -= bm.g(r * dim + k) * bm.g(jc * dim + k) * bm.g(k * dim + k);
                }
                bm.s(r * dim + jc, v / dj);
            }
        }
        for r in 0..dim {
            for k in 0..r {
                let v = y.g(r) - bm.g(r * dim + k) * y.g(k);
                y.s(r, v);
            }
        }
        for r in 0..dim {
            let v = y.g(r) / bm.g(r * dim + r);
            y.s(r, v);
        }
        for r in (0..dim).rev() {
            for k in r + 1..dim {
                let v = y.g(r) - bm.g(k * dim + r) * y.g(k);
                y.s(r, v);
            }
        }
        for k in 0..np {
            let mut acc = 0.0f32;
            for r in 0..dim {
                acc += em.g(r * np + k) * y.g(r);
            }
            dz.s(k, q.g(k) * (wv.g(k) - acc));
        }
        if (0..dim).any(|r| !y.g(r).is_finite()) || (0..np).any(|k| !dz.g(k).is_finite()) {
            return Ok(4);
        }
        for x in 0..nv {
            let xi = [0, 1, 2, 3, 4, 5].map(|c| y.g(6 * x + c));
            let (dt, dq) = se3_exp(&xi);
            let r = quat_to_rot(&dq);
            let n = t0 + x;
            let rt = mat_vec(&r, &trans(&tp, n));
            let qn = normalised(quat_mul(&dq, &quat(&tp, n)));
            for c in 0..3 {
                tp.s(n * 7 + c, rt[c] + dt[c]);
            }
            for c in 0..4 {
                tp.s(n * 7 + 3 + c, qn[c]);
            }
        }
        for k in 0..np {
            let v = xp.g(k * 3 + 2) + dz.g(k);
            xp.s(k * 3 + 2, if v > 0.001 { v } else { 0.001 });
        }
        if (0..7 * n_poses).any(|i| !tp.g(i).is_finite())
            || (0..3 * np).any(|i| !xp.g(i).is_finite())
        {
            return Ok(4);
        }
    }
    Ok(0)
}
