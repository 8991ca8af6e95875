//! Small shared helpers: error construction, input access, axis handling and
//! a per-dtype dispatch macro for ops that only move elements.

use crate::OpError;
use gapc_ir::{DType, Data, Tensor};
use half::{bf16, f16};

/// Returns early with an [`OpError`] built from a format string.
macro_rules! bail {
    ($($arg:tt)*) => { return Err($crate::OpError(format!($($arg)*))) };
}
pub(crate) use bail;

pub(crate) type OpResult<T> = Result<T, OpError>;

/// The `i`th input, which must be present.
pub(crate) fn req<'a>(inputs: &[Option<&'a Tensor>], i: usize, what: &str) -> OpResult<&'a Tensor> {
    match inputs.get(i).copied().flatten() {
        Some(t) => Ok(t),
        None => bail!("missing required input #{i} ({what})"),
    }
}

/// The `i`th input if given.
pub(crate) fn opt<'a>(inputs: &[Option<&'a Tensor>], i: usize) -> Option<&'a Tensor> {
    inputs.get(i).copied().flatten()
}

/// A tensor from dims and data, turning a length mismatch into an OpError.
pub(crate) fn tensor(dims: Vec<usize>, data: Data) -> OpResult<Tensor> {
    Tensor::new(dims, data).map_err(|e| OpError(format!("internal: {e}")))
}

pub(crate) fn f32_data<'a>(t: &'a Tensor, what: &str) -> OpResult<&'a [f32]> {
    match t.as_f32() {
        Some(v) => Ok(v),
        None => bail!("{what} must be f32, got {}", t.dtype()),
    }
}

/// Integer contents of an axes/pads/shape-like input.
pub(crate) fn int_values(t: &Tensor, what: &str) -> OpResult<Vec<i64>> {
    match t.data().to_i64_vec() {
        Some(v) => Ok(v),
        None => bail!("{what} must be an integer tensor, got {}", t.dtype()),
    }
}

/// Resolves a possibly negative axis against `rank` (ONNX: `-rank..rank`).
pub(crate) fn norm_axis(axis: i64, rank: usize) -> OpResult<usize> {
    let r = rank as i64;
    let a = if axis < 0 { axis + r } else { axis };
    if a < 0 || a >= r {
        bail!("axis {axis} is out of range for rank {rank}");
    }
    Ok(a as usize)
}

/// Product of dims with overflow checking.
pub(crate) fn numel(dims: &[usize]) -> OpResult<usize> {
    match dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d)) {
        Some(n) => Ok(n),
        None => bail!("shape {dims:?} has too many elements"),
    }
}

/// Row-major strides of `dims`.
pub(crate) fn strides(dims: &[usize]) -> Vec<usize> {
    let mut s = vec![1usize; dims.len()];
    for i in (0..dims.len().saturating_sub(1)).rev() {
        s[i] = s[i + 1].saturating_mul(dims[i + 1]);
    }
    s
}

/// An element type that [`Data`] can hold; lets element-moving ops be
/// written once, generically.
pub(crate) trait Elem: Copy + PartialEq + 'static {
    fn slice(d: &Data) -> Option<&[Self]>;
    fn wrap(v: Vec<Self>) -> Data;
}

macro_rules! impl_elem {
    ($($t:ty => $v:ident),* $(,)?) => {$(
        impl Elem for $t {
            fn slice(d: &Data) -> Option<&[Self]> {
                match d { Data::$v(x) => Some(x), _ => None }
            }
            fn wrap(v: Vec<Self>) -> Data { Data::$v(v) }
        }
    )*};
}
impl_elem!(f32 => F32, f64 => F64, f16 => F16, bf16 => BF16, i8 => I8, u8 => U8, i16 => I16,
    u16 => U16, i32 => I32, u32 => U32, i64 => I64, u64 => U64, bool => Bool);

/// Runs `$body` with the type alias `$T` bound to the Rust element type of
/// `$dt`.
macro_rules! for_dtype {
    ($dt:expr, $T:ident => $body:expr) => {
        match $dt {
            gapc_ir::DType::F32 => {
                type $T = f32;
                $body
            }
            gapc_ir::DType::F64 => {
                type $T = f64;
                $body
            }
            gapc_ir::DType::F16 => {
                type $T = half::f16;
                $body
            }
            gapc_ir::DType::BF16 => {
                type $T = half::bf16;
                $body
            }
            gapc_ir::DType::I8 => {
                type $T = i8;
                $body
            }
            gapc_ir::DType::U8 => {
                type $T = u8;
                $body
            }
            gapc_ir::DType::I16 => {
                type $T = i16;
                $body
            }
            gapc_ir::DType::U16 => {
                type $T = u16;
                $body
            }
            gapc_ir::DType::I32 => {
                type $T = i32;
                $body
            }
            gapc_ir::DType::U32 => {
                type $T = u32;
                $body
            }
            gapc_ir::DType::I64 => {
                type $T = i64;
                $body
            }
            gapc_ir::DType::U64 => {
                type $T = u64;
                $body
            }
            gapc_ir::DType::Bool => {
                type $T = bool;
                $body
            }
        }
    };
}
pub(crate) use for_dtype;

/// The typed element slice of `t` (the caller dispatched on its dtype).
pub(crate) fn elems<T: Elem>(t: &Tensor) -> OpResult<&[T]> {
    match T::slice(t.data()) {
        Some(s) => Ok(s),
        None => bail!("internal: element type mismatch ({})", t.dtype()),
    }
}

/// Marker for an index in a gather list that means "use the fill value".
pub(crate) const FILL: usize = usize::MAX;

/// `out[i] = src[idx[i]]` (or `fill` where `idx[i] == FILL`), any dtype.
/// All element-moving ops (transpose, slice, expand, pad, ...) reduce to this.
pub(crate) fn take(src: &Tensor, idx: &[usize], fill: Option<&Tensor>) -> OpResult<Data> {
    for_dtype!(src.dtype(), T => {
        let s = elems::<T>(src)?;
        let f: Option<T> = match fill {
            Some(f) => elems::<T>(f)?.first().copied(),
            None => None,
        };
        let mut out = Vec::with_capacity(idx.len());
        for &i in idx {
            if i == FILL {
                match f {
                    Some(v) => out.push(v),
                    None => bail!("internal: fill element requested without a fill value"),
                }
            } else {
                match s.get(i) {
                    Some(&v) => out.push(v),
                    None => bail!("internal: element index {i} out of range {}", s.len()),
                }
            }
        }
        Ok(T::wrap(out))
    })
}

/// A one-element zero tensor of `dtype` (the default pad value).
pub(crate) fn zero_scalar(dtype: DType) -> Tensor {
    match Tensor::zeros(dtype, vec![]) {
        Ok(t) => t,
        // A rank-0 tensor always has one element; keep the type checker happy.
        Err(_) => Tensor::scalar_f32(0.0),
    }
}
