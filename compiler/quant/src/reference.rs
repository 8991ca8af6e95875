//! The bit-exact reference executor of a [`QuantizedGraph`]: int8 nodes
//! exactly as the kernels compute them (`gapc_numerics::int8`/`elementwise`),
//! fp16/bf16 nodes rounded to storage after every operation, transcendentals
//! and division by the numerics crate's approximations. Ops it cannot run
//! exactly are an error naming the node, never a silent f32 fallback.
//!
//! Float kernels: elementwise add/sub/mul widen both operands, one f32 op,
//! round (= `add_f16` …); division is `f(f32(a)·recip_f32(f32(b)))`;
//! sigmoid/exp/tanh are `sigmoid_f16` …; LayerNorm/InstanceNorm use
//! `layernorm_f16` per row (per channel for InstanceNorm); softmax uses
//! `softmax_f16` along its axis (columns at a stride for a non-last axis);
//! ReduceSum/Mean/Max use `reduce_f16`, BatchNorm `batchnorm_f16`; Sqrt is
//! `x·rsqrt_f32(x)`, Pow a constant 2 or 0.5 only ([`pow_kernel`]); binary
//! ops broadcast as numpy does; FC/Conv/MatMul accumulate in f32 in
//! index order (`dot_f16` order: kh, kw, ci) and round once after the bias;
//! ScatterElements(add) accumulates with a storage rounding per update in
//! index order. Data movement, max and comparisons are exact, so they run on
//! widened values through the f32 interpreter and are narrowed back.

use crate::policy::Prec;
use crate::ptq::{quantize_f32, NodeQuant, QuantizedGraph, Storage};
use crate::QuantError;
use gapc_ir::{
    BinaryOp, ConvAttrs, DType, Data, EntityRef, Graph, Layout, NodeId, Op, PoolAttrs,
    ScatterReduction, Tensor, UnaryOp,
};
use gapc_numerics::approx::{exp_f32, recip_f32, rsqrt_f32, sigmoid_f32, tanh_f32};
use gapc_numerics::elementwise::{add_requant, rescale};
use gapc_numerics::f16;
use gapc_numerics::float::{
    bf16_from_f32, bf16_to_f32, dequantize_bf16, dequantize_f16, f16_from_f32, f16_to_f32,
};
use gapc_numerics::int8::requantize;
use gapc_numerics::kernels::{batchnorm_f16, layernorm_f16, reduce_f16, softmax_f16, ReduceKind};

type R<T> = Result<T, String>;

/// Runs the quantized graph on f32 inputs (by name). `observe` sees every
/// node's outputs in their storage type. Outputs are in storage type too
/// (see [`to_f32`]).
pub fn run_reference(
    qg: &QuantizedGraph,
    inputs: &[(String, Tensor)],
    observe: &mut dyn FnMut(NodeId, &[Tensor]),
) -> Result<Vec<(String, Tensor)>, QuantError> {
    let g = &qg.graph;
    let mut env: Vec<Option<Tensor>> = vec![None; g.values.len()];
    for &v in &g.inputs {
        let val = g.value(v);
        let (_, t) = inputs.iter().find(|(n, _)| *n == val.name).ok_or_else(|| {
            QuantError::Input(format!("graph input '{}' was not given", val.name))
        })?;
        let dims = val.ty.shape.static_dims().unwrap_or_default();
        if t.dtype() != val.ty.dtype || t.dims() != dims.as_slice() {
            return Err(QuantError::Input(format!(
                "graph input '{}' expects {}, got {}",
                val.name,
                val.ty,
                t.ty()
            )));
        }
        env[v.index()] = Some(t.clone());
    }
    // Free intermediates after their last use.
    let mut last_use = vec![usize::MAX; g.values.len()];
    for (i, &n) in g.order().iter().enumerate() {
        for v in g.node(n).inputs.iter().flatten() {
            last_use[v.index()] = i;
        }
    }
    for (i, &n) in g.order().iter().enumerate() {
        let node = g.node(n);
        let mut ins: Vec<Option<&Tensor>> = Vec::with_capacity(node.inputs.len());
        for inp in &node.inputs {
            ins.push(match inp {
                None => None,
                Some(v) => Some(
                    env[v.index()]
                        .as_ref()
                        .or_else(|| g.const_data(*v))
                        .ok_or_else(|| QuantError::Node {
                            node: g.describe_node(n),
                            message: format!("input '{}' has no value", g.value(*v).name),
                        })?,
                ),
            });
        }
        let outs = exec_node(qg, n, &ins).map_err(|message| QuantError::Node {
            node: g.describe_node(n),
            message,
        })?;
        observe(n, &outs);
        for (&o, t) in node.outputs.iter().zip(outs) {
            env[o.index()] = Some(t);
        }
        for v in node.inputs.iter().flatten() {
            if last_use[v.index()] == i && !g.outputs.contains(v) && !g.inputs.contains(v) {
                env[v.index()] = None;
            }
        }
    }
    g.outputs
        .iter()
        .map(|&o| {
            // A constant output (e.g. a folded Shape) is its data.
            env[o.index()]
                .clone()
                .or_else(|| g.const_data(o).cloned())
                .map(|t| (g.value(o).name.clone(), t))
                .ok_or_else(|| {
                    QuantError::Input(format!("output '{}' was not computed", g.value(o).name))
                })
        })
        .collect()
}

/// A tensor of storage `s` as real f32 values (int8 dequantized exactly in f64).
pub fn to_f32(t: &Tensor, s: &Storage) -> Option<Vec<f32>> {
    match (t.data(), s) {
        (Data::I8(q), Storage::Int8 { scale, zero_point }) => Some(
            q.iter()
                .map(|&v| ((i32::from(v) - zero_point) as f64 * *scale as f64) as f32)
                .collect(),
        ),
        (Data::F32(v), _) => Some(v.clone()),
        (Data::F16(v), _) => Some(v.iter().map(|&h| f16_to_f32(h)).collect()),
        (Data::BF16(v), _) => Some(v.iter().map(|&h| bf16_to_f32(h)).collect()),
        _ => None,
    }
}

