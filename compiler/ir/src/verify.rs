//! Structural checks that hold between passes. A failure is a bug in gapc
//! (the importer rejects bad models with its own errors first), and the
//! message says so.

use crate::{Graph, NodeId, ValueId};
use cranelift_entity::SecondaryMap;

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum VerifyError {
    #[error("internal error (gapc bug): {node} reads {value} before anything defines it")]
    UseBeforeDef { node: String, value: ValueId },
    #[error("internal error (gapc bug): {value} is written by more than one node or is also an input/constant ({node})")]
    MultipleDefs { node: String, value: ValueId },
    #[error("internal error (gapc bug): {node} has {got} inputs, the op takes {min}..={max}")]
    InputArity {
        node: String,
        got: usize,
        min: usize,
        max: String,
    },
    #[error("internal error (gapc bug): {node} lacks required input #{index}")]
    MissingInput { node: String, index: usize },
    #[error("internal error (gapc bug): {node} has {got} outputs, the op makes {min}..={max}")]
    OutputArity {
        node: String,
        got: usize,
        min: usize,
        max: usize,
    },
    #[error("internal error (gapc bug): producer of {value} is recorded as {recorded:?} but {actual} writes it")]
    ProducerMismatch {
        value: ValueId,
        recorded: Option<NodeId>,
        actual: NodeId,
    },
    #[error("internal error (gapc bug): graph output {value} is never defined")]
    UndefinedOutput { value: ValueId },
    #[error(
        "internal error (gapc bug): constant {value} has type {declared} but data of type {actual}"
    )]
    ConstTypeMismatch {
        value: ValueId,
        declared: String,
        actual: String,
    },
    #[error("internal error (gapc bug): node {0} appears twice in the order")]
    DuplicateNode(NodeId),
}

/// Checks that the order is topological, every value has one definition,
/// arities fit the ops, recorded producers are right and constants match
/// their declared types.
pub fn verify(g: &Graph) -> Result<(), VerifyError> {
    let mut defined: SecondaryMap<ValueId, bool> = SecondaryMap::new();
    let mut seen: SecondaryMap<NodeId, bool> = SecondaryMap::new();
    for &v in &g.inputs {
        defined[v] = true;
    }
    for (v, val) in g.values.iter() {
        if let Some(t) = &val.init {
            if defined[v] {
                return Err(VerifyError::MultipleDefs {
                    node: "graph input".into(),
                    value: v,
                });
            }
            if t.ty() != val.ty {
                return Err(VerifyError::ConstTypeMismatch {
                    value: v,
                    declared: val.ty.to_string(),
                    actual: t.ty().to_string(),
                });
            }
            defined[v] = true;
        }
    }
    for &n in g.order() {
        if seen[n] {
            return Err(VerifyError::DuplicateNode(n));
        }
        seen[n] = true;
        let node = g.node(n);
        let (min, max) = node.op.input_arity();
        if node.inputs.len() < min || max.is_some_and(|m| node.inputs.len() > m) {
            return Err(VerifyError::InputArity {
                node: g.describe_node(n),
                got: node.inputs.len(),
                min,
                max: max.map_or("∞".to_string(), |m| m.to_string()),
            });
        }
        for (i, inp) in node.inputs.iter().enumerate() {
            match inp {
                None if i < node.op.required_inputs() => {
                    return Err(VerifyError::MissingInput {
                        node: g.describe_node(n),
                        index: i,
                    })
                }
                None => {}
                Some(v) if !defined[*v] => {
                    return Err(VerifyError::UseBeforeDef {
                        node: g.describe_node(n),
                        value: *v,
                    })
                }
                Some(_) => {}
            }
        }
        let (omin, omax) = node.op.output_arity();
        if node.outputs.len() < omin || node.outputs.len() > omax {
            return Err(VerifyError::OutputArity {
                node: g.describe_node(n),
                got: node.outputs.len(),
                min: omin,
                max: omax,
            });
        }
        for &o in &node.outputs {
            if defined[o] {
                return Err(VerifyError::MultipleDefs {
                    node: g.describe_node(n),
                    value: o,
                });
            }
            if g.value(o).producer() != Some(n) {
                return Err(VerifyError::ProducerMismatch {
                    value: o,
                    recorded: g.value(o).producer(),
                    actual: n,
                });
            }
            defined[o] = true;
        }
    }
    for &o in &g.outputs {
        if !defined[o] {
            return Err(VerifyError::UndefinedOutput { value: o });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DType, Op, Shape, TensorType, UnaryOp};

    #[test]
    fn catches_use_before_def_and_bad_arity() {
        let ty = TensorType::new(DType::F32, Shape::known(&[2]));
        let mut g = Graph::new("t");
        let x = g.add_input("x", ty.clone());
        let a = g.add_value("a", ty.clone());
        let b = g.add_value("b", ty.clone());
        g.add_node("n0", Op::Unary(UnaryOp::Relu), vec![Some(a)], vec![b]);
        g.add_node("n1", Op::Unary(UnaryOp::Relu), vec![Some(x)], vec![a]);
        g.outputs.push(b);
        assert!(matches!(verify(&g), Err(VerifyError::UseBeforeDef { .. })));
        g.sort_topologically().unwrap();
        assert_eq!(verify(&g), Ok(()));

        let c = g.add_value("c", ty);
        g.add_node("bad", Op::MatMul, vec![Some(x)], vec![c]);
        assert!(matches!(verify(&g), Err(VerifyError::InputArity { .. })));
    }
}
