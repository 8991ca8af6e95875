//! Dense layers with constant weights become `FullyConnected` (weight [N, K]).
//!
//! - `MatMul(A, W)` with `W` a constant [K, N] and A of rank >= 2 →
//!   `FC(A, Wᵀ)`; a following `Add` of a constant bias ([N], or [1..,N]) that
//!   is the MatMul's only reader becomes the FC bias.
//! - `Gemm(A, B, C?)` with A 2-D, B constant, C absent or a constant of
//!   [N]/[1,N]/scalar → `FC(op(A), alpha·op(B)ᵀ, beta·C)`; a constant C of
//!   [M, N] or [M, 1] → `Add(FC(op(A), alpha·op(B)ᵀ), beta·C)`; transA puts
//!   a `Transpose` of A before the FC.
//!
//! MatMul/Gemm of two activations stay as they are.

use crate::util::{const_f64, dims_of, f32_const, is_f32, sole_user, transpose_tensor};
use crate::PassError;
use gapc_ir::{Activation, BinaryOp, DType, Graph, NodeId, Op, Shape, Tensor, TensorType, ValueId};

pub const NAME: &str = "fuse_fc";

pub fn run(g: &mut Graph) -> Result<(), PassError> {
    for n in g.order().to_vec() {
        if !g.is_live(n) {
            continue;
        }
        match g.node(n).op.clone() {
            Op::MatMul => fuse_matmul(g, n),
            Op::Gemm(a) => fuse_gemm(g, n, a.alpha as f64, a.beta as f64, a.trans_a, a.trans_b),
            _ => {}
        }
    }
    Ok(())
}

/// A bias constant that broadcasts to the last axis only, as `n` values.
fn bias_values(g: &Graph, v: ValueId, n: usize) -> Option<Vec<f64>> {
    if !is_f32(g, v) {
        return None;
    }
    let d = dims_of(g, v)?;
    let last_ok = d.last().is_none_or(|&x| x == n || x == 1);
    if !last_ok || d.iter().rev().skip(1).any(|&x| x != 1) {
        return None;
    }
    let data = const_f64(g, v)?;
    match data.len() {
        1 => Some(vec![data[0]; n]),
        l if l == n => Some(data),
        _ => None,
    }
}

fn fuse_matmul(g: &mut Graph, n: NodeId) {
    let node = g.node(n);
    let (Some(a), Some(w)) = (node.input(0), node.input(1)) else {
        return;
    };
    let y = node.outputs[0];
    let Some(wt) = g.const_data(w).filter(|t| t.rank() == 2 && is_f32(g, w)) else {
        return;
    };
    if dims_of(g, a).is_none_or(|d| d.len() < 2) {
        return;
    }
    let nout = wt.dims()[1];
    let weight = transpose_tensor(wt, &[1, 0]);
    // An Add of a bias constant that alone reads the MatMul output.
    let mut bias = None;
    let mut out = y;
    let mut replaced = n;
    if let Some(add) = sole_user(g, y) {
        let an = g.node(add);
        if an.op == Op::Binary(BinaryOp::Add) {
            let other = if an.input(0) == Some(y) {
                an.input(1)
            } else {
                an.input(0)
            };
            if let Some(b) = other
                .filter(|&o| o != y)
                .and_then(|o| bias_values(g, o, nout))
            {
                if g.value(an.outputs[0]).ty == g.value(y).ty {
                    bias = Some(b);
                    out = an.outputs[0];
                    replaced = add;
                }
            }
        }
    }
    let name = g.node(n).name.clone();
    let wname = g.fresh_name(&format!("{name}.weight_nk"));
    let wv = g.add_const(wname, weight);
    let bv = bias.map(|b| f32_const(g, &format!("{name}.bias"), vec![nout], &b));
    replace_with_fc(g, n, replaced, a, wv, bv, out);
}

