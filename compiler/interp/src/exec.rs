//! Whole-graph execution: bind inputs, run nodes in order, free each
//! intermediate after its last use, collect outputs.

use crate::{eval_op, InterpError};
use gapc_ir::{Dim, EntityRef, Graph, NodeId, Tensor, Value, ValueId};

/// A live value: borrowed from the caller or the graph, or produced here.
enum Slot<'a> {
    Borrowed(&'a Tensor),
    Owned(Tensor),
}

impl Slot<'_> {
    fn get(&self) -> &Tensor {
        match self {
            Slot::Borrowed(t) => t,
            Slot::Owned(t) => t,
        }
    }
}

/// Live values by id (a plain Vec: `Slot` borrows, so it is not `Clone`
/// as `SecondaryMap` would need).
struct Env<'a> {
    slots: Vec<Option<Slot<'a>>>,
}

impl<'a> std::ops::Index<ValueId> for Env<'a> {
    type Output = Option<Slot<'a>>;
    fn index(&self, v: ValueId) -> &Self::Output {
        self.slots.get(v.index()).unwrap_or(&None)
    }
}

impl<'a> Env<'a> {
    fn set(&mut self, v: ValueId, s: Option<Slot<'a>>) {
        if let Some(x) = self.slots.get_mut(v.index()) {
            *x = s;
        }
    }
}

/// Does `t` fit the declared type of graph input `v`?
fn check_input(v: &Value, t: &Tensor) -> Result<(), InterpError> {
    let mismatch = || InterpError::InputMismatch {
        name: v.name.clone(),
        expected: v.ty.to_string(),
        got: t.ty().to_string(),
    };
    if t.dtype() != v.ty.dtype {
        return Err(mismatch());
    }
    if let Some(dims) = v.ty.shape.dims() {
        if dims.len() != t.rank() {
            return Err(mismatch());
        }
        for (d, &e) in dims.iter().zip(t.dims()) {
            if let Dim::Known(k) = d {
                if *k != e {
                    return Err(mismatch());
                }
            }
        }
    }
    Ok(())
}

pub(crate) fn execute(
    graph: &Graph,
    inputs: &[(String, Tensor)],
    observe: &mut dyn FnMut(NodeId, &[Tensor]),
) -> Result<Vec<(String, Tensor)>, InterpError> {
    let mut env = Env {
        slots: (0..graph.values.len()).map(|_| None).collect(),
    };
    for (name, _) in inputs {
        if !graph.inputs.iter().any(|&v| &graph.value(v).name == name) {
            let known: Vec<&str> = graph
                .inputs
                .iter()
                .map(|&v| graph.value(v).name.as_str())
                .collect();
            return Err(InterpError::InputMismatch {
                name: name.clone(),
                expected: format!("one of the graph inputs {known:?}"),
                got: "a tensor for an unknown input".into(),
            });
        }
    }
    for &v in &graph.inputs {
        let val = graph.value(v);
        match inputs.iter().find(|(n, _)| *n == val.name) {
            Some((_, t)) => {
                check_input(val, t)?;
                env.set(v, Some(Slot::Borrowed(t)));
            }
            // ONNX lets an initializer double as a default for a graph input
            None if val.init.is_some() => {}
            None => return Err(InterpError::MissingInput(val.name.clone())),
        }
    }
    let mut uses = graph.use_counts();
    for &id in graph.order() {
        let node = graph.node(id);
        let attribute = |message: String| InterpError::Node {
            node: graph.describe_node(id),
            message,
        };
        let mut args: Vec<Option<&Tensor>> = Vec::with_capacity(node.inputs.len());
        for inp in &node.inputs {
            match inp {
                None => args.push(None),
                Some(v) => match (env[*v].as_ref(), graph.const_data(*v)) {
                    (Some(s), _) => args.push(Some(s.get())),
                    (None, Some(c)) => args.push(Some(c)),
                    (None, None) => {
                        return Err(attribute(format!(
                            "input '{}' has no value (not computed yet)",
                            graph.value(*v).name
                        )))
                    }
                },
            }
        }
        let outs = eval_op(&node.op, &args).map_err(|e| attribute(e.0))?;
        drop(args);
        if outs.len() < node.outputs.len() {
            return Err(attribute(format!(
                "produced {} outputs, the node has {}",
                outs.len(),
                node.outputs.len()
            )));
        }
        observe(id, &outs[..node.outputs.len()]);
        for (&v, t) in node.outputs.iter().zip(outs) {
            if uses[v] > 0 {
                env.set(v, Some(Slot::Owned(t)));
            }
        }
        // free what this node was the last reader of
        for v in node.inputs.iter().flatten() {
            uses[*v] = uses[*v].saturating_sub(1);
            if uses[*v] == 0 {
                env.set(*v, None);
            }
        }
    }
    let mut result = Vec::with_capacity(graph.outputs.len());
    for &o in &graph.outputs {
        let name = graph.value(o).name.clone();
        let t = match (env[o].as_ref(), graph.const_data(o)) {
            (Some(s), _) => s.get().clone(),
            (None, Some(c)) => c.clone(),
            (None, None) => {
                return Err(InterpError::Node {
                    node: format!("graph output '{name}'"),
                    message: "no node produced it".into(),
                })
            }
        };
        result.push((name, t));
    }
    Ok(result)
}