fn i8s(t: &Tensor) -> R<&[i8]> {
    match t.data() {
        Data::I8(v) => Ok(v),
        d => Err(format!("expected an i8 tensor, got {}", d.dtype())),
    }
}

fn widen(t: &Tensor) -> R<Tensor> {
    let v: Vec<f32> = match t.data() {
        Data::F16(v) => v.iter().map(|&h| f16_to_f32(h)).collect(),
        Data::BF16(v) => v.iter().map(|&h| bf16_to_f32(h)).collect(),
        Data::F32(v) => v.clone(),
        _ => return Ok(t.clone()),
    };
    Tensor::from_f32(t.dims().to_vec(), v).map_err(|e| e.to_string())
}

fn narrow(t: Tensor, p: Prec) -> R<Tensor> {
    let dims = t.dims().to_vec();
    let data = match (t.data(), p) {
        (Data::F32(v), Prec::Fp16) => Data::F16(v.iter().map(|&x| f16_from_f32(x)).collect()),
        (Data::F32(v), Prec::Bf16) => Data::BF16(v.iter().map(|&x| bf16_from_f32(x)).collect()),
        _ => return Ok(t),
    };
    Tensor::new(dims, data).map_err(|e| e.to_string())
}

fn round_to(x: f32, p: Prec) -> f32 {
    match p {
        Prec::Fp16 => f16_to_f32(f16_from_f32(x)),
        Prec::Bf16 => bf16_to_f32(bf16_from_f32(x)),
        _ => x,
    }
}

fn interp(op: &Op, ins: &[Option<&Tensor>]) -> R<Vec<Tensor>> {
    gapc_interp::eval_op(op, ins).map_err(|e| e.0)
}

fn req<'a>(ins: &[Option<&'a Tensor>], i: usize) -> R<&'a Tensor> {
    ins.get(i)
        .copied()
        .flatten()
        .ok_or_else(|| format!("input #{i} is missing"))
}

fn f32s(t: &Tensor) -> R<Vec<f32>> {
    to_f32(t, &Storage::F32).ok_or_else(|| format!("expected a float tensor, got {}", t.dtype()))
}

