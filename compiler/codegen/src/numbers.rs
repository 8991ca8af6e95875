//! The quantizer's numbers for the planned graph.
//!
//! The quantizer works on the canonical graph and returns a
//! [`QuantizedGraph`] (the canonical graph plus its own conversion nodes);
//! the planner plans the canonical graph plus *its* conversion nodes. Both
//! append to the canonical arenas, so canonical node and value ids mean the
//! same thing in both, and the planner's conversions correspond to the
//! quantizer's one for one (same value, same target storage). This module is
//! that correspondence, and the bytes of every planner-packed buffer
//! (weights per output channel, 12-byte parameter slots; NE16's in its own
//! layouts, [`crate::ne16_layout`]) built from it.

use gapc_ir::{DType, Data, EntityRef, Graph, NodeId, Op, ValueId};
use gapc_numerics::int8::{
    int8_acc_range, ne16_exact_range, ne16_fold, ne16_signed_input_bias, Requant,
};
use gapc_program::{KernelKind, OperandRole};
use gapc_quant::{NodeQuant, QuantizedGraph, Storage};

use crate::ne16_layout;

/// Scale width of NE16's normquant (CONFIG0 NORM_BITS): the quantizer's.
pub const NE16_SCALE_BITS: gapc_numerics::int8::ScaleBits = gapc_quant::ptq::SCALE_BITS;

/// Bytes of one per-channel parameter slot (`params` operand of the planner):
/// three little-endian 32-bit words.
pub const PARAM_SLOT: usize = 12;

/// What a planner-inserted conversion computes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ConvertNumbers {
    /// float -> int8: `clamp(rhe(x·inv_scale) + zp)`.
    Quantize { inv_scale: f32, zero_point: i32 },
    /// int8 -> float: `(q − zp)·scale`, rounded to the target type.
    Dequantize { scale: f32, zero_point: i32 },
    /// float -> float (round to nearest even) or a same-type copy.
    Float,
}

pub struct Numbers<'a> {
    qg: &'a QuantizedGraph,
    planned: &'a Graph,
    canonical_nodes: usize,
}

