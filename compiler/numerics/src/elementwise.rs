//! Elementwise int8 helpers of the cluster kernels: residual add of two
//! tensors with different scales, average pool, max pool, and the
//! requantization of concat inputs. All exact integer arithmetic built on
//! [`crate::int8::rounding_shift_right`].

use crate::int8::{
    choose_multiplier, requantize, rounding_shift_right, Multiplier, Requant, ScaleBits, MAX_SHIFT,
};
use crate::NumericsError;

/// Residual add `out = zo + round((sa(a − za) + sb(b − zb)) / so)` as
/// integers: two scales sharing one shift.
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

/// Choose the integer scales of a residual add for the real multipliers
/// `ma = sa/so`, `mb = sb/so`: the shift is the one [`choose_multiplier`]
/// picks for `max(ma, mb)`, the other scale is `round(m·2^shift)`.
/// Each scale is within `2^−(shift+1)` of its multiplier. With 16-bit scales
/// and int8 inputs the sum needs at most 26 bits, so C may use int32.
pub fn choose_add_params(
    ma: f64,
    mb: f64,
    bits: ScaleBits,
    zero_a: i32,
    zero_b: i32,
    out: &Requant,
) -> Result<AddParams, NumericsError> {
    let big = choose_multiplier(ma.max(mb), bits)?;
    let small = ma.min(mb);
    if !(small.is_finite() && small > 0.0) {
        return Err(NumericsError::MultiplierNotPositive { value: small });
    }
    // small ≤ big, so round(small·2^shift) ≤ big.scale: in range, exact cast.
    let other = (small * (1u64 << big.shift) as f64).round() as u32;
    let (scale_a, scale_b) = if ma >= mb {
        (big.scale, other)
    } else {
        (other, big.scale)
    };
    Ok(AddParams {
        scale_a,
        scale_b,
        shift: big.shift,
        zero_a,
        zero_b,
        zero_out: out.zero_point,
        qmin: out.qmin,
        qmax: out.qmax,
    })
}

/// ```text
/// acc = (a − za)·sa + (b − zb)·sb          int64 (fits int32 for ≤ 16-bit scales)
/// y   = (acc + 2^(shift−1)) >> shift       round half up
/// out = clamp(y + zo, qmin, qmax)
/// ```
pub fn add_requant(a: i32, b: i32, p: &AddParams) -> i32 {
    let acc = (i64::from(a) - i64::from(p.zero_a)) * i64::from(p.scale_a)
        + (i64::from(b) - i64::from(p.zero_b)) * i64::from(p.scale_b);
    let y = rounding_shift_right(acc, p.shift.min(MAX_SHIFT)) + i64::from(p.zero_out);
    y.clamp(i64::from(p.qmin), i64::from(p.qmax)) as i32
}

/// int8 residual add (qmin/qmax of `p` must lie in int8; they are clamped to it).
pub fn add_i8(a: i8, b: i8, p: &AddParams) -> i8 {
    add_requant(i32::from(a), i32::from(b), p).clamp(-128, 127) as i8
}

/// Multiplier of an average pool over `count` elements with input/output
/// scale ratio `s_in / s_out`: `choose_multiplier(ratio / count)`.
pub fn avgpool_multiplier(
    scale_ratio: f64,
    count: u32,
    bits: ScaleBits,
) -> Result<Multiplier, NumericsError> {
    if count == 0 {
        return Err(NumericsError::Empty {
            what: "average pool window",
        });
    }
    choose_multiplier(scale_ratio / f64::from(count), bits)
}

/// Average pool of one window: `requantize(Σ (x − zp_in), p)` with `p` from
/// [`avgpool_multiplier`] (division by an integer reciprocal, rounded half up).
/// The window holds the elements counted in `count` (padding included or not
/// is the caller's choice; padded zeros contribute `zp_in`).
pub fn avgpool_i8(window: &[i8], zp_in: i32, p: &Requant) -> i32 {
    let sum = window
        .iter()
        .fold(0i32, |acc, &x| acc.wrapping_add(i32::from(x) - zp_in));
    requantize(sum, p)
}

