//! Element type conversions (runtime-c `gapc_convert`, `gapc_cvt_t`), plus
//! the f32 ends of quantization: F32_TO_I8 is compiler/quant's
//! `quantize_f32` (`clamp(rhe(x·inv_scale) + zp, -128, 127)`), I8_TO_F32
//! the reference's `(q − zp) as f32 · scale`.

use crate::check;
use crate::error::Error;
use crate::le::Le;
use crate::numerics::{
    bf16_from_f32, bf16_to_f16, bf16_to_f32, dequantize_bf16, dequantize_f16, dequantize_f32,
    f16_from_f32, f16_to_bf16, f16_to_f32, quantize_bf16, quantize_f16, quantize_f32, Bf16, F16,
};
use crate::split::Split;

/// Conversion kinds (runtime-c `gapc_cvt_t` in its order, then the f32 pair).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Cvt {
    /// Dequantize: `f16((q − zp)·scale)`.
    I8ToF16,
    U8ToF16,
    /// Quantize: `clamp(rhe(x·inv_scale) + zp)` to int8.
    F16ToI8,
    F16ToU8,
    I8ToBf16,
    Bf16ToI8,
    F32ToF16,
    F16ToF32,
    F32ToBf16,
    Bf16ToF32,
    F16ToBf16,
    Bf16ToF16,
    /// Quantize an f32 to int8.
    F32ToI8,
    /// Dequantize int8 to f32.
    I8ToF32,
}

impl Cvt {
    /// Bytes of one input element and one output element.
    pub fn elem_bytes(self) -> (usize, usize) {
        match self {
            Cvt::I8ToF16 | Cvt::U8ToF16 | Cvt::I8ToBf16 => (1, 2),
            Cvt::F16ToI8 | Cvt::F16ToU8 | Cvt::Bf16ToI8 => (2, 1),
            Cvt::F32ToF16 | Cvt::F32ToBf16 => (4, 2),
            Cvt::F16ToF32 | Cvt::Bf16ToF32 => (2, 4),
            Cvt::F16ToBf16 | Cvt::Bf16ToF16 => (2, 2),
            Cvt::F32ToI8 => (4, 1),
            Cvt::I8ToF32 => (1, 4),
        }
    }
}

/// A conversion of `n` elements (runtime-c `gapc_convert_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct Convert<'a> {
    pub x: &'a [u8],
    pub n: u32,
    pub kind: Cvt,
    /// Dequantization scale.
    pub scale: f32,
    /// Quantization `1/scale` (computed once at compile time).
    pub inv_scale: f32,
    pub zero_point: i32,
}

fn at<T: Le + Default>(x: &[u8], i: usize) -> T {
    T::load(x, i).unwrap_or_default()
}

/// Converts `x` into `y`; splits elements.
pub fn convert(a: &Convert<'_>, y: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "convert";
    let (eb_in, eb_out) = a.kind.elem_bytes();
    let n = a.n as usize;
    check::operand(K, "x", check::bytes(K, n, eb_in)?, a.x.len())?;
    check::operand(K, "y", check::bytes(K, n, eb_out)?, y.len())?;
    let (x, zp) = (a.x, a.zero_point);
    let s8 = |i: usize| i32::from(at::<i8>(x, i));
    for i in split.range(n) {
        // Stores are in bounds (checked above); their Option is always Some.
        let _ = match a.kind {
            Cvt::I8ToF16 => dequantize_f16(s8(i), zp, a.scale).store(y, i),
            Cvt::U8ToF16 => dequantize_f16(i32::from(at::<u8>(x, i)), zp, a.scale).store(y, i),
            Cvt::F16ToI8 => {
                (quantize_f16(at::<F16>(x, i), a.inv_scale, zp, -128, 127) as i8).store(y, i)
            }
            Cvt::F16ToU8 => {
                (quantize_f16(at::<F16>(x, i), a.inv_scale, zp, 0, 255) as u8).store(y, i)
            }
            Cvt::I8ToBf16 => dequantize_bf16(s8(i), zp, a.scale).store(y, i),
            Cvt::Bf16ToI8 => {
                (quantize_bf16(at::<Bf16>(x, i), a.inv_scale, zp, -128, 127) as i8).store(y, i)
            }
            Cvt::F32ToF16 => f16_from_f32(at::<f32>(x, i)).store(y, i),
            Cvt::F16ToF32 => f16_to_f32(at::<F16>(x, i)).store(y, i),
            Cvt::F32ToBf16 => bf16_from_f32(at::<f32>(x, i)).store(y, i),
            Cvt::Bf16ToF32 => bf16_to_f32(at::<Bf16>(x, i)).store(y, i),
            Cvt::F16ToBf16 => f16_to_bf16(at::<F16>(x, i)).store(y, i),
            Cvt::Bf16ToF16 => bf16_to_f16(at::<Bf16>(x, i)).store(y, i),
            Cvt::F32ToI8 => {
                (quantize_f32(at::<f32>(x, i), a.inv_scale, zp, -128, 127) as i8).store(y, i)
            }
            Cvt::I8ToF32 => dequantize_f32(s8(i), zp, a.scale).store(y, i),
        };
    }
    Ok(())
}
