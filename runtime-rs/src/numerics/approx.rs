//! The contract's deterministic approximations (`gapc_numerics::approx`):
//! e^x, 1/x, 1/√x, sigmoid and tanh as fixed sequences of f32 operations
//! (no libm, no fused multiply-add; constants by their bit patterns). The
//! f16/bf16 versions widen, run the f32 sequence and round once.

use super::float::F32_CANONICAL_NAN;
use super::float::{bf16_from_f32, bf16_to_f32, f16_from_f32, f16_to_f32, Bf16, F16};

const LOG2E: f32 = f32::from_bits(0x3fb8_aa3b);
const LN2_HI: f32 = f32::from_bits(0x3f31_8000); // 9 significant bits: k·LN2_HI exact
const LN2_LO: f32 = f32::from_bits(0xb95e_8083);
const MAGIC_ROUND: f32 = 12_582_912.0; // 1.5·2^23
/// Taylor coefficients 1/n!, n = 0..=6.
const EXP_POLY: [f32; 7] = [
    1.0,
    1.0,
    0.5,
    f32::from_bits(0x3e2a_aaab),
    f32::from_bits(0x3d2a_aaab),
    f32::from_bits(0x3c08_8889),
    f32::from_bits(0x3ab6_0b61),
];
const EXP_OVERFLOW: f32 = 89.0;
const EXP_UNDERFLOW: f32 = -104.0;
const INF: f32 = f32::INFINITY;

/// 2^k for k ∈ [-126, 127] from its bit pattern.
fn pow2(k: i32) -> f32 {
    f32::from_bits(((k + 127) as u32) << 23)
}

/// e^x: Cody–Waite reduction by k = rne(x·log2 e), degree-6 Horner
/// polynomial, scaling by 2^(k>>1) then 2^(k − k>>1).
pub fn exp_f32(x: f32) -> f32 {
    if x.is_nan() {
        return x;
    }
    if x > EXP_OVERFLOW {
        return INF;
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

fn recip_core(a: f32) -> f32 {
    let mut y = f32::from_bits(0x7ef3_11c3u32.wrapping_sub(a.to_bits()));
    for _ in 0..3 {
        let e = 1.0 - a * y;
        y = y + y * e;
    }
    y
}

/// 1/x by a bit-trick guess and three Newton steps; sign restored at the end.
pub fn recip_f32(x: f32) -> f32 {
    let sign = x.to_bits() & 0x8000_0000;
    let a = f32::from_bits(x.to_bits() & 0x7fff_ffff);
    let y = if a.is_nan() {
        return x;
    } else if a == 0.0 || a < pow2(-126) * 0.25 {
        INF
    } else if a == INF {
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

fn rsqrt_core(x: f32) -> f32 {
    let h = 0.5 * x;
    let mut y = f32::from_bits(0x5f37_5a86u32.wrapping_sub(x.to_bits() >> 1));
    for _ in 0..3 {
        let r = 0.5 - h * (y * y);
        y = y + y * r;
    }
    y
}

/// 1/√x by a bit-trick guess and three Newton steps (NaN or x < 0 → NaN).
pub fn rsqrt_f32(x: f32) -> f32 {
    if x.is_nan() || x < 0.0 {
        return f32::from_bits(F32_CANONICAL_NAN);
    }
    if x == 0.0 {
        return INF;
    }
    if x == INF {
        return 0.0;
    }
    if x < pow2(-125) {
        return rsqrt_core(x * pow2(24)) * pow2(12);
    }
    rsqrt_core(x)
}

/// Logistic sigmoid: `recip(1 + e^-x)` for x ≥ 0, else `e^x · recip(1 + e^x)`.
pub fn sigmoid_f32(x: f32) -> f32 {
    if x >= 0.0 {
        recip_f32(1.0 + exp_f32(-x))
    } else {
        let e = exp_f32(x);
        e * recip_f32(1.0 + e)
    }
}

/// tanh: series below 2^-6, 1 above 10, else `(1 − t)·recip(1 + t)` with
/// t = e^(−2|x|); the sign of x restored (NaN stays NaN).
pub fn tanh_f32(x: f32) -> f32 {
    const SMALL: f32 = 0.015625;
    const ONE: f32 = 10.0;
    const MINUS_THIRD: f32 = f32::from_bits(0xbeaa_aaab);
    let sign = x.to_bits() & 0x8000_0000;
    let a = f32::from_bits(x.to_bits() & 0x7fff_ffff);
    let y = if a < SMALL {
        a + a * ((a * a) * MINUS_THIRD)
    } else if a > ONE {
        1.0
    } else {
        let t = exp_f32(-2.0 * a);
        (1.0 - t) * recip_f32(1.0 + t)
    };
    f32::from_bits(y.to_bits() | sign)
}

macro_rules! storage_fn {
    ($name:ident, $f32fn:ident, $t:ty, $to:ident, $from:ident) => {
        #[doc = concat!("`", stringify!($f32fn), "` of the widened input, rounded once.")]
        pub fn $name(x: $t) -> $t {
            $from($f32fn($to(x)))
        }
    };
}

storage_fn!(exp_f16, exp_f32, F16, f16_to_f32, f16_from_f32);
storage_fn!(sigmoid_f16, sigmoid_f32, F16, f16_to_f32, f16_from_f32);
storage_fn!(tanh_f16, tanh_f32, F16, f16_to_f32, f16_from_f32);
storage_fn!(rsqrt_f16, rsqrt_f32, F16, f16_to_f32, f16_from_f32);
storage_fn!(recip_f16, recip_f32, F16, f16_to_f32, f16_from_f32);
storage_fn!(exp_bf16, exp_f32, Bf16, bf16_to_f32, bf16_from_f32);
storage_fn!(sigmoid_bf16, sigmoid_f32, Bf16, bf16_to_f32, bf16_from_f32);
storage_fn!(tanh_bf16, tanh_f32, Bf16, bf16_to_f32, bf16_from_f32);
storage_fn!(rsqrt_bf16, rsqrt_f32, Bf16, bf16_to_f32, bf16_from_f32);
storage_fn!(recip_bf16, recip_f32, Bf16, bf16_to_f32, bf16_from_f32);
