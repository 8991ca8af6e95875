//! Small graph and tensor helpers shared by the passes.

use crate::PassError;
use gapc_ir::{DType, Data, Graph, NodeId, Tensor, ValueId};

/// Static dims of `v`, if known.
pub fn dims_of(g: &Graph, v: ValueId) -> Option<Vec<usize>> {
    g.value(v).ty.shape.static_dims()
}

/// Static dims of input `i` of node `n`, or a shape error naming the node.
pub fn input_dims(g: &Graph, n: NodeId, i: usize) -> Result<Vec<usize>, PassError> {
    let v = g
        .node(n)
        .input(i)
        .ok_or_else(|| shape_err(g, n, format!("input #{i} is missing")))?;
    dims_of(g, v).ok_or_else(|| {
        shape_err(
            g,
            n,
            format!(
                "input #{i} {v} ('{}') has no static shape ({})",
                g.value(v).name,
                g.value(v).ty
            ),
        )
    })
}

pub fn shape_err(g: &Graph, n: NodeId, message: String) -> PassError {
    PassError::Shape {
        node: g.describe_node(n),
        message,
    }
}

/// Constant `f32` data of `v` widened to f64.
pub fn const_f64(g: &Graph, v: ValueId) -> Option<Vec<f64>> {
    let t = g.const_data(v)?;
    match t.data() {
        Data::F32(x) => Some(x.iter().map(|&a| a as f64).collect()),
        _ => None,
    }
}

/// Numpy/ONNX multidirectional broadcast of two shapes.
pub fn broadcast(a: &[usize], b: &[usize]) -> Option<Vec<usize>> {
    let r = a.len().max(b.len());
    let mut out = vec![0; r];
    for (i, o) in out.iter_mut().enumerate() {
        let da = if i + a.len() >= r {
            a[i + a.len() - r]
        } else {
            1
        };
        let db = if i + b.len() >= r {
            b[i + b.len() - r]
        } else {
            1
        };
        *o = if da == db || db == 1 {
            da
        } else if da == 1 {
            db
        } else {
            return None;
        };
    }
    Some(out)
}

/// Normalises a possibly negative axis against `rank`.
pub fn norm_axis(axis: i64, rank: usize) -> Option<usize> {
    let r = rank as i64;
    let a = if axis < 0 { axis + r } else { axis };
    (0..r).contains(&a).then_some(a as usize)
}

/// The single live reader of `v` (node, slot), if exactly one node reads it
/// once and it is not a graph output.
pub fn sole_user(g: &Graph, v: ValueId) -> Option<NodeId> {
    if g.is_graph_output(v) {
        return None;
    }
    match g.uses(v).as_slice() {
        [(n, _)] => Some(*n),
        _ => None,
    }
}

/// Inverse of a permutation.
pub fn invert_perm(p: &[usize]) -> Vec<usize> {
    let mut inv = vec![0; p.len()];
    for (i, &x) in p.iter().enumerate() {
        inv[x] = i;
    }
    inv
}

/// `dims` permuted like ONNX Transpose: `out[i] = dims[perm[i]]`.
pub fn permute_dims(dims: &[usize], perm: &[usize]) -> Vec<usize> {
    perm.iter().map(|&p| dims[p]).collect()
}

fn permute_vec<T: Clone>(v: &[T], dims: &[usize], perm: &[usize]) -> Vec<T> {
    let rank = dims.len();
    let out_dims = permute_dims(dims, perm);
    let mut in_strides = vec![1usize; rank];
    for i in (0..rank.saturating_sub(1)).rev() {
        in_strides[i] = in_strides[i + 1] * dims[i + 1];
    }
    let n = v.len();
    let mut out = Vec::with_capacity(n);
    let mut idx = vec![0usize; rank];
    for _ in 0..n {
        let off: usize = (0..rank).map(|i| idx[i] * in_strides[perm[i]]).sum();
        out.push(v[off].clone());
        for i in (0..rank).rev() {
            idx[i] += 1;
            if idx[i] < out_dims[i] {
                break;
            }
            idx[i] = 0;
        }
    }
    out
}

/// A tensor transposed with an ONNX perm (caller guarantees a valid perm).
pub fn transpose_tensor(t: &Tensor, perm: &[usize]) -> Tensor {
    let d = t.dims();
    macro_rules! p {
        ($($var:ident),*) => {
            match t.data() {
                $(Data::$var(v) => Data::$var(permute_vec(v, d, perm)),)*
            }
        };
    }
    let data = p!(F32, F64, F16, BF16, I8, U8, I16, U16, I32, U32, I64, U64, Bool);
    Tensor::new(permute_dims(d, perm), data).unwrap_or_else(|_| t.clone())
}

/// A new f32 constant from f64 values (rounded once).
pub fn f32_const(g: &mut Graph, base: &str, dims: Vec<usize>, v: &[f64]) -> ValueId {
    let data: Vec<f32> = v.iter().map(|&x| x as f32).collect();
    let t = Tensor::new(dims, Data::F32(data)).unwrap_or_else(|_| Tensor::scalar_f32(0.0));
    let name = g.fresh_name(base);
    g.add_const(name, t)
}

/// Is `dt` a floating type the folding passes do arithmetic on.
pub fn is_f32(g: &Graph, v: ValueId) -> bool {
    g.value(v).ty.dtype == DType::F32
}

/// Renames `keep` to the name of `gone` when `gone` is a graph output that
/// `keep` now stands for, so outputs keep their ONNX names.
pub fn take_output_name(g: &mut Graph, keep: ValueId, gone: ValueId) {
    let name = g.value(gone).name.clone();
    g.value_mut(keep).name = name;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn broadcast_rules() {
        assert_eq!(broadcast(&[2, 1, 4], &[3, 1]), Some(vec![2, 3, 4]));
        assert_eq!(broadcast(&[], &[3]), Some(vec![3]));
        assert_eq!(broadcast(&[2, 3], &[4]), None);
    }

    #[test]
    fn transpose_moves_elements() {
        let t = Tensor::from_f32(vec![2, 3], vec![0., 1., 2., 3., 4., 5.]).unwrap();
        let u = transpose_tensor(&t, &[1, 0]);
        assert_eq!(u.dims(), &[3, 2]);
        assert_eq!(u.as_f32().unwrap(), &[0., 3., 1., 4., 2., 5.]);
        let t = Tensor::from_f32(vec![1, 2, 2, 3], (0..12).map(|x| x as f32).collect()).unwrap();
        let u = transpose_tensor(&t, &[0, 2, 3, 1]);
        assert_eq!(u.dims(), &[1, 2, 3, 2]);
        // u[0,h,w,c] = t[0,c,h,w]
        assert_eq!(u.as_f32().unwrap()[1], 6.0);
        let back = transpose_tensor(&u, &invert_perm(&[0, 2, 3, 1]));
        assert_eq!(back, t);
    }
}