impl<'a> Numbers<'a> {
    /// Checks that `planned` and `qg` share the canonical graph (same node
    /// names at the shared ids).
    pub fn new(qg: &'a QuantizedGraph, planned: &'a Graph) -> Result<Numbers<'a>, String> {
        let canonical_nodes = qg.graph.nodes.len().saturating_sub(qg.conversions);
        for i in 0..canonical_nodes {
            let n = NodeId::new(i);
            let (a, b) = (planned.nodes.get(n), qg.graph.nodes.get(n));
            if let (Some(a), Some(b)) = (a, b) {
                if a.name != b.name {
                    return Err(format!(
                        "node {n}: planned graph has '{}', quantized graph '{}' \
                         (they were not built from the same canonical graph)",
                        a.name, b.name
                    ));
                }
            }
        }
        Ok(Numbers {
            qg,
            planned,
            canonical_nodes,
        })
    }

    fn is_canonical(&self, n: NodeId) -> bool {
        n.index() < self.canonical_nodes
    }

    /// The quantizer's parameters of canonical node `n`.
    pub fn node(&self, n: NodeId) -> Result<&'a NodeQuant, String> {
        if !self.is_canonical(n) {
            return Err(format!("node {n} is not in the quantized graph"));
        }
        self.qg
            .nodes
            .get(n)
            .ok_or_else(|| format!("node {n} has no quantization entry"))
    }

    /// The activation input of a pass-through Mul/Div by a positive constant.
    pub fn passthrough_slot(&self, n: NodeId) -> usize {
        let node = self.qg.graph.node(n);
        gapc_quant::ptq::positive_scalar_const(&self.qg.graph, node)
            .map(|s| s.0)
            .unwrap_or(0)
    }

    /// The quantized graph's data for constant `v` of the planned graph in
    /// storage `dtype`: `v` itself when the quantizer stored it so, else the
    /// constant the quantizer put in its place where a canonical node reads
    /// it (an int8 operand of an Add/Concat/MatMul, quantized with its own
    /// range). Planner copies of a constant are found through the same
    /// reader slots.
    pub fn constant_as(&self, v: ValueId, dtype: DType) -> Option<&'a gapc_ir::Tensor> {
        let qg = &self.qg.graph;
        if v.index() < self.qg.original_values {
            if let Some(t) = qg.const_data(v).filter(|t| t.dtype() == dtype) {
                return Some(t);
            }
        }
        for &n in self.planned.order() {
            if !self.is_canonical(n) || !qg.is_live(n) {
                continue;
            }
            for (i, inp) in self.planned.node(n).inputs.iter().enumerate() {
                if *inp != Some(v) {
                    continue;
                }
                let w = qg.node(n).inputs.get(i).copied().flatten();
                if let Some(t) = w.and_then(|w| qg.const_data(w)) {
                    if t.dtype() == dtype {
                        return Some(t);
                    }
                }
            }
        }
        None
    }

    /// Whether constant `v` of the planned graph is read only by pass-through
    /// nodes (a positive scalar folded into the output scale) or as int8
    /// Clip bounds (baked into the call): the kernels never read its bytes.
    pub fn folded_constant(&self, v: ValueId) -> bool {
        let g = &self.qg.graph;
        let mut read = false;
        for &n in self.planned.order() {
            for (i, inp) in self.planned.node(n).inputs.iter().enumerate() {
                if *inp != Some(v) {
                    continue;
                }
                read = true;
                if !self.is_canonical(n) || !g.is_live(n) {
                    return false;
                }
                let folded = match self.qg.nodes.get(n) {
                    // Mul/Div by a positive scalar folded into the output scale.
                    Some(NodeQuant::Passthrough) => {
                        gapc_quant::ptq::positive_scalar_const(g, g.node(n))
                            .is_some_and(|(slot, _)| i != slot)
                    }
                    // Clip bounds (inputs 1 and 2), not the clipped value.
                    Some(NodeQuant::Clip { .. }) => i != 0,
                    _ => false,
                };
                if !folded {
                    return false;
                }
            }
        }
        read
    }

    /// Storage of canonical value `v`.
    pub fn storage(&self, v: ValueId) -> Option<&'a Storage> {
        (v.index() < self.qg.original_values)
            .then(|| self.qg.values.get(v))
            .flatten()
    }

    /// What conversion node `n` of the planned graph computes (a Cast the
    /// planner inserted, or a canonical Cast).
    pub fn convert(&self, n: NodeId, from: DType, to: DType) -> Result<ConvertNumbers, String> {
        let node = self.planned.node(n);
        let v = node
            .input(0)
            .ok_or_else(|| format!("conversion '{}' has no input", node.name))?;
        let src = self.storage(v);
        match (from, to) {
            (DType::I8, t) if t.is_float() => match src {
                Some(Storage::Int8 { scale, zero_point }) => Ok(ConvertNumbers::Dequantize {
                    scale: *scale,
                    zero_point: *zero_point,
                }),
                _ => Err(format!(
                    "'{}': value '{}' is not int8 in the quantized graph",
                    node.name,
                    self.planned.value(v).name
                )),
            },
            (f, DType::I8) if f.is_float() => {
                // The quantizer's Quantize node of the same value.
                for &m in self.qg.graph.order() {
                    let q = self.qg.graph.node(m);
                    if matches!(q.op, Op::Quantize { .. }) && q.input(0) == Some(v) {
                        if let Some(NodeQuant::Quantize {
                            inv_scale,
                            zero_point,
                        }) = self.qg.nodes.get(m)
                        {
                            return Ok(ConvertNumbers::Quantize {
                                inv_scale: *inv_scale,
                                zero_point: *zero_point,
                            });
                        }
                    }
                }
                Err(format!(
                    "'{}': the quantized graph has no Quantize of '{}'",
                    node.name,
                    self.planned.value(v).name
                ))
            }
            (f, t) if f.is_float() && t.is_float() => Ok(ConvertNumbers::Float),
            (f, t) => Err(format!("'{}': no conversion {f} -> {t}", node.name)),
        }
    }

    /// int8 weights of canonical node `n` (input 1) with their dims.
    fn weights_i8(&self, n: NodeId) -> Result<(&'a [i8], &'a [usize]), String> {
        let w = self.qg.graph.node(n).input(1).ok_or("no weight input")?;
        let t = self
            .qg
            .graph
            .const_data(w)
            .ok_or("the weights are not a constant")?;
        match t.data() {
            Data::I8(d) => Ok((d, t.dims())),
            d => Err(format!(
                "the weights are {} in the quantized graph",
                d.dtype()
            )),
        }
    }

    /// The bytes of the planner-packed buffer of `(node, role)` of
    /// `bytes` bytes, for a layer running `kernel` whose jobs compute the
    /// output channels `[start, start + len)` of `chan_tiles` (NE16's
    /// layouts are packed per such range; empty = one range).
    pub fn packed_bytes(
        &self,
        n: NodeId,
        role: OperandRole,
        kernel: KernelKind,
        bytes: u64,
        chan_tiles: &[(u64, u64)],
    ) -> Result<Vec<u8>, String> {
        let q = self.node(n)?;
        if matches!(q, NodeQuant::Float) {
            return self.packed_float(n, role, bytes);
        }
        let NodeQuant::Linear {
            zp_in: _,
            bias,
            requant,
            ..
        } = q
        else {
            return Err(format!(
                "'{}' is not an int8 conv/linear node in the quantized graph",
                self.qg.graph.node(n).name
            ));
        };
        let (w, dims) = self.weights_i8(n)?;
        let cout = dims.first().copied().unwrap_or(0);
        if cout == 0 || bias.len() != cout || requant.len() != cout {
            return Err(format!(
                "{cout} output channels, {} biases, {} requantizers",
                bias.len(),
                requant.len()
            ));
        }
        let per_in = w.len() / cout;
        let mut out = vec![0u8; bytes as usize];
        let ranges = if kernel.is_ne16() {
            channel_ranges(chan_tiles, cout)?
        } else {
            Vec::new()
        };
        match role {
            OperandRole::Weights if kernel.is_ne16() => {
                let per = bytes as usize / cout;
                let in_c = match kernel {
                    KernelKind::Ne16Conv3x3 => per_in / 9,
                    KernelKind::Ne16Depthwise3x3 => cout,
                    _ => per_in,
                };
                for &(c0, len) in &ranges {
                    ne16_layout::pack_weights(
                        kernel,
                        &w[c0 * per_in..(c0 + len) * per_in],
                        in_c,
                        len,
                        per,
                        &mut out[c0 * per..(c0 + len) * per],
                    )
                    .map_err(|e| {
                        format!("{e} (NE16 runs 8-bit weights only here: use --weight-bits 8)")
                    })?;
                }
            }
            OperandRole::Weights => {
                let per = bytes as usize / cout;
                if per != per_in {
                    return Err(format!(
                        "{per} bytes per output channel reserved for {per_in} int8 weights \
                         (sub-byte weight packing is not emitted yet: use --weight-bits 8)"
                    ));
                }
                for c in 0..cout {
                    for (i, &x) in w[c * per_in..(c + 1) * per_in].iter().enumerate() {
                        out[c * per + i] = x as u8;
                    }
                }
            }
            OperandRole::Params => {
                if (bytes as usize) < cout * PARAM_SLOT {
                    return Err(format!("{bytes} parameter bytes for {cout} channels"));
                }
                if kernel.is_ne16() {
                    let mut norms = Vec::with_capacity(cout);
                    for c in 0..cout {
                        let sum: i32 = w[c * per_in..(c + 1) * per_in]
                            .iter()
                            .map(|&x| i32::from(x))
                            .sum();
                        let [b, scale, shift] = ne16_words(bias[c], sum, &requant[c])?;
                        norms.push((b as i32, scale, shift as u8));
                    }
                    for &(c0, len) in &ranges {
                        ne16_layout::pack_norm(
                            &norms[c0..c0 + len],
                            NE16_SCALE_BITS.bits(),
                            &mut out[c0 * PARAM_SLOT..(c0 + len) * PARAM_SLOT],
                        )?;
                    }
                    return Ok(out);
                }
                for c in 0..cout {
                    let words: [u32; 3] = [
                        bias[c] as u32,
                        requant[c].mult.scale,
                        u32::from(requant[c].mult.shift),
                    ];
                    for (k, word) in words.iter().enumerate() {
                        let at = c * PARAM_SLOT + 4 * k;
                        out[at..at + 4].copy_from_slice(&word.to_le_bytes());
                    }
                }
            }
            other => return Err(format!("no packed data for operand {other:?}")),
        }
        Ok(out)
    }
}

