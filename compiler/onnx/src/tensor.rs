//! TensorProto → [`gapc_ir::Tensor`]: element types, typed fields, raw
//! little-endian bytes and external data. Every size is checked against the
//! bytes actually present before anything is allocated from it.

use crate::external::ExternalData;
use crate::proto::{DataLocation, DataType, TensorProto};
use gapc_ir::{DType, Data, Tensor};
use half::{bf16, f16};

/// Largest element count a tensor or value may declare (2^40).
pub(crate) const MAX_ELEMENTS: u64 = 1 << 40;
/// Largest rank of a tensor or value (ONNX models rarely exceed 6).
pub(crate) const MAX_RANK: usize = 16;
/// Largest single extent (2^31).
pub(crate) const MAX_DIM: i64 = 1 << 31;

/// The gapc element type of an ONNX type code.
pub(crate) fn dtype_from_onnx(code: i32) -> Result<DType, String> {
    let t = DataType::try_from(code).map_err(|_| format!("unknown element type code {code}"))?;
    Ok(match t {
        DataType::Float => DType::F32,
        DataType::Double => DType::F64,
        DataType::Float16 => DType::F16,
        DataType::Bfloat16 => DType::BF16,
        DataType::Int8 => DType::I8,
        DataType::Uint8 => DType::U8,
        DataType::Int16 => DType::I16,
        DataType::Uint16 => DType::U16,
        DataType::Int32 => DType::I32,
        DataType::Uint32 => DType::U32,
        DataType::Int64 => DType::I64,
        DataType::Uint64 => DType::U64,
        DataType::Bool => DType::Bool,
        DataType::Undefined => return Err("element type is UNDEFINED".into()),
        other => {
            return Err(format!(
                "element type {} is not supported by gapc",
                other.onnx_name()
            ))
        }
    })
}

/// Checked dims: non-negative, each ≤ 2^31, product ≤ 2^40.
pub(crate) fn checked_dims(dims: &[i64]) -> Result<(Vec<usize>, usize), String> {
    if dims.len() > MAX_RANK {
        return Err(format!(
            "has rank {}, more than gapc supports ({MAX_RANK})",
            dims.len()
        ));
    }
    let mut out = Vec::with_capacity(dims.len());
    let mut numel: u64 = 1;
    for &d in dims {
        if d < 0 {
            return Err(format!("dimension {d} in {dims:?} is negative"));
        }
        if d > MAX_DIM {
            return Err(format!("dimension {d} in {dims:?} is larger than 2^31"));
        }
        numel = numel.saturating_mul(d as u64);
        out.push(d as usize);
    }
    if numel > MAX_ELEMENTS {
        return Err(format!(
            "shape {dims:?} has {numel} elements, more than gapc accepts (2^40)"
        ));
    }
    let numel = usize::try_from(numel).map_err(|_| format!("shape {dims:?} is too large"))?;
    Ok((out, numel))
}

/// Converts a tensor; errors are reasons, the caller names the tensor.
pub(crate) fn tensor_from_proto(
    t: &TensorProto,
    external: &dyn ExternalData,
) -> Result<Tensor, String> {
    if t.segment.is_some() {
        return Err("segmented tensors are not supported".into());
    }
    if t.data_type == DataType::String as i32 {
        return Err("string tensors are not supported by gapc".into());
    }
    let dtype = dtype_from_onnx(t.data_type)?;
    let (dims, numel) = checked_dims(&t.dims)?;
    let elem = dtype.size_bytes();
    let data = if t.data_location == DataLocation::External as i32 {
        let bytes = read_external(t, numel, elem, external)?;
        from_raw(dtype, &bytes, numel)?
    } else if t.data_location != DataLocation::Default as i32 {
        return Err(format!("unknown data_location {}", t.data_location));
    } else if !t.raw_data.is_empty() {
        from_raw(dtype, &t.raw_data, numel)?
    } else {
        from_typed(t, dtype, numel)?
    };
    Tensor::new(dims, data).map_err(|e| e.to_string())
}

