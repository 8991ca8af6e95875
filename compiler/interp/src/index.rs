//! Index-driven ops: Gather and ScatterElements. Negative indices wrap once;
//! anything still out of range is an error that names the index.

use crate::elementwise::Arith;
use crate::util::{
    bail, elems, for_dtype, int_values, norm_axis, numel, strides, tensor, Elem, OpResult,
};
use gapc_ir::{DType, ScatterReduction, Tensor};

fn indices(t: &Tensor, what: &str) -> OpResult<Vec<i64>> {
    if !matches!(t.dtype(), DType::I64 | DType::I32) {
        bail!("{what} indices must be int32 or int64, got {}", t.dtype());
    }
    int_values(t, what)
}

/// Wraps a negative index and checks it against `extent`.
fn resolve(i: i64, extent: usize, axis: usize, what: &str) -> OpResult<usize> {
    let e = extent as i64;
    let j = if i < 0 { i + e } else { i };
    if j < 0 || j >= e {
        bail!("{what} index {i} is out of range for axis {axis} of extent {extent}");
    }
    Ok(j as usize)
}

pub(crate) fn gather(axis: i64, data: &Tensor, idx: &Tensor) -> OpResult<Tensor> {
    let d = data.dims();
    let a = norm_axis(axis, d.len())?;
    let ind = indices(idx, "Gather")?;
    let resolved = ind
        .iter()
        .map(|&i| resolve(i, d[a], a, "Gather"))
        .collect::<OpResult<Vec<_>>>()?;
    let outer = numel(&d[..a])?;
    let inner = numel(&d[a + 1..])?;
    let mut src = Vec::with_capacity(outer * resolved.len() * inner);
    for o in 0..outer {
        for &r in &resolved {
            let base = (o * d[a] + r) * inner;
            src.extend(base..base + inner);
        }
    }
    let mut dims = d[..a].to_vec();
    dims.extend_from_slice(idx.dims());
    dims.extend_from_slice(&d[a + 1..]);
    tensor(dims, crate::util::take(data, &src, None)?)
}

pub(crate) fn scatter_elements(
    axis: i64,
    reduction: ScatterReduction,
    data: &Tensor,
    idx: &Tensor,
    upd: &Tensor,
) -> OpResult<Tensor> {
    let d = data.dims();
    let a = norm_axis(axis, d.len())?;
    if idx.dims() != upd.dims() || idx.rank() != d.len() {
        bail!("ScatterElements indices {:?} and updates {:?} must have data's rank ({}) and equal shapes", idx.dims(), upd.dims(), d.len());
    }
    if upd.dtype() != data.dtype() {
        bail!(
            "ScatterElements updates are {} but data is {}",
            upd.dtype(),
            data.dtype()
        );
    }
    for (ax, (&i, &e)) in idx.dims().iter().zip(d).enumerate() {
        if ax != a && i > e {
            bail!(
                "ScatterElements indices shape {:?} exceeds data shape {d:?} on axis {ax}",
                idx.dims()
            );
        }
    }
    let ind = indices(idx, "ScatterElements")?;
    let ds = strides(d);
    // target flat index of every update, in index (row-major) order
    let mut targets = Vec::with_capacity(ind.len());
    let id = idx.dims();
    let mut coord = vec![0usize; id.len()];
    for &i in &ind {
        let mut t = 0usize;
        for ax in 0..id.len() {
            let c = if ax == a {
                resolve(i, d[a], a, "ScatterElements")?
            } else {
                coord[ax]
            };
            t += c * ds[ax];
        }
        targets.push(t);
        for ax in (0..id.len()).rev() {
            coord[ax] += 1;
            if coord[ax] < id[ax] {
                break;
            }
            coord[ax] = 0;
        }
    }
    if reduction == ScatterReduction::None {
        return for_dtype!(data.dtype(), T => {
            let mut out = elems::<T>(data)?.to_vec();
            apply(&mut out, &targets, elems::<T>(upd)?, |_, u| u)?;
            tensor(d.to_vec(), T::wrap(out))
        });
    }
    macro_rules! reduce {
        ($T:ty) => {{
            let mut out = elems::<$T>(data)?.to_vec();
            let u = elems::<$T>(upd)?;
            match reduction {
                ScatterReduction::Add => apply(&mut out, &targets, u, <$T as Arith>::add)?,
                ScatterReduction::Mul => apply(&mut out, &targets, u, <$T as Arith>::mul)?,
                ScatterReduction::Max => {
                    apply(&mut out, &targets, u, |x, y| if y > x { y } else { x })?
                }
                _ => apply(&mut out, &targets, u, |x, y| if y < x { y } else { x })?,
            }
            tensor(d.to_vec(), <$T as Elem>::wrap(out))
        }};
    }
    match data.dtype() {
        DType::F32 => reduce!(f32),
        DType::F64 => reduce!(f64),
        DType::F16 => reduce!(half::f16),
        DType::BF16 => reduce!(half::bf16),
        DType::I8 => reduce!(i8),
        DType::U8 => reduce!(u8),
        DType::I16 => reduce!(i16),
        DType::U16 => reduce!(u16),
        DType::I32 => reduce!(i32),
        DType::U32 => reduce!(u32),
        DType::I64 => reduce!(i64),
        DType::U64 => reduce!(u64),
        DType::Bool => bail!("ScatterElements reduction {reduction:?} is not defined on bool"),
    }
}