fn exec_node(qg: &QuantizedGraph, n: NodeId, ins: &[Option<&Tensor>]) -> R<Vec<Tensor>> {
    let g = &qg.graph;
    let node = g.node(n);
    let out_storage = |i: usize| -> Storage {
        node.outputs
            .get(i)
            .map(|&o| qg.values[o].clone())
            .unwrap_or_default()
    };
    let out_dims = |i: usize| -> Vec<usize> {
        node.outputs
            .get(i)
            .and_then(|&o| g.value(o).ty.shape.static_dims())
            .unwrap_or_default()
    };
    let prec = qg.prec.get(&n).copied().unwrap_or(Prec::F32);
    match &qg.nodes[n] {
        NodeQuant::Quantize {
            inv_scale,
            zero_point,
        } => {
            let x = f32s(req(ins, 0)?)?;
            let q: Vec<i8> = x
                .iter()
                .map(|&v| quantize_f32(v, *inv_scale, *zero_point) as i8)
                .collect();
            Ok(vec![tensor(out_dims(0), Data::I8(q))?])
        }
        NodeQuant::Dequantize { scale, zero_point } => {
            let q = i8s(req(ins, 0)?)?;
            let data = match out_storage(0) {
                Storage::F16 => Data::F16(
                    q.iter()
                        .map(|&v| dequantize_f16(v.into(), *zero_point, *scale))
                        .collect(),
                ),
                Storage::BF16 => Data::BF16(
                    q.iter()
                        .map(|&v| dequantize_bf16(v.into(), *zero_point, *scale))
                        .collect(),
                ),
                _ => Data::F32(
                    q.iter()
                        .map(|&v| (i32::from(v) - zero_point) as f32 * *scale)
                        .collect(),
                ),
            };
            Ok(vec![tensor(out_dims(0), data)?])
        }
        NodeQuant::Linear {
            zp_in,
            bias,
            requant,
            ..
        } => {
            let x = i8s(req(ins, 0)?)?;
            let w = i8s(req(ins, 1)?)?;
            let xd = req(ins, 0)?.dims().to_vec();
            let acc = match &node.op {
                Op::Conv(c) => conv_acc(
                    c,
                    x,
                    &xd,
                    w,
                    req(ins, 1)?.dims(),
                    &out_dims(0),
                    i8::try_from(*zp_in).map_err(|_| "input zero point outside int8")?,
                    |xs, ws, b| {
                        xs.iter()
                            .zip(ws)
                            .fold(b, |a, (&p, &q)| a.wrapping_add(i32::from(p) * i32::from(q)))
                    },
                    bias,
                )?,
                _ => fc_acc(x, &xd, w, bias, |xs, ws, b| {
                    xs.iter()
                        .zip(ws)
                        .fold(b, |a, (&p, &q)| a.wrapping_add(i32::from(p) * i32::from(q)))
                })?,
            };
            let c = requant.len();
            let q: Vec<i8> = acc
                .iter()
                .enumerate()
                .map(|(i, &a)| requantize(a, &requant[i % c]) as i8)
                .collect();
            Ok(vec![tensor(out_dims(0), Data::I8(q))?])
        }
        NodeQuant::MatMulInt8 {
            zp_a,
            zp_b,
            requant,
        } => {
            let (a, b) = (req(ins, 0)?, req(ins, 1)?);
            let acc = matmul_acc_i8(i8s(a)?, a.dims(), i8s(b)?, b.dims(), *zp_a, *zp_b)?;
            let q: Vec<i8> = acc.iter().map(|&v| requantize(v, requant) as i8).collect();
            let od = out_dims(0);
            if od.iter().product::<usize>() != q.len() {
                return Err(format!(
                    "MatMul {:?}×{:?} gives {} elements, the output {od:?}",
                    a.dims(),
                    b.dims(),
                    q.len()
                ));
            }
            Ok(vec![tensor(od, Data::I8(q))?])
        }
        NodeQuant::Add(p) => {
            let (a, b) = (req(ins, 0)?, req(ins, 1)?);
            let (av, bv) = (i8s(a)?, i8s(b)?);
            let pairs = broadcast(a.dims(), b.dims(), &out_dims(0))?;
            let q: Vec<i8> = pairs
                .iter()
                .map(|&(i, j)| add_requant(av[i].into(), bv[j].into(), p) as i8)
                .collect();
            Ok(vec![tensor(out_dims(0), Data::I8(q))?])
        }
        NodeQuant::Mean { zp_in, n, requant } => {
            let x = i8s(req(ins, 0)?)?;
            let n = (*n as usize).max(1);
            let q: Vec<i8> = x
                .chunks(n)
                .map(|row| {
                    let s = row
                        .iter()
                        .fold(0i32, |a, &v| a.wrapping_add(i32::from(v) - zp_in));
                    requantize(s, requant) as i8
                })
                .collect();
            Ok(vec![tensor(out_dims(0), Data::I8(q))?])
        }
        NodeQuant::Clip { lo, hi } => {
            let x = i8s(req(ins, 0)?)?;
            let q: Vec<i8> = x
                .iter()
                .map(|&v| i32::from(v).clamp(*lo, (*hi).max(*lo)) as i8)
                .collect();
            Ok(vec![tensor(out_dims(0), Data::I8(q))?])
        }
        NodeQuant::Lut { table } => {
            let x = i8s(req(ins, 0)?)?;
            if table.len() != 256 {
                return Err(format!("lookup table has {} entries, not 256", table.len()));
            }
            let q: Vec<i8> = x
                .iter()
                .map(|&v| table[(i32::from(v) + 128) as usize])
                .collect();
            Ok(vec![tensor(out_dims(0), Data::I8(q))?])
        }
        NodeQuant::Relu { zero_point } => {
            let x = i8s(req(ins, 0)?)?;
            let q: Vec<i8> = x
                .iter()
                .map(|&v| i32::from(v).max(*zero_point) as i8)
                .collect();
            Ok(vec![tensor(out_dims(0), Data::I8(q))?])
        }
        NodeQuant::AvgPool { zp_in, by_count } => {
            let x = req(ins, 0)?;
            let xd = x.dims().to_vec();
            let od = out_dims(0);
            let (attrs, global) = match &node.op {
                Op::AveragePool(p) => (Some(p), false),
                _ => (None, true),
            };
            let q = avgpool_i8(i8s(x)?, &xd, &od, attrs, global, *zp_in, by_count)?;
            Ok(vec![tensor(od, Data::I8(q))?])
        }
        NodeQuant::Concat { zp_in, requant } => {
            let mut parts = Vec::new();
            for (i, (z, r)) in zp_in.iter().zip(requant).enumerate() {
                let t = req(ins, i)?;
                let v: Vec<f32> = i8s(t)?
                    .iter()
                    .map(|&q| rescale(q.into(), *z, r) as f32)
                    .collect();
                parts.push(Tensor::from_f32(t.dims().to_vec(), v).map_err(|e| e.to_string())?);
            }
            let refs: Vec<Option<&Tensor>> = parts.iter().map(Some).collect();
            let out = interp(&node.op, &refs)?;
            let o = out.into_iter().next().ok_or("concat produced nothing")?;
            Ok(vec![ints_to_i8(&o, 0)?])
        }
        NodeQuant::Passthrough => {
            if matches!(node.op, Op::Binary(BinaryOp::Mul | BinaryOp::Div)) {
                let slot = crate::ptq::positive_scalar_const(g, node)
                    .map(|s| s.0)
                    .unwrap_or(0);
                return Ok(vec![req(ins, slot)?.clone()]);
            }
            // Centered integers through the f32 interpreter (exact: data movement and max only).
            let (scale, zp) = match node.input(0).map(|v| &qg.values[v]) {
                Some(Storage::Int8 { scale, zero_point }) => (*scale, *zero_point),
                _ => return Err("int8 data movement on a value that is not int8".into()),
            };
            let mut owned = Vec::new();
            for (i, t) in ins.iter().enumerate() {
                owned.push(match t {
                    None => None,
                    Some(t) if i == 0 => Some(
                        Tensor::from_f32(
                            t.dims().to_vec(),
                            i8s(t)?
                                .iter()
                                .map(|&q| (i32::from(q) - zp) as f32)
                                .collect(),
                        )
                        .map_err(|e| e.to_string())?,
                    ),
                    // Pad constant value: real → the input's grid, centered.
                    Some(t) if t.dtype() == DType::F32 => {
                        let v: Vec<f32> = f32s(t)?
                            .iter()
                            .map(|&x| {
                                (i32::from(crate::ptq::pad_value_i8(x, scale, zp)) - zp) as f32
                            })
                            .collect();
                        Some(Tensor::from_f32(t.dims().to_vec(), v).map_err(|e| e.to_string())?)
                    }
                    Some(t) => Some((*t).clone()),
                });
            }
            let refs: Vec<Option<&Tensor>> = owned.iter().map(|t| t.as_ref()).collect();
            let outs = interp(&node.op, &refs)?;
            outs.into_iter()
                .take(node.outputs.len())
                .map(|o| {
                    if o.dtype() == DType::F32 {
                        ints_to_i8(&o, zp)
                    } else {
                        Ok(o)
                    }
                })
                .collect()
        }
        NodeQuant::Float => float_node(g, node, prec, ins, &out_dims(0)),
    }
}

fn tensor(dims: Vec<usize>, d: Data) -> R<Tensor> {
    Tensor::new(dims, d).map_err(|e| e.to_string())
}

/// Integral f32 values (centered by `-zp`) back to i8.
fn ints_to_i8(t: &Tensor, zp: i32) -> R<Tensor> {
    let v = f32s(t)?;
    let q: Vec<i8> = v
        .iter()
        .map(|&x| (x as i32 + zp).clamp(-128, 127) as i8)
        .collect();
    tensor(t.dims().to_vec(), Data::I8(q))
}