fn read_external(
    t: &TensorProto,
    numel: usize,
    elem: usize,
    external: &dyn ExternalData,
) -> Result<Vec<u8>, String> {
    let mut location = None;
    let mut offset = 0u64;
    let mut length = None;
    for e in &t.external_data {
        let number = |what: &str| {
            e.value.trim().parse::<u64>().map_err(|_| {
                format!(
                    "external data {what} '{}' is not a non-negative integer",
                    e.value
                )
            })
        };
        match e.key.as_str() {
            "location" => location = Some(e.value.as_str()),
            "offset" => offset = number("offset")?,
            "length" => length = Some(number("length")?),
            _ => {} // checksum and the like: not needed to read the bytes
        }
    }
    let location = location.ok_or("external data has no 'location' entry")?;
    let expected = (numel as u64)
        .checked_mul(elem as u64)
        .ok_or("tensor size overflows")?;
    if let Some(l) = length {
        if l != expected {
            return Err(format!(
                "external data length {l} does not match the declared shape ({expected} bytes)"
            ));
        }
    }
    let bytes = external
        .read(location, offset, Some(expected))
        .map_err(|e| format!("external data: {e}"))?;
    if bytes.len() as u64 != expected {
        return Err(format!(
            "external data '{location}' gave {} bytes, the declared shape needs {expected}",
            bytes.len()
        ));
    }
    Ok(bytes)
}

macro_rules! le_vec {
    ($bytes:expr, $ty:ty, $n:literal) => {
        $bytes
            .chunks_exact($n)
            .map(|c| {
                let mut a = [0u8; $n];
                a.copy_from_slice(c);
                <$ty>::from_le_bytes(a)
            })
            .collect::<Vec<$ty>>()
    };
}

fn from_raw(dtype: DType, bytes: &[u8], numel: usize) -> Result<Data, String> {
    let need = numel
        .checked_mul(dtype.size_bytes())
        .ok_or("tensor size overflows")?;
    if bytes.len() != need {
        return Err(format!(
            "raw_data has {} bytes, the declared shape needs {need} ({numel} elements of {dtype})",
            bytes.len()
        ));
    }
    Ok(match dtype {
        DType::F32 => Data::F32(le_vec!(bytes, f32, 4)),
        DType::F64 => Data::F64(le_vec!(bytes, f64, 8)),
        DType::F16 => Data::F16(
            le_vec!(bytes, u16, 2)
                .into_iter()
                .map(f16::from_bits)
                .collect(),
        ),
        DType::BF16 => Data::BF16(
            le_vec!(bytes, u16, 2)
                .into_iter()
                .map(bf16::from_bits)
                .collect(),
        ),
        DType::I8 => Data::I8(bytes.iter().map(|&b| b as i8).collect()),
        DType::U8 => Data::U8(bytes.to_vec()),
        DType::I16 => Data::I16(le_vec!(bytes, i16, 2)),
        DType::U16 => Data::U16(le_vec!(bytes, u16, 2)),
        DType::I32 => Data::I32(le_vec!(bytes, i32, 4)),
        DType::U32 => Data::U32(le_vec!(bytes, u32, 4)),
        DType::I64 => Data::I64(le_vec!(bytes, i64, 8)),
        DType::U64 => Data::U64(le_vec!(bytes, u64, 8)),
        DType::Bool => Data::Bool(bytes.iter().map(|&b| b != 0).collect()),
    })
}

fn from_typed(t: &TensorProto, dtype: DType, numel: usize) -> Result<Data, String> {
    let (field, len) = match dtype {
        DType::F32 => ("float_data", t.float_data.len()),
        DType::F64 => ("double_data", t.double_data.len()),
        DType::I64 => ("int64_data", t.int64_data.len()),
        DType::U32 | DType::U64 => ("uint64_data", t.uint64_data.len()),
        _ => ("int32_data", t.int32_data.len()),
    };
    if len != numel {
        return Err(format!(
            "{field} has {len} elements, the declared shape needs {numel}"
        ));
    }
    let i32s = &t.int32_data;
    // int32_data carries narrower types as (bit patterns of) int32 values;
    // `as` keeps the low bits, which is how exporters write them.
    Ok(match dtype {
        DType::F32 => Data::F32(t.float_data.clone()),
        DType::F64 => Data::F64(t.double_data.clone()),
        DType::I64 => Data::I64(t.int64_data.clone()),
        DType::U64 => Data::U64(t.uint64_data.clone()),
        DType::U32 => Data::U32(t.uint64_data.iter().map(|&v| v as u32).collect()),
        DType::I32 => Data::I32(i32s.clone()),
        DType::I16 => Data::I16(i32s.iter().map(|&v| v as i16).collect()),
        DType::U16 => Data::U16(i32s.iter().map(|&v| v as u16).collect()),
        DType::I8 => Data::I8(i32s.iter().map(|&v| v as i8).collect()),
        DType::U8 => Data::U8(i32s.iter().map(|&v| v as u8).collect()),
        DType::Bool => Data::Bool(i32s.iter().map(|&v| v != 0).collect()),
        DType::F16 => Data::F16(i32s.iter().map(|&v| f16::from_bits(v as u16)).collect()),
        DType::BF16 => Data::BF16(i32s.iter().map(|&v| bf16::from_bits(v as u16)).collect()),
    })
}
