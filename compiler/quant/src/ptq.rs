//! Building the quantized graph: storage per value, exact integer
//! parameters per int8 node, explicit conversion nodes.
//!
//! int8 scheme (matches NE16 and the cluster kernels, docs/quantization.md):
//! - activations: int8 per tensor, asymmetric (`x = s·(q − zp)`), range from
//!   the observer; ReLU outputs get `zp = −128`, so the fused ReLU is NE16's
//!   plain int8 clip `[−128, 127]`.
//! - weights: symmetric per output channel, `bits` ∈ 2..=8, `q ∈ ±(2^(b−1)−1)`.
//! - bias: int32 at scale `s_x·s_w[c]`, folded with the input zero point:
//!   `bias' = bias − zp_x·Σw[c]` (padding reads `zp_x`, i.e. real zero).
//! - requantization: per channel `choose_multiplier(s_x·s_w[c]/s_y, 16 bit)`,
//!   `requantize(acc, ·)`; NE16 parameters via `ne16_fold` when they fit.
//! - MatMul of two int8 tensors (on request): `Σ (q_a − zp_a)(q_b − zp_b)`,
//!   one per-tensor `choose_multiplier(s_a·s_b/s_out)`.

use crate::calibrate::{int8_params, Calibration};
use crate::policy::{Assignment, Prec};
use crate::{QuantError, QuantOptions};
use gapc_ir::{
    Activation, BinaryOp, DType, Data, Graph, Node, NodeId, Op, SecondaryMap, Tensor, UnaryOp,
    ValueId,
};
use gapc_numerics::elementwise::{avgpool_multiplier, choose_add_params, AddParams};
use gapc_numerics::float::{bf16_from_f32, f16_from_f32};
use gapc_numerics::int8::{
    choose_multiplier, int8_acc_range, ne16_exact_multiplier, ne16_exact_range, ne16_fold,
    Multiplier, Ne16Norm, Requant, ScaleBits,
};
use std::collections::BTreeMap;

/// Requantization scale width of every int8 node (NE16 NORM_BITS = 16).
pub const SCALE_BITS: ScaleBits = ScaleBits::B16;

/// How a value is stored.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub enum Storage {
    /// Float graph interface or an f32 node.
    #[default]
    F32,
    F16,
    BF16,
    /// int8 per tensor: `x = scale·(q − zero_point)`.
    Int8 {
        scale: f32,
        zero_point: i32,
    },
    /// Weights: int8 container, symmetric per output channel.
    Int8PerChannel {
        scales: Vec<f32>,
        bits: u8,
    },
    /// Bias at scale `s_x·s_w[c]` (already folded with the input zero point).
    Int32 {
        scales: Vec<f32>,
    },
    /// Not a float tensor (indices, shapes, masks): kept as it is.
    Native,
}

impl Storage {
    pub fn name(&self) -> String {
        match self {
            Storage::F32 => "f32".into(),
            Storage::F16 => "f16".into(),
            Storage::BF16 => "bf16".into(),
            Storage::Int8 { .. } => "i8".into(),
            Storage::Int8PerChannel { bits, .. } => format!("i8/w{bits}"),
            Storage::Int32 { .. } => "i32".into(),
            Storage::Native => "native".into(),
        }
    }

    fn of_float(p: Prec) -> Storage {
        match p {
            Prec::Fp16 => Storage::F16,
            Prec::Bf16 => Storage::BF16,
            Prec::F32 | Prec::Int8 => Storage::F32,
        }
    }

    fn dtype(&self, native: DType) -> DType {
        match self {
            Storage::F32 => DType::F32,
            Storage::F16 => DType::F16,
            Storage::BF16 => DType::BF16,
            Storage::Int8 { .. } | Storage::Int8PerChannel { .. } => DType::I8,
            Storage::Int32 { .. } => DType::I32,
            Storage::Native => native,
        }
    }
}

