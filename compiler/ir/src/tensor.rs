use crate::{DType, Shape, TensorType};
use half::{bf16, f16};

/// Element storage of a [`Tensor`], one variant per [`DType`].
#[derive(Clone, Debug, PartialEq)]
pub enum Data {
    F32(Vec<f32>),
    F64(Vec<f64>),
    F16(Vec<f16>),
    BF16(Vec<bf16>),
    I8(Vec<i8>),
    U8(Vec<u8>),
    I16(Vec<i16>),
    U16(Vec<u16>),
    I32(Vec<i32>),
    U32(Vec<u32>),
    I64(Vec<i64>),
    U64(Vec<u64>),
    Bool(Vec<bool>),
}

impl Data {
    pub fn dtype(&self) -> DType {
        match self {
            Data::F32(_) => DType::F32,
            Data::F64(_) => DType::F64,
            Data::F16(_) => DType::F16,
            Data::BF16(_) => DType::BF16,
            Data::I8(_) => DType::I8,
            Data::U8(_) => DType::U8,
            Data::I16(_) => DType::I16,
            Data::U16(_) => DType::U16,
            Data::I32(_) => DType::I32,
            Data::U32(_) => DType::U32,
            Data::I64(_) => DType::I64,
            Data::U64(_) => DType::U64,
            Data::Bool(_) => DType::Bool,
        }
    }

