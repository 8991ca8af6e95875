//! The project's deterministic approximations of transcendentals, each a
//! fixed sequence of f32 operations (no libm, no FMA: every `a*b + c` below is
//! a rounded multiply followed by a rounded add). Constants are given by
//! their f32 bit patterns. The f16/bf16 versions widen the input (exact), run
//! the f32 sequence and round once to storage.
//!
//! Measured errors (exhaustive over all 65536 f16 inputs, see the tests and
//! `docs/numerics.md`) are asserted by the tests.

use crate::float::{bf16_from_f32, bf16_to_f32, f16_from_f32, f16_to_f32};
use half::{bf16, f16};

const LOG2E: f32 = f32::from_bits(0x3fb8_aa3b); // 1.44269502
const LN2_HI: f32 = f32::from_bits(0x3f31_8000); // 0.693359375 (9 significant bits: k·LN2_HI exact)
const LN2_LO: f32 = f32::from_bits(0xb95e_8083); // -2.12194442e-4
const MAGIC_ROUND: f32 = 12_582_912.0; // 1.5·2^23
/// Taylor coefficients 1/n!, n = 0..=6, for e^r on |r| ≤ ln2/2.
const EXP_POLY: [f32; 7] = [
    1.0,
    1.0,
    0.5,
    f32::from_bits(0x3e2a_aaab), // 1/6
    f32::from_bits(0x3d2a_aaab), // 1/24
    f32::from_bits(0x3c08_8889), // 1/120
    f32::from_bits(0x3ab6_0b61), // 1/720
];
const EXP_OVERFLOW: f32 = 89.0; // e^89 > FLT_MAX
const EXP_UNDERFLOW: f32 = -104.0; // e^-104 < 2^-150: rounds to 0

/// 2^k for k ∈ [-126, 127] from its bit pattern.
fn pow2(k: i32) -> f32 {
    f32::from_bits(((k + 127) as u32) << 23)
}

/// e^x in f32.
///
/// ```text
/// NaN → NaN; x > 89 → +inf; x < -104 → 0
/// kf = (x·LOG2E + 1.5·2^23) − 1.5·2^23      round to nearest int (ties even), |kf| ≤ 151
/// r  = (x − kf·LN2_HI) − kf·LN2_LO           Cody–Waite reduction
/// p  = Horner(r; 1/6!, 1/5!, …, 1, 1)          p = p·r + c, from c6 down to c0
/// k1 = k >> 1 (arithmetic), k2 = k − k1
/// y  = (p · 2^k1) · 2^k2                      the last multiply rounds once (overflow/subnormal)
/// ```
pub fn exp_f32(x: f32) -> f32 {
    if x.is_nan() {
        return x;
    }
    if x > EXP_OVERFLOW {
        return f32::INFINITY;
    }
    if x < EXP_UNDERFLOW {
        return 0.0;
    }
    let kf = (x * LOG2E + MAGIC_ROUND) - MAGIC_ROUND;
    let k = kf as i32; // integral, |kf| ≤ 151: exact
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    let mut p = EXP_POLY[6];
    for &c in EXP_POLY[..6].iter().rev() {
        p = p * r + c;
    }
    let k1 = k >> 1;
    let k2 = k - k1;
    (p * pow2(k1)) * pow2(k2)
}

/// 1/x in f32 by bit-trick guess and 3 Newton steps.
///
/// ```text
/// s = sign bit of x, a = |x|
/// NaN → NaN; a = 0 → ±inf; a = inf → ±0; a < 2^-128 → ±inf
/// a > 2^125:  y = core(a·2^-8)·2^-8        a < 2^-125: y = core(a·2^8)·2^8
/// core(a): y = bits(0x7EF311C3 − bits(a)); 3×: e = 1 − a·y; y = y + y·e
/// result: y with sign s
/// ```
pub fn recip_f32(x: f32) -> f32 {
    let sign = x.to_bits() & 0x8000_0000;
    let a = f32::from_bits(x.to_bits() & 0x7fff_ffff);
    let y = if a.is_nan() {
        return x;
    } else if a == 0.0 || a < pow2(-126) * 0.25 {
        f32::INFINITY
    } else if a == f32::INFINITY {
        0.0
    } else if a > pow2(125) {
        recip_core(a * pow2(-8)) * pow2(-8)
    } else if a < pow2(-125) {
        recip_core(a * pow2(8)) * pow2(8)
    } else {
        recip_core(a)
    };
    f32::from_bits(y.to_bits() | sign)
}