/// Exact parameters of a node of the quantized graph.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum NodeQuant {
    /// Runs in its float type, or is not a float computation at all.
    #[default]
    Float,
    /// int8 Conv / FullyConnected: `acc = bias[c] + Σ q_x·q_w` (wrapping
    /// int32), `out = requantize(acc, requant[c])`.
    Linear {
        zp_in: i32,
        bias: Vec<i32>,
        requant: Vec<Requant>,
        /// NE16 normquant per channel (`None` where the fold does not fit).
        ne16: Option<Vec<Ne16Norm>>,
    },
    /// int8 MatMul of two int8 tensors (activations, or a constant quantized
    /// per tensor): `acc[.., m, n] = Σ_k (a[.., m, k] − zp_a)·(b[.., k, n] − zp_b)`
    /// (wrapping int32, numpy batch broadcasting), `out = requantize(acc, requant)`
    /// with `requant.mult = choose_multiplier(s_a·s_b/s_out)`, per tensor.
    MatMulInt8 {
        zp_a: i32,
        zp_b: i32,
        requant: Requant,
    },
    /// int8 residual add.
    Add(AddParams),
    /// int8 ReLU on its own: `max(q, zero_point)`.
    Relu { zero_point: i32 },
    /// int8 Clip with constant bounds, same scale in and out:
    /// `clamp(q, lo, hi)` with the bounds quantized on the input's grid.
    Clip { lo: i32, hi: i32 },
    /// Average pool: `requantize(Σ(q − zp_in), by_count[count])`.
    AvgPool {
        zp_in: i32,
        by_count: BTreeMap<u32, Requant>,
    },
    /// Mean over the trailing `n` elements of every row (ReduceMean):
    /// `requantize(Σ(q − zp_in), requant)`.
    Mean {
        zp_in: i32,
        n: u32,
        requant: Requant,
    },
    /// Concat: each input rescaled to the output: `rescale(q, zp_in[i], requant[i])`.
    Concat {
        zp_in: Vec<i32>,
        requant: Vec<Requant>,
    },
    /// int8 → int8 elementwise unary by table lookup (LeakyRelu, HardSigmoid,
    /// HardSwish; Sigmoid/Tanh on request): `y = table[(x + 128)]`, the
    /// 256 entries computed at compile time by [`lut_table`].
    Lut { table: Vec<i8> },
    /// Same integers in and out (data movement, max pool, multiplication by a
    /// positive constant folded into the output scale).
    Passthrough,
    /// float → int8: `clamp(rhe(f32(x)·inv_scale) + zp)`.
    Quantize { inv_scale: f32, zero_point: i32 },
    /// int8 → float: `(q − zp)·scale` rounded to the target type.
    Dequantize { scale: f32, zero_point: i32 },
}

/// A graph with storage types and exact integer parameters.
#[derive(Clone, Debug)]
pub struct QuantizedGraph {
    pub graph: Graph,
    pub values: SecondaryMap<ValueId, Storage>,
    pub nodes: SecondaryMap<NodeId, NodeQuant>,
    pub prec: BTreeMap<NodeId, Prec>,
    pub weight_bits: u8,
    /// Number of values of the canonical graph (ids below it are shared).
    pub original_values: usize,
    /// Conversion nodes inserted (Quantize/Dequantize/Cast).
    pub conversions: usize,
    pub notices: Vec<String>,
}

/// A Pad's constant value `x` on the int8 grid of the padded tensor:
/// `clamp(rne(x / scale) + zp)`. The reference and the emitted kernels both
/// take it from here.
pub fn pad_value_i8(x: f32, scale: f32, zero_point: i32) -> i8 {
    let q = gapc_numerics::float::round_half_even_f32(x / scale);
    q.saturating_add(zero_point).clamp(-128, 127) as i8
}

/// `(activation slot, c)` when a Mul/Div has one positive scalar constant.
pub fn positive_scalar_const(g: &Graph, node: &Node) -> Option<(usize, f32)> {
    let scalar = |slot: usize| -> Option<f32> {
        let t = g.const_data(node.input(slot)?)?;
        let v = t.as_f32()?;
        (v.len() == 1 && v[0] > 0.0 && v[0].is_finite()).then(|| v[0])
    };
    match node.op {
        Op::Binary(BinaryOp::Div) => scalar(1).map(|c| (0, c)),
        Op::Binary(BinaryOp::Mul) => scalar(1)
            .map(|c| (0, c))
            .or_else(|| scalar(0).map(|c| (1, c))),
        _ => None,
    }
}

fn node_err(g: &Graph, n: NodeId, message: impl Into<String>) -> QuantError {
    QuantError::Node {
        node: g.describe_node(n),
        message: message.into(),
    }
}

struct Builder<'a> {
    g: Graph,
    cal: &'a Calibration,
    opts: &'a QuantOptions,
    values: SecondaryMap<ValueId, Storage>,
    nodes: SecondaryMap<NodeId, NodeQuant>,
    prec: BTreeMap<NodeId, Prec>,
    /// (value, target storage name) → converted value.
    converted: BTreeMap<(ValueId, String), ValueId>,
    conversions: usize,
    notices: Vec<String>,
    /// (node, scale bits) of layers whose requantizers were narrowed for NE16.
    narrowed: Vec<(String, u32)>,
}

