//! Ops that move elements: Transpose, Concat, Expand, Slice, Pad.
//!
//! Each builds, per output axis, the source offset of every output
//! coordinate (already multiplied by the source stride, `None` = padding);
//! [`compose`] turns those into one flat gather list for [`take`].

use crate::broadcast::broadcast_shape;
use crate::util::{
    bail, elems, for_dtype, int_values, norm_axis, numel, opt, req, strides, take, tensor, Elem,
    OpResult, FILL,
};
use gapc_ir::movement::{pad_amounts, slice_axes};
use gapc_ir::{PadMode, Tensor};

type AxisMap = Vec<Option<usize>>;

/// Row-major outer product of per-axis source offsets.
fn compose(axes: &[AxisMap]) -> OpResult<Vec<usize>> {
    let lens: Vec<usize> = axes.iter().map(Vec::len).collect();
    let mut idx = Vec::with_capacity(numel(&lens)?);
    idx.push(0usize);
    for m in axes {
        let mut next = Vec::with_capacity(idx.len() * m.len());
        for &p in &idx {
            for &o in m {
                next.push(match o {
                    Some(o) if p != FILL => p + o,
                    _ => FILL,
                });
            }
        }
        idx = next;
    }
    Ok(idx)
}

pub(crate) fn transpose(perm: Option<&[usize]>, x: &Tensor) -> OpResult<Tensor> {
    let r = x.rank();
    let perm: Vec<usize> = match perm {
        Some(p) => p.to_vec(),
        None => (0..r).rev().collect(),
    };
    let mut seen = vec![false; r];
    if perm.len() != r
        || !perm
            .iter()
            .all(|&p| p < r && !std::mem::replace(&mut seen[p], true))
    {
        bail!("Transpose perm {perm:?} is not a permutation of 0..{r}");
    }
    let st = strides(x.dims());
    let d = x.dims();
    let maps: Vec<AxisMap> = perm
        .iter()
        .map(|&p| (0..d[p]).map(|j| Some(j * st[p])).collect())
        .collect();
    let dims = perm.iter().map(|&p| d[p]).collect();
    tensor(dims, take(x, &compose(&maps)?, None)?)
}

pub(crate) fn concat(axis: i64, inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let xs: Vec<&Tensor> = inputs.iter().flatten().copied().collect();
    let Some(first) = xs.first() else {
        bail!("Concat needs at least one input");
    };
    let r = first.rank();
    let a = norm_axis(axis, r)?;
    let mut dims = first.dims().to_vec();
    dims[a] = 0;
    for t in &xs {
        if t.dtype() != first.dtype() || t.rank() != r {
            bail!(
                "Concat inputs differ: {} {:?} vs {} {:?}",
                first.dtype(),
                first.dims(),
                t.dtype(),
                t.dims()
            );
        }
        for (i, (&p, &q)) in first.dims().iter().zip(t.dims()).enumerate() {
            if i != a && p != q {
                bail!(
                    "Concat inputs differ off axis {a}: {:?} vs {:?}",
                    first.dims(),
                    t.dims()
                );
            }
        }
        dims[a] += t.dims()[a];
    }
    let outer = numel(&dims[..a])?;
    let inner = numel(&dims[a + 1..])?;
    for_dtype!(first.dtype(), T => {
        let parts = xs.iter().map(|t| Ok((elems::<T>(t)?, t.dims()[a] * inner))).collect::<OpResult<Vec<_>>>()?;
        let mut out: Vec<T> = Vec::with_capacity(numel(&dims)?);
        for o in 0..outer {
            for (v, chunk) in &parts {
                match v.get(o * chunk..(o + 1) * chunk) {
                    Some(s) => out.extend_from_slice(s),
                    None => bail!("internal: Concat chunk out of range"),
                }
            }
        }
        tensor(dims, T::wrap(out))
    })
}

/// Expand: bidirectional broadcast of `x` with the requested shape.
pub(crate) fn expand(x: &Tensor, shape: &Tensor) -> OpResult<Tensor> {
    let spec = int_values(shape, "Expand shape")?;
    if spec.iter().any(|&d| d < 0) {
        bail!("Expand shape {spec:?} has a negative extent");
    }
    let want: Vec<usize> = spec.iter().map(|&d| d as usize).collect();
    let out = broadcast_shape(&[x.dims(), &want])?;
    let idx = crate::broadcast::broadcast_index(x.dims(), &out)?;
    tensor(out, take(x, &idx, None)?)
}