/// Max pool of one window (same scale in and out); `None` for an empty window.
pub fn maxpool_i8(window: &[i8]) -> Option<i8> {
    window.iter().copied().max()
}

/// Requantize one input of a concat (or any tensor) to the output's scale:
/// `requantize(x − zp_in, p)` with `p.mult = choose_multiplier(s_in / s_out)`.
/// When input and output quantization are equal use [`Multiplier::ONE`]: then
/// this is the identity.
pub fn rescale(x: i32, zp_in: i32, p: &Requant) -> i32 {
    requantize(x.wrapping_sub(zp_in), p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn out_i8(zp: i32) -> Requant {
        Requant::new_i8(Multiplier::ONE, zp, false).unwrap()
    }

    #[test]
    fn add_same_scales_is_saturating_add() {
        let p = choose_add_params(1.0, 1.0, ScaleBits::B16, 0, 0, &out_i8(0)).unwrap();
        assert_eq!(add_i8(100, 100, &p), 127);
        assert_eq!(add_i8(-100, -100, &p), -128);
        assert_eq!(add_i8(5, -7, &p), -2);
    }

    #[test]
    fn pools() {
        let m = avgpool_multiplier(1.0, 4, ScaleBits::B16).unwrap();
        let p = Requant::new_i8(m, 0, false).unwrap();
        // (1+2+3+4)/4 = 2.5 → 3 (half up); (-1-2-3-4)/4 = -2.5 → -2.
        assert_eq!(avgpool_i8(&[1, 2, 3, 4], 0, &p), 3);
        assert_eq!(avgpool_i8(&[-1, -2, -3, -4], 0, &p), -2);
        assert_eq!(maxpool_i8(&[-5, 3, 2]), Some(3));
        assert_eq!(maxpool_i8(&[]), None);
        assert!(avgpool_multiplier(1.0, 0, ScaleBits::B8).is_err());
    }

    #[test]
    fn rescale_identity() {
        let p = Requant::new_i8(Multiplier::ONE, 3, false).unwrap();
        for x in -128..=127 {
            assert_eq!(rescale(x, 3, &p), x);
        }
    }

    proptest! {
        /// The integer residual add is within 1 of the real-valued rounded sum
        /// (0.5 for rounding + the scales' error on at most 2·255 input units).
        #[test]
        fn add_close_to_real(a in any::<i8>(), b in any::<i8>(), sa in 0.01f64..2.0, sb in 0.01f64..2.0, so in 0.01f64..2.0,
                             za in -10i32..10, zb in -10i32..10, zo in -10i32..10) {
            let ma = sa / so; let mb = sb / so;
            prop_assume!(ma.max(mb) < 255.0);
            let p = choose_add_params(ma, mb, ScaleBits::B16, za, zb, &out_i8(zo)).unwrap();
            let real = f64::from(zo) + ma * f64::from(i32::from(a) - za) + mb * f64::from(i32::from(b) - zb);
            let got = f64::from(add_i8(a, b, &p));
            let err_scales = (f64::from(p.scale_a) / (1u64 << p.shift) as f64 - ma).abs() * 265.0
                + (f64::from(p.scale_b) / (1u64 << p.shift) as f64 - mb).abs() * 265.0;
            let clipped = real.clamp(-128.0, 127.0);
            prop_assert!((got - clipped).abs() <= 0.5 + err_scales + 1e-9, "got {} real {}", got, real);
        }

        #[test]
        fn avgpool_close_to_mean(w in proptest::collection::vec(any::<i8>(), 1..50)) {
            let m = avgpool_multiplier(1.0, w.len() as u32, ScaleBits::B16).unwrap();
            let p = Requant::new_i8(m, 0, false).unwrap();
            let mean = w.iter().map(|&x| f64::from(x)).sum::<f64>() / w.len() as f64;
            let got = f64::from(avgpool_i8(&w, 0, &p));
            let bound = 0.5 + 128.0 * w.len() as f64 * (m.as_f64() - 1.0 / w.len() as f64).abs() + 1e-9;
            prop_assert!((got - mean).abs() <= bound);
        }
    }
}