/// Index pairs of a numpy broadcast of `a` and `b` to `out`.
fn broadcast(a: &[usize], b: &[usize], out: &[usize]) -> R<Vec<(usize, usize)>> {
    let r = out.len();
    let pad = |d: &[usize]| -> R<Vec<usize>> {
        if d.len() > r {
            return Err("broadcast rank mismatch".into());
        }
        let mut v = vec![1; r - d.len()];
        v.extend_from_slice(d);
        Ok(v)
    };
    let (ad, bd) = (pad(a)?, pad(b)?);
    let strides = |d: &[usize]| {
        let mut s = vec![0; r];
        let mut acc = 1;
        for i in (0..r).rev() {
            s[i] = if d[i] == 1 { 0 } else { acc };
            acc *= d[i];
        }
        s
    };
    let (sa, sb) = (strides(&ad), strides(&bd));
    let total: usize = out.iter().product();
    let mut res = Vec::with_capacity(total);
    let mut idx = vec![0usize; r];
    for _ in 0..total {
        let (mut i, mut j) = (0, 0);
        for k in 0..r {
            i += idx[k] * sa[k];
            j += idx[k] * sb[k];
        }
        res.push((i, j));
        for k in (0..r).rev() {
            idx[k] += 1;
            if idx[k] < out[k] {
                break;
            }
            idx[k] = 0;
        }
    }
    Ok(res)
}

/// NHWC conv accumulation (OHWI weights), padding reads `pad`; `dot(xs, ws,
/// bias)` reduces one output element in (kh, kw, ci) order.
#[allow(clippy::too_many_arguments)]
fn conv_acc<T: Copy, A: Copy>(
    c: &ConvAttrs,
    x: &[T],
    xd: &[usize],
    w: &[T],
    wd: &[usize],
    od: &[usize],
    pad: T,
    dot: impl Fn(&[T], &[T], A) -> A,
    bias: &[A],
) -> R<Vec<A>> {
    if c.layout != Layout::Nhwc || xd.len() != 4 || wd.len() != 4 || od.len() != 4 {
        return Err("conv: only NHWC activations with OHWI weights are supported".into());
    }
    let (n, h, wi, ci) = (xd[0], xd[1], xd[2], xd[3]);
    let (oc, kh, kw, cig) = (wd[0], wd[1], wd[2], wd[3]);
    let (oh, ow) = (od[1], od[2]);
    let groups = c.group.max(1);
    if ci != cig * groups || oc % groups != 0 || bias.len() != oc || od[3] != oc {
        return Err("conv: channel counts do not match the group count".into());
    }
    let ocg = oc / groups;
    let mut out = Vec::with_capacity(n * oh * ow * oc);
    let mut patch = vec![pad; kh * kw * cig];
    for b in 0..n {
        for y in 0..oh {
            for xo in 0..ow {
                for o in 0..oc {
                    let gi = o / ocg;
                    let mut k = 0;
                    for ky in 0..kh {
                        let iy =
                            (y * c.strides[0] + ky * c.dilations[0]) as isize - c.pads[0] as isize;
                        for kx in 0..kw {
                            let ix = (xo * c.strides[1] + kx * c.dilations[1]) as isize
                                - c.pads[1] as isize;
                            let inside =
                                iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < wi;
                            let base = if inside {
                                ((b * h + iy as usize) * wi + ix as usize) * ci + gi * cig
                            } else {
                                0
                            };
                            for cc in 0..cig {
                                patch[k] = if inside { x[base + cc] } else { pad };
                                k += 1;
                            }
                        }
                    }
                    out.push(dot(
                        &patch,
                        &w[o * kh * kw * cig..(o + 1) * kh * kw * cig],
                        bias[o],
                    ));
                }
            }
        }
    }
    Ok(out)
}

/// FC accumulation: x `[.., K]`, w `[N, K]`.
fn fc_acc<T: Copy, A: Copy>(
    x: &[T],
    xd: &[usize],
    w: &[T],
    bias: &[A],
    dot: impl Fn(&[T], &[T], A) -> A,
) -> R<Vec<A>> {
    let k = *xd.last().ok_or("fc: input has rank 0")?;
    let nout = bias.len();
    if k == 0 || w.len() != nout * k || !x.len().is_multiple_of(k) {
        return Err("fc: weight shape does not match the input".into());
    }
    let mut out = Vec::with_capacity(x.len() / k * nout);
    for row in x.chunks_exact(k) {
        for o in 0..nout {
            out.push(dot(row, &w[o * k..(o + 1) * k], bias[o]));
        }
    }
    Ok(out)
}

/// int8 MatMul accumulators `Σ_k (a − zp_a)(b − zp_b)` (wrapping int32, k in
/// index order) of `a [.., M, K]` and `b [.., K, N]` with numpy broadcasting
/// of the batch dims; result `[batch.., M, N]` row-major.
fn matmul_acc_i8(a: &[i8], ad: &[usize], b: &[i8], bd: &[usize], za: i32, zb: i32) -> R<Vec<i32>> {
    if ad.len() < 2 || bd.len() < 2 {
        return Err(format!(
            "int8 MatMul {ad:?}×{bd:?}: both operands need rank ≥ 2"
        ));
    }
    let (m, k) = (ad[ad.len() - 2], ad[ad.len() - 1]);
    let (k2, n) = (bd[bd.len() - 2], bd[bd.len() - 1]);
    if k != k2 || a.len() != ad.iter().product::<usize>() || b.len() != bd.iter().product::<usize>()
    {
        return Err(format!("int8 MatMul {ad:?}×{bd:?}: inner dims differ"));
    }
    let (ab, bb) = (&ad[..ad.len() - 2], &bd[..bd.len() - 2]);
    let r = ab.len().max(bb.len());
    let pad = |d: &[usize]| {
        let mut v = vec![1; r - d.len()];
        v.extend_from_slice(d);
        v
    };
    let (pa, pb) = (pad(ab), pad(bb));
    let mut ob = Vec::with_capacity(r);
    for (&x, &y) in pa.iter().zip(&pb) {
        if x != y && x != 1 && y != 1 {
            return Err(format!(
                "int8 MatMul {ad:?}×{bd:?}: batch dims do not broadcast"
            ));
        }
        ob.push(x.max(y));
    }
    let pairs = broadcast(ab, bb, &ob)?;
    let mut out = Vec::with_capacity(pairs.len() * m * n);
    for (ia, ib) in pairs {
        let (a0, b0) = (ia * m * k, ib * k * n);
        for i in 0..m {
            for j in 0..n {
                let mut acc = 0i32;
                for t in 0..k {
                    let x = i32::from(a[a0 + i * k + t]) - za;
                    let y = i32::from(b[b0 + t * n + j]) - zb;
                    acc = acc.wrapping_add(x * y);
                }
                out.push(acc);
            }
        }
    }
    Ok(out)
}

