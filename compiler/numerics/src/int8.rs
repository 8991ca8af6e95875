//! int8 requantization with NE16 semantics.
//!
//! The contract (exact integer arithmetic, no floats at run time):
//!
//! ```text
//! acc  = Σ x·w + bias                       int32, wrapping (two's complement)
//! prod = (int64)acc · (int64)scale          scale unsigned, ≤ 8/16/32 bits: never overflows int64
//! y    = (prod + (shift > 0 ? 2^(shift-1) : 0)) >> shift     arithmetic shift, shift ∈ [0, 31]
//! out  = clamp(y + zero_point, qmin, qmax)  (compared in int64, so y + zp never overflows)
//! ```
//!
//! i.e. round half up (towards +∞) of `acc·scale/2^shift`, then the output
//! zero point, then clip. ReLU is `qmin = zero_point`.
//!
//! NE16 itself (public RTL `pulp-platform/ne16` and GVSoC `pulp/ne16`) adds no
//! rounding: it computes `((acc·scale mod 2^32) + bias_ne16) mod 2^32 >> shift`
//! with a *scaled* bias, then saturates to int8 or (ReLU mode) uint8.
//! [`ne16_fold`] folds `bias·scale + 2^(shift-1) + zp·2^shift` into that bias so
//! that [`ne16_normquant`] equals [`requantize`] whenever nothing wraps; the
//! planner checks that with [`ne16_fits_without_wrap`].

use crate::NumericsError;

/// Width of a requantization scale: NE16 supports 8 (default), 16 or 32 bits;
/// cluster kernels use 16 or 32.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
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

    /// Largest scale of this width (unsigned).
    pub fn max_scale(self) -> u32 {
        match self {
            ScaleBits::B8 => u8::MAX as u32,
            ScaleBits::B16 => u16::MAX as u32,
            ScaleBits::B32 => u32::MAX,
        }
    }
}

/// Largest right shift of the contract (NE16's shift field is 5 bits).
pub const MAX_SHIFT: u8 = 31;

/// A fixed-point multiplier `scale / 2^shift`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Multiplier {
    pub scale: u32,
    pub shift: u8,
}

impl Multiplier {
    /// The identity multiplier (1 / 2^0).
    pub const ONE: Multiplier = Multiplier { scale: 1, shift: 0 };

    /// The real value this multiplier stands for (compile-time use only).
    pub fn as_f64(self) -> f64 {
        self.scale as f64 / (1u64 << self.shift) as f64
    }
}

/// Choose `(scale, shift)` approximating the real multiplier `m` as closely as
/// the scale width allows: the largest `shift ≤ 31` such that
/// `round(m·2^shift) ≤ 2^bits − 1`, with `scale = round(m·2^shift)`.
///
/// Error bound (tested): `|scale/2^shift − m| ≤ 2^−(shift+1)`; when `shift < 31`
/// `m·2^shift ≥ 2^(bits−1) − 1/4` (a larger shift was rejected), so the
/// relative error is below `1 / (2^bits − 1)` (8-bit: 0.392 %, 16-bit:
/// 1.53e-5, 32-bit: 2.3e-10).
/// With `shift = 31` (m < 2^(bits−31)) only the absolute bound 2^−32 holds.
/// `m ∈ (0, 2^bits − 0.5)`; otherwise an error.
///
/// Runs at compile time only; f64 scaling by powers of two is exact and
/// `f64::round` (half away from zero) is deterministic on every host.
pub fn choose_multiplier(m: f64, bits: ScaleBits) -> Result<Multiplier, NumericsError> {
    if !(m.is_finite() && m > 0.0) {
        return Err(NumericsError::MultiplierNotPositive { value: m });
    }
    let max = bits.max_scale() as f64;
    for shift in (0..=MAX_SHIFT).rev() {
        let s = (m * (1u64 << shift) as f64).round();
        if s <= max {
            // s is an integer in [0, max], so the conversion is exact.
            return Ok(Multiplier {
                scale: s as u32,
                shift,
            });
        }
    }
    Err(NumericsError::MultiplierTooLarge {
        value: m,
        bits: bits.bits(),
        max: max + 0.5,
    })
}

/// Requantization parameters of one output channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Requant {
    pub mult: Multiplier,
    pub zero_point: i32,
    pub qmin: i32,
    pub qmax: i32,
}

