//! Kernel-level float numerics over slices: dot products, LayerNorm and
//! softmax, each an exact sequence of f32 operations on widened storage
//! values, rounded to storage only at the end.
//!
//! Accumulation type: **f32, sequential in index order**. Every product of
//! two f16 values is exact in f32 (11+11 significant bits, exponents within
//! f32's normal range), so `acc + a·b` rounds once per term whether or not a
//! kernel fuses it (`fmadd.s` gives the same bits). bf16 products (8+8 bits)
//! are exact too unless they leave f32's exponent range. GAP9's expanding
//! SIMD dot product (`vfdotpex.s.h`, FPnew SDOTP) adds two products and the
//! accumulator with its own rounding, so kernels must not use it unless shown
//! to give the same bits; the order of summation is part of the contract.

use crate::approx::{exp_f32, recip_f32, rsqrt_f32};
use crate::float::{bf16_to_f32, f16_from_f32, f16_to_f32};
use crate::NumericsError;
use half::{bf16, f16};

/// `Σ x_i·w_i` in f32, `acc = acc + f32(x_i)·f32(w_i)` for i = 0, 1, …
/// (only the common prefix of the two slices is used).
pub fn dot_f16(x: &[f16], w: &[f16]) -> f32 {
    x.iter()
        .zip(w)
        .fold(0.0f32, |acc, (&a, &b)| acc + f16_to_f32(a) * f16_to_f32(b))
}

/// bf16 dot product, as [`dot_f16`].
pub fn dot_bf16(x: &[bf16], w: &[bf16]) -> f32 {
    x.iter().zip(w).fold(0.0f32, |acc, (&a, &b)| {
        acc + bf16_to_f32(a) * bf16_to_f32(b)
    })
}

/// One output of a fully connected f16 layer: `f16(dot_f16(x, w) + f32(bias))`.
pub fn linear_f16(x: &[f16], w: &[f16], bias: f16) -> f16 {
    f16_from_f32(dot_f16(x, w) + f16_to_f32(bias))
}

/// LayerNorm over one row, statistics in f32:
///
/// ```text
/// n_inv = recip_f32((float)n)
/// s = 0;  for i: s = s + f32(x_i)          mean = s · n_inv
/// q = 0;  for i: d = f32(x_i) − mean; q = q + d·d
/// var = q · n_inv;  rstd = rsqrt_f32(var + eps)
/// y_i = f16(((f32(x_i) − mean) · rstd) · f32(gamma_i) + f32(beta_i))
/// ```
pub fn layernorm_f16(
    x: &[f16],
    gamma: &[f16],
    beta: &[f16],
    eps: f32,
) -> Result<Vec<f16>, NumericsError> {
    if x.is_empty() {
        return Err(NumericsError::Empty {
            what: "layernorm row",
        });
    }
    for (what, len) in [
        ("layernorm gamma", gamma.len()),
        ("layernorm beta", beta.len()),
    ] {
        if len != x.len() {
            return Err(NumericsError::LengthMismatch {
                what,
                got: len,
                expected: x.len(),
            });
        }
    }
    let n_inv = recip_f32(x.len() as f32);
    let mean = x.iter().fold(0.0f32, |s, &v| s + f16_to_f32(v)) * n_inv;
    let q = x.iter().fold(0.0f32, |q, &v| {
        let d = f16_to_f32(v) - mean;
        q + d * d
    });
    let rstd = rsqrt_f32(q * n_inv + eps);
    Ok(x.iter()
        .zip(gamma.iter().zip(beta))
        .map(|(&v, (&g, &b))| {
            f16_from_f32(((f16_to_f32(v) - mean) * rstd) * f16_to_f32(g) + f16_to_f32(b))
        })
        .collect())
}

