//! ReduceSum / ReduceMean / ReduceMax over an axes input, with keepdims and
//! noop_with_empty_axes. Float sums accumulate in f64 (then round once);
//! integer sums wrap in their own type.

use crate::broadcast::walk;
use crate::cast::cast;
use crate::elementwise::Arith;
use crate::util::{bail, elems, int_values, norm_axis, numel, opt, req, strides, tensor, OpResult};
use gapc_ir::{DType, Data, ReduceAttrs, ReduceOp, Tensor};

pub(crate) fn reduce(r: &ReduceAttrs, inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let x = req(inputs, 0, "data")?;
    let rank = x.rank();
    let axes_in = match opt(inputs, 1) {
        Some(a) => int_values(a, "axes")?,
        None => vec![],
    };
    if axes_in.is_empty() && r.noop_with_empty_axes {
        return Ok(x.clone());
    }
    let mut reduced = vec![axes_in.is_empty(); rank];
    for &a in &axes_in {
        reduced[norm_axis(a, rank)?] = true;
    }
    let d = x.dims();
    let kept: Vec<usize> = d
        .iter()
        .zip(&reduced)
        .map(|(&e, &red)| if red { 1 } else { e })
        .collect();
    let count: usize = d
        .iter()
        .zip(&reduced)
        .filter(|(_, &red)| red)
        .map(|(&e, _)| e)
        .product();
    let n_out = numel(&kept)?;
    // for each input element (row-major), its output slot
    let ks = strides(&kept);
    let walk_st: Vec<usize> = ks
        .iter()
        .zip(&reduced)
        .map(|(&s, &red)| if red { 0 } else { s })
        .collect();
    let mut slot = Vec::with_capacity(x.len());
    walk(d, &walk_st, |i| slot.push(i));
    let out_dims: Vec<usize> = if r.keepdims {
        kept.clone()
    } else {
        d.iter()
            .zip(&reduced)
            .filter(|(_, &red)| !red)
            .map(|(&e, _)| e)
            .collect()
    };
    let data = match x.dtype() {
        DType::F32 | DType::F64 | DType::F16 | DType::BF16 => {
            let v = x.data().to_f64_vec();
            let mut acc: Vec<Option<f64>> = vec![None; n_out];
            for (&s, &e) in slot.iter().zip(&v) {
                if let Some(a) = acc.get_mut(s) {
                    *a = Some(match (*a, r.op) {
                        (None, _) => e,
                        (Some(p), ReduceOp::Max) => {
                            if e > p || e.is_nan() {
                                e
                            } else {
                                p
                            }
                        }
                        (Some(p), _) => p + e,
                    });
                }
            }
            let res: Vec<f64> = acc
                .into_iter()
                .map(|a| match (a, r.op) {
                    (Some(s), ReduceOp::Mean) => s / count as f64,
                    (Some(s), _) => s,
                    (None, ReduceOp::Sum) => 0.0,
                    (None, ReduceOp::Mean) => f64::NAN,
                    (None, ReduceOp::Max) => f64::NEG_INFINITY,
                })
                .collect();
            let t = tensor(out_dims.clone(), Data::F64(res))?;
            return cast(&t, x.dtype());
        }
        DType::I8 => int_reduce::<i8>(r.op, x, &slot, n_out, count)?,
        DType::U8 => int_reduce::<u8>(r.op, x, &slot, n_out, count)?,
        DType::I16 => int_reduce::<i16>(r.op, x, &slot, n_out, count)?,
        DType::U16 => int_reduce::<u16>(r.op, x, &slot, n_out, count)?,
        DType::I32 => int_reduce::<i32>(r.op, x, &slot, n_out, count)?,
        DType::U32 => int_reduce::<u32>(r.op, x, &slot, n_out, count)?,
        DType::I64 => int_reduce::<i64>(r.op, x, &slot, n_out, count)?,
        DType::U64 => int_reduce::<u64>(r.op, x, &slot, n_out, count)?,
        DType::Bool => bail!("reductions are not defined on bool"),
    };
    tensor(out_dims, data)
}

fn int_reduce<T: Arith + TryFrom<usize>>(
    op: ReduceOp,
    x: &Tensor,
    slot: &[usize],
    n: usize,
    count: usize,
) -> OpResult<Data> {
    let v = elems::<T>(x)?;
    let mut acc: Vec<Option<T>> = vec![None; n];
    for (&s, &e) in slot.iter().zip(v) {
        if let Some(a) = acc.get_mut(s) {
            *a = Some(match (*a, op) {
                (None, _) => e,
                (Some(p), ReduceOp::Max) => {
                    if e > p {
                        e
                    } else {
                        p
                    }
                }
                (Some(p), _) => T::add(p, e),
            });
        }
    }
    let mut out = Vec::with_capacity(n);
    for a in acc {
        out.push(match (a, op) {
            (Some(s), ReduceOp::Mean) => match T::try_from(count) {
                Ok(c) => T::div(s, c)?,
                Err(_) => bail!("ReduceMean count {count} does not fit the element type"),
            },
            (Some(s), _) => s,
            (None, ReduceOp::Max) => bail!("ReduceMax over an empty axis has no value"),
            (None, _) => T::zero(),
        });
    }
    Ok(T::wrap(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn attrs(op: ReduceOp, keepdims: bool, noop: bool) -> ReduceAttrs {
        ReduceAttrs {
            op,
            keepdims,
            noop_with_empty_axes: noop,
        }
    }

    #[test]
    fn reduce_axes_keepdims_and_empty() {
        let x = Tensor::from_f32(vec![2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        let ax = Tensor::vec_i64(vec![-1]);
        let r = reduce(&attrs(ReduceOp::Sum, true, false), &[Some(&x), Some(&ax)]).unwrap();
        assert_eq!(r.dims(), &[2, 1]);
        assert_eq!(r.as_f32().unwrap(), &[6.0, 15.0]);
        let r = reduce(
            &attrs(ReduceOp::Mean, false, false),
            &[Some(&x), Some(&Tensor::vec_i64(vec![0]))],
        )
        .unwrap();
        assert_eq!(r.dims(), &[3]);
        assert_eq!(r.as_f32().unwrap(), &[2.5, 3.5, 4.5]);
        let r = reduce(&attrs(ReduceOp::Max, false, false), &[Some(&x)]).unwrap();
        assert_eq!(r.dims(), &[] as &[usize]);
        assert_eq!(r.as_f32().unwrap(), &[6.0]);
        let empty = Tensor::vec_i64(vec![]);
        let r = reduce(&attrs(ReduceOp::Sum, true, true), &[Some(&x), Some(&empty)]).unwrap();
        assert_eq!(r, x);
    }

    #[test]
    fn int_sum_and_max() {
        let x = Tensor::from_i64(vec![2, 2], vec![1, -5, 3, 4]).unwrap();
        let r = reduce(
            &attrs(ReduceOp::Sum, false, false),
            &[Some(&x), Some(&Tensor::vec_i64(vec![1]))],
        )
        .unwrap();
        assert_eq!(r.as_i64().unwrap(), &[-4, 7]);
        let r = reduce(
            &attrs(ReduceOp::Max, true, false),
            &[Some(&x), Some(&Tensor::vec_i64(vec![0]))],
        )
        .unwrap();
        assert_eq!(r.as_i64().unwrap(), &[3, 4]);
    }
}