impl Builder<'_> {
    fn is_activation(&self, v: ValueId) -> bool {
        self.g.const_data(v).is_none() && self.values[v] != Storage::Native
    }

    /// int8 parameters of original value `v` from calibration.
    fn act_params(&self, v: ValueId, n: NodeId) -> Result<(f32, i32), QuantError> {
        let st = self.cal.get(v).ok_or_else(|| {
            node_err(
                &self.g,
                n,
                format!(
                    "value '{}' was never seen during calibration",
                    self.g.value(v).name
                ),
            )
        })?;
        let (lo, hi) = st.range(self.opts.observer);
        Ok(int8_params(lo, hi))
    }

    fn add_conversion(
        &mut self,
        before: NodeId,
        v: ValueId,
        to: Storage,
        op: Op,
        q: NodeQuant,
        p: Prec,
    ) -> ValueId {
        let key = (v, format!("{to:?}"));
        if let Some(&c) = self.converted.get(&key) {
            return c;
        }
        let mut ty = self.g.value(v).ty.clone();
        ty.dtype = to.dtype(ty.dtype);
        let base = format!("{}.{}", self.g.value(v).name, to.name().replace('/', "_"));
        let name = self.g.fresh_name(&base);
        let out = self.g.add_value(name.clone(), ty);
        let n = self
            .g
            .insert_node_before(before, name, op, vec![Some(v)], vec![out]);
        self.nodes[n] = q;
        self.prec.insert(n, p);
        self.values[out] = to;
        self.converted.insert(key, out);
        self.conversions += 1;
        out
    }

    /// Makes activation input `v` of node `n` int8; returns the int8 value.
    fn int8_input(&mut self, n: NodeId, v: ValueId) -> Result<ValueId, QuantError> {
        let cur = self.values[v].clone();
        match cur {
            Storage::Int8 { .. } => Ok(v),
            Storage::F32 | Storage::F16 | Storage::BF16 => {
                let (scale, zero_point) = self.act_params(v, n)?;
                let src_prec = match cur {
                    Storage::F16 => Prec::Fp16,
                    Storage::BF16 => Prec::Bf16,
                    _ => Prec::F32,
                };
                Ok(self.add_conversion(
                    n,
                    v,
                    Storage::Int8 { scale, zero_point },
                    Op::Quantize {
                        scale,
                        zero_point,
                        to: DType::I8,
                    },
                    NodeQuant::Quantize {
                        inv_scale: (1.0 / scale as f64) as f32,
                        zero_point,
                    },
                    src_prec,
                ))
            }
            other => Err(node_err(
                &self.g,
                n,
                format!("cannot quantize a {} value", other.name()),
            )),
        }
    }

    /// Makes activation input `v` of node `n` float of precision `p`.
    fn float_input(&mut self, n: NodeId, v: ValueId, p: Prec) -> Result<ValueId, QuantError> {
        let want = Storage::of_float(p);
        let cur = self.values[v].clone();
        if cur == want {
            return Ok(v);
        }
        let to = want.dtype(DType::F32);
        match cur {
            Storage::Int8 { scale, zero_point } => Ok(self.add_conversion(
                n,
                v,
                want,
                Op::Dequantize {
                    scale,
                    zero_point,
                    to,
                },
                NodeQuant::Dequantize { scale, zero_point },
                p,
            )),
            Storage::F32 | Storage::F16 | Storage::BF16 => {
                Ok(self.add_conversion(n, v, want, Op::Cast { to }, NodeQuant::Float, p))
            }
            other => Err(node_err(
                &self.g,
                n,
                format!("cannot convert a {} value to {}", other.name(), p.name()),
            )),
        }
    }

    /// A float constant converted to `p`'s storage (new constant value).
    fn const_float(&mut self, v: ValueId, p: Prec) -> ValueId {
        let want = Storage::of_float(p);
        if want == Storage::F32 {
            return v;
        }
        let key = (v, format!("{want:?}"));
        if let Some(&c) = self.converted.get(&key) {
            return c;
        }
        let Some(t) = self.g.const_data(v) else {
            return v;
        };
        let Some(x) = t.as_f32() else { return v };
        let dims = t.dims().to_vec();
        let data = match want {
            Storage::BF16 => Data::BF16(x.iter().map(|&a| bf16_from_f32(a)).collect()),
            _ => Data::F16(x.iter().map(|&a| f16_from_f32(a)).collect()),
        };
        let Ok(t) = Tensor::new(dims, data) else {
            return v;
        };
        let name = self
            .g
            .fresh_name(&format!("{}.{}", self.g.value(v).name, want.name()));
        let c = self.g.add_const(name, t);
        self.values[c] = want;
        self.converted.insert(key, c);
        c
    }

    /// A float data constant (Concat row, Add operand) quantized per tensor
    /// with its own range.
    fn const_int8(&mut self, v: ValueId) -> Option<ValueId> {
        let t = self.g.const_data(v)?;
        let x = t.as_f32()?.to_vec();
        let dims = t.dims().to_vec();
        let (lo, hi) = x
            .iter()
            .fold((0.0f32, 0.0f32), |(a, b), &y| (a.min(y), b.max(y)));
        let (scale, zp) = int8_params(lo, hi);
        let inv = (1.0 / scale as f64) as f32;
        let q: Vec<i8> = x.iter().map(|&y| quantize_f32(y, inv, zp) as i8).collect();
        let t = Tensor::new(dims, Data::I8(q)).ok()?;
        let name = self.g.fresh_name(&format!("{}.i8", self.g.value(v).name));
        let c = self.g.add_const(name, t);
        self.values[c] = Storage::Int8 {
            scale,
            zero_point: zp,
        };
        Some(c)
    }

    fn int8_of(&self, v: ValueId) -> (f32, i32) {
        match self.values[v] {
            Storage::Int8 { scale, zero_point } => (scale, zero_point),
            _ => (1.0, 0),
        }
    }

    fn set_output(&mut self, o: ValueId, s: Storage) {
        let native = self.g.value(o).ty.dtype;
        self.g.value_mut(o).ty.dtype = s.dtype(native);
        self.values[o] = s;
    }

    fn node_float(&mut self, n: NodeId, p: Prec) -> Result<(), QuantError> {
        let inputs = self.g.node(n).inputs.clone();
        for (i, inp) in inputs.iter().enumerate() {
            let Some(v) = *inp else { continue };
            if self.values[v] == Storage::Native {
                continue;
            }
            let keep_f32 = self.g.node(n).op.keeps_f32_input(i);
            let nv = if keep_f32 && self.g.const_data(v).is_some() {
                v
            } else if keep_f32 {
                self.float_input(n, v, Prec::F32)?
            } else if self.g.const_data(v).is_some() {
                self.const_float(v, p)
            } else {
                self.float_input(n, v, p)?
            };
            self.g.node_mut(n).inputs[i] = Some(nv);
        }
        for o in self.g.node(n).outputs.clone() {
            let s = if self.g.value(o).ty.dtype.is_float() {
                Storage::of_float(p)
            } else {
                Storage::Native
            };
            self.set_output(o, s);
        }
        self.nodes[n] = NodeQuant::Float;
        Ok(())
    }

    fn node_int8(&mut self, n: NodeId) -> Result<(), QuantError> {
        let node = self.g.node(n).clone();
        let out = node
            .outputs
            .first()
            .copied()
            .ok_or_else(|| node_err(&self.g, n, "no output"))?;
        // Activation inputs to int8 (constants of Conv/FC handled below).
        let linear = matches!(node.op, Op::Conv(_) | Op::FullyConnected { .. });
        let rescale = positive_scalar_const(&self.g, &node);
        for (i, inp) in node.inputs.iter().enumerate() {
            let Some(v) = *inp else { continue };
            if self.is_activation(v) {
                let q = self.int8_input(n, v)?;
                self.g.node_mut(n).inputs[i] = Some(q);
            } else if !linear
                && rescale.is_none()
                && self.g.value(v).ty.dtype.is_float()
                && matches!(
                    node.op,
                    Op::Binary(BinaryOp::Add) | Op::Concat { .. } | Op::MatMul
                )
            {
                let q = self
                    .const_int8(v)
                    .ok_or_else(|| node_err(&self.g, n, "cannot quantize constant input"))?;
                self.g.node_mut(n).inputs[i] = Some(q);
            }
        }
        let node = self.g.node(n).clone();
        let x0 = node
            .input(0)
            .ok_or_else(|| node_err(&self.g, n, "missing input"))?;
        match &node.op {
            Op::Conv(_) | Op::FullyConnected { .. } => self.linear(n, &node, out)?,
            Op::MatMul => {
                let b = node
                    .input(1)
                    .ok_or_else(|| node_err(&self.g, n, "missing input"))?;
                let ((sa, za), (sb, zb)) = (self.int8_of(x0), self.int8_of(b));
                let (so, zo) = self.act_params(out, n)?;
                let m = choose_multiplier(sa as f64 * sb as f64 / so as f64, SCALE_BITS)
                    .map_err(|e| node_err(&self.g, n, e.to_string()))?;
                let requant = Requant::new_i8(m, zo, false)
                    .map_err(|e| node_err(&self.g, n, e.to_string()))?;
                self.nodes[n] = NodeQuant::MatMulInt8 {
                    zp_a: za,
                    zp_b: zb,
                    requant,
                };
                self.set_output(
                    out,
                    Storage::Int8 {
                        scale: so,
                        zero_point: zo,
                    },
                );
            }
            Op::Binary(BinaryOp::Add) => {
                let (a, b) = (
                    x0,
                    node.input(1)
                        .ok_or_else(|| node_err(&self.g, n, "missing input"))?,
                );
                let ((sa, za), (sb, zb)) = (self.int8_of(a), self.int8_of(b));
                let (so, zo) = self.act_params(out, n)?;
                let req = Requant::new_i8(Multiplier::ONE, zo, false)
                    .map_err(|e| node_err(&self.g, n, e.to_string()))?;
                let p = choose_add_params(
                    sa as f64 / so as f64,
                    sb as f64 / so as f64,
                    SCALE_BITS,
                    za,
                    zb,
                    &req,
                )
                .map_err(|e| node_err(&self.g, n, e.to_string()))?;
                self.nodes[n] = NodeQuant::Add(p);
                self.set_output(
                    out,
                    Storage::Int8 {
                        scale: so,
                        zero_point: zo,
                    },
                );
            }
            Op::Binary(BinaryOp::Mul | BinaryOp::Div) => {
                let (slot, c) = rescale.ok_or_else(|| {
                    node_err(&self.g, n, "int8 Mul/Div needs a positive scalar constant")
                })?;
                let v = node
                    .input(slot)
                    .ok_or_else(|| node_err(&self.g, n, "missing input"))?;
                let (s, z) = self.int8_of(v);
                let s = if matches!(node.op, Op::Binary(BinaryOp::Div)) {
                    s / c
                } else {
                    s * c
                };
                self.nodes[n] = NodeQuant::Passthrough;
                self.set_output(
                    out,
                    Storage::Int8 {
                        scale: s,
                        zero_point: z,
                    },
                );
            }
            Op::Clip => {
                let (s, z) = self.int8_of(x0);
                let bound =
                    |slot: usize, default: i32| -> Result<i32, QuantError> {
                        match node.input(slot) {
                            None => Ok(default),
                            Some(v) => {
                                let t = self.g.const_data(v).and_then(|t| t.as_f32()).ok_or_else(
                                    || node_err(&self.g, n, "int8 Clip needs constant bounds"),
                                )?;
                                let b = *t
                                    .first()
                                    .ok_or_else(|| node_err(&self.g, n, "empty Clip bound"))?;
                                Ok(quantize_f32(b, (1.0 / s as f64) as f32, z))
                            }
                        }
                    };
                let (lo, hi) = (bound(1, -128)?, bound(2, 127)?);
                self.nodes[n] = NodeQuant::Clip { lo, hi };
                self.set_output(
                    out,
                    Storage::Int8 {
                        scale: s,
                        zero_point: z,
                    },
                );
            }
            op if lut_fn(op).is_some() => {
                let f = lut_fn(op).ok_or_else(|| node_err(&self.g, n, "no table function"))?;
                let (si, zi) = self.int8_of(x0);
                let (so, zo) = self.act_params(out, n)?;
                self.nodes[n] = NodeQuant::Lut {
                    table: lut_table(&f, si, zi, so, zo),
                };
                self.set_output(
                    out,
                    Storage::Int8 {
                        scale: so,
                        zero_point: zo,
                    },
                );
            }
            Op::Unary(UnaryOp::Relu) => {
                let (s, z) = self.int8_of(x0);
                self.nodes[n] = NodeQuant::Relu { zero_point: z };
                self.set_output(
                    out,
                    Storage::Int8 {
                        scale: s,
                        zero_point: z,
                    },
                );
            }
            Op::Reduce(_) => {
                let (_, count) = crate::policy::trailing_mean(&self.g, n).ok_or_else(|| {
                    node_err(&self.g, n, "int8 Reduce is a mean over trailing axes only")
                })?;
                let (si, zi) = self.int8_of(x0);
                let (so, zo) = self.act_params(out, n)?;
                let count =
                    u32::try_from(count).map_err(|_| node_err(&self.g, n, "too many elements"))?;
                let m = avgpool_multiplier(si as f64 / so as f64, count, SCALE_BITS)
                    .map_err(|e| node_err(&self.g, n, e.to_string()))?;
                let requant = Requant::new_i8(m, zo, false)
                    .map_err(|e| node_err(&self.g, n, e.to_string()))?;
                self.nodes[n] = NodeQuant::Mean {
                    zp_in: zi,
                    n: count,
                    requant,
                };
                self.set_output(
                    out,
                    Storage::Int8 {
                        scale: so,
                        zero_point: zo,
                    },
                );
            }
            Op::AveragePool(_) | Op::GlobalAveragePool { .. } => {
                let (si, zi) = self.int8_of(x0);
                let (so, zo) = self.act_params(out, n)?;
                let counts: Vec<u32> = match &node.op {
                    Op::AveragePool(p) => (1..=(p.kernel[0] * p.kernel[1]) as u32).collect(),
                    _ => {
                        let d = self.g.value(x0).ty.shape.static_dims().unwrap_or_default();
                        vec![
                            d.get(1).copied().unwrap_or(1) as u32
                                * d.get(2).copied().unwrap_or(1) as u32,
                        ]
                    }
                };
                let mut by_count = BTreeMap::new();
                for c in counts {
                    let m = avgpool_multiplier(si as f64 / so as f64, c, SCALE_BITS)
                        .map_err(|e| node_err(&self.g, n, e.to_string()))?;
                    let r = Requant::new_i8(m, zo, false)
                        .map_err(|e| node_err(&self.g, n, e.to_string()))?;
                    by_count.insert(c, r);
                }
                self.nodes[n] = NodeQuant::AvgPool {
                    zp_in: zi,
                    by_count,
                };
                self.set_output(
                    out,
                    Storage::Int8 {
                        scale: so,
                        zero_point: zo,
                    },
                );
            }
            Op::Concat { .. } => {
                let (so, zo) = self.act_params(out, n)?;
                let mut zp_in = Vec::new();
                let mut requant = Vec::new();
                for v in node.inputs.iter().flatten() {
                    let (si, zi) = self.int8_of(*v);
                    let m = if si == so {
                        Multiplier::ONE
                    } else {
                        choose_multiplier(si as f64 / so as f64, SCALE_BITS)
                            .map_err(|e| node_err(&self.g, n, e.to_string()))?
                    };
                    zp_in.push(zi);
                    requant.push(
                        Requant::new_i8(m, zo, false)
                            .map_err(|e| node_err(&self.g, n, e.to_string()))?,
                    );
                }
                self.nodes[n] = NodeQuant::Concat { zp_in, requant };
                self.set_output(
                    out,
                    Storage::Int8 {
                        scale: so,
                        zero_point: zo,
                    },
                );
            }
            _ => {
                let (s, z) = self.int8_of(x0);
                self.nodes[n] = NodeQuant::Passthrough;
                for o in node.outputs.clone() {
                    let st = if self.g.value(o).ty.dtype.is_float() {
                        Storage::Int8 {
                            scale: s,
                            zero_point: z,
                        }
                    } else {
                        Storage::Native
                    };
                    self.set_output(o, st);
                }
            }
        }
        Ok(())
    }

    fn linear(&mut self, n: NodeId, node: &Node, out: ValueId) -> Result<(), QuantError> {
        let relu = match &node.op {
            Op::Conv(c) => c.activation == Activation::Relu,
            Op::FullyConnected { activation } => *activation == Activation::Relu,
            _ => false,
        };
        let x = node
            .input(0)
            .ok_or_else(|| node_err(&self.g, n, "missing input"))?;
        let wv = node
            .input(1)
            .ok_or_else(|| node_err(&self.g, n, "missing weight"))?;
        let w = self
            .g
            .const_data(wv)
            .and_then(|t| t.as_f32().map(|d| (t.dims().to_vec(), d.to_vec())))
            .ok_or_else(|| node_err(&self.g, n, "int8 needs constant f32 weights"))?;
        let (wdims, wdata) = w;
        let cout = *wdims
            .first()
            .ok_or_else(|| node_err(&self.g, n, "weight has rank 0"))?;
        if cout == 0 || wdata.len() % cout != 0 {
            return Err(node_err(
                &self.g,
                n,
                "weight shape does not split into output channels",
            ));
        }
        let per = wdata.len() / cout;
        let bias_f: Vec<f32> = match node.input(2).and_then(|b| self.g.const_data(b)) {
            Some(t) => t
                .as_f32()
                .map(<[f32]>::to_vec)
                .ok_or_else(|| node_err(&self.g, n, "bias is not f32"))?,
            None => vec![0.0; cout],
        };
        if bias_f.len() != cout {
            return Err(node_err(
                &self.g,
                n,
                "bias length differs from output channels",
            ));
        }
        let bits = self.opts.weight_bits;
        let qmax = ((1i32 << (bits - 1)) - 1) as f32;
        let (sx, zx) = self.int8_of(x);
        let (sy, zy) = self.act_params(out, n)?;
        let mut qw = Vec::with_capacity(wdata.len());
        let mut scales = Vec::with_capacity(cout);
        let mut bias = Vec::with_capacity(cout);
        let mut requant = Vec::with_capacity(cout);
        let mut ne16 = Some(Vec::with_capacity(cout));
        // Shapes NE16 runs (3×3 / 1×1 convs, linear): their requantizers are
        // kept NE16-exact; `narrowed` is the narrowest scale width needed.
        let ne16_shape = match &node.op {
            Op::Conv(cv) => (cv.kernel == [3, 3] || cv.kernel == [1, 1]) && cv.dilations == [1, 1],
            Op::FullyConnected { .. } => true,
            _ => false,
        };
        let mut narrowed = 16u32;
        for c in 0..cout {
            let row = &wdata[c * per..(c + 1) * per];
            let amax = row.iter().fold(0.0f32, |m, &v| m.max(v.abs()));
            let sw = if amax > 0.0 { amax / qmax } else { 1.0 };
            let inv = (1.0 / sw as f64) as f32;
            let q: Vec<i8> = row
                .iter()
                .map(|&v| quantize_f32(v, inv, 0).clamp(-(qmax as i32), qmax as i32) as i8)
                .collect();
            let wsum: i64 = q.iter().map(|&v| i64::from(v)).sum();
            let acc_scale = sx as f64 * sw as f64;
            let b = (bias_f[c] as f64 / acc_scale).round() - zx as f64 * wsum as f64;
            if b.is_nan() || b.abs() >= 2f64.powi(31) {
                return Err(node_err(
                    &self.g,
                    n,
                    format!(
                        "int32 bias of channel {c} overflows ({b:e}); help: run this layer in fp16"
                    ),
                ));
            }
            let mut m = choose_multiplier(acc_scale / sy as f64, SCALE_BITS)
                .map_err(|e| node_err(&self.g, n, format!("channel {c}: {e}")))?;
            let r =
                Requant::new_i8(m, zy, relu).map_err(|e| node_err(&self.g, n, e.to_string()))?;
            // NE16 keeps 32 bits of acc·scale: where the 16-bit scale could
            // wrap for some int8 input, round low scale bits away until it
            // cannot, so NE16 and the cluster compute the same integers.
            if ne16_shape {
                let (lo, hi) = int8_acc_range(&q);
                if !ne16_exact_range(lo, hi, b as i32, &r) {
                    if let Some(m2) =
                        ne16_exact_multiplier(m, lo, hi, b as i32, r.zero_point, r.qmin, r.qmax)
                    {
                        narrowed = narrowed.min(32 - m2.scale.leading_zeros());
                        m = m2;
                    }
                }
            }
            let r =
                Requant::new_i8(m, zy, relu).map_err(|e| node_err(&self.g, n, e.to_string()))?;
            bias.push(b as i32);
            if let Some(v) = ne16.as_mut() {
                match ne16_fold(b as i32, &r, SCALE_BITS) {
                    Ok(p) => v.push(p),
                    Err(_) => ne16 = None,
                }
            }
            requant.push(r);
            scales.push(sw);
            qw.extend(q);
        }
        if narrowed < 16 {
            self.narrowed.push((node.name.clone(), narrowed));
        }
        let wt =
            Tensor::new(wdims, Data::I8(qw)).map_err(|e| node_err(&self.g, n, e.to_string()))?;
        let wname = self.g.fresh_name(&format!("{}.i8", self.g.value(wv).name));
        let wq = self.g.add_const(wname, wt);
        self.values[wq] = Storage::Int8PerChannel {
            scales: scales.clone(),
            bits,
        };
        let bt = Tensor::new(vec![cout], Data::I32(bias.clone()))
            .map_err(|e| node_err(&self.g, n, e.to_string()))?;
        let bname = self.g.fresh_name(&format!("{}.bias.i32", node.name));
        let bq = self.g.add_const(bname, bt);
        self.values[bq] = Storage::Int32 {
            scales: scales.iter().map(|&s| s * sx).collect(),
        };
        let nm = self.g.node_mut(n);
        nm.inputs.resize(3, None);
        nm.inputs[1] = Some(wq);
        nm.inputs[2] = Some(bq);
        self.nodes[n] = NodeQuant::Linear {
            zp_in: zx,
            bias,
            requant,
            ne16,
        };
        self.set_output(
            out,
            Storage::Int8 {
                scale: sy,
                zero_point: zy,
            },
        );
        Ok(())
    }
}

