//! Folds per-channel affine ops that follow a Conv into its weights and bias:
//!
//! - `BatchNorm(conv(x))` with constant parameters: `s = scale/sqrt(var+eps)`,
//!   `W' = W·s` (per output channel), `b' = (b - mean)·s + bias`;
//! - `Mul(conv(x), c)` with `c` constant and scalar or per-channel:
//!   `W' = W·c`, `b' = b·c`;
//! - `Add(conv(x), c)` with `c` constant per-channel or scalar: `b' = b + c`.
//!
//! Only when the Conv output is read by that op alone and is not a graph
//! output. The output channel is axis 0 of the weight in both OIHW and OHWI
//! and in group convs too, so scaling weight rows per output channel is right
//! for any group. Arithmetic is f64, rounded once to f32. New weight and bias
//! constants are made (the originals may be shared).
//!
//! A BatchNorm that cannot be folded stays a `BatchNorm` node: the back end
//! runs it as a per-channel affine, and keeping the op keeps `inspect` output
//! readable.

use crate::util::{const_f64, f32_const, is_f32, sole_user, take_output_name};
use crate::PassError;
use gapc_ir::{BinaryOp, Graph, Layout, NodeId, Op, ValueId};

pub const NAME: &str = "fold_batchnorm";

pub fn run(g: &mut Graph) -> Result<(), PassError> {
    // Folding one op can enable the next (Conv→Mul→Add), so repeat.
    loop {
        let mut changed = false;
        for n in g.order().to_vec() {
            if g.is_live(n) && try_fold(g, n) {
                changed = true;
            }
        }
        if !changed {
            return Ok(());
        }
    }
}

/// Per-output-channel (scale, shift) of the affine op `m` applied to the
/// Conv output `y` with `cout` channels, if `m` is one we fold.
fn affine_of(
    g: &Graph,
    m: NodeId,
    y: ValueId,
    cout: usize,
    layout: Layout,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let node = g.node(m);
    match &node.op {
        Op::BatchNorm { epsilon, layout: l } if *l == layout && node.input(0) == Some(y) => {
            let p: Vec<Vec<f64>> = (1..5)
                .map(|i| node.input(i).and_then(|v| const_f64(g, v)))
                .collect::<Option<_>>()?;
            if p.iter().any(|v| v.len() != cout) {
                return None;
            }
            let (scale, bias, mean, var) = (&p[0], &p[1], &p[2], &p[3]);
            let s: Vec<f64> = (0..cout)
                .map(|c| scale[c] / (var[c] + *epsilon as f64).sqrt())
                .collect();
            let t = (0..cout).map(|c| bias[c] - mean[c] * s[c]).collect();
            Some((s, t))
        }
        Op::Binary(op @ (BinaryOp::Mul | BinaryOp::Add)) => {
            let other = if node.input(0) == Some(y) {
                node.input(1)?
            } else {
                node.input(0)?
            };
            if other == y {
                return None;
            }
            let c = per_channel(g, other, cout, layout)?;
            Some(match op {
                BinaryOp::Mul => (c, vec![0.0; cout]),
                _ => (vec![1.0; cout], c),
            })
        }
        _ => None,
    }
}

/// The values of a constant that broadcasts against a 4-D conv output only
/// along the channel axis (or is a scalar), one per channel.
fn per_channel(g: &Graph, v: ValueId, cout: usize, layout: Layout) -> Option<Vec<f64>> {
    if !is_f32(g, v) {
        return None;
    }
    let t = g.const_data(v)?;
    let data = const_f64(g, v)?;
    let d = t.dims();
    if d.len() > 4 {
        return None;
    }
    let ch_axis = match layout {
        Layout::Nchw => 1,
        Layout::Nhwc => 3,
    };
    // Right-align the constant's dims with the 4-D output.
    let off = 4 - d.len();
    for (i, &e) in d.iter().enumerate() {
        if e != 1 && !(i + off == ch_axis && e == cout) {
            return None;
        }
    }
    match data.len() {
        1 => Some(vec![data[0]; cout]),
        n if n == cout => Some(data),
        _ => None,
    }
}

