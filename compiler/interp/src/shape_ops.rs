//! Ops that change only the shape (the elements stay in order): Reshape,
//! Flatten, Squeeze, Unsqueeze; plus the shape-valued ops Shape and
//! ConstantOfShape, and the pass-throughs Identity and Dropout.

use crate::util::{bail, int_values, norm_axis, numel, opt, req, tensor, OpResult};
use gapc_ir::{Data, Tensor};

fn with_dims(x: &Tensor, dims: Vec<usize>) -> OpResult<Tensor> {
    let n = numel(&dims)?;
    if n != x.len() {
        bail!(
            "cannot view {} elements of shape {:?} as {dims:?}",
            x.len(),
            x.dims()
        );
    }
    tensor(dims, x.data().clone())
}

/// Reshape: 0 copies the input dim (unless `allowzero`), −1 is inferred.
pub(crate) fn reshape(allowzero: bool, x: &Tensor, shape: &Tensor) -> OpResult<Tensor> {
    let spec = int_values(shape, "Reshape shape")?;
    let mut dims = Vec::with_capacity(spec.len());
    let mut infer = None;
    for (i, &s) in spec.iter().enumerate() {
        match s {
            -1 => {
                if infer.replace(i).is_some() {
                    bail!("Reshape shape {spec:?} has more than one -1");
                }
                dims.push(1);
            }
            0 if !allowzero => match x.dims().get(i) {
                Some(&d) => dims.push(d),
                None => bail!(
                    "Reshape shape {spec:?} copies dim {i} but the input has rank {}",
                    x.rank()
                ),
            },
            s if s < 0 => bail!("Reshape shape {spec:?} has invalid entry {s}"),
            s => dims.push(s as usize),
        }
    }
    if let Some(i) = infer {
        let known = numel(&dims)?;
        if known == 0 || !x.len().is_multiple_of(known) {
            bail!(
                "Reshape cannot infer -1 in {spec:?} for {} elements (shape {:?})",
                x.len(),
                x.dims()
            );
        }
        dims[i] = x.len() / known;
    }
    with_dims(x, dims)
}

/// Flatten to 2-D at `axis` (0 ≤ axis ≤ rank after normalisation).
pub(crate) fn flatten(axis: i64, x: &Tensor) -> OpResult<Tensor> {
    let r = x.rank() as i64;
    let a = if axis < 0 { axis + r } else { axis };
    if a < 0 || a > r {
        bail!("Flatten axis {axis} out of range for rank {r}");
    }
    let a = a as usize;
    let (lead, rest) = x.dims().split_at(a);
    with_dims(x, vec![numel(lead)?, numel(rest)?])
}

/// Sorted, deduplicated normalised axes.
fn axis_set(axes: &[i64], rank: usize, what: &str) -> OpResult<Vec<usize>> {
    let mut v = axes
        .iter()
        .map(|&a| norm_axis(a, rank))
        .collect::<OpResult<Vec<_>>>()?;
    v.sort_unstable();
    let n = v.len();
    v.dedup();
    if v.len() != n {
        bail!("{what} axes {axes:?} repeat an axis");
    }
    Ok(v)
}

pub(crate) fn squeeze(inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let x = req(inputs, 0, "data")?;
    let d = x.dims();
    let dims = match opt(inputs, 1) {
        None => d.iter().copied().filter(|&e| e != 1).collect(),
        Some(a) => {
            let axes = axis_set(&int_values(a, "Squeeze axes")?, d.len(), "Squeeze")?;
            for &ax in &axes {
                if d[ax] != 1 {
                    bail!(
                        "Squeeze axis {ax} has extent {} (must be 1) in shape {d:?}",
                        d[ax]
                    );
                }
            }
            d.iter()
                .enumerate()
                .filter(|(i, _)| !axes.contains(i))
                .map(|(_, &e)| e)
                .collect()
        }
    };
    with_dims(x, dims)
}

pub(crate) fn unsqueeze(x: &Tensor, axes: &Tensor) -> OpResult<Tensor> {
    let a = int_values(axes, "Unsqueeze axes")?;
    let out_rank = x.rank() + a.len();
    let axes = axis_set(&a, out_rank, "Unsqueeze")?;
    let mut src = x.dims().iter();
    let mut dims = Vec::with_capacity(out_rank);
    for i in 0..out_rank {
        if axes.contains(&i) {
            dims.push(1);
        } else if let Some(&e) = src.next() {
            dims.push(e);
        }
    }
    with_dims(x, dims)
}