fn recip_core(a: f32) -> f32 {
    let mut y = f32::from_bits(0x7ef3_11c3 - a.to_bits());
    for _ in 0..3 {
        // y + y·(1 − a·y): the small correction keeps the bits that
        // y·(2 − a·y) would round away (so recip(2^k) is exact).
        let e = 1.0 - a * y;
        y = y + y * e;
    }
    y
}

/// 1/√x in f32 by bit-trick guess and 3 Newton steps.
///
/// ```text
/// NaN or x < 0 → NaN; x = ±0 → +inf; x = +inf → 0
/// x < 2^-125: y = core(x·2^24)·2^12         (keeps h = x/2 normal)
/// core(x): h = 0.5·x; y = bits(0x5F375A86 − (bits(x) >> 1));
///          3×: t = y·y; t = h·t; r = 0.5 − t; y = y + y·r
/// ```
pub fn rsqrt_f32(x: f32) -> f32 {
    if x.is_nan() || x < 0.0 {
        return f32::NAN;
    }
    if x == 0.0 {
        return f32::INFINITY;
    }
    if x == f32::INFINITY {
        return 0.0;
    }
    if x < pow2(-125) {
        return rsqrt_core(x * pow2(24)) * pow2(12);
    }
    rsqrt_core(x)
}

fn rsqrt_core(x: f32) -> f32 {
    let h = 0.5 * x;
    let mut y = f32::from_bits(0x5f37_5a86 - (x.to_bits() >> 1));
    for _ in 0..3 {
        let r = 0.5 - h * (y * y);
        y = y + y * r;
    }
    y
}

/// Logistic sigmoid in f32.
///
/// ```text
/// x ≥ 0: e = exp_f32(−x); y = recip_f32(1 + e)
/// else:  e = exp_f32(x);  y = e · recip_f32(1 + e)
/// ```
/// (NaN falls in the second branch and stays NaN.)
pub fn sigmoid_f32(x: f32) -> f32 {
    if x >= 0.0 {
        recip_f32(1.0 + exp_f32(-x))
    } else {
        let e = exp_f32(x);
        e * recip_f32(1.0 + e)
    }
}

const TANH_SMALL: f32 = 0.015625; // 2^-6
const TANH_ONE: f32 = 10.0; // tanh(10) rounds to 1 in f32
const MINUS_THIRD: f32 = f32::from_bits(0xbeaa_aaab);

/// Hyperbolic tangent in f32.
///
/// ```text
/// a = |x| (clear sign bit)
/// a < 2^-6: y = a + a·((a·a)·(−1/3))         (series; avoids cancellation)
/// a > 10:   y = 1
/// else:     t = exp_f32(−2a); y = (1 − t) · recip_f32(1 + t)
/// result: y with the sign of x (NaN stays NaN)
/// ```
pub fn tanh_f32(x: f32) -> f32 {
    let sign = x.to_bits() & 0x8000_0000;
    let a = f32::from_bits(x.to_bits() & 0x7fff_ffff);
    let y = if a < TANH_SMALL {
        a + a * ((a * a) * MINUS_THIRD)
    } else if a > TANH_ONE {
        1.0
    } else {
        let t = exp_f32(-2.0 * a);
        (1.0 - t) * recip_f32(1.0 + t)
    };
    f32::from_bits(y.to_bits() | sign)
}

macro_rules! storage_fn {
    ($name:ident, $f32fn:ident, $t:ty, $to:ident, $from:ident) => {
        #[doc = concat!("`", stringify!($f32fn), "` on the widened input, rounded once to storage.")]
        pub fn $name(x: $t) -> $t {
            $from($f32fn($to(x)))
        }
    };
}

storage_fn!(exp_f16, exp_f32, f16, f16_to_f32, f16_from_f32);
storage_fn!(sigmoid_f16, sigmoid_f32, f16, f16_to_f32, f16_from_f32);
storage_fn!(tanh_f16, tanh_f32, f16, f16_to_f32, f16_from_f32);
storage_fn!(rsqrt_f16, rsqrt_f32, f16, f16_to_f32, f16_from_f32);
storage_fn!(recip_f16, recip_f32, f16, f16_to_f32, f16_from_f32);
storage_fn!(exp_bf16, exp_f32, bf16, bf16_to_f32, bf16_from_f32);
storage_fn!(sigmoid_bf16, sigmoid_f32, bf16, bf16_to_f32, bf16_from_f32);
storage_fn!(tanh_bf16, tanh_f32, bf16, bf16_to_f32, bf16_from_f32);
storage_fn!(rsqrt_bf16, rsqrt_f32, bf16, bf16_to_f32, bf16_from_f32);
storage_fn!(recip_bf16, recip_f32, bf16, bf16_to_f32, bf16_from_f32);