fn try_fold(g: &mut Graph, conv: NodeId) -> bool {
    let Op::Conv(attrs) = &g.node(conv).op else {
        return false;
    };
    let layout = attrs.layout;
    let node = g.node(conv);
    let (Some(x), Some(wv), bv, y) = (node.input(0), node.input(1), node.input(2), node.outputs[0])
    else {
        return false;
    };
    let Some(m) = sole_user(g, y) else {
        return false;
    };
    let Some(w) = g.const_data(wv).filter(|_| is_f32(g, wv)) else {
        return false;
    };
    let wdims = w.dims().to_vec();
    let Some(&cout) = wdims.first() else {
        return false;
    };
    let Some(wdata) = const_f64(g, wv) else {
        return false;
    };
    let bias = match bv {
        None => vec![0.0; cout],
        Some(b) => match const_f64(g, b) {
            Some(v) if v.len() == cout => v,
            _ => return false,
        },
    };
    let Some((s, t)) = affine_of(g, m, y, cout, layout) else {
        return false;
    };
    // The affine op's output must have the conv's shape (no broadcasting up).
    let out = g.node(m).outputs[0];
    if g.value(out).ty != g.value(y).ty {
        return false;
    }
    let per = wdata.len() / cout;
    let new_w: Vec<f64> = wdata
        .iter()
        .enumerate()
        .map(|(i, &w)| w * s[i / per])
        .collect();
    let new_b: Vec<f64> = (0..cout).map(|c| bias[c] * s[c] + t[c]).collect();
    let base = g.node(conv).name.clone();
    let w2 = f32_const(g, &format!("{base}.weight_folded"), wdims, &new_w);
    let b2 = f32_const(g, &format!("{base}.bias_folded"), vec![cout], &new_b);
    let cn = g.node_mut(conv);
    cn.inputs = vec![Some(x), Some(w2), Some(b2)];
    // The conv now computes the affine op's output: it takes its name and
    // its readers.
    take_output_name(g, y, out);
    g.replace_uses(out, y);
    g.remove_node(m);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use gapc_ir::Tensor;

    fn bn(g: &mut Graph, x: ValueId, c: usize, seed: u64) -> ValueId {
        let scale = g.add_const("s", rand_tensor(&[c], seed));
        let bias = g.add_const("b", rand_tensor(&[c], seed + 1));
        let mean = g.add_const("m", rand_tensor(&[c], seed + 2));
        let var = Tensor::from_f32(
            vec![c],
            rand_vec(c, seed + 3)
                .iter()
                .map(|v| v.abs() + 0.1)
                .collect(),
        )
        .unwrap();
        let var = g.add_const("v", var);
        node(
            g,
            Op::BatchNorm {
                epsilon: 1e-5,
                layout: Layout::Nchw,
            },
            &[x, scale, bias, mean, var],
        )
    }

    #[test]
    fn bn_folds_into_conv_and_group_conv() {
        for (group, bias) in [(1, false), (2, true), (4, true)] {
            let mut g = Graph::new("t");
            let x = input(&mut g, "x", &[1, 4, 6, 6]);
            let (y, _) = conv(
                &mut g,
                x,
                8,
                4,
                3,
                bias,
                gapc_ir::ConvAttrs {
                    group,
                    ..conv_attrs(3, 1)
                },
            );
            let z = bn(&mut g, y, 8, 10);
            g.outputs.push(z);
            crate::infer_shapes::run(&mut g).unwrap();
            let after = check_pass(&g, |g| run(g).unwrap());
            assert_eq!(count_ops(&after, "BatchNormalization"), 0);
            assert_eq!(after.outputs, vec![y]);
            assert_eq!(after.value(y).name, g.value(z).name);
        }
    }

    #[test]
    fn mul_add_chain_folds_and_bn_on_shared_conv_output_stays() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 3, 5, 5]);
        let (y, _) = conv(&mut g, x, 4, 3, 1, true, conv_attrs(3, 1));
        let s = g.add_const("s", rand_tensor(&[1, 4, 1, 1], 5));
        let m = node(&mut g, Op::Binary(BinaryOp::Mul), &[s, y]);
        let c = g.add_const("c", rand_tensor(&[4, 1, 1], 6));
        let a = node(&mut g, Op::Binary(BinaryOp::Add), &[m, c]);
        let (y2, _) = conv(&mut g, a, 4, 4, 2, false, conv_attrs(1, 1));
        let b = bn(&mut g, y2, 4, 20);
        g.outputs.extend([b, y2]);
        crate::infer_shapes::run(&mut g).unwrap();
        let after = check_pass(&g, |g| run(g).unwrap());
        assert_eq!(count_ops(&after, "Mul") + count_ops(&after, "Add"), 0);
        // y2 is a graph output, so its BatchNorm cannot fold.
        assert_eq!(count_ops(&after, "BatchNormalization"), 1);
    }

    #[test]
    fn spatial_constant_is_not_folded() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 3, 5, 5]);
        let (y, _) = conv(&mut g, x, 4, 3, 1, true, conv_attrs(3, 1));
        let c = g.add_const("c", rand_tensor(&[1, 1, 5, 5], 6));
        let a = node(&mut g, Op::Binary(BinaryOp::Add), &[y, c]);
        g.outputs.push(a);
        crate::infer_shapes::run(&mut g).unwrap();
        run(&mut g).unwrap();
        assert_eq!(count_ops(&g, "Add"), 1);
    }
}