impl Numbers<'_> {
    /// Packed data of an fp16/bf16 conv/linear node: its 16-bit weights per
    /// output-channel slot, and the 16-bit bias in the first two bytes of
    /// each 12-byte parameter slot.
    fn packed_float(&self, n: NodeId, role: OperandRole, bytes: u64) -> Result<Vec<u8>, String> {
        let node = self.qg.graph.node(n);
        let halves = |slot: usize| -> Result<Option<(Vec<u16>, usize)>, String> {
            let Some(v) = node.input(slot) else {
                return Ok(None);
            };
            let t = self
                .qg
                .graph
                .const_data(v)
                .ok_or_else(|| format!("input {slot} is not a constant"))?;
            let rows = t.dims().first().copied().unwrap_or(1);
            match t.data() {
                Data::F16(d) => Ok(Some((d.iter().map(|h| h.to_bits()).collect(), rows))),
                Data::BF16(d) => Ok(Some((d.iter().map(|h| h.to_bits()).collect(), rows))),
                d => Err(format!(
                    "input {slot} is {} in the quantized graph",
                    d.dtype()
                )),
            }
        };
        let mut out = vec![0u8; bytes as usize];
        match role {
            OperandRole::Weights => {
                let (w, cout) = halves(1)?.ok_or("no weights")?;
                let per_in = w.len() / cout.max(1);
                let per = bytes as usize / cout.max(1);
                if per < 2 * per_in {
                    return Err(format!(
                        "{per} bytes per channel for {per_in} 16-bit weights"
                    ));
                }
                for c in 0..cout {
                    for (i, h) in w[c * per_in..(c + 1) * per_in].iter().enumerate() {
                        out[c * per + 2 * i..c * per + 2 * i + 2].copy_from_slice(&h.to_le_bytes());
                    }
                }
            }
            OperandRole::Params => {
                if let Some((b, _)) = halves(2)? {
                    for (c, h) in b.iter().enumerate() {
                        let at = c * PARAM_SLOT;
                        if at + 2 <= out.len() {
                            out[at..at + 2].copy_from_slice(&h.to_le_bytes());
                        }
                    }
                }
            }
            other => return Err(format!("no packed data for operand {other:?}")),
        }
        Ok(out)
    }
}