fn fuse_gemm(g: &mut Graph, n: NodeId, alpha: f64, beta: f64, trans_a: bool, trans_b: bool) {
    let node = g.node(n);
    let (Some(a), Some(b), c, y) = (node.input(0), node.input(1), node.input(2), node.outputs[0])
    else {
        return;
    };
    let Some(ad) = dims_of(g, a).filter(|d| d.len() == 2) else {
        return;
    };
    if !is_f32(g, b) || g.const_data(b).is_none() {
        return;
    }
    let Some(bt) = g.const_data(b).filter(|t| t.rank() == 2) else {
        return;
    };
    // FC wants [N, K]: B is [K, N] unless transB.
    let bt: Tensor = if trans_b {
        bt.clone()
    } else {
        transpose_tensor(bt, &[1, 0])
    };
    let nout = bt.dims()[0];
    let m = if trans_a { ad[1] } else { ad[0] };
    // C of [N]/[1,N]/scalar is the FC bias; a constant C of another shape
    // that broadcasts to [M, N] ([M, 1], [M, N]) is added after the FC.
    let (bias, add_c) = match c {
        Some(_) if beta == 0.0 => (None, None),
        Some(cv) => match bias_values(g, cv, nout) {
            Some(v) => (Some(v.iter().map(|x| x * beta).collect::<Vec<_>>()), None),
            None => match c_addend(g, cv, m, nout) {
                Some((dims, v)) => (
                    None,
                    Some((dims, v.iter().map(|x| x * beta).collect::<Vec<f64>>())),
                ),
                None => return,
            },
        },
        None => (None, None),
    };
    let Some(wdata) = bt.as_f32() else { return };
    let scaled: Vec<f64> = wdata.iter().map(|&w| w as f64 * alpha).collect();
    let name = g.node(n).name.clone();
    let wv = f32_const(g, &format!("{name}.weight_nk"), bt.dims().to_vec(), &scaled);
    let bv = bias.map(|bv| f32_const(g, &format!("{name}.bias"), vec![nout], &bv));
    let ty = |dims: &[usize]| TensorType {
        dtype: DType::F32,
        shape: Shape::known(dims),
    };
    // transA: the FC reads Aᵀ, a Transpose of A placed before it.
    let x = if trans_a {
        let at = g.add_value(g.fresh_name(&format!("{name}.a_t")), ty(&[ad[1], ad[0]]));
        g.insert_node_before(
            n,
            format!("{name}/transpose_a"),
            Op::Transpose {
                perm: Some(vec![1, 0]),
            },
            vec![Some(a)],
            vec![at],
        );
        at
    } else {
        a
    };
    match add_c {
        None => replace_with_fc(g, n, n, x, wv, bv, y),
        Some((dims, v)) => {
            let acc = g.add_value(g.fresh_name(&format!("{name}.ab")), ty(&[m, nout]));
            let cv = f32_const(g, &format!("{name}.c"), dims, &v);
            let add = g.insert_node_before(
                n,
                format!("{name}/add_c"),
                Op::Binary(BinaryOp::Add),
                vec![Some(acc), Some(cv)],
                vec![y],
            );
            // The FC goes before the Add that reads it.
            g.insert_node_before(
                add,
                name,
                Op::FullyConnected {
                    activation: Activation::None,
                },
                vec![Some(x), Some(wv), None],
                vec![acc],
            );
            g.remove_node(n);
        }
    }
}

/// A constant C that broadcasts to `[m, n]` but is not a per-column bias:
/// its dims (rank 2) and values.
fn c_addend(g: &Graph, v: ValueId, m: usize, n: usize) -> Option<(Vec<usize>, Vec<f64>)> {
    if !is_f32(g, v) {
        return None;
    }
    let d = dims_of(g, v)?;
    let d2 = match d.as_slice() {
        [r, c] => [*r, *c],
        [c] => [1, *c],
        _ => return None,
    };
    let fits = |got: usize, want: usize| got == want || got == 1;
    if !fits(d2[0], m) || !fits(d2[1], n) {
        return None;
    }
    Some((d2.to_vec(), const_f64(g, v)?))
}

