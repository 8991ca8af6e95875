//! Placement: which engine and kernel run each node, by modelled cost, with
//! the reason recorded for the report.

use crate::cost;
use gapc_ir::{BinaryOp, Graph, NodeId, Op, UnaryOp};
use gapc_program::{Engine, ExecPrecision, KernelKind};
use gapc_target::{Ne16Mode, Target};

/// Where a node runs and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Placement {
    pub engine: Engine,
    pub kernel: Option<KernelKind>,
    pub reason: String,
}

/// Ops that are views of their input (no data movement in NHWC/row-major).
pub fn is_alias(op: &Op) -> bool {
    matches!(
        op,
        Op::Reshape { .. }
            | Op::Flatten { .. }
            | Op::Squeeze
            | Op::Unsqueeze
            | Op::Identity
            | Op::Dropout
    )
}

/// Output shape of a node as u64 dims (canonical graphs are static).
/// Static dims of `v`; a scalar (rank 0) is planned as a one-element `[1]`
/// tensor so that every layer has at least one axis to tile.
pub fn value_dims(g: &Graph, v: gapc_ir::ValueId) -> Vec<u64> {
    let d: Vec<u64> = g
        .value(v)
        .ty
        .shape
        .static_dims()
        .map(|d| d.into_iter().map(|x| x as u64).collect())
        .unwrap_or_default();
    if d.is_empty() {
        vec![1]
    } else {
        d
    }
}

pub fn out_dims(g: &Graph, n: NodeId) -> Vec<u64> {
    g.node(n)
        .outputs
        .first()
        .map(|&v| value_dims(g, v))
        .unwrap_or_else(|| vec![1])
}

pub fn in_dims(g: &Graph, n: NodeId, i: usize) -> Vec<u64> {
    g.node(n)
        .input(i)
        .map(|v| value_dims(g, v))
        .unwrap_or_else(|| vec![1])
}

/// The NE16 mode a conv could use, or why none fits.
fn ne16_conv_mode(c: &gapc_ir::ConvAttrs, cin: u64, cout: u64) -> Result<Ne16Mode, String> {
    if c.dilations != [1, 1] {
        return Err(format!(
            "dilation {}x{}: NE16 has no dilated mode",
            c.dilations[0], c.dilations[1]
        ));
    }
    if c.strides[0] != c.strides[1] || c.strides[0] > 2 {
        return Err(format!(
            "stride {}x{}: NE16 supports 1 and 2",
            c.strides[0], c.strides[1]
        ));
    }
    match c.kernel {
        [3, 3] if c.group == 1 => Ok(Ne16Mode::Conv3x3),
        [3, 3] if c.group as u64 == cin && cin == cout => Ok(Ne16Mode::Conv3x3Dw),
        [1, 1] if c.group == 1 && c.strides == [1, 1] => Ok(Ne16Mode::Conv1x1),
        [1, 1] if c.group == 1 => Err("1x1 with stride 2: NE16 strides only in 3x3 modes".into()),
        [kh, kw] if c.group == 1 || c.group as u64 == cin => {
            Err(format!("{kh}x{kw} kernel: NE16 supports 3x3/1x1 only"))
        }
        _ => Err(format!(
            "grouped conv (group {}): NE16 supports dense and depthwise only",
            c.group
        )),
    }
}

/// Engine forced by an override glob, if any matches the node name.
fn overridden(
    name: &str,
    overrides: &[(String, crate::EngineChoice)],
) -> Option<crate::EngineChoice> {
    overrides
        .iter()
        .rev()
        .find(|(pat, _)| glob_match(pat, name))
        .map(|(_, e)| *e)
}

pub use gapc_program::glob_match;

