//! NumPy `.npy` / `.npz` files as gapc tensors.
//!
//! Works on byte buffers so that only the CLI touches the file system.
//! `.npz` archives (what `np.savez[_compressed]` writes) are read whole; their
//! arrays keep the archive's order.

use gapc_ir::{DType, Data, Tensor};
use half::{bf16, f16};
use npyz::{NpyFile, WriterBuilder};
use std::io::{Cursor, Read, Seek};

#[derive(Debug, thiserror::Error)]
pub enum TensorIoError {
    #[error("not a valid .npy file: {0}")]
    BadNpy(String),
    #[error("not a valid .npz archive: {0}")]
    BadNpz(String),
    #[error(".npy dtype {0} is not supported (use float32/64, float16, int8..int64, uint8..uint64 or bool)")]
    UnsupportedDType(String),
    #[error(".npy array is stored in Fortran order; save it with np.ascontiguousarray first")]
    FortranOrder,
    #[error("array shape {0:?} is too large")]
    TooLarge(Vec<u64>),
    #[error("cannot write {0} tensors to .npy")]
    UnwritableDType(DType),
}

/// Parses one `.npy` file.
pub fn read_npy(bytes: &[u8]) -> Result<Tensor, TensorIoError> {
    let npy = NpyFile::new(Cursor::new(bytes)).map_err(|e| TensorIoError::BadNpy(e.to_string()))?;
    from_npy(npy)
}

/// Parses a `.npz` archive into (name, tensor) pairs in archive order.
pub fn read_npz(bytes: &[u8]) -> Result<Vec<(String, Tensor)>, TensorIoError> {
    let mut archive = npyz::npz::NpzArchive::new(Cursor::new(bytes))
        .map_err(|e| TensorIoError::BadNpz(e.to_string()))?;
    let names: Vec<String> = archive.array_names().map(str::to_string).collect();
    let mut out = Vec::with_capacity(names.len());
    for name in names {
        let npy = archive
            .by_name(&name)
            .map_err(|e| TensorIoError::BadNpz(format!("array '{name}': {e}")))?
            .ok_or_else(|| TensorIoError::BadNpz(format!("array '{name}' vanished")))?;
        let t = from_npy(npy).map_err(|e| TensorIoError::BadNpz(format!("array '{name}': {e}")))?;
        out.push((name, t));
    }
    Ok(out)
}

fn from_npy<R: Read>(npy: NpyFile<R>) -> Result<Tensor, TensorIoError> {
    if npy.order() == npyz::Order::Fortran && npy.shape().len() > 1 {
        return Err(TensorIoError::FortranOrder);
    }
    let shape = npy.shape().to_vec();
    let dims: Vec<usize> = shape
        .iter()
        .map(|&d| usize::try_from(d).ok().filter(|&d| d < (1 << 40)))
        .collect::<Option<_>>()
        .ok_or_else(|| TensorIoError::TooLarge(shape.clone()))?;
    let descr = npy.dtype().descr();
    let ts = match npy.dtype() {
        npyz::DType::Plain(ts) => ts,
        _ => return Err(TensorIoError::UnsupportedDType(descr)),
    };
    let bad = |e: std::io::Error| TensorIoError::BadNpy(e.to_string());
    use npyz::TypeChar as C;
    let data = match (ts.type_char(), ts.size_field()) {
        (C::Float, 4) => Data::F32(npy.into_vec().map_err(bad)?),
        (C::Float, 8) => Data::F64(npy.into_vec().map_err(bad)?),
        (C::Float, 2) => Data::F16(npy.into_vec::<f16>().map_err(bad)?),
        (C::Int, 1) => Data::I8(npy.into_vec().map_err(bad)?),
        (C::Int, 2) => Data::I16(npy.into_vec().map_err(bad)?),
        (C::Int, 4) => Data::I32(npy.into_vec().map_err(bad)?),
        (C::Int, 8) => Data::I64(npy.into_vec().map_err(bad)?),
        (C::Uint, 1) => Data::U8(npy.into_vec().map_err(bad)?),
        (C::Uint, 2) => Data::U16(npy.into_vec().map_err(bad)?),
        (C::Uint, 4) => Data::U32(npy.into_vec().map_err(bad)?),
        (C::Uint, 8) => Data::U64(npy.into_vec().map_err(bad)?),
        (C::Bool, 1) => Data::Bool(npy.into_vec().map_err(bad)?),
        _ => return Err(TensorIoError::UnsupportedDType(descr)),
    };
    Tensor::new(dims, data).map_err(|e| TensorIoError::BadNpy(e.to_string()))
}

