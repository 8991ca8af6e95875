//! Cast between every pair of element types.
//!
//! Floats go through f64 (exact for f32/f16/bf16 sources, so the one rounding
//! to the target is correct), integers through i128 (exact for all of them).
//! float→int truncates toward zero and saturates (NaN → 0) instead of the
//! undefined behaviour of a C cast; int→int wraps like C; anything→bool is
//! `x != 0`; bool→number is 0/1.

use crate::util::{tensor, OpResult};
use gapc_ir::{DType, Data, Tensor};
use half::{bf16, f16};

enum Source {
    Float(Vec<f64>),
    Int(Vec<i128>),
    Bool(Vec<bool>),
}

fn source(d: &Data) -> Source {
    match d {
        Data::F32(v) => Source::Float(v.iter().map(|&x| x as f64).collect()),
        Data::F64(v) => Source::Float(v.clone()),
        Data::F16(v) => Source::Float(v.iter().map(|x| x.to_f64()).collect()),
        Data::BF16(v) => Source::Float(v.iter().map(|x| x.to_f64()).collect()),
        Data::I8(v) => Source::Int(v.iter().map(|&x| x as i128).collect()),
        Data::U8(v) => Source::Int(v.iter().map(|&x| x as i128).collect()),
        Data::I16(v) => Source::Int(v.iter().map(|&x| x as i128).collect()),
        Data::U16(v) => Source::Int(v.iter().map(|&x| x as i128).collect()),
        Data::I32(v) => Source::Int(v.iter().map(|&x| x as i128).collect()),
        Data::U32(v) => Source::Int(v.iter().map(|&x| x as i128).collect()),
        Data::I64(v) => Source::Int(v.iter().map(|&x| x as i128).collect()),
        Data::U64(v) => Source::Int(v.iter().map(|&x| x as i128).collect()),
        Data::Bool(v) => Source::Bool(v.clone()),
    }
}

macro_rules! to_int {
    ($src:expr, $t:ty, $variant:ident) => {
        Data::$variant(match $src {
            // `as` from float truncates toward zero, saturates, maps NaN to 0
            Source::Float(v) => v.iter().map(|&x| x as $t).collect(),
            // `as` between ints wraps (two's complement), as C does
            Source::Int(v) => v.iter().map(|&x| x as $t).collect(),
            Source::Bool(v) => v.iter().map(|&b| b as u8 as $t).collect(),
        })
    };
}

/// Converts `x` to `to`.
pub(crate) fn cast(x: &Tensor, to: DType) -> OpResult<Tensor> {
    if x.dtype() == to {
        return Ok(x.clone());
    }
    // f32 → f16/bf16/f64 directly (no detour through a big f64 buffer)
    if let Data::F32(v) = x.data() {
        let d = match to {
            DType::F64 => Some(Data::F64(v.iter().map(|&a| a as f64).collect())),
            DType::F16 => Some(Data::F16(v.iter().map(|&a| f16::from_f32(a)).collect())),
            DType::BF16 => Some(Data::BF16(v.iter().map(|&a| bf16::from_f32(a)).collect())),
            _ => None,
        };
        if let Some(d) = d {
            return tensor(x.dims().to_vec(), d);
        }
    }
    let src = source(x.data());
    let d = match to {
        DType::F32 => Data::F32(match &src {
            Source::Float(v) => v.iter().map(|&a| a as f32).collect(),
            Source::Int(v) => v.iter().map(|&a| a as f32).collect(),
            Source::Bool(v) => v.iter().map(|&b| b as u8 as f32).collect(),
        }),
        DType::F64 => Data::F64(match &src {
            Source::Float(v) => v.clone(),
            Source::Int(v) => v.iter().map(|&a| a as f64).collect(),
            Source::Bool(v) => v.iter().map(|&b| b as u8 as f64).collect(),
        }),
        DType::F16 => Data::F16(match &src {
            Source::Float(v) => v.iter().map(|&a| f16::from_f64(a)).collect(),
            Source::Int(v) => v.iter().map(|&a| f16::from_f64(a as f64)).collect(),
            Source::Bool(v) => v.iter().map(|&b| f16::from_f32(b as u8 as f32)).collect(),
        }),
        DType::BF16 => Data::BF16(match &src {
            Source::Float(v) => v.iter().map(|&a| bf16::from_f64(a)).collect(),
            Source::Int(v) => v.iter().map(|&a| bf16::from_f64(a as f64)).collect(),
            Source::Bool(v) => v.iter().map(|&b| bf16::from_f32(b as u8 as f32)).collect(),
        }),
        DType::I8 => to_int!(&src, i8, I8),
        DType::U8 => to_int!(&src, u8, U8),
        DType::I16 => to_int!(&src, i16, I16),
        DType::U16 => to_int!(&src, u16, U16),
        DType::I32 => to_int!(&src, i32, I32),
        DType::U32 => to_int!(&src, u32, U32),
        DType::I64 => to_int!(&src, i64, I64),
        DType::U64 => to_int!(&src, u64, U64),
        DType::Bool => Data::Bool(match &src {
            Source::Float(v) => v.iter().map(|&a| a != 0.0).collect(),
            Source::Int(v) => v.iter().map(|&a| a != 0).collect(),
            Source::Bool(v) => v.clone(),
        }),
    };
    tensor(x.dims().to_vec(), d)
}

