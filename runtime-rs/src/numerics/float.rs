//! f16 / bf16 storage types (bit patterns), their conversions to and from
//! f32 (round to nearest, ties to even; NaN becomes the canonical quiet NaN
//! the RISC-V FPU produces) and the storage-rounded `+ − × ÷`.
//! Mirrors `gapc_numerics::float` and runtime-c's numerics.c operation by
//! operation: integer bit manipulation only, no compiler float16 support.

/// IEEE binary16 value, by its bit pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[repr(transparent)]
pub struct F16(pub u16);

/// bfloat16 value, by its bit pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[repr(transparent)]
pub struct Bf16(pub u16);

impl F16 {
    pub const CANONICAL_NAN: F16 = F16(0x7E00);
    pub const fn from_bits(b: u16) -> F16 {
        F16(b)
    }
    pub const fn to_bits(self) -> u16 {
        self.0
    }
}

impl Bf16 {
    pub const CANONICAL_NAN: Bf16 = Bf16(0x7FC0);
    pub const fn from_bits(b: u16) -> Bf16 {
        Bf16(b)
    }
    pub const fn to_bits(self) -> u16 {
        self.0
    }
}

/// The f32 NaN every widening produces (`0x7FC00000`).
pub const F32_CANONICAL_NAN: u32 = 0x7FC0_0000;

/// Round an f32 to f16, ties to even; overflow to ±inf; NaN → 0x7E00.
pub fn f16_from_f32(x: f32) -> F16 {
    let b = x.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let e = ((b >> 23) & 0xff) as i32;
    let m = b & 0x007f_ffff;
    if e == 0xff {
        return if m != 0 {
            F16::CANONICAL_NAN
        } else {
            F16(sign | 0x7c00)
        };
    }
    let exp = e - 127;
    if exp > 15 {
        return F16(sign | 0x7c00);
    }
    if exp >= -14 {
        // Normal: keep 10 mantissa bits, round on the 13 dropped ones; a
        // carry out of the mantissa bumps the exponent (up to inf).
        let h = (((exp + 15) as u32) << 10) | (m >> 13);
        let rem = m & 0x1fff;
        let up = rem > 0x1000 || (rem == 0x1000 && (h & 1) == 1);
        return F16(sign | (h + u32::from(up)) as u16);
    }
    if exp >= -25 {
        // Subnormal k·2^-24 with k = full >> s.
        let full = m | 0x0080_0000;
        let s = (-(exp + 1)) as u32; // 14..=24
        let k = full >> s;
        let rem = full & ((1u32 << s) - 1);
        let half = 1u32 << (s - 1);
        let up = rem > half || (rem == half && (k & 1) == 1);
        return F16(sign | (k + u32::from(up)) as u16);
    }
    F16(sign) // below 2^-25, f32 subnormals included: ±0
}