/// The cluster kernel for a node at a precision.
pub fn cluster_kernel(op: &Op, prec: ExecPrecision) -> KernelKind {
    let int8 = matches!(prec, ExecPrecision::Int8 { .. });
    let f32_ = prec == ExecPrecision::F32;
    match op {
        Op::Conv(c) => {
            if int8 {
                if c.group > 1 {
                    KernelKind::ClusterDepthwiseInt8
                } else {
                    KernelKind::ClusterConvInt8
                }
            } else {
                KernelKind::ClusterConvF16
            }
        }
        Op::FullyConnected { .. } | Op::MatMul | Op::Gemm(_) => {
            if int8 {
                KernelKind::ClusterFcInt8
            } else {
                KernelKind::ClusterFcF16
            }
        }
        Op::MaxPool(_) | Op::AveragePool(_) | Op::GlobalAveragePool { .. } if int8 => {
            KernelKind::ClusterPoolInt8
        }
        Op::Binary(BinaryOp::Add | BinaryOp::Sub) if int8 => KernelKind::ClusterAddInt8,
        Op::LayerNorm { .. } if int8 => KernelKind::ClusterLayerNormInt8,
        Op::LayerNorm { .. } => KernelKind::ClusterLayerNormF16,
        Op::InstanceNorm { .. } | Op::BatchNorm { .. } if int8 => KernelKind::ClusterLayerNormInt8,
        Op::InstanceNorm { .. } | Op::BatchNorm { .. } => KernelKind::ClusterNormF16,
        Op::Softmax { .. } if int8 => KernelKind::ClusterSoftmaxInt8,
        Op::Softmax { .. } => KernelKind::ClusterSoftmaxF16,
        Op::Gather { .. } if !int8 => KernelKind::ClusterGatherF16,
        Op::ScatterElements { .. } if !int8 => KernelKind::ClusterScatterF16,
        Op::PatchCorr { .. } if prec == ExecPrecision::Fp16 => KernelKind::ClusterPatchCorrF16,
        Op::BundleAdjust { .. } if f32_ => KernelKind::ClusterBundleAdjustF32,
        Op::Cast { .. } => KernelKind::Convert,
        Op::Transpose { .. }
        | Op::Concat { .. }
        | Op::Slice
        | Op::Pad { .. }
        | Op::Expand
        | Op::Gather { .. }
        | Op::ScatterElements { .. }
        | Op::Where
        | Op::ConstantOfShape { .. }
        | Op::Shape { .. } => KernelKind::ClusterDataMove,
        _ if f32_ => KernelKind::ClusterElementwiseF32,
        _ if int8 => KernelKind::ClusterElementwiseInt8,
        _ => KernelKind::ClusterElementwiseF16,
    }
}

