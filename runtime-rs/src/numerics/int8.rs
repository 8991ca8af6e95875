//! Integer numerics (`gapc_numerics::int8` and `::elementwise`): the
//! contract's requantization, NE16 normquant and bias folding, the
//! two-scale residual add, pools of one window and rescale. Exact integer
//! arithmetic; int32 accumulators wrap.

use crate::error::{Error, FoldError};

/// Largest right shift of the contract (NE16's shift field is 5 bits).
pub const MAX_SHIFT: u8 = 31;

/// One output channel's requantization (runtime-c `gapc_requant_t`):
/// `clamp(rshr(acc·scale, shift) + zero_point, qmin, qmax)`, shift clamped to 31.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Requant {
    pub scale: u32,
    pub shift: u8,
    pub zero_point: i32,
    pub qmin: i32,
    pub qmax: i32,
}

impl Requant {
    /// scale 1, shift 0, zero point 0, int8 range.
    pub const IDENTITY_I8: Requant = Requant {
        scale: 1,
        shift: 0,
        zero_point: 0,
        qmin: -128,
        qmax: 127,
    };
}

/// `(v + 2^(shift−1)) >> shift` (arithmetic), shift clamped to 31, 0 = identity:
/// round half up of `v / 2^shift`.
pub fn rounding_shift_right(v: i64, shift: u8) -> i64 {
    let s = u32::from(shift.min(MAX_SHIFT));
    if s == 0 {
        v
    } else {
        // |v| < 2^63 − 2^30 for every acc·scale, so the add cannot overflow.
        v.wrapping_add(1i64 << (s - 1)) >> s
    }
}

/// The contract's requantization of one int32 accumulator (bias included).
pub fn requantize(acc: i32, p: &Requant) -> i32 {
    let prod = i64::from(acc) * i64::from(p.scale);
    let y = rounding_shift_right(prod, p.shift);
    let lo = i64::from(p.qmin) - i64::from(p.zero_point);
    let hi = i64::from(p.qmax) - i64::from(p.zero_point);
    if y < lo {
        p.qmin
    } else if y > hi {
        p.qmax
    } else {
        (y + i64::from(p.zero_point)) as i32
    }
}

fn requantize_hwc<T>(
    kernel: &'static str,
    acc: &[i32],
    params: &[Requant],
    out: &mut [T],
    range: (i32, i32),
    narrow: impl Fn(i32) -> T,
) -> Result<(), Error> {
    let c = params.len();
    #[allow(clippy::manual_is_multiple_of)] // rust-version 1.85 predates is_multiple_of
    if c == 0 || acc.len() % c != 0 {
        return Err(Error::Shape {
            kernel,
            what: "accumulator count is not a multiple of the channel count",
        });
    }
    if out.len() < acc.len() {
        return Err(Error::Operand {
            kernel,
            operand: "out",
            need: acc.len(),
            got: out.len(),
        });
    }
    if params.iter().any(|p| p.qmin < range.0 || p.qmax > range.1) {
        return Err(Error::Shape {
            kernel,
            what: "a channel's [qmin, qmax] leaves the output type",
        });
    }
    for ((o, &a), p) in out.iter_mut().zip(acc).zip(params.iter().cycle()) {
        *o = narrow(requantize(a, p));
    }
    Ok(())
}

/// Requantize channels-last accumulators (element i uses `params[i % C]`) to int8.
pub fn requantize_hwc_i8(acc: &[i32], params: &[Requant], out: &mut [i8]) -> Result<(), Error> {
    requantize_hwc("requantize_hwc_i8", acc, params, out, (-128, 127), |v| {
        v as i8
    })
}

/// Requantize channels-last accumulators to uint8.
pub fn requantize_hwc_u8(acc: &[i32], params: &[Requant], out: &mut [u8]) -> Result<(), Error> {
    requantize_hwc("requantize_hwc_u8", acc, params, out, (0, 255), |v| v as u8)
}

/// int8 × int8 dot product over the common prefix, wrapping int32.
pub fn dot_i8(x: &[i8], w: &[i8]) -> i32 {
    x.iter().zip(w).fold(0i32, |acc, (&a, &b)| {
        acc.wrapping_add(i32::from(a) * i32::from(b))
    })
}

/// uint8 × int8 dot product (NE16 activations), wrapping int32.
pub fn dot_u8_i8(x: &[u8], w: &[i8]) -> i32 {
    x.iter().zip(w).fold(0i32, |acc, (&a, &b)| {
        acc.wrapping_add(i32::from(a) * i32::from(b))
    })
}

// ---------------------------------------------------------------- NE16 ----

/// Width of an NE16 scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ScaleBits {
    B8,
    B16,
    B32,
}

impl ScaleBits {
    pub fn bits(self) -> u32 {
        match self {
            ScaleBits::B8 => 8,
            ScaleBits::B16 => 16,
            ScaleBits::B32 => 32,
        }
    }
    pub fn max_scale(self) -> u32 {
        match self {
            ScaleBits::B8 => 0xFF,
            ScaleBits::B16 => 0xFFFF,
            ScaleBits::B32 => u32::MAX,
        }
    }
}

/// NE16 output saturation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Ne16Out {
    /// Saturate to int8 [-128, 127].
    S8,
    /// Rectify: saturate to uint8 [0, 255].
    U8,
}