/// `Quantize`: q = clamp(round_half_even(x / scale) + zero_point) in the
/// range of `to` (int8 or uint8), the division done in f32.
pub(crate) fn quantize(x: &Tensor, scale: f32, zero_point: i32, to: DType) -> OpResult<Tensor> {
    let (lo, hi) = match to {
        DType::I8 => (-128i32, 127i32),
        DType::U8 => (0, 255),
        other => {
            return Err(crate::OpError(format!(
                "Quantize to {other}: only int8 and uint8 are quantized storage types"
            )))
        }
    };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(crate::OpError(format!(
            "Quantize scale {scale} must be positive"
        )));
    }
    let q = |v: f64| -> i32 {
        let r = ((v as f32) / scale).round_ties_even();
        // f32 → i32 `as` saturates and maps NaN to 0: defined, unlike C.
        (r as i32).saturating_add(zero_point).clamp(lo, hi)
    };
    let vals = x.data().to_f64_vec();
    let data = match to {
        DType::I8 => Data::I8(vals.iter().map(|&v| q(v) as i8).collect()),
        _ => Data::U8(vals.iter().map(|&v| q(v) as u8).collect()),
    };
    tensor(x.dims().to_vec(), data)
}

/// `Dequantize`: x = scale · (q − zero_point), computed in f32, then stored
/// as `to`.
pub(crate) fn dequantize(x: &Tensor, scale: f32, zero_point: i32, to: DType) -> OpResult<Tensor> {
    let q: Vec<i64> = x.data().to_i64_vec().ok_or_else(|| {
        crate::OpError(format!(
            "Dequantize takes an integer tensor, got {}",
            x.dtype()
        ))
    })?;
    let f: Vec<f32> = q
        .iter()
        .map(|&v| scale * (v - zero_point as i64) as f32)
        .collect();
    let t = tensor(x.dims().to_vec(), Data::F32(f))?;
    if to == DType::F32 {
        Ok(t)
    } else {
        cast(&t, to)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_to_int_truncates_toward_zero_and_never_panics() {
        let x = Tensor::from_f32(vec![6], vec![1.7, -1.7, 2.5, -0.5, f32::NAN, 1e20]).unwrap();
        let r = cast(&x, DType::I32).unwrap();
        assert_eq!(r.data(), &Data::I32(vec![1, -1, 2, 0, 0, i32::MAX]));
        let r = cast(&x, DType::I8).unwrap();
        assert_eq!(r.data(), &Data::I8(vec![1, -1, 2, 0, 0, 127]));
    }

    #[test]
    fn bool_round_trips_and_int_wraps() {
        let x = Tensor::from_f32(vec![3], vec![0.0, -0.0, 0.1]).unwrap();
        assert_eq!(
            cast(&x, DType::Bool).unwrap().data(),
            &Data::Bool(vec![false, false, true])
        );
        let b = Tensor::new(vec![2], Data::Bool(vec![true, false])).unwrap();
        assert_eq!(cast(&b, DType::F32).unwrap().as_f32().unwrap(), &[1.0, 0.0]);
        let i = Tensor::from_i64(vec![2], vec![300, -1]).unwrap();
        assert_eq!(
            cast(&i, DType::U8).unwrap().data(),
            &Data::U8(vec![44, 255])
        );
    }

    #[test]
    fn f16_rounds_to_nearest_even() {
        // 1 + 2^-11 lies exactly between two f16 values: ties to even (1.0)
        let x = Tensor::from_f32(vec![2], vec![1.0 + 2f32.powi(-11), 65520.0]).unwrap();
        let r = cast(&x, DType::F16).unwrap();
        assert_eq!(
            r.data(),
            &Data::F16(vec![f16::from_f32(1.0), f16::INFINITY])
        );
        let back = cast(&r, DType::F32).unwrap();
        assert_eq!(back.as_f32().unwrap()[0], 1.0);
        let r = cast(&x, DType::BF16).unwrap();
        assert_eq!(cast(&r, DType::I64).unwrap().as_i64().unwrap()[1], 65536);
    }
}
