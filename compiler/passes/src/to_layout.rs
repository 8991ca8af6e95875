//! Rewrites spatial ops from ONNX's NCHW to the back end's NHWC.
//!
//! 1. Every Nchw Conv/MaxPool/AveragePool/GlobalAveragePool/BatchNorm/
//!    InstanceNorm on a 4-D input becomes its Nhwc form between a
//!    `Transpose[0,2,3,1]` (to NHWC) and a `Transpose[0,3,1,2]` (back), and
//!    conv weights become OHWI constants. A Conv whose weight is not a
//!    constant stays Nchw.
//! 2. Transposes are then moved down and cancelled, to a fixpoint:
//!    - `T(T(x, p1), p2)` composes into one Transpose, or into nothing if the
//!      composition is the identity;
//!    - an elementwise unary op (Unary, LeakyRelu, Clip, Cast) on `T(x, p)`
//!      becomes `T(op(x), p)`;
//!    - a binary op on `T(x, p)` and `T(y, p)`, or on `T(x, p)` and a
//!      constant (scalar, per-channel `[1,C,1,1]`, anything of rank <= the
//!      other's: it is permuted with `p⁻¹`), becomes `T(op(x, y'), p)`;
//!    - `Concat` of inputs all `T(·, p)` becomes `T(Concat(·, axis p[a]), p)`.
//!
//! So a conv chain with residual adds and scalar divides keeps one Transpose
//! at its input and one per output. Graph inputs and outputs keep their ONNX
//! layout. Ops that depend on the layout and that transposes are not moved
//! through (Reshape, Flatten, Softmax, Reduce, Slice, ...) get their input
//! transposed back to NCHW: correctness first.

use crate::util::{invert_perm, permute_dims, take_output_name, transpose_tensor};
use crate::{eliminate_dead, PassError};
use gapc_ir::{Graph, Layout, NodeId, Op, Shape, TensorType, ValueId};

pub const NAME: &str = "to_layout";

const TO_NHWC: [usize; 4] = [0, 2, 3, 1];
const TO_NCHW: [usize; 4] = [0, 3, 1, 2];