/// Softmax over one row:
///
/// ```text
/// m = f32(x_0); for i ≥ 1: if f32(x_i) > m { m = f32(x_i) }
/// e_i = exp_f32(f32(x_i) − m)                (kept in f32, or recomputed: same bits)
/// s = 0; for i: s = s + e_i
/// inv = recip_f32(s)
/// y_i = f16(e_i · inv)
/// ```
/// Any NaN input makes every output NaN; so does a +inf input.
pub fn softmax_f16(x: &[f16]) -> Result<Vec<f16>, NumericsError> {
    let (first, rest) = x.split_first().ok_or(NumericsError::Empty {
        what: "softmax row",
    })?;
    let m = rest.iter().fold(f16_to_f32(*first), |m, &v| {
        let v = f16_to_f32(v);
        if v > m {
            v
        } else {
            m
        }
    });
    let e: Vec<f32> = x.iter().map(|&v| exp_f32(f16_to_f32(v) - m)).collect();
    let s = e.iter().fold(0.0f32, |s, &v| s + v);
    let inv = recip_f32(s);
    Ok(e.iter().map(|&v| f16_from_f32(v * inv)).collect())
}

/// The reduction of [`reduce_f16`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReduceKind {
    Sum,
    Mean,
    Max,
}

/// ReduceSum/Mean/Max of a row-major f16 tensor of `dims` over the dims
/// where `reduced` is true; the result is row-major over the kept dims.
/// For each output element the reduced elements are visited in row-major
/// order of the input:
///
/// ```text
/// Sum:  s = 0;  for v: s = s + f32(v)                 y = f16(s)
/// Mean: the same s, n_inv = recip_f32((float)n)       y = f16(s · n_inv)
/// Max:  m = f32(first);  for the rest: if f32(v) > m { m = f32(v) }   y = f16(m)
/// ```
///
/// (n = reduced elements per output; a NaN first element stays, later NaNs
/// are skipped; with no reduced dim each output is its one element.)
pub fn reduce_f16(
    x: &[f16],
    dims: &[usize],
    reduced: &[bool],
    kind: ReduceKind,
) -> Result<Vec<f16>, NumericsError> {
    if dims.len() != reduced.len() {
        return Err(NumericsError::LengthMismatch {
            what: "reduce mask",
            got: reduced.len(),
            expected: dims.len(),
        });
    }
    let total: usize = dims.iter().product();
    if x.len() != total {
        return Err(NumericsError::LengthMismatch {
            what: "reduce input",
            got: x.len(),
            expected: total,
        });
    }
    let n: usize = dims
        .iter()
        .zip(reduced)
        .filter(|(_, &r)| r)
        .map(|(&d, _)| d)
        .product();
    if n == 0 {
        return Err(NumericsError::Empty {
            what: "reduce window",
        });
    }
    // Row-major strides of the input, then output slot of every input
    // element: visiting inputs in order visits each output's window in
    // row-major order, so accumulating in input order is the contract.
    let rank = dims.len();
    let mut strides = vec![1usize; rank];
    for d in (0..rank.saturating_sub(1)).rev() {
        strides[d] = strides[d + 1] * dims[d + 1];
    }
    let outs = total / n;
    let mut acc = vec![0.0f32; outs];
    let mut seen = vec![false; outs];
    for (i, &v) in x.iter().enumerate() {
        let mut o = 0usize;
        for d in 0..rank {
            if !reduced[d] {
                o = o * dims[d] + (i / strides[d]) % dims[d];
            }
        }
        let f = f16_to_f32(v);
        match kind {
            ReduceKind::Sum | ReduceKind::Mean => acc[o] += f,
            ReduceKind::Max => {
                if !seen[o] || f > acc[o] {
                    acc[o] = f;
                }
            }
        }
        seen[o] = true;
    }
    let n_inv = recip_f32(n as f32);
    Ok(acc
        .into_iter()
        .map(|s| {
            f16_from_f32(match kind {
                ReduceKind::Mean => s * n_inv,
                _ => s,
            })
        })
        .collect())
}