/// Serialises a tensor as a little-endian, C-order `.npy` file.
///
/// bf16 has no NumPy dtype; it is written widened to float32.
pub fn write_npy(t: &Tensor) -> Result<Vec<u8>, TensorIoError> {
    let shape: Vec<u64> = t.dims().iter().map(|&d| d as u64).collect();
    let mut buf = Cursor::new(Vec::new());
    let io = |e: std::io::Error| TensorIoError::BadNpy(e.to_string());
    match t.data() {
        Data::F32(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::F64(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::F16(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::BF16(v) => {
            let w: Vec<f32> = v.iter().map(|x: &bf16| x.to_f32()).collect();
            write_slice(&mut buf, &shape, &w).map_err(io)?
        }
        Data::I8(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::U8(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::I16(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::U16(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::I32(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::U32(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::I64(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::U64(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
        Data::Bool(v) => write_slice(&mut buf, &shape, v).map_err(io)?,
    }
    Ok(buf.into_inner())
}

fn write_slice<T, W>(w: &mut W, shape: &[u64], v: &[T]) -> std::io::Result<()>
where
    T: npyz::Serialize + npyz::AutoSerialize + Copy,
    W: std::io::Write + Seek,
{
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(w)
        .begin_nd()?;
    writer.extend(v.iter().copied())?;
    writer.finish()
}

/// Serialises (name, tensor) pairs as an uncompressed `.npz` archive
/// (readable by [`read_npz`] and NumPy), in the given order.
pub fn write_npz(arrays: &[(String, Tensor)]) -> Result<Vec<u8>, TensorIoError> {
    use std::io::Write;
    let mut zip = npyz::zip::ZipWriter::new(Cursor::new(Vec::new()));
    let opts = npyz::zip::write::FileOptions::default()
        .compression_method(npyz::zip::CompressionMethod::Stored)
        .large_file(true);
    let bad = |e: String| TensorIoError::BadNpz(e);
    for (name, t) in arrays {
        zip.start_file(npyz::npz::file_name_from_array_name(name), opts)
            .map_err(|e| bad(format!("array '{name}': {e}")))?;
        zip.write_all(&write_npy(t)?)
            .map_err(|e| bad(format!("array '{name}': {e}")))?;
    }
    let out = zip.finish().map_err(|e| bad(e.to_string()))?;
    Ok(out.into_inner())
}

#[cfg(test)]
mod tests {
    #[test]
    fn npz_round_trips() {
        let a = Tensor::from_f32(vec![2, 3], vec![0.5, -1.0, 2.0, 3.5, 4.0, -0.25]).unwrap();
        let b = Tensor::from_i64(vec![3], vec![7, -8, 9]).unwrap();
        let bytes = write_npz(&[("net".into(), a.clone()), ("idx".into(), b.clone())]).unwrap();
        let mut back = read_npz(&bytes).unwrap();
        back.sort_by(|x, y| x.0.cmp(&y.0));
        assert_eq!(back, vec![("idx".into(), b), ("net".into(), a)]);
    }

    use super::*;

    #[test]
    fn npy_roundtrip_keeps_dtype_shape_and_data() {
        let cases = vec![
            Tensor::from_f32(vec![2, 3], vec![1.0, -2.0, 3.5, 0.0, 1e-8, 7.0]).unwrap(),
            Tensor::from_i64(vec![3], vec![-1, 0, i64::MAX]).unwrap(),
            Tensor::new(vec![2], Data::Bool(vec![true, false])).unwrap(),
            Tensor::new(vec![], Data::U8(vec![200])).unwrap(),
            Tensor::new(vec![1, 2], Data::F16(vec![f16::from_f32(0.5), f16::MAX])).unwrap(),
        ];
        for t in cases {
            let bytes = write_npy(&t).unwrap();
            assert_eq!(read_npy(&bytes).unwrap(), t);
        }
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        assert!(read_npy(b"").is_err());
        assert!(read_npy(b"\x93NUMPY\x01\x00garbage").is_err());
        assert!(read_npz(b"PK\x03\x04 truncated").is_err());
    }
}