/// The NE16 jobs' output-channel ranges as a partition of `0..cout`
/// (`(start, len)`, sorted); one range when there are none. Ranges that
/// overlap differently cannot share one packed layout.
fn channel_ranges(tiles: &[(u64, u64)], cout: usize) -> Result<Vec<(usize, usize)>, String> {
    let mut r: Vec<(usize, usize)> = tiles
        .iter()
        .map(|&(s, l)| (s as usize, l as usize))
        .filter(|&(_, l)| l > 0)
        .collect();
    r.sort_unstable();
    r.dedup();
    if r.is_empty() {
        return Ok(vec![(0, cout)]);
    }
    let mut next = 0;
    for &(s, l) in &r {
        if s != next || s + l > cout {
            return Err(format!(
                "its NE16 jobs' output-channel ranges {r:?} do not partition its {cout} channels                  (NE16's weight and normquant layouts are packed per range)"
            ));
        }
        next = s + l;
    }
    if next != cout {
        return Err(format!(
            "its NE16 jobs' output-channel ranges {r:?} cover {next} of {cout} channels"
        ));
    }
    Ok(r)
}

/// NE16 reads uint8 activations: the emitted code feeds int8 tiles as
/// `q + 128` (XOR 0x80), which adds `128·Σw[c]` to every accumulator; the
/// bias folded into NE16's normquant takes it back out. NE16 keeps 32 bits
/// of `acc·scale + bias_ne16`, so the folded bias is needed only modulo
/// 2^32; what must hold is that the true sum fits int32 ([`ne16_exact`]).
fn ne16_words(bias: i32, weight_sum: i32, rq: &Requant) -> Result<[u32; 3], String> {
    let bias_u = ne16_signed_input_bias(bias, weight_sum);
    // Fold with zero bias (always fits), then add bias_u·scale mod 2^32.
    let norm = ne16_fold(0, rq, NE16_SCALE_BITS).map_err(|e| {
        format!(
            "its requantization does not fold into NE16's normquant ({e}); run it on the cluster"
        )
    })?;
    let b = norm
        .bias
        .ok_or("the NE16 fold produced no bias (NORM_BIAS off is not emitted)")?;
    let b = b.wrapping_add(bias_u.wrapping_mul(norm.scale as i32));
    Ok([b as u32, norm.scale, u32::from(norm.shift)])
}