/// Inference BatchNorm over channels-last f16 data (`x` is `[pixels][C]`):
///
/// ```text
/// a_c = f32(scale_c) · rsqrt_f32(f32(var_c) + eps)
/// b_c = f32(bias_c) − f32(mean_c) · a_c
/// y   = f16(f32(x) · a_c + b_c)          (multiply, then add: two f32 roundings)
/// ```
pub fn batchnorm_f16(x: &[f16], params: [&[f16]; 4], eps: f32) -> Result<Vec<f16>, NumericsError> {
    let [scale, bias, mean, var] = params;
    let c = scale.len();
    if c == 0 {
        return Err(NumericsError::Empty {
            what: "BatchNorm channels",
        });
    }
    for (what, p) in [
        ("BatchNorm bias", bias),
        ("BatchNorm mean", mean),
        ("BatchNorm var", var),
    ] {
        if p.len() != c {
            return Err(NumericsError::LengthMismatch {
                what,
                got: p.len(),
                expected: c,
            });
        }
    }
    if x.len() % c != 0 {
        return Err(NumericsError::LengthMismatch {
            what: "BatchNorm input (a multiple of the channels)",
            got: x.len(),
            expected: c,
        });
    }
    let a: Vec<f32> = (0..c)
        .map(|i| f16_to_f32(scale[i]) * rsqrt_f32(f16_to_f32(var[i]) + eps))
        .collect();
    let b: Vec<f32> = (0..c)
        .map(|i| f16_to_f32(bias[i]) - f16_to_f32(mean[i]) * a[i])
        .collect();
    Ok(x.iter()
        .enumerate()
        .map(|(i, &v)| f16_from_f32(f16_to_f32(v) * a[i % c] + b[i % c]))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::float::f16_from_f32 as h;

    #[test]
    fn reduce_visits_windows_in_row_major_order() {
        // [2,3,4] over axes {0, 2}: out[j] over i, k in that order.
        let x: Vec<f16> = (0..24).map(|i| h(i as f32 * 0.37 - 3.0)).collect();
        let dims = [2, 3, 4];
        let mask = [true, false, true];
        let sum = reduce_f16(&x, &dims, &mask, ReduceKind::Sum).unwrap();
        let mean = reduce_f16(&x, &dims, &mask, ReduceKind::Mean).unwrap();
        let max = reduce_f16(&x, &dims, &mask, ReduceKind::Max).unwrap();
        assert_eq!(sum.len(), 3);
        for j in 0..3 {
            let mut s = 0.0f32;
            let mut m = f32::NEG_INFINITY;
            for i in 0..2 {
                for k in 0..4 {
                    let v = f16_to_f32(x[(i * 3 + j) * 4 + k]);
                    s += v;
                    m = m.max(v);
                }
            }
            assert_eq!(sum[j], h(s));
            assert_eq!(mean[j], h(s * recip_f32(8.0)));
            assert_eq!(max[j], h(m));
        }
        // No reduced dim: every output is its element; a mask of the wrong
        // length and an empty window are errors.
        let id = reduce_f16(&x, &dims, &[false; 3], ReduceKind::Mean).unwrap();
        assert_eq!(id, x);
        assert!(reduce_f16(&x, &dims, &[true], ReduceKind::Sum).is_err());
        assert!(reduce_f16(&[], &[0], &[true], ReduceKind::Sum).is_err());
    }

    /// Small deterministic generator (xorshift64*), so the tests need no RNG crate.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            // Box–Muller; test data only.
            let (u, v) = (self.next().max(1e-300), self.next());
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        }
        fn f16_vec(&mut self, n: usize, sigma: f64, mu: f64) -> Vec<f16> {
            (0..n)
                .map(|_| f16::from_f64(mu + sigma * self.normal()))
                .collect()
        }
    }

    fn widen(v: &[f16]) -> Vec<f64> {
        v.iter().map(|&x| f64::from(f16_to_f32(x))).collect()
    }

    #[test]
    fn dot_is_sequential_f32_with_exact_products() {
        let x = [h(1.0), h(1e-4), h(-1.0)];
        let w = [h(1.0), h(1.0), h(1.0)];
        // (1 + 1e-4) − 1 in f32, not 1e-4 exactly: the order is the contract.
        let want = (1.0f32 + f16_to_f32(h(1e-4))) - 1.0;
        assert_eq!(dot_f16(&x, &w), want);
        let mut r = Rng(7);
        for _ in 0..200 {
            let a = r.f16_vec(64, 2.0, 0.0);
            let b = r.f16_vec(64, 2.0, 0.0);
            let fused = a.iter().zip(&b).fold(0.0f32, |acc, (&p, &q)| {
                f16_to_f32(p).mul_add(f16_to_f32(q), acc)
            });
            assert_eq!(
                dot_f16(&a, &b).to_bits(),
                fused.to_bits(),
                "fma must not change f16 dot products"
            );
        }
        assert_eq!(
            dot_bf16(&[bf16::from_f32(2.0)], &[bf16::from_f32(3.0)]),
            6.0
        );
        assert_eq!(linear_f16(&[h(2.0)], &[h(3.0)], h(0.5)), h(6.5));
    }

    #[test]
    fn layernorm_error_vs_f64() {
        let mut r = Rng(42);
        let mut worst: f64 = 0.0;
        for &(n, sigma, mu) in &[
            (96usize, 1.0, 0.0),
            (384, 3.0, 5.0),
            (64, 0.01, 0.0),
            (1000, 30.0, -100.0),
        ] {
            for _ in 0..50 {
                let x = r.f16_vec(n, sigma, mu);
                let g = r.f16_vec(n, 0.5, 1.0);
                let b = r.f16_vec(n, 0.5, 0.0);
                let y = layernorm_f16(&x, &g, &b, 1e-3).unwrap();
                let (xf, gf, bf) = (widen(&x), widen(&g), widen(&b));
                let mean = xf.iter().sum::<f64>() / n as f64;
                let var = xf.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
                let rstd = 1.0 / (var + f64::from(1e-3f32)).sqrt();
                for i in 0..n {
                    let want = (xf[i] - mean) * rstd * gf[i] + bf[i];
                    let got = f64::from(f16_to_f32(y[i]));
                    // Error relative to the output's scale (|gamma| + |beta| ~ O(1)).
                    let e = (got - want).abs() / want.abs().max(1.0);
                    worst = worst.max(e);
                }
            }
        }
        println!("layernorm_f16 worst error {worst:e}");
        assert!(worst <= 1.0e-3, "{worst:e}");
    }

    #[test]
    fn softmax_error_vs_f64() {
        let mut r = Rng(3);
        let (mut worst_abs, mut worst_rel): (f64, f64) = (0.0, 0.0);
        for &(n, sigma) in &[(8usize, 1.0), (96, 4.0), (441, 10.0), (2000, 2.0)] {
            for _ in 0..50 {
                let x = r.f16_vec(n, sigma, 0.0);
                let y = softmax_f16(&x).unwrap();
                let xf = widen(&x);
                let m = xf.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let s: f64 = xf.iter().map(|v| (v - m).exp()).sum();
                for i in 0..n {
                    let want = (xf[i] - m).exp() / s;
                    let got = f64::from(f16_to_f32(y[i]));
                    worst_abs = worst_abs.max((got - want).abs());
                    if want >= 6.103515625e-05 {
                        worst_rel = worst_rel.max((got - want).abs() / want);
                    }
                }
            }
        }
        println!("softmax_f16 worst abs {worst_abs:e} rel (normal outputs) {worst_rel:e}");
        assert!(
            worst_abs <= 2.5e-4 && worst_rel <= 5.0e-4,
            "{worst_abs:e} {worst_rel:e}"
        );
    }

    #[test]
    fn softmax_and_layernorm_edge_cases() {
        assert_eq!(softmax_f16(&[h(3.0)]).unwrap(), vec![h(1.0)]);
        assert_eq!(
            softmax_f16(&[h(0.0), h(0.0)]).unwrap(),
            vec![h(0.5), h(0.5)]
        );
        assert!(softmax_f16(&[h(1.0), f16::NAN])
            .unwrap()
            .iter()
            .all(|v| v.is_nan()));
        assert!(softmax_f16(&[]).is_err());
        assert!(layernorm_f16(&[h(1.0)], &[], &[h(0.0)], 1e-3).is_err());
        let y = layernorm_f16(&[h(2.0); 16], &[h(1.0); 16], &[h(0.25); 16], 1e-3).unwrap();
        assert!(y.iter().all(|&v| v == h(0.25)));
    }
}
