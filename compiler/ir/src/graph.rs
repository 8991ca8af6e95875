use crate::{Op, Tensor, TensorType};
use cranelift_entity::{entity_impl, PrimaryMap, SecondaryMap};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Id of a [`Value`] in [`Graph::values`].
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ValueId(u32);
entity_impl!(ValueId, "%");

/// Id of a [`Node`] in [`Graph::nodes`].
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(u32);
entity_impl!(NodeId, "n");

/// A tensor in the graph: a graph input, a constant, or a node output.
#[derive(Clone, Debug)]
pub struct Value {
    /// The name it had in the model (or one a pass made up); for messages.
    pub name: String,
    pub ty: TensorType,
    /// Constant data (ONNX initializer or folded result).
    pub init: Option<Tensor>,
    /// The node that writes it; maintained by [`Graph`] (set by `add_node`,
    /// cleared by `remove_node`).
    producer: Option<NodeId>,
}

impl Value {
    pub fn producer(&self) -> Option<NodeId> {
        self.producer
    }
}

/// An operation applied to values.
#[derive(Clone, Debug)]
pub struct Node {
    /// The ONNX node name (or a made-up one), for messages and reports.
    pub name: String,
    pub op: Op,
    /// `None` for an absent optional input.
    pub inputs: Vec<Option<ValueId>>,
    pub outputs: Vec<ValueId>,
}

impl Node {
    /// The `i`th input if present.
    pub fn input(&self, i: usize) -> Option<ValueId> {
        self.inputs.get(i).copied().flatten()
    }
}

/// A dataflow graph: arenas of values and nodes plus a topological node order.
///
/// Nodes removed by a pass stay in the arena (ids are never reused) but leave
/// the order; [`Graph::order`] is the set of live nodes.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    pub name: String,
    /// Default-domain opset the model was written against.
    pub opset: i64,
    /// `metadata_props` of the model, in file order.
    pub metadata: Vec<(String, String)>,
    pub values: PrimaryMap<ValueId, Value>,
    pub nodes: PrimaryMap<NodeId, Node>,
    pub inputs: Vec<ValueId>,
    pub outputs: Vec<ValueId>,
    order: Vec<NodeId>,
}

/// The graph has a cycle through this node (so it cannot be ordered).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CycleAt(pub NodeId);

impl Graph {
    pub fn new(name: impl Into<String>) -> Graph {
        Graph {
            name: name.into(),
            ..Graph::default()
        }
    }

    /// Adds a value nobody writes yet.
    pub fn add_value(&mut self, name: impl Into<String>, ty: TensorType) -> ValueId {
        self.values.push(Value {
            name: name.into(),
            ty,
            init: None,
            producer: None,
        })
    }

    /// Adds a graph input.
    pub fn add_input(&mut self, name: impl Into<String>, ty: TensorType) -> ValueId {
        let v = self.add_value(name, ty);
        self.inputs.push(v);
        v
    }

    /// Adds a constant; its type is the tensor's.
    pub fn add_const(&mut self, name: impl Into<String>, t: Tensor) -> ValueId {
        let ty = t.ty();
        self.values.push(Value {
            name: name.into(),
            ty,
            init: Some(t),
            producer: None,
        })
    }

    /// Appends a node at the end of the order and records it as the producer
    /// of its outputs.
    pub fn add_node(
        &mut self,
        name: impl Into<String>,
        op: Op,
        inputs: Vec<Option<ValueId>>,
        outputs: Vec<ValueId>,
    ) -> NodeId {
        let id = self.push_node(name.into(), op, inputs, outputs);
        self.order.push(id);
        id
    }

    /// Inserts a node just before `before` in the order.
    pub fn insert_node_before(
        &mut self,
        before: NodeId,
        name: impl Into<String>,
        op: Op,
        inputs: Vec<Option<ValueId>>,
        outputs: Vec<ValueId>,
    ) -> NodeId {
        let id = self.push_node(name.into(), op, inputs, outputs);
        let pos = self
            .order
            .iter()
            .position(|&n| n == before)
            .unwrap_or(self.order.len());
        self.order.insert(pos, id);
        id
    }