fn avgpool_i8(
    x: &[i8],
    xd: &[usize],
    od: &[usize],
    p: Option<&PoolAttrs>,
    global: bool,
    zp: i32,
    by_count: &std::collections::BTreeMap<u32, gapc_numerics::int8::Requant>,
) -> R<Vec<i8>> {
    if xd.len() != 4 || od.len() != 4 {
        return Err("average pool: rank 4 NHWC only".into());
    }
    if let Some(p) = p {
        if p.layout != Layout::Nhwc || p.ceil_mode {
            return Err("average pool: NHWC without ceil_mode only".into());
        }
    }
    let (n, h, w, c) = (xd[0], xd[1], xd[2], xd[3]);
    let (k, s, pads, incl) = match p {
        Some(p) => (p.kernel, p.strides, p.pads, p.count_include_pad),
        None if global => ([h, w], [1, 1], [0; 4], false),
        None => return Err("average pool without attributes".into()),
    };
    let mut out = Vec::with_capacity(od.iter().product());
    for b in 0..n {
        for y in 0..od[1] {
            for xo in 0..od[2] {
                for ch in 0..c {
                    let (mut sum, mut count) = (0i32, 0u32);
                    for ky in 0..k[0] {
                        let iy = (y * s[0] + ky) as isize - pads[0] as isize;
                        for kx in 0..k[1] {
                            let ix = (xo * s[1] + kx) as isize - pads[1] as isize;
                            if iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w {
                                sum = sum.wrapping_add(
                                    i32::from(
                                        x[((b * h + iy as usize) * w + ix as usize) * c + ch],
                                    ) - zp,
                                );
                                count += 1;
                            } else if incl {
                                count += 1;
                            }
                        }
                    }
                    let r = by_count
                        .get(&count)
                        .ok_or_else(|| format!("no reciprocal for window count {count}"))?;
                    out.push(requantize(sum, r) as i8);
                }
            }
        }
    }
    Ok(out)
}

/// `(outer, n, inner)` of a Softmax over `dims`: the axis of n elements at
/// stride `inner`; pre-13 (`legacy_2d`) softmax flattens the axis and
/// everything after it into one contiguous row (inner = 1).
pub fn softmax_geometry(dims: &[usize], axis: i64, legacy_2d: bool) -> R<(usize, usize, usize)> {
    let r = dims.len() as i64;
    let ax = if axis < 0 { axis + r } else { axis };
    if !(0..r).contains(&ax) {
        return Err(format!("Softmax axis {axis} is out of range for rank {r}"));
    }
    let ax = ax as usize;
    let outer = dims[..ax].iter().product();
    if legacy_2d {
        return Ok((outer, dims[ax..].iter().product(), 1));
    }
    Ok((outer, dims[ax], dims[ax + 1..].iter().product()))
}

/// Which dims of a rank-`rank` input a Reduce reduces: the `axes`
/// (negative from the end), or with none every dim unless
/// `noop_with_empty_axes` (ONNX).
pub fn reduce_mask(rank: usize, axes: &[i64], noop_with_empty_axes: bool) -> R<Vec<bool>> {
    if axes.is_empty() {
        return Ok(vec![!noop_with_empty_axes; rank]);
    }
    let mut mask = vec![false; rank];
    for &a in axes {
        let ax = if a < 0 { a + rank as i64 } else { a };
        if !(0..rank as i64).contains(&ax) {
            return Err(format!("Reduce axis {a} is out of range for rank {rank}"));
        }
        mask[ax as usize] = true;
    }
    Ok(mask)
}

/// Float sqrt of the contract: `x · rsqrt_f32(x)` in f32 (±0 stays ±0,
/// a negative x gives NaN), rounded once to storage by the caller.
pub fn sqrt_f32(x: f32) -> f32 {
    if x == 0.0 {
        x
    } else {
        x * rsqrt_f32(x)
    }
}

/// The float kernels of `Pow(x, e)`: an exponent that is one value (any
/// shape, all elements equal) of 2 or 0.5. Other exponents have no float
/// kernel (no general pow without a host libm).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PowKernel {
    /// `f32(x)·f32(x)`, rounded once.
    Square,
    /// [`sqrt_f32`], rounded once.
    Sqrt,
}

/// Which float kernel computes `Pow` with these exponent values, if any.
pub fn pow_kernel(exponent: &[f32]) -> Option<PowKernel> {
    let (&first, rest) = exponent.split_first()?;
    if rest.iter().any(|&e| e.to_bits() != first.to_bits()) {
        return None;
    }
    if first == 2.0 {
        Some(PowKernel::Square)
    } else if first == 0.5 {
        Some(PowKernel::Sqrt)
    } else {
        None
    }
}

fn describe_exponent(e: &[f32]) -> String {
    match e {
        [v] => format!("{v}"),
        _ => format!("tensor of {} values", e.len()),
    }
}

fn float_data(v: Vec<f32>, p: Prec) -> Data {
    match p {
        Prec::Fp16 => Data::F16(v.into_iter().map(f16_from_f32).collect()),
        Prec::Bf16 => Data::BF16(v.into_iter().map(bf16_from_f32).collect()),
        _ => Data::F32(v),
    }
}