#[cfg(test)]
mod tests {
    use super::*;

    /// Worst errors of an approximation against an f64 reference.
    #[derive(Default, Debug)]
    struct Err {
        /// relative error where |ref| ≥ `rel_floor`
        rel: f64,
        /// absolute error where |ref| < `rel_floor` (and overall)
        abs: f64,
        /// error in units of the result type's ulp at the reference
        ulps: f64,
    }

    fn ulp_f16(r: f64) -> f64 {
        let a = r.abs().max(6.103515625e-05); // below min normal: subnormal spacing 2^-24
        2f64.powi(a.log2().floor() as i32 - 10)
    }
    fn ulp_f32(r: f64) -> f64 {
        let a = r.abs().max(1.1754943508222875e-38);
        2f64.powi(a.log2().floor() as i32 - 23)
    }

    /// Evaluate `f` on every finite f16 input whose reference result is
    /// finite and representable in f16 (|ref| ≤ 65504).
    fn measure_f16(
        f: impl Fn(f16) -> f16,
        reference: impl Fn(f64) -> f64,
        domain: impl Fn(f64) -> bool,
    ) -> Err {
        let mut e = Err::default();
        for b in 0..=u16::MAX {
            let x = f16::from_bits(b);
            let xf = f64::from(f16_to_f32(x));
            if !xf.is_finite() || !domain(xf) {
                continue;
            }
            let r = reference(xf);
            if !r.is_finite() || r.abs() > 65504.0 {
                continue;
            }
            let y = f64::from(f16_to_f32(f(x)));
            let d = (y - r).abs();
            e.abs = e.abs.max(d);
            if r.abs() >= 6.103515625e-05 {
                e.rel = e.rel.max(d / r.abs());
            }
            e.ulps = e.ulps.max(d / ulp_f16(r));
        }
        e
    }