    pub fn len(&self) -> usize {
        match self {
            Data::F32(v) => v.len(),
            Data::F64(v) => v.len(),
            Data::F16(v) => v.len(),
            Data::BF16(v) => v.len(),
            Data::I8(v) => v.len(),
            Data::U8(v) => v.len(),
            Data::I16(v) => v.len(),
            Data::U16(v) => v.len(),
            Data::I32(v) => v.len(),
            Data::U32(v) => v.len(),
            Data::I64(v) => v.len(),
            Data::U64(v) => v.len(),
            Data::Bool(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every element widened to f64 (exact for all but the widest ints).
    pub fn to_f64_vec(&self) -> Vec<f64> {
        match self {
            Data::F32(v) => v.iter().map(|&x| x as f64).collect(),
            Data::F64(v) => v.clone(),
            Data::F16(v) => v.iter().map(|x| x.to_f64()).collect(),
            Data::BF16(v) => v.iter().map(|x| x.to_f64()).collect(),
            Data::I8(v) => v.iter().map(|&x| x as f64).collect(),
            Data::U8(v) => v.iter().map(|&x| x as f64).collect(),
            Data::I16(v) => v.iter().map(|&x| x as f64).collect(),
            Data::U16(v) => v.iter().map(|&x| x as f64).collect(),
            Data::I32(v) => v.iter().map(|&x| x as f64).collect(),
            Data::U32(v) => v.iter().map(|&x| x as f64).collect(),
            Data::I64(v) => v.iter().map(|&x| x as f64).collect(),
            Data::U64(v) => v.iter().map(|&x| x as f64).collect(),
            Data::Bool(v) => v.iter().map(|&x| x as u8 as f64).collect(),
        }
    }

    /// Every element as i64, if the type is integral or bool (floats are
    /// rejected rather than silently truncated).
    pub fn to_i64_vec(&self) -> Option<Vec<i64>> {
        Some(match self {
            Data::I8(v) => v.iter().map(|&x| x as i64).collect(),
            Data::U8(v) => v.iter().map(|&x| x as i64).collect(),
            Data::I16(v) => v.iter().map(|&x| x as i64).collect(),
            Data::U16(v) => v.iter().map(|&x| x as i64).collect(),
            Data::I32(v) => v.iter().map(|&x| x as i64).collect(),
            Data::U32(v) => v.iter().map(|&x| x as i64).collect(),
            Data::I64(v) => v.clone(),
            Data::U64(v) => v.iter().map(|&x| x as i64).collect(),
            Data::Bool(v) => v.iter().map(|&x| x as i64).collect(),
            _ => return None,
        })
    }

    /// Elements `range` as a new buffer of the same type (`None` if out of
    /// bounds).
    pub fn slice(&self, range: std::ops::Range<usize>) -> Option<Data> {
        macro_rules! cut {
            ($($v:ident),*) => {
                match self {
                    $(Data::$v(v) => Data::$v(v.get(range)?.to_vec()),)*
                }
            };
        }
        Some(cut!(
            F32, F64, F16, BF16, I8, U8, I16, U16, I32, U32, I64, U64, Bool
        ))
    }

    /// The elements as little-endian bytes in their own type (bool as one
    /// byte 0/1): what a device buffer of this type holds.
    pub fn to_le_bytes(&self) -> Vec<u8> {
        macro_rules! le {
            ($($v:ident),*) => {
                match self {
                    Data::Bool(v) => v.iter().map(|&b| u8::from(b)).collect(),
                    $(Data::$v(v) => v.iter().flat_map(|e| e.to_le_bytes()).collect(),)*
                }
            };
        }
        le!(F32, F64, F16, BF16, I8, U8, I16, U16, I32, U32, I64, U64)
    }

    /// A zero-filled buffer of `len` elements of `dtype`.
    pub fn zeros(dtype: DType, len: usize) -> Data {
        match dtype {
            DType::F32 => Data::F32(vec![0.0; len]),
            DType::F64 => Data::F64(vec![0.0; len]),
            DType::F16 => Data::F16(vec![f16::ZERO; len]),
            DType::BF16 => Data::BF16(vec![bf16::ZERO; len]),
            DType::I8 => Data::I8(vec![0; len]),
            DType::U8 => Data::U8(vec![0; len]),
            DType::I16 => Data::I16(vec![0; len]),
            DType::U16 => Data::U16(vec![0; len]),
            DType::I32 => Data::I32(vec![0; len]),
            DType::U32 => Data::U32(vec![0; len]),
            DType::I64 => Data::I64(vec![0; len]),
            DType::U64 => Data::U64(vec![0; len]),
            DType::Bool => Data::Bool(vec![false; len]),
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum TensorError {
    #[error("tensor of shape {dims:?} needs {expected} elements but has {actual}")]
    LengthMismatch {
        dims: Vec<usize>,
        expected: usize,
        actual: usize,
    },
    #[error("tensor shape {dims:?} has more elements than memory can address")]
    TooLarge { dims: Vec<usize> },
}

/// A dense, row-major tensor with a static shape.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    dims: Vec<usize>,
    data: Data,
}

impl Tensor {
    /// Builds a tensor, checking that `data` holds exactly `prod(dims)` elements.
    pub fn new(dims: Vec<usize>, data: Data) -> Result<Tensor, TensorError> {
        let expected =
            checked_numel(&dims).ok_or_else(|| TensorError::TooLarge { dims: dims.clone() })?;
        if expected != data.len() {
            return Err(TensorError::LengthMismatch {
                dims,
                expected,
                actual: data.len(),
            });
        }
        Ok(Tensor { dims, data })
    }

    pub fn scalar_f32(x: f32) -> Tensor {
        Tensor {
            dims: vec![],
            data: Data::F32(vec![x]),
        }
    }

    pub fn from_f32(dims: Vec<usize>, v: Vec<f32>) -> Result<Tensor, TensorError> {
        Tensor::new(dims, Data::F32(v))
    }

    pub fn from_i64(dims: Vec<usize>, v: Vec<i64>) -> Result<Tensor, TensorError> {
        Tensor::new(dims, Data::I64(v))
    }

    /// A 1-D int64 tensor, the form ONNX uses for shapes, axes and pads.
    pub fn vec_i64(v: Vec<i64>) -> Tensor {
        Tensor {
            dims: vec![v.len()],
            data: Data::I64(v),
        }
    }

    pub fn zeros(dtype: DType, dims: Vec<usize>) -> Result<Tensor, TensorError> {
        let n = checked_numel(&dims).ok_or_else(|| TensorError::TooLarge { dims: dims.clone() })?;
        Ok(Tensor {
            dims,
            data: Data::zeros(dtype, n),
        })
    }

    pub fn dims(&self) -> &[usize] {
        &self.dims
    }

    pub fn rank(&self) -> usize {
        self.dims.len()
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    pub fn dtype(&self) -> DType {
        self.data.dtype()
    }

    pub fn data(&self) -> &Data {
        &self.data
    }

    pub fn data_mut(&mut self) -> &mut Data {
        &mut self.data
    }

    pub fn into_data(self) -> Data {
        self.data
    }

    pub fn ty(&self) -> TensorType {
        TensorType::new(self.dtype(), Shape::known(&self.dims))
    }

    pub fn as_f32(&self) -> Option<&[f32]> {
        match &self.data {
            Data::F32(v) => Some(v),
            _ => None,
        }
    }

    pub fn as_i64(&self) -> Option<&[i64]> {
        match &self.data {
            Data::I64(v) => Some(v),
            _ => None,
        }
    }

    /// Same elements, new shape (the element count must agree).
    pub fn reshaped(self, dims: Vec<usize>) -> Result<Tensor, TensorError> {
        Tensor::new(dims, self.data)
    }

    /// The `i`th slice along the first axis (a calibration or test sample
    /// from a stacked `.npz` array), with that axis removed.
    pub fn sample(&self, i: usize) -> Option<Tensor> {
        let (&n, rest) = self.dims.split_first()?;
        if i >= n {
            return None;
        }
        let per = checked_numel(rest)?;
        let data = self.data.slice(i * per..(i + 1) * per)?;
        Some(Tensor {
            dims: rest.to_vec(),
            data,
        })
    }

    /// Bytes of the element storage.
    pub fn size_bytes(&self) -> usize {
        self.len() * self.dtype().size_bytes()
    }
}

/// Product of extents, `None` on overflow.
pub(crate) fn checked_numel(dims: &[usize]) -> Option<usize> {
    dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn new_checks_length() {
        assert!(Tensor::from_f32(vec![2, 3], vec![0.0; 6]).is_ok());
        assert_eq!(
            Tensor::from_f32(vec![2, 3], vec![0.0; 5]),
            Err(TensorError::LengthMismatch {
                dims: vec![2, 3],
                expected: 6,
                actual: 5
            })
        );
        assert!(matches!(
            Tensor::zeros(DType::F32, vec![usize::MAX, 2]),
            Err(TensorError::TooLarge { .. })
        ));
    }

    #[test]
    fn sample_takes_one_slice_of_the_first_axis() {
        let t = Tensor::from_i64(vec![3, 2], vec![0, 1, 2, 3, 4, 5]).unwrap();
        assert_eq!(
            t.sample(1),
            Some(Tensor::from_i64(vec![2], vec![2, 3]).unwrap())
        );
        assert_eq!(t.sample(3), None);
        assert_eq!(Tensor::scalar_f32(1.0).sample(0), None);
    }

    #[test]
    fn scalar_has_one_element() {
        let t = Tensor::scalar_f32(2.5);
        assert_eq!(t.rank(), 0);
        assert_eq!(t.len(), 1);
    }
}
