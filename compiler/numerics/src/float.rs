//! fp16 / bf16 storage types: conversions and arithmetic with rounding to
//! storage after every operation.
//!
//! Conversions are written as integer bit operations (round to nearest, ties
//! to even; subnormals kept; NaN becomes the canonical quiet NaN the RISC-V
//! FPU produces: f16 `0x7E00`, bf16 `0x7FC0`, f32 `0x7FC00000`), so C can copy
//! them and needs no compiler support for `_Float16`.
//!
//! An f16/bf16 operation is: widen both operands to f32 (exact), do the one
//! f32 operation, round to storage. For `+ − × ÷` this equals the correctly
//! rounded f16 (resp. bf16) operation, because f32 has at least 2p+2 bits of
//! precision (p = 11 for f16, 8 for bf16), so the double rounding is
//! innocuous; a GAP9 kernel may therefore use the native `fadd.h` & co.
//! (bf16 exception: a subnormal product or quotient may double-round; the
//! contract is the f32-then-round definition.)

use half::{bf16, f16};

const F16_CANONICAL_NAN: u16 = 0x7E00;
const BF16_CANONICAL_NAN: u16 = 0x7FC0;
const F32_CANONICAL_NAN: u32 = 0x7FC0_0000;

/// Round an f32 to f16, ties to even; overflow to ±inf; NaN → 0x7E00.
pub fn f16_from_f32(x: f32) -> f16 {
    f16::from_bits(f32_bits_to_f16_bits(x.to_bits()))
}

fn f32_bits_to_f16_bits(b: u32) -> u16 {
    let sign = ((b >> 16) & 0x8000) as u16;
    let e = ((b >> 23) & 0xff) as i32;
    let m = b & 0x007f_ffff;
    if e == 0xff {
        return if m != 0 {
            F16_CANONICAL_NAN
        } else {
            sign | 0x7c00
        };
    }
    let exp = e - 127;
    if exp > 15 {
        return sign | 0x7c00;
    }
    if exp >= -14 {
        // Normal f16: keep 10 mantissa bits, round on the 13 dropped ones.
        // A carry out of the mantissa bumps the exponent (up to inf): correct.
        let h = (((exp + 15) as u32) << 10) | (m >> 13);
        let rem = m & 0x1fff;
        let up = rem > 0x1000 || (rem == 0x1000 && (h & 1) == 1);
        return sign | (h + u32::from(up)) as u16;
    }
    if exp >= -25 {
        // Subnormal f16 k·2^-24: k = full·2^(exp+1), i.e. full >> s.
        let full = m | 0x0080_0000;
        let s = (-(exp + 1)) as u32; // 14..=24
        let k = full >> s;
        let rem = full & ((1u32 << s) - 1);
        let half = 1u32 << (s - 1);
        let up = rem > half || (rem == half && (k & 1) == 1);
        return sign | (k + u32::from(up)) as u16;
    }
    sign // below 2^-25 (including all f32 subnormals): ±0
}

/// Widen f16 to f32 (exact); NaN → canonical f32 NaN.
pub fn f16_to_f32(h: f16) -> f32 {
    let h = u32::from(h.to_bits());
    let sign = (h & 0x8000) << 16;
    let e = (h >> 10) & 0x1f;
    let m = h & 0x3ff;
    let bits = if e == 0x1f {
        if m != 0 {
            F32_CANONICAL_NAN
        } else {
            sign | 0x7f80_0000
        }
    } else if e == 0 {
        if m == 0 {
            sign
        } else {
            // Subnormal m·2^-24: normalise the mantissa.
            let mut mm = m;
            let mut ee: i32 = -14;
            while mm & 0x400 == 0 {
                mm <<= 1;
                ee -= 1;
            }
            sign | (((ee + 127) as u32) << 23) | ((mm & 0x3ff) << 13)
        }
    } else {
        sign | ((e + 112) << 23) | (m << 13)
    };
    f32::from_bits(bits)
}

/// Round an f32 to bf16, ties to even; NaN → 0x7FC0.
pub fn bf16_from_f32(x: f32) -> bf16 {
    let b = x.to_bits();
    if x.is_nan() {
        return bf16::from_bits(BF16_CANONICAL_NAN);
    }
    // Non-NaN bit patterns stay below 0xFF80_0000 + 0x8000: no u32 overflow.
    let r = b + 0x7fff + ((b >> 16) & 1);
    bf16::from_bits((r >> 16) as u16)
}

/// Widen bf16 to f32 (exact); NaN → canonical f32 NaN.
pub fn bf16_to_f32(h: bf16) -> f32 {
    let b = u32::from(h.to_bits()) << 16;
    let x = f32::from_bits(b);
    if x.is_nan() {
        f32::from_bits(F32_CANONICAL_NAN)
    } else {
        x
    }
}

/// bf16 → f16: widen (exact) then one rounding.
pub fn bf16_to_f16(h: bf16) -> f16 {
    f16_from_f32(bf16_to_f32(h))
}

