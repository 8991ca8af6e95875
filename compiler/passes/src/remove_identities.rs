//! Removes Identity and inference-mode Dropout.
//!
//! Readers of the output are rewired to the input. If the output is a graph
//! output, the input value takes over the output's ONNX name so that results
//! stay addressable by the names onnxruntime uses. An Identity (or Dropout)
//! that passes a graph input, a constant or another graph output straight to
//! a graph output is kept: renaming that value would rename a graph input or
//! merge two outputs.
//!
//! A Dropout whose mask is read gets an all-true constant mask. A Dropout
//! with a constant true `training_mode` is left to the interpreter.

use crate::PassError;
use gapc_ir::{Data, Graph, NodeId, Op, Tensor, ValueId};

pub const NAME: &str = "remove_identities";

pub fn run(g: &mut Graph) -> Result<(), PassError> {
    for n in g.order().to_vec() {
        let node = g.node(n);
        let passes_through = match node.op {
            Op::Identity => true,
            Op::Dropout => is_inference_dropout(g, n),
            _ => false,
        };
        if !passes_through {
            continue;
        }
        let (Some(x), Some(&y)) = (node.input(0), node.outputs.first()) else {
            continue;
        };
        if g.is_graph_output(y)
            && (g.inputs.contains(&x) || g.const_data(x).is_some() || g.is_graph_output(x))
        {
            continue;
        }
        if let Some(&mask) = g.node(n).outputs.get(1) {
            if !g.uses(mask).is_empty() || g.is_graph_output(mask) {
                let dims = g.value(mask).ty.shape.static_dims().ok_or_else(|| {
                    crate::util::shape_err(g, n, "Dropout mask has no static shape".into())
                })?;
                let len = dims.iter().product();
                let t = Tensor::new(dims, Data::Bool(vec![true; len]))
                    .map_err(|e| crate::util::shape_err(g, n, e.to_string()))?;
                g.make_const(mask, t);
            }
        }
        if g.is_graph_output(y) {
            crate::util::take_output_name(g, x, y);
        }
        g.replace_uses(y, x);
        g.remove_node(n);
    }
    Ok(())
}

fn is_inference_dropout(g: &Graph, n: NodeId) -> bool {
    match g.node(n).input(2) {
        None => true,
        Some(v) => const_bool(g, v) == Some(false),
    }
}

fn const_bool(g: &Graph, v: ValueId) -> Option<bool> {
    let d = g.const_data(v)?.data().to_f64_vec();
    d.first().map(|&x| x != 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use gapc_ir::{DType, Shape, TensorType, UnaryOp};

    #[test]
    fn identity_and_dropout_go_and_outputs_keep_names() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[2, 3]);
        let r = node(&mut g, Op::Unary(UnaryOp::Relu), &[x]);
        let i = node(&mut g, Op::Identity, &[r]);
        let d = g.add_value("d", unknown_f32());
        let m = g.add_value("mask", TensorType::new(DType::Bool, Shape::unknown()));
        g.add_node("drop", Op::Dropout, vec![Some(i)], vec![d, m]);
        let nm = node(&mut g, Op::Unary(UnaryOp::Not), &[m]);
        let y = g.add_value("y", unknown_f32());
        g.add_node("id_out", Op::Identity, vec![Some(d)], vec![y]);
        g.outputs.extend([y, nm]);
        crate::infer_shapes::run(&mut g).unwrap();
        let after = check_pass(&g, |g| run(g).unwrap());
        assert_eq!(count_ops(&after, "Identity"), 0);
        assert_eq!(count_ops(&after, "Dropout"), 0);
        assert_eq!(after.outputs[0], r);
        assert_eq!(after.value(r).name, "y");
        assert!(after.const_data(m).is_some());
    }

    #[test]
    fn input_passthrough_to_output_is_kept() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[2]);
        let y = node(&mut g, Op::Identity, &[x]);
        g.outputs.push(y);
        crate::infer_shapes::run(&mut g).unwrap();
        let after = check_pass(&g, |g| run(g).unwrap());
        assert_eq!(count_ops(&after, "Identity"), 1);
        assert_eq!(after.value(x).name, "x");
    }
}
