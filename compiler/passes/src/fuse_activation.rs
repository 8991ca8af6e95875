//! Conv/FullyConnected followed by Relu → the op with `activation = Relu`.
//!
//! Only when the Relu is the sole reader of the output and the output is not
//! a graph output. Clip(0, 6) stays a separate node (the back end has no
//! fused Relu6 yet).

use crate::util::{sole_user, take_output_name};
use gapc_ir::{Activation, Graph, Op, UnaryOp};

pub const NAME: &str = "fuse_activation";

pub fn run(g: &mut Graph) {
    for n in g.order().to_vec() {
        if !g.is_live(n) {
            continue;
        }
        let none = match &g.node(n).op {
            Op::Conv(c) => c.activation == Activation::None,
            Op::FullyConnected { activation } => *activation == Activation::None,
            _ => false,
        };
        let y = g.node(n).outputs[0];
        let Some(r) = sole_user(g, y).filter(|_| none) else {
            continue;
        };
        if g.node(r).op != Op::Unary(UnaryOp::Relu) {
            continue;
        }
        match &mut g.node_mut(n).op {
            Op::Conv(c) => c.activation = Activation::Relu,
            Op::FullyConnected { activation } => *activation = Activation::Relu,
            _ => {}
        }
        let out = g.node(r).outputs[0];
        take_output_name(g, y, out);
        g.replace_uses(out, y);
        g.remove_node(r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use gapc_ir::BinaryOp;

    #[test]
    fn relu_fuses_unless_output_is_shared() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 2, 4, 4]);
        let (y, cn) = conv(&mut g, x, 3, 2, 1, true, conv_attrs(3, 1));
        let r = node(&mut g, Op::Unary(UnaryOp::Relu), &[y]);
        let (y2, cn2) = conv(&mut g, r, 3, 3, 2, true, conv_attrs(1, 1));
        let r2 = node(&mut g, Op::Unary(UnaryOp::Relu), &[y2]);
        let s = node(&mut g, Op::Binary(BinaryOp::Add), &[r2, y2]);
        g.outputs.extend([s, r]);
        crate::infer_shapes::run(&mut g).unwrap();
        let after = check_pass(&g, run);
        assert!(matches!(&after.node(cn).op, Op::Conv(c) if c.activation == Activation::Relu));
        assert!(matches!(&after.node(cn2).op, Op::Conv(c) if c.activation == Activation::None));
        assert_eq!(count_ops(&after, "Relu"), 1);
        assert_eq!(after.outputs[1], y);
        assert_eq!(after.value(y).name, g.value(r).name);
    }
}