impl Requant {
    /// Checked constructor: shift ≤ 31, qmin ≤ zero_point-independent range valid.
    pub fn new(
        mult: Multiplier,
        zero_point: i32,
        qmin: i32,
        qmax: i32,
    ) -> Result<Self, NumericsError> {
        if mult.shift > MAX_SHIFT {
            return Err(NumericsError::ShiftTooLarge { shift: mult.shift });
        }
        if qmin > qmax {
            return Err(NumericsError::BadOutputRange {
                qmin,
                qmax,
                zero_point,
                ty: "int32",
            });
        }
        Ok(Requant {
            mult,
            zero_point,
            qmin,
            qmax,
        })
    }

    /// int8 output; `relu` clips below at the zero point.
    pub fn new_i8(mult: Multiplier, zero_point: i32, relu: bool) -> Result<Self, NumericsError> {
        Self::typed(
            mult,
            zero_point,
            relu,
            i8::MIN as i32,
            i8::MAX as i32,
            "int8",
        )
    }

    /// uint8 output; `relu` clips below at the zero point.
    pub fn new_u8(mult: Multiplier, zero_point: i32, relu: bool) -> Result<Self, NumericsError> {
        Self::typed(
            mult,
            zero_point,
            relu,
            u8::MIN as i32,
            u8::MAX as i32,
            "uint8",
        )
    }

    fn typed(
        mult: Multiplier,
        zp: i32,
        relu: bool,
        lo: i32,
        hi: i32,
        ty: &'static str,
    ) -> Result<Self, NumericsError> {
        if !(lo..=hi).contains(&zp) {
            return Err(NumericsError::BadOutputRange {
                qmin: lo,
                qmax: hi,
                zero_point: zp,
                ty,
            });
        }
        Self::new(mult, zp, if relu { zp } else { lo }, hi)
    }

    fn check_range(&self, lo: i32, hi: i32, ty: &'static str) -> Result<(), NumericsError> {
        if self.qmin < lo || self.qmax > hi {
            return Err(NumericsError::BadOutputRange {
                qmin: self.qmin,
                qmax: self.qmax,
                zero_point: self.zero_point,
                ty,
            });
        }
        Ok(())
    }
}

/// `(v + 2^(shift−1)) >> shift` (no rounding term when `shift == 0`):
/// round half up of `v / 2^shift`. `shift` is taken modulo 64 never: callers
/// guarantee `shift ≤ 31` ([`Requant::new`]); `|v| < 2^63 − 2^30` always holds
/// for `acc·scale` with `acc: i32`, `scale: u32`.
pub fn rounding_shift_right(v: i64, shift: u8) -> i64 {
    let s = u32::from(shift.min(MAX_SHIFT));
    if s == 0 {
        v
    } else {
        (v + (1i64 << (s - 1))) >> s
    }
}

/// The contract's requantization of one int32 accumulator (bias included).
/// Result is in `[qmin, qmax]`.
pub fn requantize(acc: i32, p: &Requant) -> i32 {
    let prod = i64::from(acc) * i64::from(p.mult.scale);
    let y = rounding_shift_right(prod, p.mult.shift);
    let lo = i64::from(p.qmin) - i64::from(p.zero_point);
    let hi = i64::from(p.qmax) - i64::from(p.zero_point);
    if y < lo {
        p.qmin
    } else if y > hi {
        p.qmax
    } else {
        // lo ≤ y ≤ hi, so y + zp ∈ [qmin, qmax] fits i32.
        (y + i64::from(p.zero_point)) as i32
    }
}

/// Requantize a channels-last tensor (`acc.len()` a multiple of
/// `params.len()`; element `i` uses channel `i % C`) to int8.
pub fn requantize_hwc_i8(acc: &[i32], params: &[Requant]) -> Result<Vec<i8>, NumericsError> {
    for p in params {
        p.check_range(i8::MIN as i32, i8::MAX as i32, "int8")?;
    }
    // In range by the check above, so the narrowing is exact.
    hwc(acc, params, |v| v as i8)
}

