//! Constant folding: a live node whose inputs are all constants is evaluated
//! with the reference interpreter and its outputs become constants; a `Shape`
//! node folds as soon as its input's shape is static. Alternating with
//! [`crate::infer_shapes`] to a fixpoint makes shape subgraphs
//! (`Shape→Gather→Unsqueeze→Concat→Reshape`) disappear.

use crate::{infer_shapes, PassError};
use gapc_ir::{Graph, NodeId, Op, Tensor};

pub const NAME: &str = "fold_constants";

/// `ConstantOfShape`/`Expand` results above this stay nodes: folding them
/// would turn a few bytes of graph into a large constant that then has to be
/// stored in flash and copied around, where the node costs a cheap fill.
pub const MAX_EXPANDED_BYTES: usize = 1 << 20;

/// Folds every foldable node once, in order; returns whether any was folded.
pub fn run(g: &mut Graph) -> Result<bool, PassError> {
    let mut changed = false;
    for n in g.order().to_vec() {
        if let Some(outputs) = evaluate(g, n)? {
            let vals = g.node(n).outputs.clone();
            for (v, t) in vals.into_iter().zip(outputs) {
                g.make_const(v, t);
            }
            changed = true;
        }
    }
    Ok(changed)
}

/// Shape inference and folding alternately until nothing more folds. Leaves
/// every value with its inferred type.
pub fn run_to_fixpoint(g: &mut Graph) -> Result<(), PassError> {
    // Each round folds at least one node, so this terminates; the bound is
    // a guard against a bug, not a limit a real graph reaches.
    for _ in 0..=g.order().len() {
        infer_shapes::run_lenient(g)?;
        if !run(g)? {
            return Ok(());
        }
    }
    infer_shapes::run(g)
}

fn evaluate(g: &Graph, n: NodeId) -> Result<Option<Vec<Tensor>>, PassError> {
    let node = g.node(n);
    if let Op::Shape { start, end } = &node.op {
        let Some(dims) = node
            .input(0)
            .and_then(|v| g.value(v).ty.shape.static_dims())
        else {
            return Ok(None);
        };
        let r = dims.len() as i64;
        let clamp = |v: i64| (if v < 0 { v + r } else { v }).clamp(0, r) as usize;
        let (s, e) = (clamp(*start), clamp(end.unwrap_or(r)));
        let v: Vec<i64> = dims[s..e.max(s)].iter().map(|&d| d as i64).collect();
        return Ok(Some(vec![Tensor::vec_i64(v)]));
    }
    let present: Vec<_> = node.inputs.iter().flatten().collect();
    if present.is_empty() || present.iter().any(|&&v| g.const_data(v).is_none()) {
        return Ok(None);
    }
    if matches!(node.op, Op::ConstantOfShape { .. } | Op::Expand) {
        let big = node.outputs.iter().any(|&o| {
            g.value(o)
                .ty
                .size_bytes()
                .is_none_or(|b| b > MAX_EXPANDED_BYTES)
        });
        if big {
            return Ok(None);
        }
    }
    let inputs: Vec<Option<&Tensor>> = node
        .inputs
        .iter()
        .map(|i| i.and_then(|v| g.const_data(v)))
        .collect();
    let out = gapc_interp::eval_op(&node.op, &inputs).map_err(|e| PassError::Fold {
        node: g.describe_node(n),
        message: e.0,
    })?;
    if out.len() != node.outputs.len() {
        return Err(PassError::Fold {
            node: g.describe_node(n),
            message: format!(
                "interpreter returned {} outputs, node has {}",
                out.len(),
                node.outputs.len()
            ),
        });
    }
    Ok(Some(out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use gapc_ir::{BinaryOp, DType, Data};

    /// x → Reshape(x, Concat(Unsqueeze(Gather(Shape(x), 0)), [-1])).
    fn shape_subgraph() -> (Graph, gapc_ir::ValueId) {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[2, 3, 4]);
        let sh = node(
            &mut g,
            Op::Shape {
                start: 0,
                end: None,
            },
            &[x],
        );
        let i0 = g.add_const("i0", Tensor::from_i64(vec![], vec![0]).unwrap());
        let d0 = node(&mut g, Op::Gather { axis: 0 }, &[sh, i0]);
        let ax = g.add_const("ax", Tensor::vec_i64(vec![0]));
        let u = node(&mut g, Op::Unsqueeze, &[d0, ax]);
        let m1 = g.add_const("m1", Tensor::vec_i64(vec![-1]));
        let cat = node(&mut g, Op::Concat { axis: 0 }, &[u, m1]);
        let y = node(&mut g, Op::Reshape { allowzero: false }, &[x, cat]);
        g.outputs.push(y);
        (g, y)
    }

    #[test]
    fn shape_subgraph_disappears() {
        let (g, y) = shape_subgraph();
        let after = check_pass(&g, |g| run_to_fixpoint(g).unwrap());
        assert_eq!(after.order().len(), 1, "{}", gapc_ir::print_graph(&after));
        assert_eq!(count_ops(&after, "Reshape"), 1);
        assert_eq!(static_of(&after, y), vec![2, 12]);
    }

    #[test]
    fn shape_folds_without_interpreter() {
        let (mut g, _) = shape_subgraph();
        infer_shapes::run_lenient(&mut g).unwrap();
        let sh = g.order()[0];
        let out = evaluate(&g, sh).unwrap().unwrap();
        assert_eq!(out[0], Tensor::vec_i64(vec![2, 3, 4]));
    }

    #[test]
    fn large_constant_of_shape_stays_a_node() {
        let mut g = Graph::new("t");
        let s = g.add_const("s", Tensor::vec_i64(vec![1024, 1024]));
        let value = Tensor::new(vec![1], Data::F32(vec![1.0])).unwrap();
        let c = node(&mut g, Op::ConstantOfShape { value }, &[s]);
        let x = input(&mut g, "x", &[1024, 1024]);
        let y = node(&mut g, Op::Binary(BinaryOp::Add), &[x, c]);
        g.outputs.push(y);
        run_to_fixpoint(&mut g).unwrap();
        assert_eq!(count_ops(&g, "ConstantOfShape"), 1);
        assert_eq!(g.value(c).ty.dtype, DType::F32);
    }

    #[test]
    fn constant_arithmetic_folds() {
        let mut g = Graph::new("t");
        let a = g.add_const("a", rand_tensor(&[3], 1));
        let b = g.add_const("b", rand_tensor(&[3], 2));
        let s = node(&mut g, Op::Binary(BinaryOp::Mul), &[a, b]);
        let x = input(&mut g, "x", &[3]);
        let y = node(&mut g, Op::Binary(BinaryOp::Add), &[x, s]);
        g.outputs.push(y);
        let after = check_pass(&g, |g| run_to_fixpoint(g).unwrap());
        assert_eq!(after.order().len(), 1);
        let t = after.const_data(s).unwrap().as_f32().unwrap().to_vec();
        let (ta, tb) = (g.const_data(a).unwrap(), g.const_data(b).unwrap());
        let want: Vec<f32> = ta
            .as_f32()
            .unwrap()
            .iter()
            .zip(tb.as_f32().unwrap())
            .map(|(p, q)| p * q)
            .collect();
        assert_eq!(t, want);
    }
}