/// NE16 normquant of one output channel (runtime-c `gapc_ne16_norm_t`;
/// `bias: None` is NORM_BIAS off).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Ne16Norm {
    pub scale: u32,
    pub scale_bits: ScaleBits,
    pub shift: u8,
    pub bias: Option<i32>,
    pub out: Ne16Out,
}

/// NE16 normquant as the hardware computes it: exact product, 32-bit
/// wrapping bias add (48-bit sign extension without bias), truncating
/// arithmetic shift, saturation to the output type.
pub fn ne16_normquant(acc: i32, p: &Ne16Norm) -> i32 {
    let prod = i64::from(acc) * i64::from(p.scale);
    let t = match p.bias {
        Some(b) => i64::from((prod as i32).wrapping_add(b)),
        // Sign-extend the low 48 bits.
        None => ((prod as u64) << 16) as i64 >> 16,
    };
    let y = t >> u32::from(p.shift.min(MAX_SHIFT));
    let (lo, hi) = match p.out {
        Ne16Out::S8 => (-128, 127),
        Ne16Out::U8 => (0, 255),
    };
    y.clamp(lo, hi) as i32
}

/// Fold a requantization and the layer bias into NE16 parameters:
/// `bias_ne16 = bias·scale + 2^(shift−1) + zp·2^shift`, so that
/// [`ne16_normquant`] equals [`requantize`] wherever nothing wraps.
pub fn ne16_fold(bias: i32, p: &Requant, scale_bits: ScaleBits) -> Result<Ne16Norm, FoldError> {
    let out = match (p.qmin, p.qmax) {
        (-128, 127) => Ne16Out::S8,
        (0, 255) => Ne16Out::U8,
        _ => return Err(FoldError::UnsupportedClip),
    };
    if p.scale > scale_bits.max_scale() {
        return Err(FoldError::ScaleTooWide);
    }
    let s = u32::from(p.shift.min(MAX_SHIFT));
    let round = if s == 0 { 0 } else { 1i128 << (s - 1) };
    // i128: any zero point and scale, the sum cannot overflow before the check.
    let folded =
        i128::from(bias) * i128::from(p.scale) + round + i128::from(p.zero_point) * (1i128 << s);
    let bias_hw = i32::try_from(folded).map_err(|_| FoldError::BiasOverflow)?;
    Ok(Ne16Norm {
        scale: p.scale,
        scale_bits,
        shift: s as u8,
        bias: Some(bias_hw),
        out,
    })
}

/// True when `acc·scale + bias` stays in int32 for both ends of the range.
pub fn ne16_fits_without_wrap(acc_min: i32, acc_max: i32, p: &Ne16Norm) -> bool {
    let b = i64::from(p.bias.unwrap_or(0));
    let fits = |a: i32| {
        let v = i64::from(a) * i64::from(p.scale) + b;
        (i64::from(i32::MIN)..=i64::from(i32::MAX)).contains(&v)
    };
    fits(acc_min) && fits(acc_max)
}

/// Bias correction for int8 activations fed to NE16 as `x + 128`:
/// `bias − 128·Σw`, wrapping.
pub fn ne16_signed_input_bias(bias: i32, weight_sum: i32) -> i32 {
    bias.wrapping_sub(weight_sum.wrapping_mul(128))
}

// --------------------------------------------------------- elementwise ----

/// Residual add with two scales sharing one shift (`gapc_add_params_t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AddParams {
    pub scale_a: u32,
    pub scale_b: u32,
    pub shift: u8,
    pub zero_a: i32,
    pub zero_b: i32,
    pub zero_out: i32,
    pub qmin: i32,
    pub qmax: i32,
}

/// `clamp(rshr((a − za)·sa + (b − zb)·sb, shift) + zo, qmin, qmax)` in i64.
pub fn add_requant(a: i32, b: i32, p: &AddParams) -> i32 {
    // Wrapping only matters for zero points far outside int8 (C: int64 overflow).
    let acc = (i64::from(a) - i64::from(p.zero_a))
        .wrapping_mul(i64::from(p.scale_a))
        .wrapping_add((i64::from(b) - i64::from(p.zero_b)).wrapping_mul(i64::from(p.scale_b)));
    let y = rounding_shift_right(acc, p.shift).wrapping_add(i64::from(p.zero_out));
    if y < i64::from(p.qmin) {
        p.qmin
    } else if y > i64::from(p.qmax) {
        p.qmax
    } else {
        y as i32
    }
}

/// int8 residual add: [`add_requant`] clamped to int8.
pub fn add_i8(a: i8, b: i8, p: &AddParams) -> i8 {
    add_requant(i32::from(a), i32::from(b), p).clamp(-128, 127) as i8
}

/// Average pool of one window: `requantize(Σ (x − zp_in), p)`, wrapping sum.
pub fn avgpool_i8(window: &[i8], zp_in: i32, p: &Requant) -> i32 {
    let sum = window.iter().fold(0i32, |acc, &x| {
        acc.wrapping_add(i32::from(x).wrapping_sub(zp_in))
    });
    requantize(sum, p)
}

/// Max pool of one window; `None` for an empty window.
pub fn maxpool_i8(window: &[i8]) -> Option<i8> {
    window.iter().copied().max()
}

/// Requantize one value to another scale: `requantize(x − zp_in, p)`, wrapping.
pub fn rescale(x: i32, zp_in: i32, p: &Requant) -> i32 {
    requantize(x.wrapping_sub(zp_in), p)
}