    fn push_node(
        &mut self,
        name: String,
        op: Op,
        inputs: Vec<Option<ValueId>>,
        outputs: Vec<ValueId>,
    ) -> NodeId {
        let id = self.nodes.push(Node {
            name,
            op,
            inputs,
            outputs: outputs.clone(),
        });
        for v in outputs {
            self.values[v].producer = Some(id);
        }
        id
    }

    /// Takes a node out of the order; its outputs lose their producer.
    pub fn remove_node(&mut self, id: NodeId) {
        self.order.retain(|&n| n != id);
        for i in 0..self.nodes[id].outputs.len() {
            let v = self.nodes[id].outputs[i];
            if self.values[v].producer == Some(id) {
                self.values[v].producer = None;
            }
        }
    }

    /// Turns a node output into a constant: the node goes, the value stays
    /// with the same id, so its uses need no rewiring.
    pub fn make_const(&mut self, v: ValueId, t: Tensor) {
        if let Some(p) = self.values[v].producer {
            self.remove_node(p);
        }
        self.values[v].ty = t.ty();
        self.values[v].init = Some(t);
    }

    /// Live nodes in topological order.
    pub fn order(&self) -> &[NodeId] {
        &self.order
    }

    pub fn is_live(&self, id: NodeId) -> bool {
        self.order.contains(&id)
    }

    pub fn node(&self, id: NodeId) -> &Node {
        &self.nodes[id]
    }

    pub fn node_mut(&mut self, id: NodeId) -> &mut Node {
        &mut self.nodes[id]
    }

    pub fn value(&self, id: ValueId) -> &Value {
        &self.values[id]
    }

    pub fn value_mut(&mut self, id: ValueId) -> &mut Value {
        &mut self.values[id]
    }

    /// Constant data of `v`, if it is a constant.
    pub fn const_data(&self, v: ValueId) -> Option<&Tensor> {
        self.values[v].init.as_ref()
    }

    /// Rewires every use of `old` (node inputs and graph outputs) to `new`.
    pub fn replace_uses(&mut self, old: ValueId, new: ValueId) {
        for &n in &self.order {
            for inp in self.nodes[n].inputs.iter_mut() {
                if *inp == Some(old) {
                    *inp = Some(new);
                }
            }
        }
        for o in self.outputs.iter_mut() {
            if *o == old {
                *o = new;
            }
        }
    }

    /// (node, input slot) pairs of live nodes that read `v`, in order.
    pub fn uses(&self, v: ValueId) -> Vec<(NodeId, usize)> {
        let mut out = Vec::new();
        for &n in &self.order {
            for (i, inp) in self.nodes[n].inputs.iter().enumerate() {
                if *inp == Some(v) {
                    out.push((n, i));
                }
            }
        }
        out
    }

    /// How many live node inputs plus graph outputs read each value.
    pub fn use_counts(&self) -> SecondaryMap<ValueId, usize> {
        let mut counts = SecondaryMap::new();
        for &n in &self.order {
            for v in self.nodes[n].inputs.iter().flatten() {
                counts[*v] += 1;
            }
        }
        for &o in &self.outputs {
            counts[o] += 1;
        }
        counts
    }

    pub fn is_graph_output(&self, v: ValueId) -> bool {
        self.outputs.contains(&v)
    }