fn f16_vec(t: &Tensor) -> R<Vec<f16>> {
    match t.data() {
        Data::F16(v) => Ok(v.clone()),
        d => Err(format!("expected an f16 tensor, got {}", d.dtype())),
    }
}

fn float_node(
    g: &Graph,
    node: &gapc_ir::Node,
    p: Prec,
    ins: &[Option<&Tensor>],
    od: &[usize],
) -> R<Vec<Tensor>> {
    let has_float = ins.iter().flatten().any(|t| t.dtype().is_float());
    if let Op::BundleAdjust {
        t0,
        iterations,
        lmbda,
        ep,
    } = &node.op
    {
        return bundle_adjust(p, (*t0, *iterations, *lmbda, *ep), ins);
    }
    if p == Prec::F32 || !has_float {
        return interp(&node.op, ins);
    }
    let unary = |f: fn(f32) -> f32| -> R<Vec<Tensor>> {
        let x = f32s(req(ins, 0)?)?;
        Ok(vec![tensor(
            od.to_vec(),
            float_data(x.into_iter().map(f).collect(), p),
        )?])
    };
    match &node.op {
        Op::Unary(UnaryOp::Sigmoid) => unary(sigmoid_f32),
        Op::Unary(UnaryOp::Exp) => unary(exp_f32),
        Op::Unary(UnaryOp::Tanh) => unary(tanh_f32),
        Op::Unary(UnaryOp::Sqrt) => unary(sqrt_f32),
        Op::Binary(BinaryOp::Div) => {
            let a = widen(req(ins, 0)?)?;
            let b = widen(req(ins, 1)?)?;
            let r: Vec<f32> = f32s(&b)?.into_iter().map(recip_f32).collect();
            let r = Tensor::from_f32(b.dims().to_vec(), r).map_err(|e| e.to_string())?;
            let out = interp(&Op::Binary(BinaryOp::Mul), &[Some(&a), Some(&r)])?;
            out.into_iter().map(|t| narrow(t, p)).collect()
        }
        Op::Binary(BinaryOp::Pow) => {
            let e = f32s(req(ins, 1)?)?;
            let constant = node.input(1).and_then(|v| g.const_data(v)).is_some();
            match pow_kernel(&e).filter(|_| constant) {
                Some(PowKernel::Square) => unary(|x| x * x),
                Some(PowKernel::Sqrt) => unary(sqrt_f32),
                None => Err(format!(
                    "Pow has no {} kernel for {} exponent {}: only a constant 2 (x·x) or 0.5 (sqrt)",
                    p.name(),
                    if constant { "the constant" } else { "a run-time" },
                    describe_exponent(&e)
                )),
            }
        }
        Op::Reduce(r) => {
            if p != Prec::Fp16 {
                return Err(format!(
                    "{} is defined for fp16 only (reduce_f16)",
                    node.op.name()
                ));
            }
            let x = req(ins, 0)?;
            let axes = match ins.get(1).copied().flatten() {
                Some(a) => a
                    .data()
                    .to_i64_vec()
                    .ok_or("Reduce axes are not integers")?,
                None => Vec::new(),
            };
            let mask = reduce_mask(x.rank(), &axes, r.noop_with_empty_axes)?;
            let kind = match r.op {
                gapc_ir::ReduceOp::Sum => ReduceKind::Sum,
                gapc_ir::ReduceOp::Mean => ReduceKind::Mean,
                gapc_ir::ReduceOp::Max => ReduceKind::Max,
            };
            let y = reduce_f16(&f16_vec(x)?, x.dims(), &mask, kind).map_err(|e| e.to_string())?;
            Ok(vec![tensor(od.to_vec(), Data::F16(y))?])
        }
        Op::PatchCorr { radius } => patch_corr(p, *radius, ins, od),
        Op::LayerNorm { axis, epsilon } => {
            if p != Prec::Fp16 {
                return Err("LayerNorm is defined for fp16 only (layernorm_f16)".into());
            }
            let x = req(ins, 0)?;
            let r = x.rank() as i64;
            let ax = if *axis < 0 { axis + r } else { *axis };
            if !(0..r).contains(&ax) {
                return Err("LayerNorm axis out of range".into());
            }
            let row: usize = x.dims()[ax as usize..].iter().product();
            let gamma = f16_vec(req(ins, 1)?)?;
            let beta = match ins.get(2).copied().flatten() {
                Some(b) => f16_vec(b)?,
                None => vec![f16::ZERO; row],
            };
            let xv = f16_vec(x)?;
            let mut out = Vec::with_capacity(xv.len());
            for r in xv.chunks(row.max(1)) {
                out.extend(layernorm_f16(r, &gamma, &beta, *epsilon).map_err(|e| e.to_string())?);
            }
            Ok(vec![tensor(od.to_vec(), Data::F16(out))?])
        }
        Op::BatchNorm { epsilon, layout } => {
            let x = req(ins, 0)?;
            // Channels last: NHWC, or [N, C] whatever the layout.
            if p != Prec::Fp16 || (*layout != Layout::Nhwc && x.rank() != 2) {
                return Err(
                    "BatchNorm is defined for fp16 channels-last only (batchnorm_f16)".into(),
                );
            }
            let ps: Vec<Vec<f16>> = (1..5).map(|i| f16_vec(req(ins, i)?)).collect::<R<_>>()?;
            let y = batchnorm_f16(&f16_vec(x)?, [&ps[0], &ps[1], &ps[2], &ps[3]], *epsilon)
                .map_err(|e| e.to_string())?;
            Ok(vec![tensor(od.to_vec(), Data::F16(y))?])
        }
        Op::InstanceNorm { epsilon, layout } => {
            if p != Prec::Fp16 || *layout != Layout::Nhwc {
                return Err(
                    "InstanceNorm is defined for fp16 NHWC only (layernorm_f16 per channel)".into(),
                );
            }
            let x = req(ins, 0)?;
            let d = x.dims();
            if d.len() != 4 {
                return Err("InstanceNorm: rank 4 only".into());
            }
            let (n, hw, c) = (d[0], d[1] * d[2], d[3]);
            let gamma = f16_vec(req(ins, 1)?)?;
            let beta = f16_vec(req(ins, 2)?)?;
            if gamma.len() != c || beta.len() != c {
                return Err("InstanceNorm: scale/bias length differs from channels".into());
            }
            let xv = f16_vec(x)?;
            let mut out = vec![f16::ZERO; xv.len()];
            for b in 0..n {
                for ch in 0..c {
                    let row: Vec<f16> = (0..hw).map(|i| xv[(b * hw + i) * c + ch]).collect();
                    let y =
                        layernorm_f16(&row, &vec![gamma[ch]; hw], &vec![beta[ch]; hw], *epsilon)
                            .map_err(|e| e.to_string())?;
                    for (i, v) in y.into_iter().enumerate() {
                        out[(b * hw + i) * c + ch] = v;
                    }
                }
            }
            Ok(vec![tensor(od.to_vec(), Data::F16(out))?])
        }
        Op::Softmax { axis, legacy_2d } => {
            if p != Prec::Fp16 {
                return Err("Softmax is defined for fp16 only (softmax_f16)".into());
            }
            let x = req(ins, 0)?;
            let (outer, n, inner) = softmax_geometry(x.dims(), *axis, *legacy_2d)?;
            let xv = f16_vec(x)?;
            // softmax_f16 along the axis: the column of n elements at
            // stride `inner` for every (outer, inner) position.
            let mut out = vec![f16::ZERO; xv.len()];
            for o in 0..outer {
                for i in 0..inner {
                    let at = |t: usize| (o * n + t) * inner + i;
                    let col: Vec<f16> = (0..n).map(|t| xv[at(t)]).collect();
                    for (t, v) in softmax_f16(&col)
                        .map_err(|e| e.to_string())?
                        .into_iter()
                        .enumerate()
                    {
                        out[at(t)] = v;
                    }
                }
            }
            Ok(vec![tensor(od.to_vec(), Data::F16(out))?])
        }
        Op::FullyConnected { activation } | Op::Conv(ConvAttrs { activation, .. }) => {
            let x = f32s(req(ins, 0)?)?;
            let w = f32s(req(ins, 1)?)?;
            let wd = req(ins, 1)?.dims().to_vec();
            let nout = *wd.first().ok_or("weight rank 0")?;
            let bias = match ins.get(2).copied().flatten() {
                Some(b) => f32s(b)?,
                None => vec![0.0; nout],
            };
            let dot = |xs: &[f32], ws: &[f32], b: f32| {
                let s = xs.iter().zip(ws).fold(0.0f32, |a, (&u, &v)| a + u * v);
                s + b
            };
            let acc = match &node.op {
                Op::Conv(c) => conv_acc(c, &x, req(ins, 0)?.dims(), &w, &wd, od, 0.0, dot, &bias)?,
                _ => fc_acc(&x, req(ins, 0)?.dims(), &w, &bias, dot)?,
            };
            let relu = *activation == gapc_ir::Activation::Relu;
            let v = acc
                .into_iter()
                .map(|a| if relu && a < 0.0 { 0.0 } else { a })
                .collect();
            Ok(vec![tensor(od.to_vec(), float_data(v, p))?])
        }
        Op::MatMul => {
            let a = req(ins, 0)?;
            let b = req(ins, 1)?;
            let (ad, bd) = (a.dims(), b.dims());
            if ad.len() < 2 || bd.len() != 2 {
                return Err(format!(
                    "MatMul {ad:?}×{bd:?}: only [.., M, K]×[K, N] has a {} kernel",
                    p.name()
                ));
            }
            let (k, nn) = (bd[0], bd[1]);
            if ad[ad.len() - 1] != k {
                return Err("MatMul inner dims differ".into());
            }
            let (av, bv) = (f32s(a)?, f32s(b)?);
            let mut out = Vec::with_capacity(av.len() / k.max(1) * nn);
            for row in av.chunks(k.max(1)) {
                for j in 0..nn {
                    out.push(
                        row.iter()
                            .enumerate()
                            .fold(0.0f32, |s, (i, &u)| s + u * bv[i * nn + j]),
                    );
                }
            }
            Ok(vec![tensor(od.to_vec(), float_data(out, p))?])
        }
        Op::ScatterElements { axis, reduction }
            if matches!(reduction, ScatterReduction::Add | ScatterReduction::Mul) =>
        {
            let data = req(ins, 0)?;
            let idx = req(ins, 1)?
                .data()
                .to_i64_vec()
                .ok_or("indices are not integers")?;
            let upd = f32s(req(ins, 2)?)?;
            let mut out = f32s(data)?;
            let d = data.dims();
            let r = d.len() as i64;
            let ax = (if *axis < 0 { axis + r } else { *axis }) as usize;
            let ud = req(ins, 2)?.dims().to_vec();
            if ax >= d.len() || ud.len() != d.len() || idx.len() != upd.len() {
                return Err("ScatterElements: shapes do not match".into());
            }
            let inner: usize = d[ax + 1..].iter().product();
            let uinner: usize = ud[ax + 1..].iter().product();
            for (u, (&i, &val)) in idx.iter().zip(&upd).enumerate() {
                let outer = u / (uinner * ud[ax]);
                let pos = u % uinner;
                let i = if i < 0 { i + d[ax] as i64 } else { i };
                if i < 0 || i as usize >= d[ax] || pos >= inner {
                    return Err(format!("ScatterElements: index {i} out of range"));
                }
                let dst = (outer * d[ax] + i as usize) * inner + pos;
                let cur = out[dst];
                out[dst] = round_to(
                    if *reduction == ScatterReduction::Add {
                        cur + val
                    } else {
                        cur * val
                    },
                    p,
                );
            }
            Ok(vec![tensor(od.to_vec(), float_data(out, p))?])
        }
        Op::Binary(BinaryOp::Add | BinaryOp::Sub | BinaryOp::Mul)
        | Op::Unary(UnaryOp::Relu)
        | Op::MaxPool(_)
        | Op::Concat { .. }
        | Op::Reshape { .. }
        | Op::Flatten { .. }
        | Op::Transpose { .. }
        | Op::Slice
        | Op::Squeeze
        | Op::Unsqueeze
        | Op::Gather { .. }
        | Op::ScatterElements { .. }
        | Op::Expand
        | Op::Where
        | Op::Pad { .. }
        | Op::Identity
        | Op::Dropout
        | Op::Binary(BinaryOp::Equal)
        | Op::Clip
        | Op::Cast { .. } => {
            // One f32 operation on exact widened values, rounded once: the
            // contract's storage-rounded elementwise op, or exact movement.
            if let Op::Cast { to } = &node.op {
                let x = f32s(req(ins, 0)?)?;
                let tp = match to {
                    DType::F16 => Prec::Fp16,
                    DType::BF16 => Prec::Bf16,
                    _ => Prec::F32,
                };
                return Ok(vec![tensor(od.to_vec(), float_data(x, tp))?]);
            }
            let wide: Vec<Option<Tensor>> = ins
                .iter()
                .map(|t| t.map(widen).transpose())
                .collect::<R<_>>()?;
            let refs: Vec<Option<&Tensor>> = wide.iter().map(|t| t.as_ref()).collect();
            let outs = interp(&node.op, &refs)?;
            outs.into_iter().map(|t| narrow(t, p)).collect()
        }
        other => Err(format!(
            "{} has no {} kernel in the reference executor",
            other.name(),
            p.name()
        )),
    }
}

