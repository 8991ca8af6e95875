//! Removes nodes no graph output depends on. Constants nobody reads simply
//! stay unreferenced in the arena (the printer and the planner skip them).

use gapc_ir::{Graph, SecondaryMap, ValueId};

pub const NAME: &str = "eliminate_dead";

pub fn run(g: &mut Graph) {
    let mut needed: SecondaryMap<ValueId, bool> = SecondaryMap::new();
    for &o in &g.outputs {
        needed[o] = true;
    }
    let mut dead = Vec::new();
    for &n in g.order().iter().rev() {
        let node = g.node(n);
        if node.outputs.iter().any(|&o| needed[o]) {
            for v in node.inputs.iter().flatten() {
                needed[*v] = true;
            }
        } else {
            dead.push(n);
        }
    }
    for n in dead {
        g.remove_node(n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use gapc_ir::{Op, UnaryOp};

    #[test]
    fn removes_unreachable_chains_only() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[2]);
        let a = node(&mut g, Op::Unary(UnaryOp::Relu), &[x]);
        let b = node(&mut g, Op::Unary(UnaryOp::Exp), &[a]);
        let _c = node(&mut g, Op::Unary(UnaryOp::Tanh), &[b]);
        let d = node(&mut g, Op::Unary(UnaryOp::Sigmoid), &[a]);
        g.outputs.push(d);
        run(&mut g);
        assert_eq!(g.order().len(), 2);
        assert_eq!(count_ops(&g, "Exp") + count_ops(&g, "Tanh"), 0);
        gapc_ir::verify(&g).unwrap();
    }
}
