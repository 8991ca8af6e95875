//! Storage conversions: every kernel reads its float-valued operands in the
//! storage type of its own precision (int8 kernels int8, fp16 kernels fp16,
//! ...). Where a producer stored a value differently, a conversion node is
//! inserted before the first consumer that needs it (`Op::Cast` to the
//! value's own graph type, so the graph's meaning is unchanged; the planner
//! runs it as a cluster `Convert` layer). Constants need no run-time
//! conversion: their storage is set to what the consumer reads (the emitter
//! converts them when it writes the weights), duplicated when two consumers
//! need different types.

use gapc_ir::{DType, Graph, NodeId, Op, ValueId};
use gapc_program::{ExecPrecision, Precisions};
use std::collections::{BTreeMap, BTreeSet};

/// A graph with the conversions it needs, and what each inserted node is for.
pub struct Converted {
    pub graph: Graph,
    pub precs: Precisions,
    /// Inserted conversion node -> (consumer it serves, from, to).
    pub inserted: BTreeMap<NodeId, Conversion>,
}

#[derive(Clone, Copy, Debug)]
pub struct Conversion {
    pub consumer: NodeId,
    pub from: DType,
    pub to: DType,
}

/// Ops that convert by nature or do not read their input's elements.
fn exempt(op: &Op) -> bool {
    matches!(
        op,
        Op::Cast { .. } | Op::Quantize { .. } | Op::Dequantize { .. } | Op::Shape { .. }
    )
}

/// Storage the kernel of `n` reads input `v` in, when it is prescribed.
fn required(g: &Graph, precs: &Precisions, n: NodeId, v: ValueId) -> Option<DType> {
    let node = g.node(n);
    if exempt(&node.op) || !g.value(v).ty.dtype.is_float() {
        return None;
    }
    let slot = node.inputs.iter().position(|i| *i == Some(v));
    if slot.is_some_and(|s| node.op.keeps_f32_input(s)) {
        return Some(DType::F32);
    }
    Some(precs.exec(n).storage())
}

/// Mismatched operands of live nodes, in order: (node, input slot, value, needed).
fn mismatches(g: &Graph, precs: &Precisions) -> Vec<(NodeId, usize, ValueId, DType)> {
    let mut out = Vec::new();
    for &n in g.order() {
        for (i, v) in g.node(n).inputs.iter().enumerate() {
            let Some(v) = *v else { continue };
            if let Some(need) = required(g, precs, n, v) {
                if precs.storage(g, v) != need {
                    out.push((n, i, v, need));
                }
            }
        }
    }
    out
}

/// The graph with conversions inserted, or `None` when every operand already
/// has the storage its kernel reads (the common case needs no copy).
pub fn insert_conversions(g: &Graph, precs: &Precisions) -> Option<Converted> {
    let todo = mismatches(g, precs);
    if todo.is_empty() {
        return None;
    }
    // What every consumer of each constant reads it as (its storage when unprescribed).
    let mut const_needs: BTreeMap<ValueId, BTreeSet<DType>> = BTreeMap::new();
    // A constant graph output keeps its own storage (the reference's output).
    for &v in &g.outputs {
        if g.const_data(v).is_some() {
            const_needs
                .entry(v)
                .or_default()
                .insert(precs.storage(g, v));
        }
    }
    for &n in g.order() {
        for v in g.node(n).inputs.iter().flatten() {
            if g.const_data(*v).is_some() {
                let need = required(g, precs, n, *v).unwrap_or_else(|| precs.storage(g, *v));
                const_needs.entry(*v).or_default().insert(need);
            }
        }
    }
    let mut graph = g.clone();
    let mut precs = precs.clone();
    let mut inserted = BTreeMap::new();
    // One conversion (or constant copy) per (value, storage), shared by later consumers.
    let mut made: BTreeMap<(ValueId, DType), ValueId> = BTreeMap::new();
    for (n, slot, v, need) in todo {
        let from = precs.storage(&graph, v);
        let new = if let Some(&c) = made.get(&(v, need)) {
            c
        } else if let Some(t) = graph.const_data(v).cloned() {
            if const_needs.get(&v).is_some_and(|s| s.len() == 1) {
                // Every consumer reads it the same way: store it so.
                precs.value.insert(v, need);
                made.insert((v, need), v);
                v
            } else {
                let name = format!("{}.{}", graph.value(v).name, dtype_tag(need));
                let c = graph.add_const(name, t);
                precs.value.insert(c, need);
                made.insert((v, need), c);
                c
            }
        } else {
            let consumer = graph.node(n).name.clone();
            let ty = graph.value(v).ty.clone();
            let to_graph = ty.dtype;
            let name = format!("{consumer}.in{slot}.to_{}", dtype_tag(need));
            let out = graph.add_value(name.clone(), ty);
            let c = graph.insert_node_before(
                n,
                name,
                Op::Cast { to: to_graph },
                vec![Some(v)],
                vec![out],
            );
            precs.node.insert(c, precision_of_storage(need));
            precs.value.insert(out, need);
            inserted.insert(
                c,
                Conversion {
                    consumer: n,
                    from,
                    to: need,
                },
            );
            made.insert((v, need), out);
            out
        };
        graph.node_mut(n).inputs[slot] = Some(new);
    }
    Some(Converted {
        graph,
        precs,
        inserted,
    })
}

fn dtype_tag(d: DType) -> &'static str {
    match d {
        DType::I8 => "i8",
        DType::F16 => "f16",
        DType::BF16 => "bf16",
        DType::F32 => "f32",
        _ => "conv",
    }
}

/// The precision a conversion into `d` runs at (recorded on its layer).
fn precision_of_storage(d: DType) -> ExecPrecision {
    match d {
        DType::F16 => ExecPrecision::Fp16,
        DType::BF16 => ExecPrecision::Bf16,
        DType::F32 => ExecPrecision::F32,
        _ => ExecPrecision::Int8 { weight_bits: 8 },
    }
}