/// Replaces `first..=last` (the MatMul/Gemm and maybe its bias Add) by one
/// FullyConnected node writing `out`, placed where `last` was.
fn replace_with_fc(
    g: &mut Graph,
    first: NodeId,
    last: NodeId,
    x: ValueId,
    w: ValueId,
    b: Option<ValueId>,
    out: ValueId,
) {
    let name = g.node(first).name.clone();
    g.insert_node_before(
        last,
        name,
        Op::FullyConnected {
            activation: Activation::None,
        },
        vec![Some(x), Some(w), b],
        vec![out],
    );
    g.remove_node(first);
    if last != first {
        g.remove_node(last);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use gapc_ir::GemmAttrs;

    #[test]
    fn matmul_with_bias_add_becomes_fc() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[2, 3, 4]);
        let w = g.add_const("w", rand_tensor(&[4, 5], 1));
        let m = node(&mut g, Op::MatMul, &[x, w]);
        let b = g.add_const("b", rand_tensor(&[5], 2));
        let y = node(&mut g, Op::Binary(BinaryOp::Add), &[b, m]);
        // MatMul of two activations stays.
        let x2 = input(&mut g, "x2", &[5, 2]);
        let z = node(&mut g, Op::MatMul, &[y, x2]);
        g.outputs.push(z);
        crate::infer_shapes::run(&mut g).unwrap();
        let after = check_pass(&g, |g| run(g).unwrap());
        assert_eq!(count_ops(&after, "FullyConnected"), 1);
        assert_eq!(count_ops(&after, "MatMul"), 1);
        assert_eq!(count_ops(&after, "Add"), 0);
        let fc = after.value(y).producer().unwrap();
        let wv = after.node(fc).input(1).unwrap();
        assert_eq!(static_of(&after, wv), vec![5, 4]);
    }

    #[test]
    fn gemm_variants_become_fc() {
        for (trans_b, cdims) in [
            (false, Some(vec![3])),
            (true, Some(vec![1, 3])),
            (true, None),
            (false, Some(vec![])),
        ] {
            let mut g = Graph::new("t");
            let a = input(&mut g, "a", &[2, 4]);
            let bd = if trans_b { [3, 4] } else { [4, 3] };
            let b = g.add_const("b", rand_tensor(&bd, 1));
            let c = cdims.map(|d| g.add_const("c", rand_tensor(&d, 2)));
            let gemm = GemmAttrs {
                alpha: 0.5,
                beta: 2.0,
                trans_a: false,
                trans_b,
            };
            let y = g.add(Op::Gemm(gemm), &[Some(a), Some(b), c]);
            g.outputs.push(y);
            crate::infer_shapes::run(&mut g).unwrap();
            let after = check_pass(&g, |g| run(g).unwrap());
            assert_eq!(
                count_ops(&after, "FullyConnected"),
                1,
                "{}",
                gapc_ir::print_graph(&after)
            );
        }
    }

    #[test]
    fn gemm_with_full_c_or_trans_a_becomes_fc_with_add_or_transpose() {
        // (transA, C dims): a full C and an [M, 1] C are added after the FC;
        // transA transposes A first. check_pass compares the interpreter's
        // outputs before and after.
        for (trans_a, cdims, adds) in [
            (false, Some(vec![2, 3]), 1),
            (true, Some(vec![2, 1]), 1),
            (true, Some(vec![1, 3]), 0),
            (true, None, 0),
        ] {
            let mut g = Graph::new("t");
            let a = input(&mut g, "a", if trans_a { &[4, 2] } else { &[2, 4] });
            let b = g.add_const("b", rand_tensor(&[4, 3], 1));
            let c = cdims.map(|d| g.add_const("c", rand_tensor(&d, 2)));
            let gemm = GemmAttrs {
                alpha: 0.5,
                beta: 2.0,
                trans_a,
                trans_b: false,
            };
            let y = g.add(Op::Gemm(gemm), &[Some(a), Some(b), c]);
            g.outputs.push(y);
            crate::infer_shapes::run(&mut g).unwrap();
            let after = check_pass(&g, |g| run(g).unwrap());
            let text = gapc_ir::print_graph(&after);
            assert_eq!(count_ops(&after, "Gemm"), 0, "{text}");
            assert_eq!(count_ops(&after, "FullyConnected"), 1, "{text}");
            assert_eq!(count_ops(&after, "Add"), adds, "{text}");
            assert_eq!(
                count_ops(&after, "Transpose"),
                usize::from(trans_a),
                "{text}"
            );
        }
    }

    #[test]
    fn gemm_of_two_activations_stays() {
        let mut g = Graph::new("t");
        let a = input(&mut g, "a", &[2, 4]);
        let b = input(&mut g, "b", &[4, 3]);
        let gemm = GemmAttrs {
            alpha: 1.0,
            beta: 1.0,
            trans_a: false,
            trans_b: false,
        };
        g.add(Op::Gemm(gemm), &[Some(a), Some(b), None]);
        crate::infer_shapes::run(&mut g).unwrap();
        run(&mut g).unwrap();
        assert_eq!(count_ops(&g, "Gemm"), 1);
    }
}