/// Shape (opset 15 start/end, clamped to the rank).
pub(crate) fn shape(start: i64, end: Option<i64>, x: &Tensor) -> OpResult<Tensor> {
    let r = x.rank() as i64;
    let clamp = |v: i64| (if v < 0 { v + r } else { v }).clamp(0, r) as usize;
    let (s, e) = (clamp(start), clamp(end.unwrap_or(r)));
    let dims: Vec<i64> = x
        .dims()
        .get(s..e.max(s))
        .unwrap_or(&[])
        .iter()
        .map(|&d| d as i64)
        .collect();
    Ok(Tensor::vec_i64(dims))
}

pub(crate) fn constant_of_shape(value: &Tensor, shape: &Tensor) -> OpResult<Tensor> {
    let spec = int_values(shape, "ConstantOfShape shape")?;
    if spec.iter().any(|&d| d < 0) {
        bail!("ConstantOfShape shape {spec:?} has a negative extent");
    }
    let dims: Vec<usize> = spec.iter().map(|&d| d as usize).collect();
    let n = numel(&dims)?;
    if value.len() != 1 {
        bail!(
            "ConstantOfShape value must have one element, has {}",
            value.len()
        );
    }
    let idx = vec![0usize; n];
    tensor(dims, crate::util::take(value, &idx, None)?)
}

/// Dropout in inference: the input, and an all-true mask.
pub(crate) fn dropout(x: &Tensor) -> OpResult<Vec<Tensor>> {
    let mask = tensor(x.dims().to_vec(), Data::Bool(vec![true; x.len()]))?;
    Ok(vec![x.clone(), mask])
}

#[cfg(test)]
mod tests {
    use super::*;
    use gapc_ir::DType;

    fn x(d: &[usize]) -> Tensor {
        Tensor::zeros(DType::F32, d.to_vec()).unwrap()
    }

    #[test]
    fn reshape_zero_minus_one_allowzero() {
        let r = reshape(false, &x(&[2, 3, 4]), &Tensor::vec_i64(vec![0, -1])).unwrap();
        assert_eq!(r.dims(), &[2, 12]);
        assert!(reshape(false, &x(&[2, 3]), &Tensor::vec_i64(vec![-1, -1])).is_err());
        assert!(reshape(false, &x(&[2, 3]), &Tensor::vec_i64(vec![4, -1])).is_err());
        let r = reshape(true, &x(&[0, 3]), &Tensor::vec_i64(vec![3, 0])).unwrap();
        assert_eq!(r.dims(), &[3, 0]);
        assert!(reshape(true, &x(&[2, 3]), &Tensor::vec_i64(vec![0, 6])).is_err());
    }

    #[test]
    fn flatten_squeeze_unsqueeze_shape() {
        assert_eq!(flatten(0, &x(&[2, 3])).unwrap().dims(), &[1, 6]);
        assert_eq!(flatten(-1, &x(&[2, 3, 4])).unwrap().dims(), &[6, 4]);
        assert_eq!(squeeze(&[Some(&x(&[1, 3, 1]))]).unwrap().dims(), &[3]);
        let ax = Tensor::vec_i64(vec![-1]);
        assert_eq!(
            squeeze(&[Some(&x(&[1, 3, 1])), Some(&ax)]).unwrap().dims(),
            &[1, 3]
        );
        assert!(squeeze(&[Some(&x(&[1, 3])), Some(&ax)]).is_err());
        let u = unsqueeze(&x(&[3, 4]), &Tensor::vec_i64(vec![0, -1])).unwrap();
        assert_eq!(u.dims(), &[1, 3, 4, 1]);
        let s = shape(-2, None, &x(&[2, 3, 4])).unwrap();
        assert_eq!(s.as_i64().unwrap(), &[3, 4]);
        let s = shape(1, Some(-1), &x(&[2, 3, 4])).unwrap();
        assert_eq!(s.as_i64().unwrap(), &[3]);
    }

    #[test]
    fn constant_of_shape_fills() {
        let v = Tensor::from_i64(vec![1], vec![7]).unwrap();
        let r = constant_of_shape(&v, &Tensor::vec_i64(vec![2, 2])).unwrap();
        assert_eq!(r.as_i64().unwrap(), &[7, 7, 7, 7]);
        let r = constant_of_shape(&v, &Tensor::vec_i64(vec![])).unwrap();
        assert_eq!(r.dims(), &[] as &[usize]);
    }
}