/// Requantize a channels-last tensor to uint8 (see [`requantize_hwc_i8`]).
pub fn requantize_hwc_u8(acc: &[i32], params: &[Requant]) -> Result<Vec<u8>, NumericsError> {
    for p in params {
        p.check_range(u8::MIN as i32, u8::MAX as i32, "uint8")?;
    }
    hwc(acc, params, |v| v as u8)
}

fn hwc<T>(
    acc: &[i32],
    params: &[Requant],
    narrow: impl Fn(i32) -> T,
) -> Result<Vec<T>, NumericsError> {
    if params.is_empty() {
        return Err(NumericsError::Empty {
            what: "per-channel requantization parameters",
        });
    }
    #[allow(clippy::manual_is_multiple_of)] // rust-version 1.85 predates is_multiple_of
    if acc.len() % params.len() != 0 {
        return Err(NumericsError::LengthMismatch {
            what: "accumulators (not a multiple of the channel count)",
            got: acc.len(),
            expected: acc.len().next_multiple_of(params.len()),
        });
    }
    Ok(acc
        .chunks_exact(params.len())
        .flat_map(|px| {
            px.iter()
                .zip(params)
                .map(|(&a, p)| narrow(requantize(a, p)))
        })
        .collect())
}

/// int8 × int8 dot product accumulated in wrapping int32 (C: accumulate in
/// `uint32_t` to avoid signed-overflow UB, then reinterpret).
pub fn dot_i8(x: &[i8], w: &[i8]) -> i32 {
    x.iter().zip(w).fold(0i32, |acc, (&a, &b)| {
        acc.wrapping_add(i32::from(a) * i32::from(b))
    })
}

/// uint8 × int8 dot product (NE16 activations are unsigned), wrapping int32.
pub fn dot_u8_i8(x: &[u8], w: &[i8]) -> i32 {
    x.iter().zip(w).fold(0i32, |acc, (&a, &b)| {
        acc.wrapping_add(i32::from(a) * i32::from(b))
    })
}

// ---------------------------------------------------------------- NE16 ----

/// NE16 output saturation (CONFIG0 QUANT_BITS = 8; QUANT_RECT selects it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Ne16Out {
    /// "do not rectify": saturate to int8 [-128, 127].
    Signed8,
    /// "rectify": negative → 0, saturate to uint8 [0, 255].
    Unsigned8,
}

/// NE16 normquant configuration of one output channel, in the units the
/// hardware consumes (scale, shift and the pre-scaled bias).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Ne16Norm {
    pub scale: u32,
    pub scale_bits: ScaleBits,
    pub shift: u8,
    /// ScaleBias, added after the multiplication; `None` = NORM_BIAS off.
    pub bias: Option<i32>,
    pub out: Ne16Out,
}

/// Bit-exact model of NE16's normquant on one accumulator, as in the public
/// RTL (`ne16_normquant*.sv`) and GVSoC (`ne16_normquant.cpp`, `ne16_streamout.cpp`):
///
/// ```text
/// prod = acc · scale                      exact (scale unsigned)
/// t    = bias ? (int32)((uint32)prod + (uint32)bias)   32-bit wrap (RTL keeps 32 bits of the product)
///             : sign_extend_48(prod)                   48-bit intermediate without bias
/// y    = t >> shift                       arithmetic, truncating (floor); no rounding term
/// out  = Signed8 ? clamp(y, -128, 127) : clamp(y, 0, 255)
/// ```
pub fn ne16_normquant(acc: i32, p: &Ne16Norm) -> i32 {
    let prod = i64::from(acc) * i64::from(p.scale);
    let t = match p.bias {
        Some(b) => i64::from((prod as i32).wrapping_add(b)),
        None => (prod << 16) >> 16,
    };
    let y = t >> u32::from(p.shift.min(MAX_SHIFT));
    match p.out {
        Ne16Out::Signed8 => y.clamp(-128, 127) as i32,
        Ne16Out::Unsigned8 => y.clamp(0, 255) as i32,
    }
}