/// PatchCorr in fp16 storage (`gapc_numerics::patchcorr`): f16 gmap/fmap,
/// f32 coords, integer indices, f16 output.
fn patch_corr(p: Prec, radius: usize, ins: &[Option<&Tensor>], od: &[usize]) -> R<Vec<Tensor>> {
    use gapc_numerics::patchcorr::{patch_corr_f16, PatchCorrDims};
    if p != Prec::Fp16 {
        return Err(format!("PatchCorr has no {} kernel (fp16 only)", p.name()));
    }
    let gmap = f16_vec(req(ins, 0)?)?;
    let fmap = f16_vec(req(ins, 1)?)?;
    let coords = match req(ins, 2)?.data() {
        Data::F32(v) => v.clone(),
        d => return Err(format!("PatchCorr coords must be f32, got {}", d.dtype())),
    };
    let ints = |i: usize, what: &str| -> R<Vec<i64>> {
        req(ins, i)?
            .data()
            .to_i64_vec()
            .ok_or_else(|| format!("PatchCorr {what} must be integers"))
    };
    let (kk, jj) = (ints(3, "kk")?, ints(4, "jj")?);
    let (gd, fd) = (req(ins, 0)?.dims(), req(ins, 1)?.dims());
    let (&[patches, channels, 3, 3], &[frames, _, height, width]) = (gd, fd) else {
        return Err(format!(
            "PatchCorr gmap {gd:?} / fmap {fd:?} are not [P,C,3,3] / [F,C,H,W]"
        ));
    };
    let d = PatchCorrDims {
        edges: kk.len(),
        patches,
        frames,
        channels,
        height,
        width,
        radius,
    };
    let out = patch_corr_f16(&d, &gmap, &fmap, &coords, &kk, &jj).map_err(|e| e.to_string())?;
    Ok(vec![tensor(od.to_vec(), Data::F16(out))?])
}