/// Slice with ONNX clamping (negative steps, INT64 extremes as ends).
pub(crate) fn slice(inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let x = req(inputs, 0, "data")?;
    let starts = int_values(req(inputs, 1, "starts")?, "Slice starts")?;
    let ends = int_values(req(inputs, 2, "ends")?, "Slice ends")?;
    let axes = opt(inputs, 3)
        .map(|a| int_values(a, "Slice axes"))
        .transpose()?;
    let steps = opt(inputs, 4)
        .map(|s| int_values(s, "Slice steps"))
        .transpose()?;
    let d = x.dims();
    let st = strides(d);
    let plan = match slice_axes(d, &starts, &ends, axes.as_deref(), steps.as_deref()) {
        Ok(p) => p,
        Err(e) => bail!("{e}"),
    };
    let mut maps = Vec::with_capacity(d.len());
    for (ax, p) in plan.iter().enumerate() {
        let m: AxisMap = (0..p.count as i64)
            .map(|j| Some(((p.start + j * p.step) as usize) * st[ax]))
            .collect();
        maps.push(m);
    }
    let dims = plan.iter().map(|p| p.count).collect();
    tensor(dims, take(x, &compose(&maps)?, None)?)
}

/// Pad (constant / reflect / edge); negative pads crop; optional axes.
pub(crate) fn pad(mode: PadMode, inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let x = req(inputs, 0, "data")?;
    let pads = int_values(req(inputs, 1, "pads")?, "Pad pads")?;
    let r = x.rank();
    let axes = opt(inputs, 3)
        .map(|a| int_values(a, "Pad axes"))
        .transpose()?;
    let (begin, end) = match pad_amounts(r, &pads, axes.as_deref()) {
        Ok(p) => p,
        Err(e) => bail!("{e}"),
    };
    let fill = match opt(inputs, 2) {
        Some(v) if !v.is_empty() => {
            if v.dtype() != x.dtype() {
                bail!(
                    "Pad constant_value is {} but data is {}",
                    v.dtype(),
                    x.dtype()
                );
            }
            v.clone()
        }
        _ => crate::util::zero_scalar(x.dtype()),
    };
    let d = x.dims();
    let st = strides(d);
    let mut maps = Vec::with_capacity(r);
    let mut dims = Vec::with_capacity(r);
    for ax in 0..r {
        let n = d[ax] as i64;
        let out = n + begin[ax] + end[ax];
        if out < 0 {
            bail!("Pad crops axis {ax} of extent {n} by more than its size");
        }
        if n == 0 && out > 0 && mode != PadMode::Constant {
            bail!("Pad {mode:?} cannot pad the empty axis {ax}");
        }
        let m: AxisMap = (0..out)
            .map(|o| {
                let s = o - begin[ax];
                let src = if (0..n).contains(&s) {
                    Some(s)
                } else {
                    match mode {
                        PadMode::Constant => None,
                        PadMode::Edge => Some(s.clamp(0, n - 1)),
                        PadMode::Reflect if n == 1 => Some(0),
                        PadMode::Reflect => {
                            let period = 2 * (n - 1);
                            let m = s.rem_euclid(period);
                            Some(if m >= n { period - m } else { m })
                        }
                    }
                };
                src.map(|s| s as usize * st[ax])
            })
            .collect();
        maps.push(m);
        dims.push(out as usize);
    }
    tensor(dims, take(x, &compose(&maps)?, Some(&fill))?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use gapc_ir::Data;

    fn iota(d: &[usize]) -> Tensor {
        let n = d.iter().product::<usize>() as i64;
        Tensor::from_i64(d.to_vec(), (0..n).collect()).unwrap()
    }

    #[test]
    fn transpose_perm_and_default() {
        let r = transpose(Some(&[1, 0]), &iota(&[2, 3])).unwrap();
        assert_eq!(r.dims(), &[3, 2]);
        assert_eq!(r.as_i64().unwrap(), &[0, 3, 1, 4, 2, 5]);
        let r = transpose(None, &iota(&[1, 2, 3])).unwrap();
        assert_eq!(r.dims(), &[3, 2, 1]);
        assert!(transpose(Some(&[0, 0]), &iota(&[2, 2])).is_err());
    }

    #[test]
    fn concat_negative_axis() {
        let a = iota(&[2, 1]);
        let b = iota(&[2, 2]);
        let r = concat(-1, &[Some(&a), Some(&b)]).unwrap();
        assert_eq!(r.dims(), &[2, 3]);
        assert_eq!(r.as_i64().unwrap(), &[0, 0, 1, 1, 2, 3]);
        assert!(concat(0, &[Some(&a), Some(&b)]).is_err());
    }

    #[test]
    fn slice_negative_steps_clamping_and_extremes() {
        let x = iota(&[5]);
        let s = |st: i64, en: i64, step: i64| {
            let r = slice(&[
                Some(&x),
                Some(&Tensor::vec_i64(vec![st])),
                Some(&Tensor::vec_i64(vec![en])),
                None,
                Some(&Tensor::vec_i64(vec![step])),
            ])
            .unwrap();
            r.as_i64().unwrap().to_vec()
        };
        assert_eq!(s(-1, i64::MIN, -1), vec![4, 3, 2, 1, 0]);
        assert_eq!(s(10, -10, -2), vec![4, 2, 0]);
        assert_eq!(s(1, i64::MAX, 1), vec![1, 2, 3, 4]);
        assert_eq!(s(-100, 2, 1), vec![0, 1]);
        assert_eq!(s(3, 1, 1), Vec::<i64>::new());
        // 2-D with axes
        let m = iota(&[3, 4]);
        let r = slice(&[
            Some(&m),
            Some(&Tensor::vec_i64(vec![1])),
            Some(&Tensor::vec_i64(vec![-1])),
            Some(&Tensor::vec_i64(vec![-1])),
            None,
        ])
        .unwrap();
        assert_eq!(r.dims(), &[3, 2]);
        assert_eq!(r.as_i64().unwrap(), &[1, 2, 5, 6, 9, 10]);
        let zero = Tensor::vec_i64(vec![0]);
        assert!(slice(&[Some(&x), Some(&zero), Some(&zero), None, Some(&zero)]).is_err());
    }

    #[test]
    fn pad_modes_and_negative_crop() {
        let x = Tensor::from_f32(vec![1, 3], vec![1.0, 2.0, 3.0]).unwrap();
        let p = Tensor::vec_i64(vec![0, 2, 0, 1]);
        let run = |mode, pads: &Tensor, v: Option<&Tensor>, axes: Option<&Tensor>| {
            pad(mode, &[Some(&x), Some(pads), v, axes])
                .unwrap()
                .as_f32()
                .unwrap()
                .to_vec()
        };
        assert_eq!(
            run(PadMode::Constant, &p, None, None),
            vec![0.0, 0.0, 1.0, 2.0, 3.0, 0.0]
        );
        let nine = Tensor::scalar_f32(9.0);
        assert_eq!(
            run(PadMode::Constant, &p, Some(&nine), None),
            vec![9.0, 9.0, 1.0, 2.0, 3.0, 9.0]
        );
        assert_eq!(
            run(PadMode::Reflect, &p, None, None),
            vec![3.0, 2.0, 1.0, 2.0, 3.0, 2.0]
        );
        assert_eq!(
            run(PadMode::Edge, &p, None, None),
            vec![1.0, 1.0, 1.0, 2.0, 3.0, 3.0]
        );
        let crop = Tensor::vec_i64(vec![-1, 1]);
        let ax = Tensor::vec_i64(vec![-1]);
        assert_eq!(
            run(PadMode::Constant, &crop, None, Some(&ax)),
            vec![2.0, 3.0, 0.0]
        );
        assert!(pad(
            PadMode::Constant,
            &[Some(&x), Some(&Tensor::vec_i64(vec![0, -4, 0, 0]))]
        )
        .is_err());
    }

    #[test]
    fn expand_broadcasts_both_ways() {
        let x = Tensor::new(vec![3, 1], Data::Bool(vec![true, false, true])).unwrap();
        let r = expand(&x, &Tensor::vec_i64(vec![2, 1, 2])).unwrap();
        assert_eq!(r.dims(), &[2, 3, 2]);
        let r = expand(&iota(&[2, 3]), &Tensor::vec_i64(vec![1])).unwrap();
        assert_eq!(r.dims(), &[2, 3]);
    }
}