/// f16 → bf16: widen (exact) then one rounding.
pub fn f16_to_bf16(h: f16) -> bf16 {
    bf16_from_f32(f16_to_f32(h))
}

macro_rules! storage_ops {
    ($t:ty, $to:ident, $from:ident, $add:ident, $sub:ident, $mul:ident, $div:ident, $name:literal) => {
        #[doc = concat!($name, " addition: widen, f32 add, round to ", $name, ".")]
        pub fn $add(a: $t, b: $t) -> $t {
            $from($to(a) + $to(b))
        }
        #[doc = concat!($name, " subtraction: widen, f32 sub, round to ", $name, ".")]
        pub fn $sub(a: $t, b: $t) -> $t {
            $from($to(a) - $to(b))
        }
        #[doc = concat!($name, " multiplication: widen, f32 mul (exact), round to ", $name, ".")]
        pub fn $mul(a: $t, b: $t) -> $t {
            $from($to(a) * $to(b))
        }
        #[doc = concat!($name, " division: widen, IEEE f32 div, round to ", $name, ".")]
        pub fn $div(a: $t, b: $t) -> $t {
            $from($to(a) / $to(b))
        }
    };
}

storage_ops!(
    f16,
    f16_to_f32,
    f16_from_f32,
    add_f16,
    sub_f16,
    mul_f16,
    div_f16,
    "f16"
);
storage_ops!(
    bf16,
    bf16_to_f32,
    bf16_from_f32,
    add_bf16,
    sub_bf16,
    mul_bf16,
    div_bf16,
    "bf16"
);

/// Round half to even of an f32 to an integer, for quantization:
/// NaN → 0, |v| clamped to 2^22 first (anything beyond saturates int8/int16
/// anyway), then `(v + 1.5·2^23) − 1.5·2^23`, which IEEE f32 addition rounds
/// to an integer ties-to-even; that integer converts exactly.
pub fn round_half_even_f32(v: f32) -> i32 {
    const LIM: f32 = 4_194_304.0; // 2^22
    const MAGIC: f32 = 12_582_912.0; // 1.5·2^23
    if v.is_nan() {
        return 0;
    }
    let c = v.clamp(-LIM, LIM); // C: two comparisons (NaN was handled above)
    let r = (c + MAGIC) - MAGIC;
    r as i32 // integral and |r| ≤ 2^22: exact
}

/// int8/uint8 → f16 dequantization: `f16((float)(q − zp) · scale)`.
/// `q − zp` is an integer of at most 9 bits (exact in f32); the product is
/// rounded to f32, then to f16 (two roundings, by definition).
pub fn dequantize_f16(q: i32, zero_point: i32, scale: f32) -> f16 {
    f16_from_f32((q.wrapping_sub(zero_point)) as f32 * scale)
}

/// bf16 dequantization, as [`dequantize_f16`].
pub fn dequantize_bf16(q: i32, zero_point: i32, scale: f32) -> bf16 {
    bf16_from_f32((q.wrapping_sub(zero_point)) as f32 * scale)
}

/// f16 → int quantization: `clamp(rhe(f32(x) · inv_scale) + zp, qmin, qmax)`
/// with `inv_scale = 1/scale` given as f32 (computed once at compile time),
/// rhe = [`round_half_even_f32`] (NaN → zero point).
pub fn quantize_f16(x: f16, inv_scale: f32, zero_point: i32, qmin: i32, qmax: i32) -> i32 {
    quantize_f32(f16_to_f32(x), inv_scale, zero_point, qmin, qmax)
}

/// bf16 → int quantization, as [`quantize_f16`].
pub fn quantize_bf16(x: bf16, inv_scale: f32, zero_point: i32, qmin: i32, qmax: i32) -> i32 {
    quantize_f32(bf16_to_f32(x), inv_scale, zero_point, qmin, qmax)
}