/// `clamp(rhe(x·inv) + zp, −128, 127)`, the contract's quantization of an f32.
pub fn quantize_f32(x: f32, inv_scale: f32, zero_point: i32) -> i32 {
    let r =
        i64::from(gapc_numerics::float::round_half_even_f32(x * inv_scale)) + i64::from(zero_point);
    r.clamp(-128, 127) as i32
}

/// Builds the quantized graph of canonical graph `g`.
pub fn quantize(
    g: &Graph,
    cal: &Calibration,
    assignment: &Assignment,
    opts: &QuantOptions,
) -> Result<QuantizedGraph, QuantError> {
    if !(2..=8).contains(&opts.weight_bits) {
        return Err(QuantError::Options(format!(
            "--weight-bits {} is outside 2..=8",
            opts.weight_bits
        )));
    }
    if assignment.overrides != opts.overrides {
        return Err(QuantError::Options(format!(
            "the precision assignment was built from {} override(s) but the options hold {}; \
             help: build it with policy::assign(graph, &options.overrides)",
            assignment.overrides.len(),
            opts.overrides.len()
        )));
    }
    let mut b = Builder {
        g: g.clone(),
        cal,
        opts,
        values: SecondaryMap::new(),
        nodes: SecondaryMap::new(),
        prec: BTreeMap::new(),
        converted: BTreeMap::new(),
        conversions: 0,
        notices: assignment.notices.clone(),
        narrowed: Vec::new(),
    };
    for (v, val) in g.values.iter() {
        b.values[v] = if val.ty.dtype.is_float() {
            Storage::F32
        } else {
            Storage::Native
        };
    }
    let order: Vec<NodeId> = g.order().to_vec();
    for n in order {
        let p = assignment.node.get(&n).copied().unwrap_or(Prec::F32);
        let node = g.node(n);
        let has_float = node
            .inputs
            .iter()
            .flatten()
            .any(|v| g.value(*v).ty.dtype.is_float())
            || node.outputs.iter().any(|v| g.value(*v).ty.dtype.is_float());
        b.prec.insert(n, p);
        if !has_float {
            b.nodes[n] = NodeQuant::Float;
            for &o in &node.outputs {
                b.values[o] = Storage::Native;
            }
            continue;
        }
        if p == Prec::Int8 {
            b.node_int8(n)?;
        } else {
            b.node_float(n, p)?;
        }
    }
    if let (Some(lo), Some(hi)) = (
        b.narrowed.iter().map(|x| x.1).min(),
        b.narrowed.iter().map(|x| x.1).max(),
    ) {
        b.notices.push(format!(
            "{} conv/linear layers use {lo}..{hi}-bit requantization scales (not 16) so that \
             NE16's 32-bit normquant computes them exactly for every int8 input (first: {})",
            b.narrowed.len(),
            b.narrowed[0].0
        ));
    }
    Ok(QuantizedGraph {
        original_values: g.values.len(),
        graph: b.g,
        values: b.values,
        nodes: b.nodes,
        prec: b.prec,
        weight_bits: opts.weight_bits,
        conversions: b.conversions,
        notices: b.notices,
    })
}