/// Widen f16 to f32 (exact); NaN → 0x7FC00000.
pub fn f16_to_f32(h: F16) -> f32 {
    let h = u32::from(h.0);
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
pub fn bf16_from_f32(x: f32) -> Bf16 {
    if x.is_nan() {
        return Bf16::CANONICAL_NAN;
    }
    let b = x.to_bits();
    // Non-NaN patterns are below 0xFF80_0001: adding at most 0x8000 cannot wrap.
    let r = b + 0x7fff + ((b >> 16) & 1);
    Bf16((r >> 16) as u16)
}

/// Widen bf16 to f32 (exact); NaN → 0x7FC00000.
pub fn bf16_to_f32(h: Bf16) -> f32 {
    let x = f32::from_bits(u32::from(h.0) << 16);
    if x.is_nan() {
        f32::from_bits(F32_CANONICAL_NAN)
    } else {
        x
    }
}

/// bf16 → f16: widen (exact), one rounding.
pub fn bf16_to_f16(h: Bf16) -> F16 {
    f16_from_f32(bf16_to_f32(h))
}

/// f16 → bf16: widen (exact), one rounding.
pub fn f16_to_bf16(h: F16) -> Bf16 {
    bf16_from_f32(f16_to_f32(h))
}

macro_rules! storage_ops {
    ($t:ty, $to:ident, $from:ident, $add:ident, $sub:ident, $mul:ident, $div:ident) => {
        /// Widen both operands, one f32 addition, round to storage.
        pub fn $add(a: $t, b: $t) -> $t {
            $from($to(a) + $to(b))
        }
        /// Widen both operands, one f32 subtraction, round to storage.
        pub fn $sub(a: $t, b: $t) -> $t {
            $from($to(a) - $to(b))
        }
        /// Widen both operands, one f32 multiplication, round to storage.
        pub fn $mul(a: $t, b: $t) -> $t {
            $from($to(a) * $to(b))
        }
        /// Widen both operands, one IEEE f32 division, round to storage.
        pub fn $div(a: $t, b: $t) -> $t {
            $from($to(a) / $to(b))
        }
    };
}

storage_ops!(
    F16,
    f16_to_f32,
    f16_from_f32,
    add_f16,
    sub_f16,
    mul_f16,
    div_f16
);
storage_ops!(
    Bf16,
    bf16_to_f32,
    bf16_from_f32,
    add_bf16,
    sub_bf16,
    mul_bf16,
    div_bf16
);

/// Round half to even of an f32 to an integer: NaN → 0, clamp to ±2^22,
/// then `(v + 1.5·2^23) − 1.5·2^23` (IEEE addition rounds ties to even).
pub fn round_half_even_f32(v: f32) -> i32 {
    const LIM: f32 = 4_194_304.0; // 2^22
    const MAGIC: f32 = 12_582_912.0; // 1.5·2^23
    if v.is_nan() {
        return 0;
    }
    let c = v.clamp(-LIM, LIM); // C: two comparisons (NaN handled above)
    let r = (c + MAGIC) - MAGIC;
    r as i32 // integral and |r| ≤ 2^22: exact
}

/// `f32((q − zp)) · scale` in f32: the dequantization every target
/// precision starts from (`(q - zp) as f32 * scale`).
pub fn dequantize_f32(q: i32, zero_point: i32, scale: f32) -> f32 {
    q.wrapping_sub(zero_point) as f32 * scale
}

/// int8/uint8 → f16: `f16(f32(q − zp) · scale)` (two roundings by definition).
pub fn dequantize_f16(q: i32, zero_point: i32, scale: f32) -> F16 {
    f16_from_f32(dequantize_f32(q, zero_point, scale))
}

/// int8/uint8 → bf16, as [`dequantize_f16`].
pub fn dequantize_bf16(q: i32, zero_point: i32, scale: f32) -> Bf16 {
    bf16_from_f32(dequantize_f32(q, zero_point, scale))
}

/// f32 → integer: `clamp(rhe(v · inv_scale) + zp, qmin, qmax)`, the sum and
/// the clamp in i64 (compiler/quant's `quantize_f32` is this with [-128, 127]).
pub fn quantize_f32(v: f32, inv_scale: f32, zero_point: i32, qmin: i32, qmax: i32) -> i32 {
    let r = i64::from(round_half_even_f32(v * inv_scale)) + i64::from(zero_point);
    if r < i64::from(qmin) {
        qmin
    } else if r > i64::from(qmax) {
        qmax
    } else {
        r as i32
    }
}

/// f16 → integer quantization, [`quantize_f32`] of the widened value.
pub fn quantize_f16(x: F16, inv_scale: f32, zero_point: i32, qmin: i32, qmax: i32) -> i32 {
    quantize_f32(f16_to_f32(x), inv_scale, zero_point, qmin, qmax)
}

/// bf16 → integer quantization, [`quantize_f32`] of the widened value.
pub fn quantize_bf16(x: Bf16, inv_scale: f32, zero_point: i32, qmin: i32, qmax: i32) -> i32 {
    quantize_f32(bf16_to_f32(x), inv_scale, zero_point, qmin, qmax)
}
