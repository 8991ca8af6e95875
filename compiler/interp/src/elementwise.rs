//! Elementwise ops: binary arithmetic and comparison (broadcasting), unary
//! activations, LeakyRelu, Clip and Where.

use crate::broadcast::{binary_map, broadcast_index, broadcast_shape};
use crate::util::{bail, elems, for_dtype, opt, req, tensor, Elem, OpResult};
use gapc_ir::{BinaryOp, DType, Data, Tensor, UnaryOp};
use half::{bf16, f16};

/// Arithmetic with ONNX/onnxruntime semantics per element type: floats are
/// IEEE, integers wrap on overflow and divide truncating toward zero.
pub(crate) trait Arith: Elem + PartialOrd {
    fn add(a: Self, b: Self) -> Self;
    fn sub(a: Self, b: Self) -> Self;
    fn mul(a: Self, b: Self) -> Self;
    fn div(a: Self, b: Self) -> OpResult<Self>;
    /// `a` raised to `b` (given as f64, the exponent may have another type).
    fn pow(a: Self, b: f64) -> Self;
    fn zero() -> Self;
}

macro_rules! impl_arith_float {
    ($($t:ty),*) => {$(
        impl Arith for $t {
            fn add(a: Self, b: Self) -> Self { a + b }
            fn sub(a: Self, b: Self) -> Self { a - b }
            fn mul(a: Self, b: Self) -> Self { a * b }
            fn div(a: Self, b: Self) -> OpResult<Self> { Ok(a / b) }
            fn pow(a: Self, b: f64) -> Self { a.powf(b as $t) }
            fn zero() -> Self { 0.0 }
        }
    )*};
}
impl_arith_float!(f32, f64);

macro_rules! impl_arith_half {
    ($($t:ty),*) => {$(
        // Computed in f32 and rounded once to the storage type.
        impl Arith for $t {
            fn add(a: Self, b: Self) -> Self { <$t>::from_f32(a.to_f32() + b.to_f32()) }
            fn sub(a: Self, b: Self) -> Self { <$t>::from_f32(a.to_f32() - b.to_f32()) }
            fn mul(a: Self, b: Self) -> Self { <$t>::from_f32(a.to_f32() * b.to_f32()) }
            fn div(a: Self, b: Self) -> OpResult<Self> { Ok(<$t>::from_f32(a.to_f32() / b.to_f32())) }
            fn pow(a: Self, b: f64) -> Self { <$t>::from_f32(a.to_f32().powf(b as f32)) }
            fn zero() -> Self { <$t>::ZERO }
        }
    )*};
}
impl_arith_half!(f16, bf16);

macro_rules! impl_arith_int {
    ($($t:ty),*) => {$(
        impl Arith for $t {
            fn add(a: Self, b: Self) -> Self { a.wrapping_add(b) }
            fn sub(a: Self, b: Self) -> Self { a.wrapping_sub(b) }
            fn mul(a: Self, b: Self) -> Self { a.wrapping_mul(b) }
            fn div(a: Self, b: Self) -> OpResult<Self> {
                if b == 0 {
                    bail!("integer division by zero");
                }
                // Rust's `/` truncates toward zero like C++ (onnxruntime).
                Ok(a.wrapping_div(b))
            }
            // onnxruntime computes integer Pow as static_cast<T>(std::pow(double, double)).
            fn pow(a: Self, b: f64) -> Self { (a as f64).powf(b) as $t }
            fn zero() -> Self { 0 }
        }
    )*};
}
impl_arith_int!(i8, u8, i16, u16, i32, u32, i64, u64);

pub(crate) fn binary(op: BinaryOp, a: &Tensor, b: &Tensor) -> OpResult<Tensor> {
    if op == BinaryOp::Pow {
        return pow(a, b);
    }
    if a.dtype() != b.dtype() {
        bail!("operand types differ: {} and {}", a.dtype(), b.dtype());
    }
    if op == BinaryOp::Equal {
        return for_dtype!(a.dtype(), T => {
            let (d, v) = binary_map(elems::<T>(a)?, a.dims(), elems::<T>(b)?, b.dims(), |x, y| x == y)?;
            tensor(d, Data::Bool(v))
        });
    }
    macro_rules! arith {
        ($T:ty) => {{
            let (x, y) = (elems::<$T>(a)?, elems::<$T>(b)?);
            let (d, v): (Vec<usize>, Vec<$T>) = match op {
                BinaryOp::Add => binary_map(x, a.dims(), y, b.dims(), <$T as Arith>::add)?,
                BinaryOp::Sub => binary_map(x, a.dims(), y, b.dims(), <$T as Arith>::sub)?,
                BinaryOp::Mul => binary_map(x, a.dims(), y, b.dims(), <$T as Arith>::mul)?,
                _ => {
                    let (d, v) = binary_map(x, a.dims(), y, b.dims(), <$T as Arith>::div)?;
                    (d, v.into_iter().collect::<OpResult<Vec<$T>>>()?)
                }
            };
            tensor(d, <$T as Elem>::wrap(v))
        }};
    }
    dispatch_numeric(a.dtype(), op_name(op), |dt| match dt {
        DType::F32 => arith!(f32),
        DType::F64 => arith!(f64),
        DType::F16 => arith!(f16),
        DType::BF16 => arith!(bf16),
        DType::I8 => arith!(i8),
        DType::U8 => arith!(u8),
        DType::I16 => arith!(i16),
        DType::U16 => arith!(u16),
        DType::I32 => arith!(i32),
        DType::U32 => arith!(u32),
        DType::I64 => arith!(i64),
        DType::U64 => arith!(u64),
        DType::Bool => unreachable_bool(),
    })
}