    /// Same for the f32 internals, over all f16 inputs (as f32) plus a dense
    /// sample of f32 inputs in `range`.
    fn measure_f32(
        f: impl Fn(f32) -> f32,
        reference: impl Fn(f64) -> f64,
        range: (f32, f32),
    ) -> Err {
        let mut e = Err::default();
        let mut eval = |x: f32| {
            let r = reference(f64::from(x));
            if !r.is_finite() || r.abs() > f64::from(f32::MAX) || r.abs() < 1.1754943508222875e-38 {
                return;
            }
            let d = (f64::from(f(x)) - r).abs();
            e.abs = e.abs.max(d);
            e.rel = e.rel.max(d / r.abs());
            e.ulps = e.ulps.max(d / ulp_f32(r));
        };
        for b in 0..=u16::MAX {
            let x = f16_to_f32(f16::from_bits(b));
            if x.is_finite() && x >= range.0 && x <= range.1 {
                eval(x);
            }
        }
        let n = 2_000_000;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            eval((f64::from(range.0) + t * (f64::from(range.1) - f64::from(range.0))) as f32);
        }
        e
    }

    fn sigmoid64(x: f64) -> f64 {
        1.0 / (1.0 + (-x).exp())
    }

    #[test]
    fn exp_errors() {
        let e32 = measure_f32(exp_f32, f64::exp, (-87.0, 88.0));
        println!("exp_f32 {e32:?}");
        assert!(e32.ulps <= 3.0, "{e32:?}");
        let e16 = measure_f16(exp_f16, f64::exp, |_| true);
        println!("exp_f16 {e16:?}");
        assert!(e16.ulps <= 0.501 && e16.rel <= 4.9e-4, "{e16:?}");
        assert_eq!(exp_f32(0.0), 1.0);
        assert_eq!(exp_f32(100.0), f32::INFINITY);
        assert_eq!(exp_f32(-200.0), 0.0);
        assert!(exp_f32(f32::NAN).is_nan());
        assert_eq!(exp_f16(f16::NEG_INFINITY).to_bits(), 0);
    }

    #[test]
    fn recip_errors() {
        let e32 = measure_f32(recip_f32, |x| 1.0 / x, (1e-30, 1e30));
        println!("recip_f32 {e32:?}");
        assert!(e32.ulps <= 1.2, "{e32:?}");
        let e16 = measure_f16(recip_f16, |x| 1.0 / x, |x| x != 0.0);
        println!("recip_f16 {e16:?}");
        assert!(e16.ulps <= 0.501 && e16.rel <= 4.9e-4, "{e16:?}");
        for x in [
            f32::MAX,
            f32::MIN_POSITIVE,
            1e-39,
            -3.0,
            2f32.powi(126),
            2f32.powi(-126),
        ] {
            let r = f64::from(recip_f32(x));
            let want = 1.0 / f64::from(x);
            if want.abs() > f64::from(f32::MAX) {
                assert!(r.is_infinite(), "{x:e} → {r:e}");
            } else {
                assert!(
                    ((r - want) / want).abs() < 1e-6
                        || (want.abs() < 1.2e-38 && (r - want).abs() < 2e-45),
                    "{x:e} → {r:e}"
                );
            }
        }
        assert_eq!(recip_f32(0.0), f32::INFINITY);
        assert_eq!(recip_f32(-0.0), f32::NEG_INFINITY);
        assert_eq!(recip_f32(f32::INFINITY), 0.0);
        assert_eq!(recip_f32(1e-45), f32::INFINITY);
    }

    #[test]
    fn rsqrt_errors() {
        let e32 = measure_f32(rsqrt_f32, |x| 1.0 / x.sqrt(), (1e-38, 1e38));
        println!("rsqrt_f32 {e32:?}");
        assert!(e32.ulps <= 1.3, "{e32:?}");
        let e16 = measure_f16(rsqrt_f16, |x| 1.0 / x.sqrt(), |x| x > 0.0);
        println!("rsqrt_f16 {e16:?}");
        assert!(e16.ulps <= 0.501 && e16.rel <= 4.9e-4, "{e16:?}");
        let sub = rsqrt_f32(1e-40);
        assert!((f64::from(sub) * f64::from(1e-40f32).sqrt() - 1.0).abs() < 1e-6);
        for k in -60..60 {
            assert_eq!(recip_f32(2f32.powi(k)), 2f32.powi(-k));
            assert_eq!(rsqrt_f32(2f32.powi(2 * k)), 2f32.powi(-k));
        }
        assert!(rsqrt_f32(-1.0).is_nan());
        assert_eq!(rsqrt_f32(0.0), f32::INFINITY);
        assert_eq!(rsqrt_f32(f32::INFINITY), 0.0);
    }

    #[test]
    fn sigmoid_errors() {
        let e32 = measure_f32(sigmoid_f32, sigmoid64, (-87.0, 20.0));
        println!("sigmoid_f32 {e32:?}");
        assert!(e32.ulps <= 4.0, "{e32:?}");
        let e16 = measure_f16(sigmoid_f16, sigmoid64, |_| true);
        println!("sigmoid_f16 {e16:?}");
        assert!(e16.ulps <= 0.501 && e16.rel <= 4.9e-4, "{e16:?}");
        assert_eq!(sigmoid_f32(0.0), 0.5);
        assert_eq!(sigmoid_f16(f16::INFINITY), f16::ONE);
        assert_eq!(sigmoid_f16(f16::NEG_INFINITY).to_bits(), 0);
    }

    #[test]
    fn tanh_errors() {
        let e32 = measure_f32(tanh_f32, f64::tanh, (-12.0, 12.0));
        println!("tanh_f32 {e32:?}");
        assert!(e32.ulps <= 10.5, "{e32:?}");
        let e16 = measure_f16(tanh_f16, f64::tanh, |_| true);
        println!("tanh_f16 {e16:?}");
        assert!(e16.ulps <= 0.501 && e16.rel <= 4.9e-4, "{e16:?}");
        assert_eq!(tanh_f32(-0.0).to_bits(), 0x8000_0000);
        assert_eq!(tanh_f16(f16::NEG_INFINITY), f16::NEG_ONE);
    }

    #[test]
    fn bf16_variants_within_half_ulp_plus() {
        for b in 0..=u16::MAX {
            let x = bf16::from_bits(b);
            let xf = f64::from(bf16_to_f32(x));
            if !xf.is_finite() || xf.abs() > 80.0 {
                continue;
            }
            let r = xf.exp();
            let y = f64::from(bf16_to_f32(exp_bf16(x)));
            if r > 1e-37 {
                // bf16 ulp at r is 2^(floor(log2 r) − 7)
                let ulp = 2f64.powi(r.log2().floor() as i32 - 7);
                assert!(
                    (y - r).abs() <= 0.5001 * ulp,
                    "exp_bf16({xf}) = {y}, want {r}"
                );
            }
        }
    }
}
