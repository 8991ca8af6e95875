//! Per-node cost figures for `gapc inspect`: multiply-accumulates, parameter
//! counts and the peak of live activation bytes. They need static shapes
//! (run `infer_shapes` first) and work on graphs before and after fusion
//! and in either layout; values without a static shape count as 0.

use gapc_ir::{Graph, Layout, NodeId, Op, ValueId};

fn dims(g: &Graph, v: Option<ValueId>) -> Option<Vec<usize>> {
    g.value(v?).ty.shape.static_dims()
}

fn prod(d: &[usize]) -> u64 {
    d.iter().map(|&x| x as u64).product()
}

/// Multiply-accumulates of one node: Conv `N·Cout·Cin/group·kh·kw·Hout·Wout`,
/// MatMul/Gemm/FullyConnected `M·K·N` with batch dims multiplied in,
/// PatchCorr `edges·9·(2r+2)²·C`; 0 for everything else.
pub fn node_macs(g: &Graph, n: NodeId) -> u64 {
    let node = g.node(n);
    let out = dims(g, node.outputs.first().copied());
    let inp = |i: usize| dims(g, node.input(i));
    let macs = || -> Option<u64> {
        let out = out?;
        match &node.op {
            Op::Conv(c) => {
                let w = inp(1)?;
                let cin_per_group = match c.layout {
                    Layout::Nchw => *w.get(1)?,
                    Layout::Nhwc => *w.get(3)?,
                };
                // Every output element takes Cin/group·kh·kw products.
                Some(prod(&out) * (cin_per_group * c.kernel[0] * c.kernel[1]) as u64)
            }
            Op::MatMul => {
                let a = inp(0)?;
                Some(prod(&out) * *a.last()? as u64)
            }
            Op::Gemm(ga) => {
                let a = inp(0)?;
                let k = if ga.trans_a { *a.first()? } else { *a.get(1)? };
                Some(prod(&out) * k as u64)
            }
            Op::FullyConnected { .. } => Some(prod(&out) * *inp(1)?.get(1)? as u64),
            // The dot products over the 8x8 integer tap window of every patch
            // pixel (docs/custom-ops.md; what the paper's accounting counts).
            Op::PatchCorr { radius } => {
                let edges = *inp(2)?.first()? as u64;
                let channels = *inp(0)?.get(1)? as u64;
                let taps = (2 * *radius as u64 + 2).pow(2);
                Some(edges * 9 * taps * channels)
            }
            _ => Some(0),
        }
    };
    macs().unwrap_or(0)
}

/// Elements of the constant weight/bias/statistics inputs of a node:
/// Conv/FC/Gemm/MatMul constant operands, BatchNorm/InstanceNorm/LayerNorm
/// scale, bias, mean and var. 0 for other ops.
pub fn node_params(g: &Graph, n: NodeId) -> u64 {
    let node = g.node(n);
    let slots: std::ops::Range<usize> = match node.op {
        Op::Conv(_) | Op::FullyConnected { .. } | Op::Gemm(_) | Op::MatMul => 0..3,
        Op::BatchNorm { .. } | Op::InstanceNorm { .. } | Op::LayerNorm { .. } => 1..5,
        _ => 0..0,
    };
    slots
        .filter_map(|i| node.input(i))
        .filter_map(|v| g.const_data(v))
        .map(|t| t.len() as u64)
        .sum()
}

/// Maximum, over the node order, of the bytes of non-constant values live at
/// that node. A value is live from its producer (graph start for inputs) to
/// its last reader (graph end for outputs).
pub fn peak_activation_bytes(g: &Graph) -> u64 {
    let order = g.order();
    let steps = order.len().max(1);
    // delta[i]: bytes becoming live at step i minus those dying before it.
    let mut delta = vec![0i128; steps + 1];
    let mut first: gapc_ir::SecondaryMap<ValueId, usize> =
        gapc_ir::SecondaryMap::with_default(usize::MAX);
    let mut last: gapc_ir::SecondaryMap<ValueId, usize> = gapc_ir::SecondaryMap::new();
    for &v in &g.inputs {
        first[v] = 0;
    }
    for (i, &n) in order.iter().enumerate() {
        for &o in &g.node(n).outputs {
            first[o] = first[o].min(i);
            last[o] = last[o].max(i);
        }
        for &v in g.node(n).inputs.iter().flatten() {
            last[v] = last[v].max(i);
        }
    }
    for &o in &g.outputs {
        last[o] = steps - 1;
    }
    for (v, val) in g.values.iter() {
        if val.init.is_some() || first[v] == usize::MAX {
            continue;
        }
        let bytes = val.ty.size_bytes().unwrap_or(0) as i128;
        delta[first[v]] += bytes;
        delta[last[v].max(first[v]) + 1] -= bytes;
    }
    let mut live = 0i128;
    let mut peak = 0i128;
    for d in &delta[..steps] {
        live += d;
        peak = peak.max(live);
    }
    peak as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use gapc_ir::{GemmAttrs, UnaryOp};

    #[test]
    fn macs_params_and_peak() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 4, 8, 8]);
        let attrs = gapc_ir::ConvAttrs {
            group: 2,
            ..conv_attrs(3, 2)
        };
        let (y, cn) = conv(&mut g, x, 6, 4, 1, true, attrs);
        let r = node(&mut g, Op::Unary(UnaryOp::Relu), &[y]);
        let a = input(&mut g, "a", &[3, 5]);
        let b = g.add_const("b", rand_tensor(&[5, 7], 2));
        let gm = g.add(
            Op::Gemm(GemmAttrs {
                alpha: 1.0,
                beta: 1.0,
                trans_a: false,
                trans_b: false,
            }),
            &[Some(a), Some(b), None],
        );
        let bb = input(&mut g, "bb", &[2, 5, 7]);
        let mm = node(&mut g, Op::MatMul, &[a, bb]);
        g.outputs.extend([r, gm, mm]);
        crate::infer_shapes::run(&mut g).unwrap();
        // out [1,6,4,4]; Cin/group = 2; 3x3
        assert_eq!(node_macs(&g, cn), 6 * 16 * 2 * 9);
        assert_eq!(node_params(&g, cn), 6 * 2 * 9 + 6);
        let order = g.order().to_vec();
        assert_eq!(node_macs(&g, order[1]), 0);
        assert_eq!(node_macs(&g, order[2]), 3 * 5 * 7);
        assert_eq!(node_params(&g, order[2]), 35);
        assert_eq!(node_macs(&g, order[3]), 2 * 3 * 5 * 7);
        assert_eq!(node_params(&g, order[3]), 0);
        // At the conv every input plus its output are live:
        // x 256 + a 15 + bb 70 + y 96 floats; later y dies but outputs stay.
        assert_eq!(peak_activation_bytes(&g), 4 * (256 + 15 + 70 + 96));
    }
}