fn op_name(op: BinaryOp) -> &'static str {
    match op {
        BinaryOp::Add => "Add",
        BinaryOp::Sub => "Sub",
        BinaryOp::Mul => "Mul",
        BinaryOp::Div => "Div",
        BinaryOp::Pow => "Pow",
        BinaryOp::Equal => "Equal",
    }
}

fn unreachable_bool<T>() -> OpResult<T> {
    bail!("internal: bool reached a numeric kernel")
}

/// Rejects bool, then runs `f` on a numeric dtype.
fn dispatch_numeric(
    dt: DType,
    what: &str,
    f: impl FnOnce(DType) -> OpResult<Tensor>,
) -> OpResult<Tensor> {
    if dt == DType::Bool {
        bail!("{what} is not defined on bool");
    }
    f(dt)
}

fn pow(a: &Tensor, b: &Tensor) -> OpResult<Tensor> {
    let e = b.data().to_f64_vec();
    macro_rules! p {
        ($T:ty) => {{
            let (d, v) = binary_map(elems::<$T>(a)?, a.dims(), &e, b.dims(), |x, y| {
                <$T as Arith>::pow(x, y)
            })?;
            tensor(d, <$T as Elem>::wrap(v))
        }};
    }
    // f32 ** f32 stays in f32 so it matches onnxruntime's powf.
    if let (Some(x), Some(y)) = (a.as_f32(), b.as_f32()) {
        let (d, v) = binary_map(x, a.dims(), y, b.dims(), f32::powf)?;
        return tensor(d, Data::F32(v));
    }
    dispatch_numeric(a.dtype(), "Pow", |dt| match dt {
        DType::F32 => p!(f32),
        DType::F64 => p!(f64),
        DType::F16 => p!(f16),
        DType::BF16 => p!(bf16),
        DType::I8 => p!(i8),
        DType::U8 => p!(u8),
        DType::I16 => p!(i16),
        DType::U16 => p!(u16),
        DType::I32 => p!(i32),
        DType::U32 => p!(u32),
        DType::I64 => p!(i64),
        DType::U64 => p!(u64),
        DType::Bool => unreachable_bool(),
    })
}

/// Applies a float function: f32 natively, f64 natively, f16/bf16 through f32.
fn float_map(
    x: &Tensor,
    what: &str,
    f32f: impl Fn(f32) -> f32,
    f64f: impl Fn(f64) -> f64,
) -> OpResult<Tensor> {
    let d = match x.data() {
        Data::F32(v) => Data::F32(v.iter().map(|&a| f32f(a)).collect()),
        Data::F64(v) => Data::F64(v.iter().map(|&a| f64f(a)).collect()),
        Data::F16(v) => Data::F16(v.iter().map(|a| f16::from_f32(f32f(a.to_f32()))).collect()),
        Data::BF16(v) => Data::BF16(v.iter().map(|a| bf16::from_f32(f32f(a.to_f32()))).collect()),
        _ => bail!("{what} needs a float input, got {}", x.dtype()),
    };
    tensor(x.dims().to_vec(), d)
}