    /// Reorders the live nodes topologically: Kahn's algorithm that always
    /// takes the ready node that came first in the current order, so a graph
    /// already in order keeps it and the result never depends on hashing.
    /// (petgraph's toposort is DFS-based and would reshuffle file order.)
    pub fn sort_topologically(&mut self) -> Result<(), CycleAt> {
        let pos: SecondaryMap<NodeId, usize> = {
            let mut m = SecondaryMap::with_default(usize::MAX);
            for (i, &n) in self.order.iter().enumerate() {
                m[n] = i;
            }
            m
        };
        let live = |n: NodeId| pos[n] != usize::MAX;
        let mut indegree: SecondaryMap<NodeId, usize> = SecondaryMap::new();
        let mut readers: SecondaryMap<NodeId, Vec<NodeId>> = SecondaryMap::new();
        for &n in &self.order {
            for v in self.nodes[n].inputs.iter().flatten() {
                if let Some(p) = self.values[*v].producer {
                    if live(p) {
                        indegree[n] += 1;
                        readers[p].push(n);
                    }
                }
            }
        }
        let mut ready: BinaryHeap<Reverse<(usize, NodeId)>> = self
            .order
            .iter()
            .filter(|&&n| indegree[n] == 0)
            .map(|&n| Reverse((pos[n], n)))
            .collect();
        let mut sorted = Vec::with_capacity(self.order.len());
        while let Some(Reverse((_, n))) = ready.pop() {
            sorted.push(n);
            for &r in &readers[n] {
                indegree[r] -= 1;
                if indegree[r] == 0 {
                    ready.push(Reverse((pos[r], r)));
                }
            }
        }
        if sorted.len() != self.order.len() {
            let stuck = self
                .order
                .iter()
                .copied()
                .find(|&n| indegree[n] > 0)
                .unwrap_or(self.order[0]);
            return Err(CycleAt(stuck));
        }
        self.order = sorted;
        Ok(())
    }

    /// A value name not used yet, derived from `base`.
    pub fn fresh_name(&self, base: &str) -> String {
        let taken = |s: &str| self.values.values().any(|v| v.name == s);
        if !taken(base) {
            return base.to_string();
        }
        (1..)
            .map(|i| format!("{base}_{i}"))
            .find(|s| !taken(s))
            .unwrap_or_else(|| base.to_string())
    }

    /// Describes a node for messages: `node #12 '/conv1/Conv' (Conv)`, where
    /// the number is its position in the order.
    pub fn describe_node(&self, id: NodeId) -> String {
        let idx = self.order.iter().position(|&n| n == id);
        let node = &self.nodes[id];
        match idx {
            Some(i) => format!("node #{i} '{}' ({})", node.name, node.op.name()),
            None => format!("removed node '{}' ({})", node.name, node.op.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DType, Shape, UnaryOp};

    fn f32v(g: &mut Graph, name: &str) -> ValueId {
        g.add_value(name, TensorType::new(DType::F32, Shape::known(&[2])))
    }

    #[test]
    fn topo_sort_keeps_file_order_when_possible_and_finds_cycles() {
        let mut g = Graph::new("t");
        let x = g.add_input("x", TensorType::new(DType::F32, Shape::known(&[2])));
        let a = f32v(&mut g, "a");
        let b = f32v(&mut g, "b");
        // b = relu(a) listed before a = relu(x)
        let nb = g.add_node("nb", Op::Unary(UnaryOp::Relu), vec![Some(a)], vec![b]);
        let na = g.add_node("na", Op::Unary(UnaryOp::Relu), vec![Some(x)], vec![a]);
        g.sort_topologically().unwrap();
        assert_eq!(g.order(), &[na, nb]);

        // make a depend on b: cycle
        g.node_mut(na).inputs[0] = Some(b);
        assert!(g.sort_topologically().is_err());
    }

    #[test]
    fn make_const_removes_producer() {
        let mut g = Graph::new("t");
        let x = g.add_input("x", TensorType::new(DType::F32, Shape::known(&[2])));
        let a = f32v(&mut g, "a");
        let n = g.add_node("n", Op::Unary(UnaryOp::Relu), vec![Some(x)], vec![a]);
        g.make_const(a, Tensor::from_f32(vec![2], vec![1.0, 2.0]).unwrap());
        assert!(!g.is_live(n));
        assert!(g.value(a).producer().is_none());
        assert!(g.const_data(a).is_some());
    }
}