/// Fold a contract requantization (plus the layer's int32 bias) into NE16
/// parameters: `bias_ne16 = bias·scale + 2^(shift−1) + zp·2^shift`.
/// NE16 clips only to int8 or uint8, so `(qmin, qmax)` must be
/// `(-128, 127)` or `(0, 255)`; the latter with `zp = 0` is ReLU.
pub fn ne16_fold(bias: i32, p: &Requant, scale_bits: ScaleBits) -> Result<Ne16Norm, NumericsError> {
    let out = match (p.qmin, p.qmax) {
        (-128, 127) => Ne16Out::Signed8,
        (0, 255) => Ne16Out::Unsigned8,
        _ => {
            return Err(NumericsError::Ne16UnsupportedClip {
                qmin: p.qmin,
                qmax: p.qmax,
                zero_point: p.zero_point,
            })
        }
    };
    if p.mult.scale > scale_bits.max_scale() {
        return Err(NumericsError::ScaleTooWide {
            scale: p.mult.scale,
            bits: scale_bits.bits(),
        });
    }
    let s = u32::from(p.mult.shift);
    let round = if s == 0 { 0 } else { 1i64 << (s - 1) };
    let folded = i64::from(bias) * i64::from(p.mult.scale) + round + (i64::from(p.zero_point) << s);
    let bias_hw =
        i32::try_from(folded).map_err(|_| NumericsError::BiasOverflow { value: folded })?;
    Ok(Ne16Norm {
        scale: p.mult.scale,
        scale_bits,
        shift: p.mult.shift,
        bias: Some(bias_hw),
        out,
    })
}

/// True when `acc·scale + bias_ne16` stays inside int32 for every
/// `acc ∈ [acc_min, acc_max]`, i.e. NE16's 32-bit intermediate does not wrap
/// and [`ne16_normquant`] equals [`requantize`]. (Linear in acc: check ends.)
pub fn ne16_fits_without_wrap(acc_min: i32, acc_max: i32, p: &Ne16Norm) -> bool {
    let b = i64::from(p.bias.unwrap_or(0));
    let fits = |a: i32| {
        let v = i64::from(a) * i64::from(p.scale) + b;
        (i64::from(i32::MIN)..=i64::from(i32::MAX)).contains(&v)
    };
    fits(acc_min) && fits(acc_max)
}

/// Range of `acc = Σ q·w` over every int8 input `q ∈ [−128, 127]` for the
/// weights `w` of one output channel.
pub fn int8_acc_range(w: &[i8]) -> (i64, i64) {
    w.iter().fold((0i64, 0i64), |(lo, hi), &x| {
        let x = i64::from(x);
        (lo + (-128 * x).min(127 * x), hi + (-128 * x).max(127 * x))
    })
}

/// True when NE16's 32-bit normquant computes `requantize(acc + bias, p)`
/// exactly for every `acc ∈ [acc_lo, acc_hi]`: the true
/// `(acc + bias)·scale + 2^(shift−1) + zp·2^shift` fits int32 at both ends
/// (it is linear in acc), and the clip is NE16's int8 or uint8.
pub fn ne16_exact_range(acc_lo: i64, acc_hi: i64, bias: i32, p: &Requant) -> bool {
    let s = u32::from(p.mult.shift);
    let round = if s == 0 { 0 } else { 1i64 << (s - 1) };
    let v = |acc: i64| {
        (acc + i64::from(bias)) * i64::from(p.mult.scale) + round + (i64::from(p.zero_point) << s)
    };
    let r = i64::from(i32::MIN)..=i64::from(i32::MAX);
    r.contains(&v(acc_lo))
        && r.contains(&v(acc_hi))
        && matches!((p.qmin, p.qmax), (-128, 127) | (0, 255))
}

/// The widest multiplier, at most `m`'s width, with which NE16 is exact on
/// `[acc_lo, acc_hi]` ([`ne16_exact_range`]): `m` with low bits of the scale
/// rounded away (`scale' = round(scale / 2^k)`, `shift' = shift − k`), which
/// keeps the real multiplier within `2^(k−1)/scale` relative. `None` when
/// no width works.
pub fn ne16_exact_multiplier(
    m: Multiplier,
    acc_lo: i64,
    acc_hi: i64,
    bias: i32,
    zero_point: i32,
    qmin: i32,
    qmax: i32,
) -> Option<Multiplier> {
    for k in 0..=u32::from(m.shift) {
        let scale = if k == 0 {
            m.scale
        } else {
            ((u64::from(m.scale) + (1u64 << (k - 1))) >> k) as u32
        };
        if scale == 0 {
            return None;
        }
        let c = Multiplier {
            scale,
            shift: m.shift - k as u8,
        };
        let r = Requant {
            mult: c,
            zero_point,
            qmin,
            qmax,
        };
        if ne16_exact_range(acc_lo, acc_hi, bias, &r) {
            return Some(c);
        }
    }
    None
}