/// Whether NE16's normquant computes canonical int8 node `n`'s
/// requantization exactly for *every* int8 input: per channel,
/// `(acc + bias)·scale + 2^(shift−1) + zp·2^shift` must fit int32 over the
/// accumulator's whole range (`acc = Σ q·w`, `q ∈ [−128, 127]`), since NE16
/// keeps 32 bits of it (docs/numerics.md). `Err` says why not.
pub fn ne16_exact(qg: &QuantizedGraph, n: NodeId) -> Result<(), String> {
    let Some(NodeQuant::Linear { bias, requant, .. }) = qg.nodes.get(n) else {
        return Err("not an int8 conv/linear node".into());
    };
    let w = qg
        .graph
        .node(n)
        .input(1)
        .and_then(|w| qg.graph.const_data(w));
    let Some(Data::I8(w)) = w.map(|t| t.data()) else {
        return Err("no int8 weights".into());
    };
    let cout = requant.len();
    if cout == 0 || bias.len() != cout || w.len() % cout != 0 {
        return Err("inconsistent parameters".into());
    }
    let per = w.len() / cout;
    for c in 0..cout {
        let (lo, hi) = int8_acc_range(&w[c * per..(c + 1) * per]);
        let r = &requant[c];
        if !ne16_exact_range(lo, hi, bias[c], r) {
            let worst = (lo.abs().max(hi.abs()) + i64::from(bias[c]).abs()).max(1);
            let bits = ((i64::from(i32::MAX) / worst) as f64)
                .log2()
                .floor()
                .max(0.0);
            return Err(format!(
                "NE16 keeps 32 bits of acc·scale: channel {c} could reach {:.1e} with scale {} \
                 (a {bits}-bit scale would be needed)",
                (worst as f64) * f64::from(r.mult.scale),
                r.mult.scale
            ));
        }
    }
    Ok(())
}

/// Requantization of a conv/linear node's output: (zero point, qmin, qmax).
pub fn output_clip(q: &NodeQuant) -> Option<(i32, i32, i32)> {
    match q {
        NodeQuant::Linear { requant, .. } => {
            requant.first().map(|r| (r.zero_point, r.qmin, r.qmax))
        }
        _ => None,
    }
}