/// BundleAdjust in f32 (`gapc_numerics::bundle`): the only precision it has
/// a kernel for (docs/quantization.md "BundleAdjust").
fn bundle_adjust(
    p: Prec,
    (t0, iterations, lmbda, ep): (usize, usize, f32, f32),
    ins: &[Option<&Tensor>],
) -> R<Vec<Tensor>> {
    use gapc_numerics::bundle::{bundle_adjust_f32, BundleDims};
    if p != Prec::F32 {
        return Err(format!(
            "BundleAdjust has no {} kernel (f32 only: bf16 storage moves depths by more than one \
             Gauss-Newton step, docs/quantization.md)",
            p.name()
        ));
    }
    let f = |i: usize| -> R<Vec<f32>> {
        match req(ins, i)?.data() {
            Data::F32(v) => Ok(v.clone()),
            d => Err(format!(
                "BundleAdjust input #{i} must be f32, got {}",
                d.dtype()
            )),
        }
    };
    let (poses, patches, intr, target, weight) = (f(0)?, f(1)?, f(2)?, f(3)?, f(4)?);
    let n_poses = poses.len() / 7;
    let n_patches = patches.len() / 3;
    let edges = target.len() / 2;
    let idx = |i: usize, bound: usize, what: &str| -> R<Vec<usize>> {
        let v = req(ins, i)?
            .data()
            .to_i64_vec()
            .ok_or_else(|| format!("BundleAdjust {what} must be integers"))?;
        v.iter()
            .enumerate()
            .map(|(e, &x)| {
                usize::try_from(x)
                    .ok()
                    .filter(|&u| u < bound)
                    .ok_or_else(|| {
                        format!("BundleAdjust {what}[{e}] = {x} is out of range 0..{bound}")
                    })
            })
            .collect()
    };
    let ii = idx(5, n_poses, "ii")?;
    let jj = idx(6, n_poses, "jj")?;
    let kk = idx(7, n_patches, "kk")?;
    let d = BundleDims {
        poses: n_poses,
        patches: n_patches,
        edges,
        t0,
        iterations,
        lmbda,
        ep,
    };
    let (tp, xp) = bundle_adjust_f32(&d, &poses, &patches, &intr, &target, &weight, &ii, &jj, &kk)
        .map_err(|e| e.to_string())?;
    Ok(vec![
        tensor(vec![n_poses, 7], Data::F32(tp))?,
        tensor(vec![n_patches, 3], Data::F32(xp))?,
    ])
}