/// NE16 reads unsigned activations: feeding `x + 128` for int8 `x` adds
/// `128·Σw` to the accumulator, which this bias correction removes
/// (`bias − 128·Σw`, wrapping like the accumulator).
pub fn ne16_signed_input_bias(bias: i32, weight_sum: i32) -> i32 {
    bias.wrapping_sub(weight_sum.wrapping_mul(128))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Exact rational reference: floor(acc·scale/2^shift + 1/2) in i128.
    fn reference(acc: i32, p: &Requant) -> i32 {
        let num = 2 * i128::from(acc) * i128::from(p.mult.scale) + (1i128 << p.mult.shift);
        let y = num.div_euclid(1i128 << (p.mult.shift + 1));
        (y + i128::from(p.zero_point)).clamp(i128::from(p.qmin), i128::from(p.qmax)) as i32
    }

    fn bits_strategy() -> impl Strategy<Value = ScaleBits> {
        prop_oneof![
            Just(ScaleBits::B8),
            Just(ScaleBits::B16),
            Just(ScaleBits::B32)
        ]
    }

    #[test]
    fn extremes_do_not_overflow_and_match_reference() {
        let accs = [i32::MIN, i32::MIN + 1, -1, 0, 1, i32::MAX - 1, i32::MAX];
        let scales = [0u32, 1, 255, 65535, u32::MAX];
        for &acc in &accs {
            for &scale in &scales {
                for shift in 0..=MAX_SHIFT {
                    for (zp, qmin, qmax) in [
                        (0, i32::MIN, i32::MAX),
                        (i32::MAX, i32::MIN, i32::MAX),
                        (i32::MIN, i32::MIN, i32::MAX),
                        (-3, -128, 127),
                    ] {
                        let p = Requant::new(Multiplier { scale, shift }, zp, qmin, qmax).unwrap();
                        assert_eq!(
                            requantize(acc, &p),
                            reference(acc, &p),
                            "acc {acc} scale {scale} shift {shift} zp {zp}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn rounds_half_up() {
        let p = Requant::new(Multiplier { scale: 1, shift: 1 }, 0, -128, 127).unwrap();
        assert_eq!(
            [-3, -2, -1, 1, 3].map(|a| requantize(a, &p)),
            [-1, -1, 0, 1, 2]
        );
    }

    #[test]
    fn relu_clips_at_zero_point() {
        let p = Requant::new_i8(Multiplier { scale: 1, shift: 0 }, -5, true).unwrap();
        assert_eq!(requantize(-100, &p), -5);
        assert_eq!(requantize(100, &p), 95);
        assert_eq!(requantize(1000, &p), 127);
    }

    #[test]
    fn choose_multiplier_known_values() {
        let m = choose_multiplier(0.5, ScaleBits::B8).unwrap();
        assert_eq!(m.as_f64(), 0.5);
        assert!(m.scale >= 128);
        let m = choose_multiplier(200.0, ScaleBits::B8).unwrap();
        assert_eq!(
            m,
            Multiplier {
                scale: 200,
                shift: 0
            }
        );
        assert!(choose_multiplier(255.6, ScaleBits::B8).is_err());
        assert!(choose_multiplier(0.0, ScaleBits::B8).is_err());
        assert!(choose_multiplier(f64::NAN, ScaleBits::B16).is_err());
        let tiny = choose_multiplier(1e-12, ScaleBits::B8).unwrap();
        assert_eq!(
            tiny,
            Multiplier {
                scale: 0,
                shift: 31
            }
        );
    }

    #[test]
    fn hwc_uses_channel_of_each_element_and_checks_lengths() {
        let p = [
            Requant::new_i8(Multiplier { scale: 1, shift: 0 }, 0, false).unwrap(),
            Requant::new_i8(Multiplier { scale: 2, shift: 0 }, 1, false).unwrap(),
        ];
        assert_eq!(
            requantize_hwc_i8(&[3, 3, -4, 100], &p).unwrap(),
            vec![3, 7, -4, 127]
        );
        assert!(requantize_hwc_i8(&[1, 2, 3], &p).is_err());
        let wide = [Requant::new(Multiplier::ONE, 0, -1000, 1000).unwrap()];
        assert!(requantize_hwc_i8(&[1], &wide).is_err());
    }

    #[test]
    fn ne16_wraps_at_32_bits_with_bias_and_truncates() {
        let p = Ne16Norm {
            scale: 255,
            scale_bits: ScaleBits::B8,
            shift: 0,
            bias: Some(0),
            out: Ne16Out::Signed8,
        };
        // 2^24 · 255 wraps modulo 2^32 to a negative value.
        assert_eq!(ne16_normquant(1 << 24, &p), -128);
        let p = Ne16Norm {
            scale: 1,
            scale_bits: ScaleBits::B8,
            shift: 1,
            bias: None,
            out: Ne16Out::Signed8,
        };
        assert_eq!(ne16_normquant(-1, &p), -1); // floor, not round
        assert_eq!(ne16_normquant(1, &p), 0);
        let p = Ne16Norm {
            out: Ne16Out::Unsigned8,
            ..p
        };
        assert_eq!(ne16_normquant(-50, &p), 0);
        assert_eq!(ne16_normquant(1000, &p), 255);
    }

    #[test]
    fn ne16_fold_rejects_what_the_hardware_cannot_clip() {
        let relu_i8 = Requant::new_i8(Multiplier { scale: 3, shift: 2 }, 0, true).unwrap();
        assert!(matches!(
            ne16_fold(0, &relu_i8, ScaleBits::B8),
            Err(NumericsError::Ne16UnsupportedClip { .. })
        ));
        let wide = Requant::new_i8(
            Multiplier {
                scale: 300,
                shift: 2,
            },
            0,
            false,
        )
        .unwrap();
        assert!(ne16_fold(0, &wide, ScaleBits::B8).is_err());
        let big = Requant::new_i8(
            Multiplier {
                scale: 255,
                shift: 31,
            },
            100,
            false,
        )
        .unwrap();
        assert!(matches!(
            ne16_fold(0, &big, ScaleBits::B8),
            Err(NumericsError::BiasOverflow { .. })
        ));
    }

    #[test]
    fn signed_input_bias_correction() {
        let x: [i8; 4] = [-128, -3, 0, 127];
        let w: [i8; 4] = [5, -7, 127, -128];
        let xu: Vec<u8> = x.iter().map(|&v| (i32::from(v) + 128) as u8).collect();
        let wsum: i32 = w.iter().map(|&v| i32::from(v)).sum();
        let bias = 1234;
        assert_eq!(
            dot_u8_i8(&xu, &w).wrapping_add(ne16_signed_input_bias(bias, wsum)),
            dot_i8(&x, &w) + bias
        );
    }

    /// NE16 with the narrowed multiplier computes the contract's
    /// requantization for every accumulator of the channel's range: the
    /// hardware sum `(acc·scale mod 2^32) + bias_ne16` with the folded bias
    /// taken modulo 2^32, shifted and clipped, equals `requantize`.
    #[test]
    fn narrowed_multiplier_makes_ne16_exact_over_the_range() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let mut narrowed = 0;
        for _ in 0..300 {
            let taps = 9 + (next() % 600) as usize;
            let w: Vec<i8> = (0..taps).map(|_| (next() % 255) as i8).collect();
            let bias = (next() % 200_001) as i32 - 100_000;
            let m =
                choose_multiplier(1e-4 + (next() % 1000) as f64 * 1e-5, ScaleBits::B16).unwrap();
            let (lo, hi) = int8_acc_range(&w);
            let Some(c) = ne16_exact_multiplier(m, lo, hi, bias, -128, -128, 127) else {
                continue;
            };
            narrowed += usize::from(c != m);
            let r = Requant::new_i8(c, -128, false).unwrap();
            assert!(ne16_exact_range(lo, hi, bias, &r));
            let norm = ne16_fold(0, &r, ScaleBits::B16).unwrap();
            let b = norm
                .bias
                .unwrap()
                .wrapping_add(bias.wrapping_mul(r.mult.scale as i32));
            let hw = Ne16Norm {
                bias: Some(b),
                ..norm
            };
            for acc in [lo, hi, (lo + hi) / 2, lo / 3, hi / 5, 0] {
                let acc = acc as i32;
                assert_eq!(
                    ne16_normquant(acc, &hw),
                    requantize(acc.wrapping_add(bias), &r),
                    "acc {acc} bias {bias} mult {c:?}"
                );
            }
        }
        assert!(narrowed > 50, "only {narrowed} cases needed narrowing");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20000))]

        /// No i64 overflow (debug builds check) and equality with the exact
        /// rational reference, for all acc in i32, scales up to 32 bits, shift ≤ 31.
        #[test]
        fn requantize_matches_exact_reference(acc in any::<i32>(), bits in bits_strategy(), raw in any::<u32>(),
                                              shift in 0u8..=31, zp in any::<i32>(), a in any::<i32>(), b in any::<i32>()) {
            let scale = raw & bits.max_scale();
            let p = Requant::new(Multiplier { scale, shift }, zp, a.min(b), a.max(b)).unwrap();
            prop_assert_eq!(requantize(acc, &p), reference(acc, &p));
        }

        /// Accumulators of up to 2^17 int8·int8 MACs plus an int32 bias.
        #[test]
        fn requantize_realistic_layer(terms in proptest::collection::vec((any::<i8>(), any::<i8>()), 1..64),
                                      reps in 1u32..2048, bias in -(1i32 << 20)..(1 << 20), bits in bits_strategy(),
                                      m in 1e-6f64..4.0, zp in -128i32..=127, relu in any::<bool>()) {
            // reps·len ≤ 2^17 MACs, each ≤ 2^14 in magnitude.
            let dot = terms.iter().map(|&(x, w)| i64::from(x) * i64::from(w)).sum::<i64>() * i64::from(reps);
            let acc = i32::try_from(dot + i64::from(bias)).unwrap_or(i32::MAX);
            let mult = choose_multiplier(m, bits).unwrap();
            let p = Requant::new_i8(mult, zp, relu).unwrap();
            prop_assert_eq!(requantize(acc, &p), reference(acc, &p));
        }

        /// Error bound of choose_multiplier.
        #[test]
        fn multiplier_error_bound(m in 1e-9f64..250.0, bits in bits_strategy()) {
            let c = choose_multiplier(m, bits).unwrap();
            let err = (c.as_f64() - m).abs();
            prop_assert!(err <= 0.5 / (1u64 << c.shift) as f64 * (1.0 + 1e-12));
            if c.shift < MAX_SHIFT {
                let rel_bound = 1.0 / (2f64.powi(bits.bits() as i32) - 1.0);
                prop_assert!(err / m <= rel_bound, "m {} -> {:?} rel {}", m, c, err / m);
            }
        }

        /// Output error of the whole requantization, before clipping:
        /// |y − acc·m| ≤ 1/2 + |acc|·|scale/2^shift − m|.
        #[test]
        fn requantize_error_vs_real_multiplier(acc in -(1i32 << 24)..(1 << 24), m in 1e-6f64..1.0, bits in bits_strategy()) {
            let c = choose_multiplier(m, bits).unwrap();
            let p = Requant::new(c, 0, i32::MIN, i32::MAX).unwrap();
            let y = f64::from(requantize(acc, &p));
            let bound = 0.5 + f64::from(acc).abs() * (c.as_f64() - m).abs() + 1e-9;
            prop_assert!((y - f64::from(acc) * m).abs() <= bound);
        }

        /// NE16 with the folded bias equals the contract when nothing wraps.
        #[test]
        fn ne16_fold_matches_contract(acc in -(1i32 << 22)..(1 << 22), bias in -(1i32 << 16)..(1 << 16),
                                      m in 1e-5f64..1.0, zp in -128i32..=127, unsigned in any::<bool>(), bits in prop_oneof![Just(ScaleBits::B8), Just(ScaleBits::B16)]) {
            let mult = choose_multiplier(m, bits).unwrap();
            let p = if unsigned {
                Requant::new_u8(mult, zp + 128, false).unwrap()
            } else {
                Requant::new_i8(mult, zp, false).unwrap()
            };
            if let Ok(n) = ne16_fold(bias, &p, bits) {
                if ne16_fits_without_wrap(acc, acc, &n) {
                    prop_assert_eq!(ne16_normquant(acc, &n), requantize(acc + bias, &p));
                }
            }
        }
    }
}
