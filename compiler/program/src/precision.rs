//! Precision side table: how each node computes and how each value is stored.
//!
//! It lives here (not in gapc-plan) because it is data that three phases share:
//! the quantizer fills it, the planner reads it, and every kernel in the Program
//! records the precision it runs at. The quantizer can depend on this small
//! crate without depending on the planning algorithms.

use gapc_ir::{BinaryOp, DType, Graph, NodeId, Op, UnaryOp, ValueId};
use gapc_target::Target;
use std::collections::BTreeMap;
use std::fmt;

/// Arithmetic a node's kernel runs with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ExecPrecision {
    /// int8 activations, `weight_bits`-bit weights, int32 accumulation.
    Int8 {
        weight_bits: u8,
    },
    Fp16,
    Bf16,
    F32,
}

impl ExecPrecision {
    /// Storage type of float-valued tensors this precision produces.
    pub fn storage(self) -> DType {
        match self {
            ExecPrecision::Int8 { .. } => DType::I8,
            ExecPrecision::Fp16 => DType::F16,
            ExecPrecision::Bf16 => DType::BF16,
            ExecPrecision::F32 => DType::F32,
        }
    }

    pub fn is_float16(self) -> bool {
        matches!(self, ExecPrecision::Fp16 | ExecPrecision::Bf16)
    }
}

impl fmt::Display for ExecPrecision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExecPrecision::Int8 { weight_bits } => write!(f, "int8/w{weight_bits}"),
            ExecPrecision::Fp16 => f.write_str("fp16"),
            ExecPrecision::Bf16 => f.write_str("bf16"),
            ExecPrecision::F32 => f.write_str("f32"),
        }
    }
}

/// Per node an [`ExecPrecision`], per value a storage [`DType`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Precisions {
    pub node: BTreeMap<NodeId, ExecPrecision>,
    pub value: BTreeMap<ValueId, DType>,
}

/// Storage of an index/mask value on the MCU: 32-bit indices, byte booleans.
fn integer_storage(dt: DType) -> DType {
    match dt {
        DType::I64 | DType::U64 | DType::I32 | DType::U32 => DType::I32,
        DType::Bool => DType::U8,
        other => other,
    }
}

impl Precisions {
    /// Precision of `n` (F32 when the table has no entry).
    pub fn exec(&self, n: NodeId) -> ExecPrecision {
        self.node.get(&n).copied().unwrap_or(ExecPrecision::F32)
    }

    /// Storage type of `v`: the table's entry, else the graph's type with
    /// indices narrowed to 32 bit.
    pub fn storage(&self, g: &Graph, v: ValueId) -> DType {
        self.value
            .get(&v)
            .copied()
            .unwrap_or_else(|| integer_storage(g.value(v).ty.dtype))
    }

    /// The project's default policy (until the quantizer assigns precisions):
    /// int8 for Conv/FC/MatMul/Gemm and for what can follow them without
    /// leaving the integer domain (pools, adds, relu, concat, data movement);
    /// fp16 for normalisations, softmax, the scatter-softmax aggregation
    /// (ScatterElements, Exp, Div, Gather of fp16 rows), sigmoid/tanh gates and
    /// any arithmetic reading an fp16 value. f32 is never chosen: every op of
    /// the canonical set has an int8 or fp16 kernel.
    pub fn default_policy(g: &Graph) -> Precisions {
        Self::policy(g, true)
    }

    /// [`Precisions::default_policy`] adapted to `target`: where the target has
    /// no fp16 hardware (GAP8), the fp16 ops use integer kernels
    /// (integer LayerNorm/softmax, int8 elementwise) instead.
    pub fn default_policy_for(g: &Graph, target: &Target) -> Precisions {
        Self::policy(g, target.fp16_available())
    }

    fn policy(g: &Graph, fp16: bool) -> Precisions {
        let int8 = ExecPrecision::Int8 { weight_bits: 8 };
        let float = if fp16 { ExecPrecision::Fp16 } else { int8 };
        let mut p = Precisions::default();
        // Float precision of the value (as produced so far).
        let mut produced: BTreeMap<ValueId, ExecPrecision> = BTreeMap::new();
        for &n in g.order() {
            let node = g.node(n);
            let float_inputs: Vec<ExecPrecision> = node
                .inputs
                .iter()
                .flatten()
                .filter(|v| g.value(**v).ty.dtype.is_float() && g.const_data(**v).is_none())
                .filter_map(|v| produced.get(v).copied())
                .collect();
            let any_float = float_inputs.iter().any(|e| e.is_float16());
            let follow = if any_float { float } else { int8 };
            let e = match &node.op {
                Op::Conv(_) | Op::MatMul | Op::Gemm(_) | Op::FullyConnected { .. } => int8,
                Op::MaxPool(_) | Op::AveragePool(_) | Op::GlobalAveragePool { .. } => follow,
                Op::Unary(UnaryOp::Relu)
                | Op::Clip
                | Op::LeakyRelu { .. }
                | Op::HardSigmoid { .. }
                | Op::HardSwish => follow,
                Op::Binary(BinaryOp::Add | BinaryOp::Sub | BinaryOp::Mul) => follow,
                Op::Binary(BinaryOp::Equal) => follow,
                Op::Concat { .. }
                | Op::Reshape { .. }
                | Op::Flatten { .. }
                | Op::Transpose { .. }
                | Op::Slice
                | Op::Squeeze
                | Op::Unsqueeze
                | Op::Expand
                | Op::Pad { .. }
                | Op::Identity
                | Op::Dropout
                | Op::Where
                | Op::Cast { .. }
                | Op::Shape { .. }
                | Op::ConstantOfShape { .. } => follow,
                Op::Gather { .. } | Op::ScatterElements { .. } => float,
                Op::LayerNorm { .. }
                | Op::InstanceNorm { .. }
                | Op::BatchNorm { .. }
                | Op::Softmax { .. }
                | Op::Reduce(_) => float,
                Op::Unary(
                    UnaryOp::Sigmoid | UnaryOp::Tanh | UnaryOp::Exp | UnaryOp::Sqrt | UnaryOp::Not,
                ) => float,
                Op::Binary(BinaryOp::Div | BinaryOp::Pow) => float,
                Op::Quantize { .. } | Op::Dequantize { .. } => follow,
                // Geometry: correlation in fp16 (as the paper); bundle
                // adjustment in f32, because bf16 storage is useless for it
                // (docs/quantization.md "BundleAdjust").
                Op::PatchCorr { .. } => ExecPrecision::Fp16,
                Op::BundleAdjust { .. } => ExecPrecision::F32,
            };
            p.node.insert(n, e);
            for &o in &node.outputs {
                produced.insert(o, e);
                let dt = g.value(o).ty.dtype;
                let st = if dt.is_float() {
                    e.storage()
                } else {
                    integer_storage(dt)
                };
                p.value.insert(o, st);
            }
        }
        // Graph inputs: stored as their first consumer computes.
        for &v in &g.inputs {
            let dt = g.value(v).ty.dtype;
            let st = if dt.is_float() {
                g.uses(v)
                    .first()
                    .map(|&(n, slot)| {
                        if g.node(n).op.keeps_f32_input(slot) {
                            DType::F32
                        } else {
                            p.exec(n).storage()
                        }
                    })
                    .unwrap_or(DType::I8)
            } else {
                integer_storage(dt)
            };
            p.value.insert(v, st);
        }
        p
    }
}