fn quantize_f32(v: f32, inv_scale: f32, zero_point: i32, qmin: i32, qmax: i32) -> i32 {
    let r = i64::from(round_half_even_f32(v * inv_scale)) + i64::from(zero_point);
    r.clamp(i64::from(qmin), i64::from(qmax)) as i32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f16_to_f32_matches_half_exhaustively() {
        for b in 0..=u16::MAX {
            let h = f16::from_bits(b);
            let ours = f16_to_f32(h);
            let theirs = h.to_f32();
            if theirs.is_nan() {
                assert_eq!(ours.to_bits(), F32_CANONICAL_NAN);
            } else {
                assert_eq!(ours.to_bits(), theirs.to_bits(), "f16 bits {b:#06x}");
            }
        }
    }

    #[test]
    fn bf16_to_f32_matches_half_exhaustively() {
        for b in 0..=u16::MAX {
            let h = bf16::from_bits(b);
            let (ours, theirs) = (bf16_to_f32(h), h.to_f32());
            assert!(
                ours.to_bits() == theirs.to_bits()
                    || (theirs.is_nan() && ours.to_bits() == F32_CANONICAL_NAN)
            );
        }
    }

    /// Every 61st f32 bit pattern (70 M values, every exponent and all
    /// rounding residues), plus the neighbours of every f16/bf16 tie point.
    #[test]
    fn f32_to_f16_and_bf16_match_half() {
        let check = |b: u32| {
            let x = f32::from_bits(b);
            let (o16, t16) = (f16_from_f32(x), f16::from_f32(x));
            let (ob, tb) = (bf16_from_f32(x), bf16::from_f32(x));
            if x.is_nan() {
                assert_eq!(o16.to_bits(), F16_CANONICAL_NAN);
                assert_eq!(ob.to_bits(), BF16_CANONICAL_NAN);
            } else {
                assert_eq!(o16.to_bits(), t16.to_bits(), "f16 of {x:e} ({b:#010x})");
                assert_eq!(ob.to_bits(), tb.to_bits(), "bf16 of {x:e} ({b:#010x})");
            }
        };
        let mut b: u64 = 0;
        while b <= u64::from(u32::MAX) {
            check(b as u32);
            b += 61;
        }
        for h in 0..=u16::MAX {
            // Midpoints between consecutive f16 values and their neighbours.
            let lo = f16_to_f32(f16::from_bits(h));
            let hi = f16_to_f32(f16::from_bits(h.wrapping_add(1)));
            if lo.is_finite() && hi.is_finite() && (h & 0x7fff) < 0x7bff {
                let mid = ((f64::from(lo) + f64::from(hi)) / 2.0) as f32;
                for d in [-1i32, 0, 1] {
                    check(mid.to_bits().wrapping_add_signed(d));
                }
            }
            let tie = (u32::from(h) << 16) | 0x8000;
            for d in [-1i32, 0, 1] {
                check(tie.wrapping_add_signed(d));
            }
        }
    }

    #[test]
    fn ops_round_after_each_operation() {
        let one = f16_from_f32(1.0);
        let eps = f16::from_bits(0x1400); // 2^-10, one ulp of 1.0
        let half_eps = f16::from_bits(0x1000); // 2^-11
        assert_eq!(add_f16(one, half_eps), one); // tie to even
        assert_eq!(add_f16(add_f16(one, eps), half_eps).to_bits(), 0x3c02);
        assert_eq!(
            mul_f16(f16_from_f32(300.0), f16_from_f32(300.0)).to_bits(),
            0x7c00
        );
        assert_eq!(div_f16(one, f16_from_f32(0.0)).to_bits(), 0x7c00);
        assert_eq!(
            sub_f16(f16::INFINITY, f16::INFINITY).to_bits(),
            F16_CANONICAL_NAN
        );
        assert_eq!(
            add_bf16(bf16::from_f32(1.0), bf16::from_f32(1.0 / 512.0)).to_f32(),
            1.0
        );
    }

    /// The f32 detour is the correctly rounded f16 product: check against
    /// f64 (exact for f16 products) on a grid of operands.
    #[test]
    fn f16_mul_and_add_are_correctly_rounded() {
        for a in (0..=0x7bffu16).step_by(97) {
            for b in (0..=0x7bffu16).step_by(89) {
                let (x, y) = (f16::from_bits(a), f16::from_bits(b | (0x8000 * (a & 1))));
                let exact_mul = f64::from(f16_to_f32(x)) * f64::from(f16_to_f32(y));
                assert_eq!(mul_f16(x, y), f16::from_f64(exact_mul));
                let exact_add = f64::from(f16_to_f32(x)) + f64::from(f16_to_f32(y));
                assert_eq!(add_f16(x, y), f16::from_f64(exact_add));
            }
        }
    }

    #[test]
    fn round_half_even_and_quantize() {
        let cases = [
            (0.5, 0),
            (1.5, 2),
            (2.5, 2),
            (-0.5, 0),
            (-1.5, -2),
            (-2.5, -2),
            (2.4999998, 2),
            (1e30, 4_194_304),
            (f32::NEG_INFINITY, -4_194_304),
            (f32::NAN, 0),
        ];
        for (v, want) in cases {
            assert_eq!(round_half_even_f32(v), want, "{v}");
        }
        // All integers and half-integers up to 2^21 round correctly.
        for i in -(1 << 21)..(1 << 21) {
            let v = i as f32 + 0.5;
            let want = if i % 2 == 0 { i } else { i + 1 };
            assert_eq!(round_half_even_f32(v), want);
            assert_eq!(round_half_even_f32(i as f32), i);
        }
        assert_eq!(quantize_f16(f16_from_f32(1000.0), 1.0, 0, -128, 127), 127);
        assert_eq!(quantize_f16(f16::NAN, 1.0, 5, -128, 127), 5);
        assert_eq!(quantize_f16(f16_from_f32(-2.5), 1.0, 3, -128, 127), 1);
        for q in -128..=127 {
            let x = dequantize_f16(q, -3, 0.125);
            assert_eq!(quantize_f16(x, 8.0, -3, -128, 127), q);
        }
    }
}