/// The real function an int8 lookup-table unary computes, in f64 (the table
/// is data: C, Rust and the reference read the same 256 bytes).
pub fn lut_fn(op: &Op) -> Option<Box<dyn Fn(f64) -> f64>> {
    Some(match op {
        Op::LeakyRelu { alpha } => {
            let a = f64::from(*alpha);
            Box::new(move |x| if x >= 0.0 { x } else { a * x })
        }
        Op::HardSigmoid { alpha, beta } => {
            let (a, b) = (f64::from(*alpha), f64::from(*beta));
            Box::new(move |x| (a * x + b).clamp(0.0, 1.0))
        }
        Op::HardSwish => Box::new(|x| x * (x / 6.0 + 0.5).clamp(0.0, 1.0)),
        Op::Unary(UnaryOp::Sigmoid) => Box::new(|x| 1.0 / (1.0 + (-x).exp())),
        Op::Unary(UnaryOp::Tanh) => Box::new(f64::tanh),
        _ => return None,
    })
}

/// `table[q + 128] = clamp(round(f((q − zp_in)·s_in) / s_out) + zp_out, −128, 127)`
/// for every int8 `q`; `round` is half away from zero.
pub fn lut_table(
    f: &dyn Fn(f64) -> f64,
    s_in: f32,
    zp_in: i32,
    s_out: f32,
    zp_out: i32,
) -> Vec<i8> {
    (-128i32..=127)
        .map(|q| {
            let y = f(f64::from(q - zp_in) * f64::from(s_in)) / f64::from(s_out);
            let r = if y.is_finite() { y.round() } else { 0.0 };
            (r + f64::from(zp_out)).clamp(-128.0, 127.0) as i8
        })
        .collect()
}