pub fn run(g: &mut Graph) -> Result<(), PassError> {
    for n in g.order().to_vec() {
        convert_node(g, n);
    }
    // Every rewrite moves a transpose past one node or removes one, so this
    // settles; the bound only guards against a bug.
    let bound = 4 * g.order().len() + 16;
    for _ in 0..bound {
        eliminate_dead::run(g);
        let mut changed = false;
        for m in g.order().to_vec() {
            if g.is_live(m) && rewrite(g, m) {
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    eliminate_dead::run(g);
    merge_duplicate_transposes(g);
    Ok(())
}

/// Branches that read the same NCHW value (a graph input feeding several
/// stems) each got their own `to_nhwc` Transpose; later ones reuse the first.
fn merge_duplicate_transposes(g: &mut Graph) {
    let mut seen: Vec<(ValueId, Vec<usize>, ValueId)> = Vec::new();
    for m in g.order().to_vec() {
        let Some((x, p)) = own_perm(g, m) else {
            continue;
        };
        let y = g.node(m).outputs[0];
        if g.is_graph_output(y) {
            continue;
        }
        match seen.iter().find(|(sx, sp, _)| *sx == x && *sp == p) {
            Some(&(_, _, first)) => {
                g.replace_uses(y, first);
                g.remove_node(m);
            }
            None => seen.push((x, p, y)),
        }
    }
}

fn with_dims(g: &Graph, v: ValueId, dims: Vec<usize>) -> TensorType {
    TensorType::new(g.value(v).ty.dtype, Shape::known(&dims))
}

fn new_value(g: &mut Graph, like: ValueId, suffix: &str, dims: Vec<usize>) -> ValueId {
    let name = g.fresh_name(&format!("{}{suffix}", g.value(like).name));
    let ty = with_dims(g, like, dims);
    g.add_value(name, ty)
}

fn dims4(g: &Graph, v: ValueId) -> Option<Vec<usize>> {
    g.value(v).ty.shape.static_dims().filter(|d| d.len() == 4)
}

fn convert_node(g: &mut Graph, n: NodeId) {
    let node = g.node(n);
    let mut op = node.op.clone();
    let layout = match &mut op {
        Op::Conv(c) => &mut c.layout,
        Op::MaxPool(p) | Op::AveragePool(p) => &mut p.layout,
        Op::GlobalAveragePool { layout }
        | Op::BatchNorm { layout, .. }
        | Op::InstanceNorm { layout, .. } => layout,
        _ => return,
    };
    if *layout != Layout::Nchw {
        return;
    }
    *layout = Layout::Nhwc;
    let (Some(x), y) = (node.input(0), node.outputs[0]) else {
        return;
    };
    let (Some(xd), Some(yd)) = (dims4(g, x), dims4(g, y)) else {
        return;
    };
    let mut inputs = node.inputs.clone();
    if let Op::Conv(_) = op {
        let Some(w) = node
            .input(1)
            .and_then(|w| g.const_data(w))
            .filter(|t| t.rank() == 4)
        else {
            return;
        };
        let ohwi = transpose_tensor(w, &TO_NHWC);
        let wname = g.fresh_name(&format!(
            "{}.ohwi",
            g.value(node.inputs[1].unwrap_or(x)).name
        ));
        inputs[1] = Some(g.add_const(wname, ohwi));
    }
    let name = g.node(n).name.clone();
    let xt = new_value(g, x, ".nhwc", permute_dims(&xd, &TO_NHWC));
    let yt = new_value(g, y, ".nhwc", permute_dims(&yd, &TO_NHWC));
    inputs[0] = Some(xt);
    g.insert_node_before(
        n,
        format!("{name}/to_nhwc"),
        transpose(&TO_NHWC),
        vec![Some(x)],
        vec![xt],
    );
    g.insert_node_before(n, name.clone(), op, inputs, vec![yt]);
    g.insert_node_before(
        n,
        format!("{name}/to_nchw"),
        transpose(&TO_NCHW),
        vec![Some(yt)],
        vec![y],
    );
    g.remove_node(n);
}

fn transpose(p: &[usize]) -> Op {
    Op::Transpose {
        perm: Some(p.to_vec()),
    }
}

/// (source, perm) if `v` is written by a live Transpose with a known perm.
fn transposed(g: &Graph, v: ValueId) -> Option<(ValueId, Vec<usize>)> {
    let p = g.value(v).producer()?;
    let node = g.node(p);
    let Op::Transpose { perm } = &node.op else {
        return None;
    };
    let x = node.input(0)?;
    let perm = match perm {
        Some(p) => p.clone(),
        None => (0..g.value(x).ty.shape.rank()?).rev().collect(),
    };
    Some((x, perm))
}

fn rewrite(g: &mut Graph, m: NodeId) -> bool {
    let op = g.node(m).op.clone();
    match op {
        Op::Transpose { .. } => compose(g, m),
        Op::Unary(_)
        | Op::LeakyRelu { .. }
        | Op::HardSigmoid { .. }
        | Op::HardSwish
        | Op::Clip
        | Op::Cast { .. } => push_unary(g, m),
        Op::Binary(_) => push_binary(g, m),
        Op::Concat { axis } => push_concat(g, m, axis),
        _ => false,
    }
}

fn compose(g: &mut Graph, m: NodeId) -> bool {
    let Some(inp) = g.node(m).input(0) else {
        return false;
    };
    let (Some((x, p1)), Some((_, p2))) = (transposed(g, inp), own_perm(g, m)) else {
        return false;
    };
    let q: Vec<usize> = p2.iter().map(|&i| p1[i]).collect();
    let y = g.node(m).outputs[0];
    if q.iter().enumerate().all(|(i, &v)| i == v) {
        if g.is_graph_output(y) {
            if g.inputs.contains(&x) || g.is_graph_output(x) || g.const_data(x).is_some() {
                // x cannot take the output's name: keep one identity
                // Transpose as the copy into the output.
                g.node_mut(m).inputs[0] = Some(x);
                g.node_mut(m).op = transpose(&q);
                return true;
            }
            take_output_name(g, x, y);
        }
        g.replace_uses(y, x);
        g.remove_node(m);
    } else {
        let node = g.node_mut(m);
        node.inputs[0] = Some(x);
        node.op = transpose(&q);
    }
    true
}

fn own_perm(g: &Graph, m: NodeId) -> Option<(ValueId, Vec<usize>)> {
    let node = g.node(m);
    let Op::Transpose { perm } = &node.op else {
        return None;
    };
    let x = node.input(0)?;
    let p = match perm {
        Some(p) => p.clone(),
        None => (0..g.value(x).ty.shape.rank()?).rev().collect(),
    };
    Some((x, p))
}

/// Replaces `m` by `op(new_inputs) → w; Transpose(w, p) → m's output`.
fn replace_pushed(g: &mut Graph, m: NodeId, op: Op, inputs: Vec<Option<ValueId>>, p: &[usize]) {
    let y = g.node(m).outputs[0];
    let Some(yd) = g.value(y).ty.shape.static_dims() else {
        return;
    };
    let w = new_value(g, y, ".t", permute_dims(&yd, &invert_perm(p)));
    let name = g.node(m).name.clone();
    g.insert_node_before(m, name.clone(), op, inputs, vec![w]);
    g.insert_node_before(
        m,
        format!("{name}/transpose"),
        transpose(p),
        vec![Some(w)],
        vec![y],
    );
    g.remove_node(m);
}

fn push_unary(g: &mut Graph, m: NodeId) -> bool {
    let node = g.node(m);
    let Some((x, p)) = node.input(0).and_then(|v| transposed(g, v)) else {
        return false;
    };
    // Clip bounds are scalars, so they need no permuting.
    let mut inputs = node.inputs.clone();
    inputs[0] = Some(x);
    let op = node.op.clone();
    if g.value(node.outputs[0]).ty.shape.static_dims().is_none() {
        return false;
    }
    replace_pushed(g, m, op, inputs, &p);
    true
}

fn push_binary(g: &mut Graph, m: NodeId) -> bool {
    let node = g.node(m);
    let (Some(a), Some(b)) = (node.input(0), node.input(1)) else {
        return false;
    };
    let op = node.op.clone();
    if g.value(node.outputs[0]).ty.shape.static_dims().is_none() {
        return false;
    }
    let (ta, tb) = (transposed(g, a), transposed(g, b));
    let new_inputs = match (ta, tb) {
        (Some((xa, pa)), Some((xb, pb))) if pa == pb => Some((xa, xb, pa)),
        (Some((xa, p)), None) => permuted_const(g, b, &p).map(|c| (xa, c, p)),
        (None, Some((xb, p))) => permuted_const(g, a, &p).map(|c| (c, xb, p)),
        _ => None,
    };
    let Some((na, nb, p)) = new_inputs else {
        return false;
    };
    replace_pushed(g, m, op, vec![Some(na), Some(nb)], &p);
    true
}

/// A constant `c` seen through `p⁻¹`: `T(c', p)` broadcasts like `c`.
fn permuted_const(g: &mut Graph, c: ValueId, p: &[usize]) -> Option<ValueId> {
    let t = g.const_data(c)?;
    if t.rank() > p.len() {
        return None;
    }
    if t.len() == 1 {
        return Some(c);
    }
    let mut dims = vec![1; p.len() - t.rank()];
    dims.extend_from_slice(t.dims());
    let full = t.clone().reshaped(dims).ok()?;
    let permuted = transpose_tensor(&full, &invert_perm(p));
    let name = g.fresh_name(&format!("{}.t", g.value(c).name));
    Some(g.add_const(name, permuted))
}

fn push_concat(g: &mut Graph, m: NodeId, axis: i64) -> bool {
    let node = g.node(m);
    let mut xs = Vec::new();
    let mut perm: Option<Vec<usize>> = None;
    for inp in &node.inputs {
        let Some((x, p)) = inp.and_then(|v| transposed(g, v)) else {
            return false;
        };
        if perm.as_ref().is_some_and(|q| *q != p) {
            return false;
        }
        perm = Some(p);
        xs.push(Some(x));
    }
    let Some(p) = perm else { return false };
    let Some(a) = crate::util::norm_axis(axis, p.len()) else {
        return false;
    };
    if g.value(node.outputs[0]).ty.shape.static_dims().is_none() {
        return false;
    }
    replace_pushed(g, m, Op::Concat { axis: p[a] as i64 }, xs, &p);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use gapc_ir::{BinaryOp, Tensor, UnaryOp};

    fn prepare(g: &mut Graph) {
        crate::infer_shapes::run(g).unwrap();
    }

    #[test]
    fn residual_chain_keeps_one_transpose_each_side() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 3, 6, 6]);
        let (y1, _) = conv(&mut g, x, 4, 3, 1, true, conv_attrs(3, 1));
        let r1 = node(&mut g, Op::Unary(UnaryOp::Relu), &[y1]);
        let (y2, _) = conv(&mut g, r1, 4, 4, 2, true, conv_attrs(3, 1));
        let s = node(&mut g, Op::Binary(BinaryOp::Add), &[r1, y2]);
        let two = g.add_const("two", Tensor::scalar_f32(2.0));
        let d = node(&mut g, Op::Binary(BinaryOp::Div), &[s, two]);
        let pc = g.add_const("pc", rand_tensor(&[1, 4, 1, 1], 9));
        let mm = node(&mut g, Op::Binary(BinaryOp::Mul), &[pc, d]);
        let p = node(&mut g, Op::MaxPool(pool_attrs(2, 2)), &[mm]);
        g.outputs.push(p);
        prepare(&mut g);
        let after = check_pass(&g, |g| {
            run(g).unwrap();
            crate::infer_shapes::run(g).unwrap();
        });
        assert_eq!(
            count_ops(&after, "Transpose"),
            2,
            "{}",
            gapc_ir::print_graph(&after)
        );
        for &n in after.order() {
            match &after.node(n).op {
                Op::Conv(c) => assert_eq!(c.layout, Layout::Nhwc),
                Op::MaxPool(c) => assert_eq!(c.layout, Layout::Nhwc),
                _ => {}
            }
        }
        // The graph output keeps its NCHW shape.
        assert_eq!(static_of(&after, after.outputs[0]), vec![1, 4, 3, 3]);
    }

    #[test]
    fn reshape_and_two_outputs_get_transposed_back() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 2, 4, 4]);
        let (y, _) = conv(&mut g, x, 3, 2, 1, false, conv_attrs(3, 2));
        let gp = node(
            &mut g,
            Op::GlobalAveragePool {
                layout: Layout::Nchw,
            },
            &[y],
        );
        let f = node(&mut g, Op::Flatten { axis: 1 }, &[y]);
        let cat = node(&mut g, Op::Concat { axis: 1 }, &[y, y]);
        g.outputs.extend([gp, f, cat]);
        prepare(&mut g);
        let after = check_pass(&g, |g| {
            run(g).unwrap();
            crate::infer_shapes::run(g).unwrap();
        });
        // input, before Flatten, and one per output that is not the Flatten.
        assert_eq!(
            count_ops(&after, "Transpose"),
            4,
            "{}",
            gapc_ir::print_graph(&after)
        );
    }

    #[test]
    fn branches_on_one_input_share_its_transpose() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 2, 5, 5]);
        let (a, _) = conv(&mut g, x, 3, 2, 1, true, conv_attrs(3, 1));
        let (b, _) = conv(&mut g, x, 4, 2, 2, false, conv_attrs(1, 1));
        g.outputs.extend([a, b]);
        prepare(&mut g);
        let after = check_pass(&g, |g| {
            run(g).unwrap();
            crate::infer_shapes::run(g).unwrap();
        });
        assert_eq!(
            count_ops(&after, "Transpose"),
            3,
            "{}",
            gapc_ir::print_graph(&after)
        );
    }

    #[test]
    fn batchnorm_and_instancenorm_convert() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 3, 4, 5]);
        let s = g.add_const("s", rand_tensor(&[3], 1));
        let b = g.add_const("b", rand_tensor(&[3], 2));
        let i = node(
            &mut g,
            Op::InstanceNorm {
                epsilon: 1e-5,
                layout: Layout::Nchw,
            },
            &[x, s, b],
        );
        let e = node(&mut g, Op::Unary(UnaryOp::Sigmoid), &[i]);
        let v = g.add_const("v", Tensor::from_f32(vec![3], vec![0.5, 1.0, 2.0]).unwrap());
        let bn = node(
            &mut g,
            Op::BatchNorm {
                epsilon: 1e-5,
                layout: Layout::Nchw,
            },
            &[e, s, b, b, v],
        );
        g.outputs.push(bn);
        prepare(&mut g);
        let after = check_pass(&g, |g| {
            run(g).unwrap();
            crate::infer_shapes::run(g).unwrap();
        });
        assert_eq!(
            count_ops(&after, "Transpose"),
            2,
            "{}",
            gapc_ir::print_graph(&after)
        );
    }
}
