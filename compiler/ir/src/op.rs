//! The closed set of operations.
//!
//! Import normalises ONNX's opset-versioned forms into one form per op: axes,
//! pads, clip bounds and the like that older opsets carried as attributes are
//! turned into constant inputs (the opset-13+ form), `Constant` nodes become
//! constant values, so that passes and executors see a single spelling.
//!
//! Spatial ops carry a [`Layout`]. `Nchw` is ONNX's: activations NCHW, conv
//! weights OIHW. `Nhwc` is what the GAP9 back end wants: activations NHWC,
//! conv weights OHWI (out, kh, kw, in/group).

use crate::{DType, Tensor};
use std::fmt::{self, Write};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Layout {
    Nchw,
    Nhwc,
}

/// An activation fused into the op that produces its input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Activation {
    None,
    Relu,
}

/// ONNX `auto_pad`; anything but `NotSet` is resolved into explicit pads once
/// the input shape is known.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AutoPad {
    NotSet,
    SameUpper,
    SameLower,
    Valid,
}

/// 2-D convolution. Inputs: x, weight, optional bias.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvAttrs {
    /// Kernel height, width.
    pub kernel: [usize; 2],
    pub strides: [usize; 2],
    /// Top, left, bottom, right.
    pub pads: [usize; 4],
    pub dilations: [usize; 2],
    pub auto_pad: AutoPad,
    pub group: usize,
    pub layout: Layout,
    pub activation: Activation,
}

/// Max/average pooling over a 2-D window. Input: x.
#[derive(Clone, Debug, PartialEq)]
pub struct PoolAttrs {
    pub kernel: [usize; 2],
    pub strides: [usize; 2],
    /// Top, left, bottom, right.
    pub pads: [usize; 4],
    pub dilations: [usize; 2],
    pub auto_pad: AutoPad,
    pub ceil_mode: bool,
    /// Average pooling only: divide by the full window, padding included.
    pub count_include_pad: bool,
    pub layout: Layout,
}