fn sigmoid32(x: f32) -> f32 {
    // Stable for large |x|: never exponentiates a large positive number.
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

fn sigmoid64(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

pub(crate) fn unary(op: UnaryOp, x: &Tensor) -> OpResult<Tensor> {
    match op {
        UnaryOp::Not => match x.data() {
            Data::Bool(v) => tensor(
                x.dims().to_vec(),
                Data::Bool(v.iter().map(|b| !b).collect()),
            ),
            _ => bail!("Not needs a bool input, got {}", x.dtype()),
        },
        UnaryOp::Relu => {
            if x.dtype().is_int() {
                return relu_int(x);
            }
            float_map(
                x,
                "Relu",
                |a| if a > 0.0 { a } else { 0.0 },
                |a| if a > 0.0 { a } else { 0.0 },
            )
        }
        UnaryOp::Sigmoid => float_map(x, "Sigmoid", sigmoid32, sigmoid64),
        UnaryOp::Tanh => float_map(x, "Tanh", f32::tanh, f64::tanh),
        UnaryOp::Exp => float_map(x, "Exp", f32::exp, f64::exp),
        UnaryOp::Sqrt => float_map(x, "Sqrt", f32::sqrt, f64::sqrt),
    }
}

fn relu_int(x: &Tensor) -> OpResult<Tensor> {
    macro_rules! r {
        ($T:ty) => {{
            let v: Vec<$T> = elems::<$T>(x)?
                .iter()
                .map(|&a| if a > 0 { a } else { 0 })
                .collect();
            tensor(x.dims().to_vec(), <$T as Elem>::wrap(v))
        }};
    }
    match x.dtype() {
        DType::I8 => r!(i8),
        DType::I16 => r!(i16),
        DType::I32 => r!(i32),
        DType::I64 => r!(i64),
        // unsigned values are never negative
        _ => Ok(x.clone()),
    }
}

pub(crate) fn leaky_relu(alpha: f32, x: &Tensor) -> OpResult<Tensor> {
    let a64 = alpha as f64;
    float_map(
        x,
        "LeakyRelu",
        |v| if v >= 0.0 { v } else { v * alpha },
        |v| if v >= 0.0 { v } else { v * a64 },
    )
}

/// HardSigmoid: `max(0, min(1, alpha·x + beta))`, evaluated in the input's
/// float type (f32 for f32: one multiply, one add, no contraction).
pub(crate) fn hard_sigmoid(alpha: f32, beta: f32, x: &Tensor) -> OpResult<Tensor> {
    let (a64, b64) = (alpha as f64, beta as f64);
    float_map(
        x,
        "HardSigmoid",
        |v| (alpha * v + beta).clamp(0.0, 1.0),
        |v| (a64 * v + b64).clamp(0.0, 1.0),
    )
}

/// HardSwish (opset 14): `x·max(0, min(1, x/6 + 1/2))`. NaN stays NaN.
pub(crate) fn hard_swish(x: &Tensor) -> OpResult<Tensor> {
    let g32 = |v: f32| v * (v * (1.0f32 / 6.0) + 0.5).clamp(0.0, 1.0);
    let g64 = |v: f64| v * (v * (1.0 / 6.0) + 0.5).clamp(0.0, 1.0);
    float_map(x, "HardSwish", g32, g64)
}

/// Clip: `min(max(x, lo), hi)` with absent bounds meaning unbounded.
// (instantiated for bool too, where the comparisons are what they look like)
#[allow(clippy::bool_comparison)]
pub(crate) fn clip(inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let x = req(inputs, 0, "input")?;
    let bound = |i: usize, what: &str| -> OpResult<Option<&Tensor>> {
        match opt(inputs, i) {
            // an empty tensor is how some exporters spell "absent"
            Some(t) if t.is_empty() => Ok(None),
            Some(t) if t.len() == 1 => {
                if t.dtype() != x.dtype() {
                    bail!(
                        "Clip {what} has type {} but input is {}",
                        t.dtype(),
                        x.dtype()
                    );
                }
                Ok(Some(t))
            }
            Some(t) => bail!("Clip {what} must be a scalar, got shape {:?}", t.dims()),
            None => Ok(None),
        }
    };
    let (lo, hi) = (bound(1, "min")?, bound(2, "max")?);
    for_dtype!(x.dtype(), T => {
        let v = elems::<T>(x)?;
        let lo: Option<T> = match lo { Some(t) => elems::<T>(t)?.first().copied(), None => None };
        let hi: Option<T> = match hi { Some(t) => elems::<T>(t)?.first().copied(), None => None };
        let out: Vec<T> = v
            .iter()
            .map(|&a| {
                let mut a = a;
                if let Some(l) = lo {
                    if a < l {
                        a = l;
                    }
                }
                if let Some(h) = hi {
                    if a > h {
                        a = h;
                    }
                }
                a
            })
            .collect();
        tensor(x.dims().to_vec(), T::wrap(out))
    })
}

/// Where(cond, x, y) with three-way broadcasting.
pub(crate) fn where_(c: &Tensor, x: &Tensor, y: &Tensor) -> OpResult<Tensor> {
    let cond = match c.data() {
        Data::Bool(v) => v,
        _ => bail!("Where condition must be bool, got {}", c.dtype()),
    };
    if x.dtype() != y.dtype() {
        bail!(
            "Where branches differ in type: {} and {}",
            x.dtype(),
            y.dtype()
        );
    }
    let out = broadcast_shape(&[c.dims(), x.dims(), y.dims()])?;
    let ic = broadcast_index(c.dims(), &out)?;
    let ix = broadcast_index(x.dims(), &out)?;
    let iy = broadcast_index(y.dims(), &out)?;
    for_dtype!(x.dtype(), T => {
        let (xv, yv) = (elems::<T>(x)?, elems::<T>(y)?);
        let mut res = Vec::with_capacity(ic.len());
        for k in 0..ic.len() {
            let pick = match (cond.get(ic[k]), xv.get(ix[k]), yv.get(iy[k])) {
                (Some(&c), Some(&a), Some(&b)) => if c { a } else { b },
                _ => bail!("internal: Where index out of range"),
            };
            res.push(pick);
        }
        tensor(out, T::wrap(res))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(d: &[usize], v: &[f32]) -> Tensor {
        Tensor::from_f32(d.to_vec(), v.to_vec()).unwrap()
    }

    #[test]
    fn int_division_truncates_toward_zero() {
        let a = Tensor::from_i64(vec![4], vec![7, -7, 7, -7]).unwrap();
        let b = Tensor::from_i64(vec![4], vec![2, 2, -2, -2]).unwrap();
        let r = binary(BinaryOp::Div, &a, &b).unwrap();
        assert_eq!(r.as_i64().unwrap(), &[3, -3, -3, 3]);
        let z = Tensor::from_i64(vec![1], vec![0]).unwrap();
        assert!(binary(BinaryOp::Div, &a, &z)
            .unwrap_err()
            .0
            .contains("division by zero"));
    }

    #[test]
    fn add_broadcasts_and_equal_gives_bool() {
        let r = binary(
            BinaryOp::Add,
            &f(&[2, 1], &[1.0, 2.0]),
            &f(&[3], &[10.0, 20.0, 30.0]),
        )
        .unwrap();
        assert_eq!(r.dims(), &[2, 3]);
        assert_eq!(r.as_f32().unwrap(), &[11.0, 21.0, 31.0, 12.0, 22.0, 32.0]);
        let e = binary(BinaryOp::Equal, &f(&[3], &[1.0, 2.0, 3.0]), &f(&[], &[2.0])).unwrap();
        assert_eq!(e.data(), &Data::Bool(vec![false, true, false]));
        assert!(binary(BinaryOp::Add, &f(&[1], &[1.0]), &Tensor::vec_i64(vec![1])).is_err());
    }

    #[test]
    fn pow_with_int_exponent_and_int_base() {
        let r = binary(
            BinaryOp::Pow,
            &f(&[2], &[2.0, 3.0]),
            &Tensor::vec_i64(vec![3]),
        )
        .unwrap();
        assert_eq!(r.as_f32().unwrap(), &[8.0, 27.0]);
        let r = binary(
            BinaryOp::Pow,
            &Tensor::vec_i64(vec![2, 3]),
            &Tensor::vec_i64(vec![-1]),
        )
        .unwrap();
        assert_eq!(r.as_i64().unwrap(), &[0, 0]);
    }

    #[test]
    fn sigmoid_is_stable_and_clip_bounds_optional() {
        let s = unary(UnaryOp::Sigmoid, &f(&[3], &[-100.0, 0.0, 100.0])).unwrap();
        assert_eq!(s.as_f32().unwrap(), &[sigmoid32(-100.0), 0.5, 1.0]);
        assert!(s.as_f32().unwrap()[0] > 0.0);
        let x = f(&[3], &[-2.0, 0.5, 9.0]);
        let hi = Tensor::scalar_f32(6.0);
        let r = clip(&[Some(&x), None, Some(&hi)]).unwrap();
        assert_eq!(r.as_f32().unwrap(), &[-2.0, 0.5, 6.0]);
        let r = clip(&[Some(&x)]).unwrap();
        assert_eq!(r.as_f32().unwrap(), x.as_f32().unwrap());
    }

    #[test]
    fn where_broadcasts_three_ways() {
        let c = Tensor::new(vec![2, 1], Data::Bool(vec![true, false])).unwrap();
        let x = Tensor::from_i64(vec![2], vec![1, 2]).unwrap();
        let y = Tensor::from_i64(vec![], vec![9]).unwrap();
        let r = where_(&c, &x, &y).unwrap();
        assert_eq!(r.dims(), &[2, 2]);
        assert_eq!(r.as_i64().unwrap(), &[1, 2, 9, 9]);
    }

    #[test]
    fn leaky_relu_scales_negatives() {
        let r = leaky_relu(0.1, &f(&[2], &[-2.0, 3.0])).unwrap();
        assert_eq!(r.as_f32().unwrap(), &[-0.2, 3.0]);
    }
}
