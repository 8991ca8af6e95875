//! Row numerics in f16 (`gapc_numerics::kernels`): dot products, one FC
//! output, LayerNorm and softmax, accumulated in f32 in index order.
//!
//! LayerNorm and softmax are split into a statistics pass over the row and
//! a per-element step, so kernels can run them on byte rows and in place
//! (each output reads only its own input element after the statistics).

use super::approx::{exp_f32, recip_f32, rsqrt_f32};
use super::float::{bf16_to_f32, f16_from_f32, f16_to_f32, Bf16, F16};
use crate::error::Error;
use crate::le::Seq16;

/// `Σ f32(x_i)·f32(w_i)` for i = 0, 1, … over the common length, f32 accumulator.
pub fn dot_f16<X: Seq16 + ?Sized, W: Seq16 + ?Sized>(x: &X, w: &W) -> f32 {
    let n = x.len16().min(w.len16());
    let mut acc = 0.0f32;
    for i in 0..n {
        acc += f16_to_f32(F16(x.at16(i))) * f16_to_f32(F16(w.at16(i)));
    }
    acc
}

/// bf16 dot product, as [`dot_f16`].
pub fn dot_bf16<X: Seq16 + ?Sized, W: Seq16 + ?Sized>(x: &X, w: &W) -> f32 {
    let n = x.len16().min(w.len16());
    let mut acc = 0.0f32;
    for i in 0..n {
        acc += bf16_to_f32(Bf16(x.at16(i))) * bf16_to_f32(Bf16(w.at16(i)));
    }
    acc
}

/// One FC output: `f16(dot_f16(x, w) + f32(bias))`.
pub fn linear_f16<X: Seq16 + ?Sized, W: Seq16 + ?Sized>(x: &X, w: &W, bias: F16) -> F16 {
    f16_from_f32(dot_f16(x, w) + f16_to_f32(bias))
}

/// Mean and reciprocal standard deviation of one LayerNorm row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LayerNormStats {
    pub mean: f32,
    pub rstd: f32,
}

/// ```text
/// n_inv = recip((float)n); mean = (Σ x_i)·n_inv
/// q = Σ (x_i − mean)²;     rstd = rsqrt(q·n_inv + eps)
/// ```
/// `None` for an empty row.
pub fn layernorm_stats<X: Seq16 + ?Sized>(x: &X, eps: f32) -> Option<LayerNormStats> {
    let n = x.len16();
    if n == 0 {
        return None;
    }
    let n_inv = recip_f32(n as f32);
    let mut s = 0.0f32;
    for i in 0..n {
        s += f16_to_f32(F16(x.at16(i)));
    }
    let mean = s * n_inv;
    let mut q = 0.0f32;
    for i in 0..n {
        let d = f16_to_f32(F16(x.at16(i))) - mean;
        q += d * d;
    }
    Some(LayerNormStats {
        mean,
        rstd: rsqrt_f32(q * n_inv + eps),
    })
}

/// `f16(((x − mean)·rstd)·gamma + beta)`.
pub fn layernorm_apply(x: F16, gamma: F16, beta: F16, s: &LayerNormStats) -> F16 {
    f16_from_f32(((f16_to_f32(x) - s.mean) * s.rstd) * f16_to_f32(gamma) + f16_to_f32(beta))
}

/// Maximum and reciprocal exponential sum of one softmax row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftmaxStats {
    pub max: f32,
    pub inv_sum: f32,
}

/// `m = max x_i` (first element, then strictly greater ones),
/// `inv_sum = recip(Σ exp(x_i − m))`. `None` for an empty row.
pub fn softmax_stats<X: Seq16 + ?Sized>(x: &X) -> Option<SoftmaxStats> {
    let n = x.len16();
    if n == 0 {
        return None;
    }
    let mut m = f16_to_f32(F16(x.at16(0)));
    for i in 1..n {
        let v = f16_to_f32(F16(x.at16(i)));
        if v > m {
            m = v;
        }
    }
    let mut s = 0.0f32;
    for i in 0..n {
        s += exp_f32(f16_to_f32(F16(x.at16(i))) - m);
    }
    Some(SoftmaxStats {
        max: m,
        inv_sum: recip_f32(s),
    })
}

/// `f16(exp(x − m)·inv_sum)` (the exponential recomputed: same bits).
pub fn softmax_apply(x: F16, s: &SoftmaxStats) -> F16 {
    f16_from_f32(exp_f32(f16_to_f32(x) - s.max) * s.inv_sum)
}

fn row_lengths(
    kernel: &'static str,
    n: usize,
    others: &[(&'static str, usize)],
) -> Result<(), Error> {
    if n == 0 {
        return Err(Error::Shape {
            kernel,
            what: "empty row",
        });
    }
    for &(operand, got) in others {
        if got < n {
            return Err(Error::Operand {
                kernel,
                operand,
                need: n,
                got,
            });
        }
    }
    Ok(())
}

/// LayerNorm of one row `x` into `y` (gamma, beta and y at least as long as x).
pub fn layernorm_f16(
    x: &[F16],
    gamma: &[F16],
    beta: &[F16],
    eps: f32,
    y: &mut [F16],
) -> Result<(), Error> {
    let n = x.len();
    row_lengths(
        "layernorm_f16",
        n,
        &[("gamma", gamma.len()), ("beta", beta.len()), ("y", y.len())],
    )?;
    let s = layernorm_stats(x, eps).ok_or(Error::Shape {
        kernel: "layernorm_f16",
        what: "empty row",
    })?;
    for (((o, &v), &g), &b) in y.iter_mut().zip(x).zip(gamma).zip(beta) {
        *o = layernorm_apply(v, g, b, &s);
    }
    Ok(())
}

/// Softmax of one row `x` into `y` (at least as long as x).
pub fn softmax_f16(x: &[F16], y: &mut [F16]) -> Result<(), Error> {
    row_lengths("softmax_f16", x.len(), &[("y", y.len())])?;
    let s = softmax_stats(x).ok_or(Error::Shape {
        kernel: "softmax_f16",
        what: "empty row",
    })?;
    for (o, &v) in y.iter_mut().zip(x) {
        *o = softmax_apply(v, &s);
    }
    Ok(())
}