/// ONNX Gemm: `alpha·op(A)·op(B) + beta·C`. Inputs: A, B, optional C.
#[derive(Clone, Debug, PartialEq)]
pub struct GemmAttrs {
    pub alpha: f32,
    pub beta: f32,
    pub trans_a: bool,
    pub trans_b: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BinaryOp {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
    Equal,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum UnaryOp {
    Relu,
    Sigmoid,
    Tanh,
    Exp,
    Sqrt,
    Not,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ReduceOp {
    Sum,
    Mean,
    Max,
}

/// Inputs: data, optional axes (int64 1-D).
#[derive(Clone, Debug, PartialEq)]
pub struct ReduceAttrs {
    pub op: ReduceOp,
    pub keepdims: bool,
    /// With no axes: reduce nothing (true) or everything (false).
    pub noop_with_empty_axes: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScatterReduction {
    None,
    Add,
    Mul,
    Max,
    Min,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PadMode {
    Constant,
    Reflect,
    Edge,
}

/// Every operation gapc knows. Inputs are listed per variant; optional ones
/// are `None` in [`crate::Node::inputs`].
#[derive(Clone, Debug, PartialEq)]
pub enum Op {
    /// x, weight, bias?
    Conv(ConvAttrs),
    /// A, B (numpy matmul semantics).
    MatMul,
    /// A, B, C?
    Gemm(GemmAttrs),
    /// Canonical dense layer: x [.., K], weight [N, K], bias [N]? → [.., N].
    FullyConnected { activation: Activation },
    /// a, b (numpy broadcasting).
    Binary(BinaryOp),
    /// x
    Unary(UnaryOp),
    /// x
    LeakyRelu { alpha: f32 },
    /// x: `max(0, min(1, alpha·x + beta))` (ONNX HardSigmoid).
    HardSigmoid { alpha: f32, beta: f32 },
    /// x: `x·max(0, min(1, x/6 + 1/2))` (ONNX HardSwish, opset 14).
    HardSwish,
    /// x, min?, max? (scalars)
    Clip,
    /// x
    MaxPool(PoolAttrs),
    /// x
    AveragePool(PoolAttrs),
    /// x
    GlobalAveragePool { layout: Layout },
    /// x, scale, bias, mean, var
    BatchNorm { epsilon: f32, layout: Layout },
    /// x, scale, bias
    InstanceNorm { epsilon: f32, layout: Layout },
    /// x, scale, bias? — normalises over axes `axis..rank`.
    LayerNorm { axis: i64, epsilon: f32 },
    /// x. `legacy_2d`: opset < 13 semantics (flatten to 2-D at `axis`).
    Softmax { axis: i64, legacy_2d: bool },
    /// data, shape
    Reshape { allowzero: bool },
    /// x
    Flatten { axis: i64 },
    /// x. `None`: reverse the axes.
    Transpose { perm: Option<Vec<usize>> },
    /// x0, x1, ...
    Concat { axis: i64 },
    /// data, starts, ends, axes?, steps?
    Slice,
    /// data, axes?
    Squeeze,
    /// data, axes
    Unsqueeze,
    /// data, indices
    Gather { axis: i64 },
    /// data, indices, updates
    ScatterElements {
        axis: i64,
        reduction: ScatterReduction,
    },
    /// x → int64 1-D
    Shape { start: i64, end: Option<i64> },
    /// shape → tensor filled with `value` (a one-element tensor).
    ConstantOfShape { value: Tensor },
    /// data, shape
    Expand,
    /// cond, x, y
    Where,
    /// data, axes?
    Reduce(ReduceAttrs),
    /// x
    Cast { to: DType },
    /// data, pads, constant_value?, axes?
    Pad { mode: PadMode },
    /// x
    Identity,
    /// data, ratio?, training_mode? → out, mask?  (inference: identity)
    Dropout,
    /// x (float) → int8/uint8 `to`: q = clamp(round_half_even(x / scale) + zero_point).
    /// An explicit storage conversion inserted by quantization.
    Quantize {
        scale: f32,
        zero_point: i32,
        to: DType,
    },
    /// q (int8/uint8) → float `to`: x = scale · (q − zero_point).
    Dequantize {
        scale: f32,
        zero_point: i32,
        to: DType,
    },
    /// ai.gapc PatchCorr (docs/custom-ops.md): gmap [P,C,3,3], fmap [F,C,H,W],
    /// coords [E,2,3,3], kk [E], jj [E] → corr [E, 2r+1, 2r+1, 3, 3].
    PatchCorr { radius: usize },
    /// ai.gapc BundleAdjust (docs/custom-ops.md): poses [N,7], patches [P,3],
    /// intrinsics [4], target [E,2], weight [E,2], ii, jj, kk [E]
    /// → poses_out [N,7], patches_out [P,3].
    BundleAdjust {
        t0: usize,
        iterations: usize,
        lmbda: f32,
        ep: f32,
    },
}

impl Op {
    /// The ONNX-style name, used in messages and the text IR.
    pub fn name(&self) -> &'static str {
        match self {
            Op::Conv(_) => "Conv",
            Op::MatMul => "MatMul",
            Op::Gemm(_) => "Gemm",
            Op::FullyConnected { .. } => "FullyConnected",
            Op::Binary(b) => match b {
                BinaryOp::Add => "Add",
                BinaryOp::Sub => "Sub",
                BinaryOp::Mul => "Mul",
                BinaryOp::Div => "Div",
                BinaryOp::Pow => "Pow",
                BinaryOp::Equal => "Equal",
            },
            Op::Unary(u) => match u {
                UnaryOp::Relu => "Relu",
                UnaryOp::Sigmoid => "Sigmoid",
                UnaryOp::Tanh => "Tanh",
                UnaryOp::Exp => "Exp",
                UnaryOp::Sqrt => "Sqrt",
                UnaryOp::Not => "Not",
            },
            Op::LeakyRelu { .. } => "LeakyRelu",
            Op::HardSigmoid { .. } => "HardSigmoid",
            Op::HardSwish => "HardSwish",
            Op::Clip => "Clip",
            Op::MaxPool(_) => "MaxPool",
            Op::AveragePool(_) => "AveragePool",
            Op::GlobalAveragePool { .. } => "GlobalAveragePool",
            Op::BatchNorm { .. } => "BatchNormalization",
            Op::InstanceNorm { .. } => "InstanceNormalization",
            Op::LayerNorm { .. } => "LayerNormalization",
            Op::Softmax { .. } => "Softmax",
            Op::Reshape { .. } => "Reshape",
            Op::Flatten { .. } => "Flatten",
            Op::Transpose { .. } => "Transpose",
            Op::Concat { .. } => "Concat",
            Op::Slice => "Slice",
            Op::Squeeze => "Squeeze",
            Op::Unsqueeze => "Unsqueeze",
            Op::Gather { .. } => "Gather",
            Op::ScatterElements { .. } => "ScatterElements",
            Op::Shape { .. } => "Shape",
            Op::ConstantOfShape { .. } => "ConstantOfShape",
            Op::Expand => "Expand",
            Op::Where => "Where",
            Op::Reduce(r) => match r.op {
                ReduceOp::Sum => "ReduceSum",
                ReduceOp::Mean => "ReduceMean",
                ReduceOp::Max => "ReduceMax",
            },
            Op::Cast { .. } => "Cast",
            Op::Pad { .. } => "Pad",
            Op::Identity => "Identity",
            Op::Dropout => "Dropout",
            Op::Quantize { .. } => "Quantize",
            Op::Dequantize { .. } => "Dequantize",
            Op::PatchCorr { .. } => "PatchCorr",
            Op::BundleAdjust { .. } => "BundleAdjust",
        }
    }

    /// Allowed number of inputs (min, max; `None` = unbounded), counting
    /// absent optional inputs.
    pub fn input_arity(&self) -> (usize, Option<usize>) {
        match self {
            Op::Conv(_) | Op::Gemm(_) | Op::FullyConnected { .. } => (2, Some(3)),
            Op::MatMul | Op::Binary(_) => (2, Some(2)),
            Op::Unary(_)
            | Op::LeakyRelu { .. }
            | Op::HardSigmoid { .. }
            | Op::HardSwish
            | Op::MaxPool(_)
            | Op::AveragePool(_)
            | Op::GlobalAveragePool { .. }
            | Op::Softmax { .. }
            | Op::Flatten { .. }
            | Op::Transpose { .. }
            | Op::Shape { .. }
            | Op::ConstantOfShape { .. }
            | Op::Cast { .. }
            | Op::Quantize { .. }
            | Op::Dequantize { .. }
            | Op::Identity => (1, Some(1)),
            Op::Clip => (1, Some(3)),
            Op::BatchNorm { .. } => (5, Some(5)),
            Op::InstanceNorm { .. } => (3, Some(3)),
            Op::LayerNorm { .. } => (2, Some(3)),
            Op::Reshape { .. } | Op::Expand | Op::Gather { .. } => (2, Some(2)),
            Op::Concat { .. } => (1, None),
            Op::Slice => (3, Some(5)),
            Op::Squeeze | Op::Reduce(_) => (1, Some(2)),
            Op::Unsqueeze => (2, Some(2)),
            Op::ScatterElements { .. } | Op::Where => (3, Some(3)),
            Op::Pad { .. } => (2, Some(4)),
            Op::Dropout => (1, Some(3)),
            Op::PatchCorr { .. } => (5, Some(5)),
            Op::BundleAdjust { .. } => (8, Some(8)),
        }
    }

    /// Allowed number of outputs (min, max).
    pub fn output_arity(&self) -> (usize, usize) {
        match self {
            Op::Dropout => (1, 2),
            Op::BundleAdjust { .. } => (2, 2),
            _ => (1, 1),
        }
    }

    /// Float inputs a low-precision kernel of this op still reads as f32
    /// (never narrowed by the quantizer or the planner): PatchCorr's `coords`,
    /// because an f16 pixel coordinate near 64 is quantized to 1/32 pixel,
    /// a 3 % error of the bilinear weights (docs/numerics.md "PatchCorr").
    pub fn keeps_f32_input(&self, slot: usize) -> bool {
        matches!(self, Op::PatchCorr { .. }) && slot == 2
    }

    /// Inputs that must be present (the rest are optional and may be `None`).
    pub fn required_inputs(&self) -> usize {
        self.input_arity().0
    }

    /// Attributes as a compact, deterministic string for the text IR.
    pub fn attrs_string(&self) -> String {
        let mut s = String::new();
        match self {
            Op::Conv(c) => {
                let _ = write!(
                    s,
                    "k={}x{} s={}x{} p={},{},{},{} d={}x{} g={} {}",
                    c.kernel[0],
                    c.kernel[1],
                    c.strides[0],
                    c.strides[1],
                    c.pads[0],
                    c.pads[1],
                    c.pads[2],
                    c.pads[3],
                    c.dilations[0],
                    c.dilations[1],
                    c.group,
                    c.layout
                );
                push_auto_pad(&mut s, c.auto_pad);
                if c.activation != Activation::None {
                    let _ = write!(s, " act={}", c.activation);
                }
            }
            Op::MaxPool(p) | Op::AveragePool(p) => {
                let _ = write!(
                    s,
                    "k={}x{} s={}x{} p={},{},{},{} d={}x{} {}",
                    p.kernel[0],
                    p.kernel[1],
                    p.strides[0],
                    p.strides[1],
                    p.pads[0],
                    p.pads[1],
                    p.pads[2],
                    p.pads[3],
                    p.dilations[0],
                    p.dilations[1],
                    p.layout
                );
                push_auto_pad(&mut s, p.auto_pad);
                if p.ceil_mode {
                    s.push_str(" ceil");
                }
                if p.count_include_pad {
                    s.push_str(" count_include_pad");
                }
            }
            Op::Gemm(g) => {
                let _ = write!(s, "alpha={} beta={}", g.alpha, g.beta);
                if g.trans_a {
                    s.push_str(" transA");
                }
                if g.trans_b {
                    s.push_str(" transB");
                }
            }
            Op::FullyConnected { activation } => {
                if *activation != Activation::None {
                    let _ = write!(s, "act={activation}");
                }
            }
            Op::LeakyRelu { alpha } => {
                let _ = write!(s, "alpha={alpha}");
            }
            Op::HardSigmoid { alpha, beta } => {
                let _ = write!(s, "alpha={alpha} beta={beta}");
            }
            Op::GlobalAveragePool { layout } => {
                let _ = write!(s, "{layout}");
            }
            Op::BatchNorm { epsilon, layout } | Op::InstanceNorm { epsilon, layout } => {
                let _ = write!(s, "eps={epsilon} {layout}");
            }
            Op::LayerNorm { axis, epsilon } => {
                let _ = write!(s, "axis={axis} eps={epsilon}");
            }
            Op::Softmax { axis, legacy_2d } => {
                let _ = write!(s, "axis={axis}");
                if *legacy_2d {
                    s.push_str(" legacy_2d");
                }
            }
            Op::Reshape { allowzero } => {
                if *allowzero {
                    s.push_str("allowzero");
                }
            }
            Op::Flatten { axis } | Op::Concat { axis } | Op::Gather { axis } => {
                let _ = write!(s, "axis={axis}");
            }
            Op::Transpose { perm } => match perm {
                Some(p) => {
                    let _ = write!(s, "perm={p:?}");
                }
                None => s.push_str("perm=reverse"),
            },
            Op::ScatterElements { axis, reduction } => {
                let _ = write!(s, "axis={axis} reduction={reduction:?}");
            }
            Op::Shape { start, end } => {
                let _ = write!(s, "start={start}");
                if let Some(e) = end {
                    let _ = write!(s, " end={e}");
                }
            }
            Op::ConstantOfShape { value } => {
                let v = value.data().to_f64_vec();
                let _ = write!(
                    s,
                    "value={}:{}",
                    value.dtype(),
                    v.first().copied().unwrap_or(0.0)
                );
            }
            Op::Reduce(r) => {
                let _ = write!(s, "keepdims={}", r.keepdims as u8);
                if r.noop_with_empty_axes {
                    s.push_str(" noop_with_empty_axes");
                }
            }
            Op::Cast { to } => {
                let _ = write!(s, "to={to}");
            }
            Op::Pad { mode } => {
                let _ = write!(s, "mode={mode:?}");
            }
            Op::Quantize {
                scale,
                zero_point,
                to,
            }
            | Op::Dequantize {
                scale,
                zero_point,
                to,
            } => {
                let _ = write!(s, "scale={scale:e} zp={zero_point} to={to}");
            }
            Op::PatchCorr { radius } => {
                let _ = write!(s, "radius={radius}");
            }
            Op::BundleAdjust {
                t0,
                iterations,
                lmbda,
                ep,
            } => {
                let _ = write!(
                    s,
                    "t0={t0} iterations={iterations} lmbda={lmbda:e} ep={ep:e}"
                );
            }
            Op::MatMul
            | Op::Binary(_)
            | Op::Unary(_)
            | Op::Clip
            | Op::HardSwish
            | Op::Slice
            | Op::Squeeze
            | Op::Unsqueeze
            | Op::Expand
            | Op::Where
            | Op::Identity
            | Op::Dropout => {}
        }
        s
    }
}

fn push_auto_pad(s: &mut String, a: AutoPad) {
    match a {
        AutoPad::NotSet => {}
        AutoPad::SameUpper => s.push_str(" auto_pad=SAME_UPPER"),
        AutoPad::SameLower => s.push_str(" auto_pad=SAME_LOWER"),
        AutoPad::Valid => s.push_str(" auto_pad=VALID"),
    }
}

impl fmt::Display for Layout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Layout::Nchw => "NCHW",
            Layout::Nhwc => "NHWC",
        })
    }
}

impl fmt::Display for Activation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Activation::None => "none",
            Activation::Relu => "relu",
        })
    }
}