/// Folds each update into its target, in index order (so duplicates
/// accumulate, and with `none` the last one wins, as onnxruntime does).
fn apply<T: Copy>(
    out: &mut [T],
    targets: &[usize],
    upd: &[T],
    f: impl Fn(T, T) -> T,
) -> OpResult<()> {
    for (&t, &u) in targets.iter().zip(upd) {
        match out.get_mut(t) {
            Some(o) => *o = f(*o, u),
            None => bail!("internal: scatter target {t} out of range"),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(d: &[usize], v: &[f32]) -> Tensor {
        Tensor::from_f32(d.to_vec(), v.to_vec()).unwrap()
    }

    #[test]
    fn gather_negative_and_scalar_and_out_of_range() {
        let data = f(&[3, 2], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let idx = Tensor::from_i64(vec![2], vec![-1, 0]).unwrap();
        let r = gather(0, &data, &idx).unwrap();
        assert_eq!(r.dims(), &[2, 2]);
        assert_eq!(r.as_f32().unwrap(), &[5.0, 6.0, 1.0, 2.0]);
        let s = Tensor::from_i64(vec![], vec![1]).unwrap();
        let r = gather(-1, &data, &s).unwrap();
        assert_eq!(r.dims(), &[3]);
        assert_eq!(r.as_f32().unwrap(), &[2.0, 4.0, 6.0]);
        let bad = Tensor::from_i64(vec![1], vec![3]).unwrap();
        let e = gather(0, &data, &bad).unwrap_err();
        assert!(e.0.contains("index 3"), "{e}");
        let bad = Tensor::from_i64(vec![1], vec![-4]).unwrap();
        assert!(gather(0, &data, &bad).unwrap_err().0.contains("index -4"));
    }

    #[test]
    fn scatter_duplicates_per_reduction() {
        let data = f(&[1, 3], &[1.0, 2.0, 3.0]);
        let idx = Tensor::from_i64(vec![1, 3], vec![1, 1, -1]).unwrap();
        let upd = f(&[1, 3], &[10.0, 20.0, 5.0]);
        let run = |r| {
            scatter_elements(1, r, &data, &idx, &upd)
                .unwrap()
                .as_f32()
                .unwrap()
                .to_vec()
        };
        assert_eq!(run(ScatterReduction::None), vec![1.0, 20.0, 5.0]);
        assert_eq!(run(ScatterReduction::Add), vec![1.0, 32.0, 8.0]);
        assert_eq!(run(ScatterReduction::Mul), vec![1.0, 400.0, 15.0]);
        assert_eq!(run(ScatterReduction::Max), vec![1.0, 20.0, 5.0]);
        assert_eq!(run(ScatterReduction::Min), vec![1.0, 2.0, 3.0]);
        let bad = Tensor::from_i64(vec![1, 3], vec![0, 3, 0]).unwrap();
        assert!(
            scatter_elements(1, ScatterReduction::None, &data, &bad, &upd)
                .unwrap_err()
                .0
                .contains("index 3")
        );
    }

    #[test]
    fn scatter_axis0_int64() {
        let data = Tensor::from_i64(vec![2, 2], vec![0, 0, 0, 0]).unwrap();
        let idx = Tensor::from_i64(vec![1, 2], vec![1, 0]).unwrap();
        let upd = Tensor::from_i64(vec![1, 2], vec![7, 8]).unwrap();
        let r = scatter_elements(0, ScatterReduction::None, &data, &idx, &upd).unwrap();
        assert_eq!(r.as_i64().unwrap(), &[0, 8, 7, 0]);
    }
}