/// Places one node. `ne16_cycles`/`cluster_cycles` are whole-layer compute estimates.
pub fn place(
    g: &Graph,
    n: NodeId,
    prec: ExecPrecision,
    target: &Target,
    opts: &crate::PlanOptions,
) -> Placement {
    let overrides = &opts.engine_overrides;
    let node = g.node(n);
    let cores = target.cluster.workers;
    let cluster = Engine::Cluster { cores };
    if is_alias(&node.op) {
        return Placement {
            engine: Engine::Alias,
            kernel: None,
            reason: "view: output aliases the input buffer".into(),
        };
    }
    let ck = cluster_kernel(&node.op, prec);
    let forced = overridden(&node.name, overrides);
    let why_not_ne16: Result<(Ne16Mode, u64), String> = (|| {
        if !target.has_ne16() {
            return Err(format!("{}: no NE16 on this target", target.name));
        }
        let ExecPrecision::Int8 { weight_bits } = prec else {
            return Err(format!("{prec}: NE16 is int8 only"));
        };
        if let Some(why) = opts.ne16_inexact.get(&node.name) {
            return Err(why.clone());
        }
        let out = out_dims(g, n);
        match &node.op {
            Op::Conv(c) => {
                if out.first().copied().unwrap_or(1) > 1 {
                    // One NE16 job computes one image; the emitted code
                    // does not loop jobs over a batch.
                    return Err(format!("batch {}: NE16 jobs take one image", out[0]));
                }
                let cin = *in_dims(g, n, 0).last().unwrap_or(&0);
                let cout = *out.last().unwrap_or(&0);
                let mode = ne16_conv_mode(c, cin, cout)?;
                if node.input(1).and_then(|w| g.const_data(w)).is_none() {
                    return Err("weights are not constant".into());
                }
                let (h, w) = (
                    out.get(1).copied().unwrap_or(1),
                    out.get(2).copied().unwrap_or(1),
                );
                let cyc = target
                    .ne16_conv_cycles(
                        mode,
                        h,
                        w,
                        cin,
                        cout,
                        u32::from(weight_bits),
                        c.strides[0] as u32,
                        true,
                        true,
                    )
                    .map_err(|e| e.to_string())?;
                Ok((mode, cyc))
            }
            Op::FullyConnected { .. } => {
                let k = *in_dims(g, n, 0).last().unwrap_or(&0);
                let nout = *out.last().unwrap_or(&0);
                let rows: u64 = out.iter().rev().skip(1).product();
                if rows > 1 {
                    // One NE16 linear job computes one input row; the
                    // emitted code does not loop jobs over rows.
                    return Err(format!("{rows} rows: NE16 linear jobs take one row"));
                }
                let cyc = target
                    .ne16_conv_cycles(
                        Ne16Mode::Linear,
                        rows,
                        1,
                        k,
                        nout,
                        u32::from(weight_bits),
                        1,
                        true,
                        true,
                    )
                    .map_err(|e| e.to_string())?;
                Ok((Ne16Mode::Linear, cyc))
            }
            other => Err(format!("{}: not a conv/linear op", other.name())),
        }
    })();
    let cl_cycles = cost::layer_estimate(g, n, ck, prec, target);
    match why_not_ne16 {
        Err(why) => {
            let reason = if forced == Some(crate::EngineChoice::Ne16) {
                format!(
                    "override to NE16 ignored: {why}; cluster {}",
                    fmt_k(cl_cycles)
                )
            } else {
                why
            };
            Placement {
                engine: cluster,
                kernel: Some(ck),
                reason,
            }
        }
        Ok((mode, ne16)) => {
            let nk = match mode {
                Ne16Mode::Conv3x3 => KernelKind::Ne16Conv3x3,
                Ne16Mode::Conv3x3Dw => KernelKind::Ne16Depthwise3x3,
                Ne16Mode::Conv1x1 => KernelKind::Ne16Conv1x1,
                Ne16Mode::Linear => KernelKind::Ne16Linear,
            };
            let (use_ne16, reason) = match forced {
                Some(crate::EngineChoice::Ne16) => (true, "override: NE16".to_string()),
                Some(crate::EngineChoice::Cluster) => (false, "override: cluster".to_string()),
                None if ne16 <= cl_cycles => (
                    true,
                    format!(
                        "modeled NE16 {} <= cluster {}",
                        fmt_k(ne16),
                        fmt_k(cl_cycles)
                    ),
                ),
                None => (
                    false,
                    format!(
                        "modeled cluster {} < NE16 {}",
                        fmt_k(cl_cycles),
                        fmt_k(ne16)
                    ),
                ),
            };
            if use_ne16 {
                Placement {
                    engine: Engine::Ne16,
                    kernel: Some(nk),
                    reason,
                }
            } else {
                Placement {
                    engine: cluster,
                    kernel: Some(ck),
                    reason,
                }
            }
        }
    }
}

fn fmt_k(c: u64) -> String {
    if c >= 10_000_000 {
        format!("{:.1}M cycles", c as f64 / 1e6)
    } else {
        format!("{:.1}k cycles", c as f64 / 1e3)
    }
}

/// Unary ops whose fp16 kernel costs a transcendental per element.
pub fn is_transcendental(op: &Op) -> bool {
    matches!(
        op,
        Op::Unary(UnaryOp::Exp | UnaryOp::Sigmoid | UnaryOp::Tanh | UnaryOp::Sqrt)
            | Op::Binary(BinaryOp::Div | BinaryOp::Pow)
    )
}
