//! Static shape and dtype inference, following ONNX's shape rules.
//!
//! Walks the live nodes in order; every input must already have a static
//! shape (graph inputs get one from `bind_dims`, constants have one). Inputs
//! that determine a shape (Reshape's shape, axes, pads, Slice bounds, ...)
//! must be constants, else [`PassError::DynamicShape`]. `auto_pad` is
//! resolved into explicit pads here. Where the model declared an output's
//! type (known rank), the declared dtype and known dims must agree with the
//! inferred ones.

use crate::util::{broadcast, input_dims, norm_axis, shape_err};
use crate::PassError;
use gapc_ir::{
    AutoPad, BinaryOp, DType, Dim, Graph, Layout, NodeId, Op, ReduceAttrs, Shape, TensorType,
    UnaryOp,
};

pub const NAME: &str = "infer_shapes";

/// Infers and records the type of every live node output.
pub fn run(g: &mut Graph) -> Result<(), PassError> {
    run_with(g, false)
}

/// Like [`run`], but a node whose shape depends on an input that is not (yet)
/// constant or not (yet) static is skipped instead of failing: constant
/// folding may still make it static. Used inside the folding fixpoint.
pub fn run_lenient(g: &mut Graph) -> Result<(), PassError> {
    run_with(g, true)
}

fn run_with(g: &mut Graph, lenient: bool) -> Result<(), PassError> {
    let order = g.order().to_vec();
    for n in order {
        if lenient {
            let unknown_input = g
                .node(n)
                .inputs
                .iter()
                .flatten()
                .any(|&v| !g.value(v).ty.shape.is_static());
            if unknown_input {
                continue;
            }
        }
        let tys = match infer_node(g, n) {
            Err(PassError::DynamicShape { .. }) if lenient => continue,
            r => r?,
        };
        let outputs = g.node(n).outputs.clone();
        for (o, ty) in outputs.iter().zip(tys) {
            check_declared(g, n, *o, &ty)?;
            g.value_mut(*o).ty = ty;
        }
    }
    Ok(())
}

fn check_declared(
    g: &Graph,
    n: NodeId,
    o: gapc_ir::ValueId,
    ty: &TensorType,
) -> Result<(), PassError> {
    let declared = &g.value(o).ty;
    // An unknown rank means the model declared nothing about this value.
    let Some(dd) = declared.shape.dims() else {
        return Ok(());
    };
    let inferred = ty.shape.dims().unwrap_or(&[]);
    let dims_ok = dd.len() == inferred.len()
        && dd.iter().zip(inferred).all(|(a, b)| match a {
            Dim::Known(_) => a == b,
            _ => true,
        });
    if dims_ok && declared.dtype == ty.dtype {
        return Ok(());
    }
    Err(PassError::TypeMismatch {
        node: g.describe_node(n),
        value: g.value(o).name.clone(),
        declared: declared.to_string(),
        inferred: ty.to_string(),
    })
}

fn dtype_in(g: &Graph, n: NodeId, i: usize) -> Result<DType, PassError> {
    let v = g
        .node(n)
        .input(i)
        .ok_or_else(|| shape_err(g, n, format!("input #{i} is missing")))?;
    Ok(g.value(v).ty.dtype)
}

/// Integer contents of constant input `i`; `Ok(None)` if the input is absent.
pub(crate) fn const_ints(
    g: &Graph,
    n: NodeId,
    i: usize,
    what: &'static str,
) -> Result<Option<Vec<i64>>, PassError> {
    let Some(v) = g.node(n).input(i) else {
        return Ok(None);
    };
    let t = g.const_data(v).ok_or_else(|| PassError::DynamicShape {
        node: g.describe_node(n),
        input: i,
        what,
    })?;
    t.data().to_i64_vec().map(Some).ok_or_else(|| {
        shape_err(
            g,
            n,
            format!("input #{i} ({what}) must be an integer tensor"),
        )
    })
}

fn ints_required(
    g: &Graph,
    n: NodeId,
    i: usize,
    what: &'static str,
) -> Result<Vec<i64>, PassError> {
    const_ints(g, n, i, what)?
        .ok_or_else(|| shape_err(g, n, format!("input #{i} ({what}) is missing")))
}

fn to_usize_dims(g: &Graph, n: NodeId, v: &[i64], what: &str) -> Result<Vec<usize>, PassError> {
    v.iter()
        .map(|&d| {
            usize::try_from(d)
                .map_err(|_| shape_err(g, n, format!("{what} has negative extent {d}")))
        })
        .collect()
}

fn tt(dtype: DType, dims: Vec<usize>) -> TensorType {
    TensorType::new(dtype, Shape::known(&dims))
}

/// Output size of one spatial axis; `None` if the window does not fit.
pub(crate) fn window_out(
    input: usize,
    kernel: usize,
    stride: usize,
    dilation: usize,
    pad_total: usize,
    ceil_mode: bool,
    pad_begin: usize,
) -> Option<usize> {
    let eff = dilation.checked_mul(kernel.checked_sub(1)?)? + 1;
    let span = (input + pad_total).checked_sub(eff)?;
    let stride = stride.max(1);
    let mut out = if ceil_mode {
        span.div_ceil(stride) + 1
    } else {
        span / stride + 1
    };
    // The last window must start inside the input or the left padding
    // (ONNX/PyTorch ceil_mode rule).
    if ceil_mode && (out - 1) * stride >= input + pad_begin {
        out -= 1;
    }
    Some(out)
}

/// Resolves `auto_pad` for one axis into (begin, end) pads.
fn auto_pads(
    mode: AutoPad,
    input: usize,
    kernel: usize,
    stride: usize,
    dilation: usize,
) -> Option<(usize, usize)> {
    match mode {
        AutoPad::NotSet => None,
        AutoPad::Valid => Some((0, 0)),
        AutoPad::SameUpper | AutoPad::SameLower => {
            let stride = stride.max(1);
            let out = input.div_ceil(stride);
            let eff = dilation * kernel.saturating_sub(1) + 1;
            let total = ((out.saturating_sub(1)) * stride + eff).saturating_sub(input);
            let small = total / 2;
            Some(if mode == AutoPad::SameUpper {
                (small, total - small)
            } else {
                (total - small, small)
            })
        }
    }
}

/// Spatial (h, w) and channel positions of a 4-D activation.
fn spatial_axes(layout: Layout) -> (usize, [usize; 2]) {
    match layout {
        Layout::Nchw => (1, [2, 3]),
        Layout::Nhwc => (3, [1, 2]),
    }
}

struct Window {
    kernel: [usize; 2],
    strides: [usize; 2],
    pads: [usize; 4],
    dilations: [usize; 2],
    auto_pad: AutoPad,
    ceil_mode: bool,
}

/// Computes (out_h, out_w) and resolves auto_pad in `w`.
fn window_shape(
    g: &Graph,
    n: NodeId,
    x: &[usize],
    sp: [usize; 2],
    w: &mut Window,
) -> Result<[usize; 2], PassError> {
    let mut out = [0; 2];
    for a in 0..2 {
        if let Some((b, e)) = auto_pads(
            w.auto_pad,
            x[sp[a]],
            w.kernel[a],
            w.strides[a],
            w.dilations[a],
        ) {
            w.pads[a] = b;
            w.pads[a + 2] = e;
        }
    }
    w.auto_pad = AutoPad::NotSet;
    for a in 0..2 {
        out[a] = window_out(
            x[sp[a]],
            w.kernel[a],
            w.strides[a],
            w.dilations[a],
            w.pads[a] + w.pads[a + 2],
            w.ceil_mode,
            w.pads[a],
        )
        .ok_or_else(|| {
            shape_err(
                g,
                n,
                format!(
                    "window {}x{} (dilation {}x{}) does not fit input {:?} with pads {:?}",
                    w.kernel[0], w.kernel[1], w.dilations[0], w.dilations[1], x, w.pads
                ),
            )
        })?;
    }
    Ok(out)
}

fn rank4(g: &Graph, n: NodeId, x: &[usize]) -> Result<(), PassError> {
    if x.len() != 4 {
        return Err(shape_err(g, n, format!("expects a 4-D input, got {x:?}")));
    }
    Ok(())
}

/// numpy matmul shape rule.
fn matmul_shape(g: &Graph, n: NodeId, a: &[usize], b: &[usize]) -> Result<Vec<usize>, PassError> {
    if a.is_empty() || b.is_empty() {
        return Err(shape_err(
            g,
            n,
            "MatMul operands must have rank >= 1".into(),
        ));
    }
    let a2: Vec<usize> = if a.len() == 1 {
        vec![1, a[0]]
    } else {
        a.to_vec()
    };
    let b2: Vec<usize> = if b.len() == 1 {
        vec![b[0], 1]
    } else {
        b.to_vec()
    };
    let (m, k) = (a2[a2.len() - 2], a2[a2.len() - 1]);
    let (k2, nn) = (b2[b2.len() - 2], b2[b2.len() - 1]);
    if k != k2 {
        return Err(shape_err(
            g,
            n,
            format!("MatMul inner dims differ: A {a:?} has K={k}, B {b:?} has K={k2}"),
        ));
    }
    let batch = broadcast(&a2[..a2.len() - 2], &b2[..b2.len() - 2]).ok_or_else(|| {
        shape_err(
            g,
            n,
            format!("MatMul batch dims of {a:?} and {b:?} do not broadcast"),
        )
    })?;
    let mut out = batch;
    if a.len() > 1 {
        out.push(m);
    }
    if b.len() > 1 {
        out.push(nn);
    }
    Ok(out)
}

fn reduce_shape(
    g: &Graph,
    n: NodeId,
    x: &[usize],
    r: &ReduceAttrs,
) -> Result<Vec<usize>, PassError> {
    let axes = const_ints(g, n, 1, "axes")?.unwrap_or_default();
    if axes.is_empty() && r.noop_with_empty_axes {
        return Ok(x.to_vec());
    }
    let mut reduced = vec![axes.is_empty(); x.len()];
    for &a in &axes {
        let a = norm_axis(a, x.len())
            .ok_or_else(|| shape_err(g, n, format!("axis {a} out of range for {x:?}")))?;
        reduced[a] = true;
    }
    Ok(x.iter()
        .zip(&reduced)
        .filter_map(|(&d, &red)| match (red, r.keepdims) {
            (false, _) => Some(d),
            (true, true) => Some(1),
            (true, false) => None,
        })
        .collect())
}

fn slice_shape(g: &Graph, n: NodeId, x: &[usize]) -> Result<Vec<usize>, PassError> {
    let starts = ints_required(g, n, 1, "starts")?;
    let ends = ints_required(g, n, 2, "ends")?;
    let axes = const_ints(g, n, 3, "axes")?.unwrap_or_else(|| (0..starts.len() as i64).collect());
    let steps = const_ints(g, n, 4, "steps")?.unwrap_or_else(|| vec![1; starts.len()]);
    if ends.len() != starts.len() || axes.len() != starts.len() || steps.len() != starts.len() {
        return Err(shape_err(
            g,
            n,
            "starts/ends/axes/steps differ in length".into(),
        ));
    }
    let mut out = x.to_vec();
    for i in 0..starts.len() {
        let a = norm_axis(axes[i], x.len())
            .ok_or_else(|| shape_err(g, n, format!("axis {} out of range for {x:?}", axes[i])))?;
        let d = x[a] as i128;
        let step = steps[i] as i128;
        if step == 0 {
            return Err(shape_err(g, n, "slice step 0".into()));
        }
        let mut s = starts[i] as i128;
        let mut e = ends[i] as i128;
        if s < 0 {
            s += d;
        }
        if e < 0 {
            e += d;
        }
        let len = if step > 0 {
            let s = s.clamp(0, d);
            let e = e.clamp(0, d);
            if e > s {
                (e - s + step - 1) / step
            } else {
                0
            }
        } else {
            let s = s.clamp(0, d - 1);
            let e = e.clamp(-1, d - 1);
            if s > e {
                (s - e + (-step) - 1) / (-step)
            } else {
                0
            }
        };
        out[a] = len as usize;
    }
    Ok(out)
}

fn reshape_shape(
    g: &Graph,
    n: NodeId,
    x: &[usize],
    allowzero: bool,
) -> Result<Vec<usize>, PassError> {
    let spec = ints_required(g, n, 1, "shape")?;
    let total: usize = x.iter().product();
    let mut out = Vec::with_capacity(spec.len());
    let mut infer_at = None;
    for (i, &s) in spec.iter().enumerate() {
        match s {
            -1 if infer_at.is_none() => {
                infer_at = Some(i);
                out.push(1);
            }
            0 if !allowzero => out.push(*x.get(i).ok_or_else(|| {
                shape_err(
                    g,
                    n,
                    format!("shape {spec:?}: 0 at axis {i} but the input {x:?} has no such axis"),
                )
            })?),
            s if s >= 0 => out.push(s as usize),
            _ => return Err(shape_err(g, n, format!("bad target shape {spec:?}"))),
        }
    }
    let known: usize = out.iter().product();
    if let Some(i) = infer_at {
        if known == 0 || !total.is_multiple_of(known) {
            return Err(shape_err(
                g,
                n,
                format!("cannot reshape {x:?} into {spec:?}"),
            ));
        }
        out[i] = total / known;
    } else if known != total {
        return Err(shape_err(
            g,
            n,
            format!("cannot reshape {x:?} ({total} elements) into {spec:?}"),
        ));
    }
    Ok(out)
}

/// Infers the output types of one node (and resolves its auto_pad).
pub fn infer_node(g: &mut Graph, n: NodeId) -> Result<Vec<TensorType>, PassError> {
    let op = g.node(n).op.clone();
    let d0 = || input_dims(g, n, 0);
    let t0 = || dtype_in(g, n, 0);
    let err = |m: String| shape_err(g, n, m);
    let out = match &op {
        Op::Conv(c) => {
            let x = d0()?;
            rank4(g, n, &x)?;
            let w = input_dims(g, n, 1)?;
            rank4(g, n, &w)?;
            let (ca, sp) = spatial_axes(c.layout);
            // OIHW or OHWI
            let (wo, wi, wk) = match c.layout {
                Layout::Nchw => (w[0], w[1], [w[2], w[3]]),
                Layout::Nhwc => (w[0], w[3], [w[1], w[2]]),
            };
            let group = c.group.max(1);
            if x[ca] != wi * group {
                return Err(err(format!(
                    "input has {} channels but weight {w:?} with group {group} expects {}",
                    x[ca],
                    wi * group
                )));
            }
            if wo % group != 0 {
                return Err(err(format!(
                    "{wo} output channels not divisible by group {group}"
                )));
            }
            let mut kernel = c.kernel;
            if kernel == [0, 0] {
                kernel = wk;
            }
            if kernel != wk {
                return Err(err(format!(
                    "kernel_shape {kernel:?} disagrees with weight {w:?}"
                )));
            }
            if let Some(bv) = g.node(n).input(2) {
                let b = input_dims(g, n, 2)?;
                if b != [wo] {
                    return Err(err(format!("bias {} has shape {b:?}, expected [{wo}]", bv)));
                }
            }
            let mut win = Window {
                kernel,
                strides: c.strides,
                pads: c.pads,
                dilations: c.dilations,
                auto_pad: c.auto_pad,
                ceil_mode: false,
            };
            let [oh, ow] = window_shape(g, n, &x, sp, &mut win)?;
            let dt = t0()?;
            if let Op::Conv(cm) = &mut g.node_mut(n).op {
                cm.kernel = kernel;
                cm.pads = win.pads;
                cm.auto_pad = AutoPad::NotSet;
            }
            let dims = match c.layout {
                Layout::Nchw => vec![x[0], wo, oh, ow],
                Layout::Nhwc => vec![x[0], oh, ow, wo],
            };
            vec![tt(dt, dims)]
        }
        Op::MaxPool(p) | Op::AveragePool(p) => {
            let x = d0()?;
            rank4(g, n, &x)?;
            let (ca, sp) = spatial_axes(p.layout);
            let mut win = Window {
                kernel: p.kernel,
                strides: p.strides,
                pads: p.pads,
                dilations: p.dilations,
                auto_pad: p.auto_pad,
                ceil_mode: p.ceil_mode,
            };
            let [oh, ow] = window_shape(g, n, &x, sp, &mut win)?;
            let dt = t0()?;
            match &mut g.node_mut(n).op {
                Op::MaxPool(pm) | Op::AveragePool(pm) => {
                    pm.pads = win.pads;
                    pm.auto_pad = AutoPad::NotSet;
                }
                _ => {}
            }
            let mut dims = x.clone();
            dims[sp[0]] = oh;
            dims[sp[1]] = ow;
            let _ = ca;
            vec![tt(dt, dims)]
        }
        Op::GlobalAveragePool { layout } => {
            let x = d0()?;
            rank4(g, n, &x)?;
            let (_, sp) = spatial_axes(*layout);
            let mut dims = x;
            dims[sp[0]] = 1;
            dims[sp[1]] = 1;
            vec![tt(t0()?, dims)]
        }
        Op::BatchNorm { layout, .. } | Op::InstanceNorm { layout, .. } => {
            let x = d0()?;
            if x.len() < 2 {
                return Err(err(format!("expects rank >= 2, got {x:?}")));
            }
            let c = match layout {
                Layout::Nchw => x[1],
                Layout::Nhwc => x[x.len() - 1],
            };
            let nparams = g.node(n).inputs.len();
            for i in 1..nparams {
                let p = input_dims(g, n, i)?;
                if p != [c] {
                    return Err(err(format!(
                        "parameter #{i} has shape {p:?}, expected [{c}] for input {x:?}"
                    )));
                }
            }
            vec![tt(t0()?, x)]
        }
        Op::LayerNorm { axis, .. } => {
            let x = d0()?;
            norm_axis(*axis, x.len())
                .ok_or_else(|| err(format!("axis {axis} out of range for {x:?}")))?;
            vec![tt(t0()?, x)]
        }
        Op::MatMul => {
            let (a, b) = (d0()?, input_dims(g, n, 1)?);
            vec![tt(t0()?, matmul_shape(g, n, &a, &b)?)]
        }
        Op::Gemm(ga) => {
            let (a, b) = (d0()?, input_dims(g, n, 1)?);
            if a.len() != 2 || b.len() != 2 {
                return Err(err(format!("Gemm needs 2-D operands, got {a:?} and {b:?}")));
            }
            let (m, k) = if ga.trans_a {
                (a[1], a[0])
            } else {
                (a[0], a[1])
            };
            let (k2, nn) = if ga.trans_b {
                (b[1], b[0])
            } else {
                (b[0], b[1])
            };
            if k != k2 {
                return Err(err(format!(
                    "Gemm inner dims differ: A {a:?} K={k}, B {b:?} K={k2}"
                )));
            }
            if g.node(n).input(2).is_some() {
                let c = input_dims(g, n, 2)?;
                if broadcast(&c, &[m, nn]).as_deref() != Some(&[m, nn][..]) {
                    return Err(err(format!("C {c:?} does not broadcast to [{m},{nn}]")));
                }
            }
            vec![tt(t0()?, vec![m, nn])]
        }
        Op::FullyConnected { .. } => {
            let (x, w) = (d0()?, input_dims(g, n, 1)?);
            if w.len() != 2 || x.last() != Some(&w[1]) {
                return Err(err(format!(
                    "FullyConnected: input {x:?} does not match weight {w:?} ([N,K])"
                )));
            }
            let mut dims = x.clone();
            let last = dims.len() - 1;
            dims[last] = w[0];
            vec![tt(t0()?, dims)]
        }
        Op::Binary(b) => {
            let (a, bd) = (d0()?, input_dims(g, n, 1)?);
            let (ta, tb) = (t0()?, dtype_in(g, n, 1)?);
            if ta != tb && *b != BinaryOp::Pow {
                return Err(err(format!("operand dtypes differ: {ta} and {tb}")));
            }
            let dims = broadcast(&a, &bd)
                .ok_or_else(|| err(format!("shapes {a:?} and {bd:?} do not broadcast")))?;
            let dt = if *b == BinaryOp::Equal {
                DType::Bool
            } else {
                ta
            };
            vec![tt(dt, dims)]
        }
        Op::Unary(u) => {
            let t = t0()?;
            if (*u == UnaryOp::Not) != (t == DType::Bool) {
                return Err(err(format!("{} does not take {t}", op.name())));
            }
            vec![tt(t, d0()?)]
        }
        Op::LeakyRelu { .. }
        | Op::HardSigmoid { .. }
        | Op::HardSwish
        | Op::Clip
        | Op::Softmax { .. }
        | Op::Identity => {
            vec![tt(t0()?, d0()?)]
        }
        Op::Cast { to } | Op::Quantize { to, .. } | Op::Dequantize { to, .. } => {
            vec![tt(*to, d0()?)]
        }
        Op::PatchCorr { radius } => {
            let coords = input_dims(g, n, 2)?;
            let n_side = 2 * radius + 1;
            match coords.as_slice() {
                [e, 2, 3, 3] => vec![tt(DType::F32, vec![*e, n_side, n_side, 3, 3])],
                _ => {
                    return Err(err(format!(
                        "coords must be [edges, 2, 3, 3], got {coords:?}"
                    )))
                }
            }
        }
        Op::BundleAdjust { .. } => {
            vec![tt(DType::F32, d0()?), tt(DType::F32, input_dims(g, n, 1)?)]
        }
        Op::Dropout => {
            let x = d0()?;
            let mut v = vec![tt(t0()?, x.clone())];
            if g.node(n).outputs.len() > 1 {
                v.push(tt(DType::Bool, x));
            }
            v
        }
        Op::Reshape { allowzero } => {
            let x = d0()?;
            vec![tt(t0()?, reshape_shape(g, n, &x, *allowzero)?)]
        }
        Op::Flatten { axis } => {
            let x = d0()?;
            let r = x.len() as i64;
            let a = if *axis < 0 { axis + r } else { *axis };
            if !(0..=r).contains(&a) {
                return Err(err(format!("axis {axis} out of range for {x:?}")));
            }
            let a = a as usize;
            vec![tt(
                t0()?,
                vec![x[..a].iter().product(), x[a..].iter().product()],
            )]
        }
        Op::Transpose { perm } => {
            let x = d0()?;
            let p: Vec<usize> = perm.clone().unwrap_or_else(|| (0..x.len()).rev().collect());
            let mut seen = vec![false; x.len()];
            if p.len() != x.len()
                || p.iter()
                    .any(|&i| i >= x.len() || std::mem::replace(&mut seen[i], true))
            {
                return Err(err(format!(
                    "perm {p:?} is not a permutation of rank {}",
                    x.len()
                )));
            }
            vec![tt(t0()?, p.iter().map(|&i| x[i]).collect())]
        }
        Op::Concat { axis } => {
            let inputs: Vec<usize> = (0..g.node(n).inputs.len())
                .filter(|&i| g.node(n).input(i).is_some())
                .collect();
            let first = *inputs
                .first()
                .ok_or_else(|| err("Concat without inputs".into()))?;
            let mut out = input_dims(g, n, first)?;
            let dt = dtype_in(g, n, first)?;
            let a = norm_axis(*axis, out.len())
                .ok_or_else(|| err(format!("axis {axis} out of range for {out:?}")))?;
            for &i in &inputs[1..] {
                let d = input_dims(g, n, i)?;
                let same = d.len() == out.len()
                    && d.iter()
                        .zip(&out)
                        .enumerate()
                        .all(|(j, (x, y))| j == a || x == y);
                if !same || dtype_in(g, n, i)? != dt {
                    return Err(err(format!(
                        "input #{i} {} {d:?} does not match input #{first} {dt} {out:?} outside axis {a}",
                        dtype_in(g, n, i)?
                    )));
                }
                out[a] += d[a];
            }
            vec![tt(dt, out)]
        }
        Op::Slice => {
            let x = d0()?;
            vec![tt(t0()?, slice_shape(g, n, &x)?)]
        }
        Op::Squeeze => {
            let x = d0()?;
            let dims = match const_ints(g, n, 1, "axes")? {
                None => x.iter().copied().filter(|&d| d != 1).collect(),
                Some(axes) => {
                    let mut drop = vec![false; x.len()];
                    for &a in &axes {
                        let i = norm_axis(a, x.len())
                            .ok_or_else(|| err(format!("axis {a} out of range for {x:?}")))?;
                        if x[i] != 1 {
                            return Err(err(format!(
                                "cannot squeeze axis {a} of {x:?}: extent is not 1"
                            )));
                        }
                        drop[i] = true;
                    }
                    x.iter()
                        .zip(&drop)
                        .filter(|(_, &d)| !d)
                        .map(|(&x, _)| x)
                        .collect()
                }
            };
            vec![tt(t0()?, dims)]
        }
        Op::Unsqueeze => {
            let x = d0()?;
            let axes = ints_required(g, n, 1, "axes")?;
            let r = x.len() + axes.len();
            let mut ins = vec![false; r];
            for &a in &axes {
                let i = norm_axis(a, r)
                    .ok_or_else(|| err(format!("axis {a} out of range for output rank {r}")))?;
                if std::mem::replace(&mut ins[i], true) {
                    return Err(err(format!("axis {a} given twice")));
                }
            }
            let mut it = x.iter();
            let dims = ins
                .iter()
                .map(|&u| if u { 1 } else { *it.next().unwrap_or(&1) })
                .collect();
            vec![tt(t0()?, dims)]
        }
        Op::Gather { axis } => {
            let (x, idx) = (d0()?, input_dims(g, n, 1)?);
            let a = norm_axis(*axis, x.len())
                .ok_or_else(|| err(format!("axis {axis} out of range for {x:?}")))?;
            if !dtype_in(g, n, 1)?.is_int() {
                return Err(err("indices must be integers".into()));
            }
            let mut dims = x[..a].to_vec();
            dims.extend_from_slice(&idx);
            dims.extend_from_slice(&x[a + 1..]);
            vec![tt(t0()?, dims)]
        }
        Op::ScatterElements { axis, .. } => {
            let (x, idx, upd) = (d0()?, input_dims(g, n, 1)?, input_dims(g, n, 2)?);
            norm_axis(*axis, x.len())
                .ok_or_else(|| err(format!("axis {axis} out of range for {x:?}")))?;
            if idx != upd || idx.len() != x.len() {
                return Err(err(format!(
                    "indices {idx:?} and updates {upd:?} must have equal shapes of rank {}",
                    x.len()
                )));
            }
            vec![tt(t0()?, x)]
        }
        Op::Shape { start, end } => {
            let r = d0()?.len() as i64;
            let clamp = |v: i64| (if v < 0 { v + r } else { v }).clamp(0, r);
            let (s, e) = (clamp(*start), clamp(end.unwrap_or(r)));
            vec![tt(DType::I64, vec![(e - s).max(0) as usize])]
        }
        Op::ConstantOfShape { value } => {
            let s = ints_required(g, n, 0, "shape")?;
            vec![tt(value.dtype(), to_usize_dims(g, n, &s, "shape")?)]
        }
        Op::Expand => {
            let x = d0()?;
            let s = ints_required(g, n, 1, "shape")?;
            let s = to_usize_dims(g, n, &s, "shape")?;
            let dims =
                broadcast(&x, &s).ok_or_else(|| err(format!("cannot expand {x:?} to {s:?}")))?;
            vec![tt(t0()?, dims)]
        }
        Op::Where => {
            let (c, x, y) = (d0()?, input_dims(g, n, 1)?, input_dims(g, n, 2)?);
            if t0()? != DType::Bool {
                return Err(err("condition must be bool".into()));
            }
            let (tx, ty) = (dtype_in(g, n, 1)?, dtype_in(g, n, 2)?);
            if tx != ty {
                return Err(err(format!("branch dtypes differ: {tx} and {ty}")));
            }
            let dims = broadcast(&c, &x)
                .and_then(|d| broadcast(&d, &y))
                .ok_or_else(|| err(format!("shapes {c:?}, {x:?}, {y:?} do not broadcast")))?;
            vec![tt(tx, dims)]
        }
        Op::Reduce(r) => {
            let x = d0()?;
            vec![tt(t0()?, reduce_shape(g, n, &x, r)?)]
        }
        Op::Pad { .. } => {
            let x = d0()?;
            let pads = ints_required(g, n, 1, "pads")?;
            let axes: Vec<usize> = match const_ints(g, n, 3, "axes")? {
                None => (0..x.len()).collect(),
                Some(a) => a
                    .iter()
                    .map(|&a| {
                        norm_axis(a, x.len())
                            .ok_or_else(|| err(format!("axis {a} out of range for {x:?}")))
                    })
                    .collect::<Result<_, _>>()?,
            };
            if pads.len() != 2 * axes.len() {
                return Err(err(format!("{} pads for {} axes", pads.len(), axes.len())));
            }
            let mut dims = x.clone();
            for (i, &a) in axes.iter().enumerate() {
                let v = x[a] as i64 + pads[i] + pads[i + axes.len()];
                dims[a] = usize::try_from(v).map_err(|_| {
                    err(format!(
                        "pads {pads:?} remove more than axis {a} of {x:?} holds"
                    ))
                })?;
            }
            vec![tt(t0()?, dims)]
        }
    };
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use gapc_ir::{ConvAttrs, PoolAttrs, Tensor};

    #[test]
    fn conv_pool_sizes_and_auto_pad() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 3, 9, 9]);
        let mut c = conv_attrs(3, 2);
        c.auto_pad = AutoPad::SameUpper;
        c.pads = [0; 4];
        let (y, cn) = conv(&mut g, x, 8, 3, 1, false, c);
        let mut p = pool_attrs(3, 2);
        p.ceil_mode = true;
        let z = node(&mut g, Op::MaxPool(p), &[y]);
        run(&mut g).unwrap();
        // SAME_UPPER, stride 2 on 9: out 5, total pad (5-1)*2+3-9 = 2
        assert_eq!(static_of(&g, y), vec![1, 8, 5, 5]);
        match &g.node(cn).op {
            Op::Conv(c) => {
                assert_eq!(c.pads, [1, 1, 1, 1]);
                assert_eq!(c.auto_pad, AutoPad::NotSet);
            }
            _ => unreachable!(),
        }
        // ceil((5-3)/2)+1 = 2
        assert_eq!(static_of(&g, z), vec![1, 8, 2, 2]);
    }

    #[test]
    fn ceil_mode_drops_window_starting_in_right_pad() {
        // input 4, kernel 2, stride 2, pad end 1: ceil gives 3 windows but
        // the third would start at 4 >= input + pad_begin.
        assert_eq!(window_out(4, 2, 2, 1, 1, true, 0), Some(2));
        assert_eq!(window_out(5, 2, 2, 1, 0, true, 0), Some(3));
        assert_eq!(window_out(2, 3, 1, 1, 0, false, 0), None);
    }

    #[test]
    fn conv_channel_mismatch_is_a_user_error() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 4, 8, 8]);
        let w = g.add_const("w", rand_tensor(&[8, 3, 3, 3], 1));
        let y = g.add_value("y", unknown_f32());
        g.add_node(
            "/c/Conv",
            Op::Conv(conv_attrs(3, 1)),
            vec![Some(x), Some(w)],
            vec![y],
        );
        let e = run(&mut g).unwrap_err();
        assert!(matches!(e, PassError::Shape { .. }));
        assert!(e.to_string().contains("node #0 '/c/Conv' (Conv)"), "{e}");
        assert!(e.to_string().contains("4 channels"), "{e}");
    }

    #[test]
    fn matmul_broadcast_and_1d() {
        let mut g = Graph::new("t");
        let a = input(&mut g, "a", &[2, 1, 3, 4]);
        let b = input(&mut g, "b", &[5, 4, 6]);
        let v = input(&mut g, "v", &[4]);
        let y = node(&mut g, Op::MatMul, &[a, b]);
        let z = node(&mut g, Op::MatMul, &[a, v]);
        let w = node(&mut g, Op::MatMul, &[v, v]);
        run(&mut g).unwrap();
        assert_eq!(static_of(&g, y), vec![2, 5, 3, 6]);
        assert_eq!(static_of(&g, z), vec![2, 1, 3]);
        assert_eq!(static_of(&g, w), Vec::<usize>::new());
        let bad = node(&mut g, Op::MatMul, &[a, a]);
        let _ = bad;
        assert!(run(&mut g).unwrap_err().to_string().contains("K=4"));
    }

    #[test]
    fn reshape_slice_gather_pad_unsqueeze() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[2, 3, 4]);
        let s = g.add_const("s", Tensor::vec_i64(vec![0, -1]));
        let r = node(&mut g, Op::Reshape { allowzero: false }, &[x, s]);
        let st = g.add_const("st", Tensor::vec_i64(vec![-1, 0]));
        let en = g.add_const("en", Tensor::vec_i64(vec![i64::MIN, i64::MAX]));
        let ax = g.add_const("ax", Tensor::vec_i64(vec![2, 1]));
        let sp = g.add_const("sp", Tensor::vec_i64(vec![-1, 2]));
        let sl = g.add(
            Op::Slice,
            &[Some(x), Some(st), Some(en), Some(ax), Some(sp)],
        );
        let idx = g.add_const("i", Tensor::from_i64(vec![2, 2], vec![0, 1, 1, 0]).unwrap());
        let ga = node(&mut g, Op::Gather { axis: -2 }, &[x, idx]);
        let pads = g.add_const("p", Tensor::vec_i64(vec![0, 1, 0, 0, -1, 2]));
        let pd = node(
            &mut g,
            Op::Pad {
                mode: gapc_ir::PadMode::Constant,
            },
            &[x, pads],
        );
        let ua = g.add_const("ua", Tensor::vec_i64(vec![-1, 0]));
        let us = node(&mut g, Op::Unsqueeze, &[x, ua]);
        run(&mut g).unwrap();
        assert_eq!(static_of(&g, r), vec![2, 12]);
        assert_eq!(static_of(&g, sl), vec![2, 2, 4]);
        assert_eq!(static_of(&g, ga), vec![2, 2, 2, 4]);
        assert_eq!(static_of(&g, pd), vec![2, 3, 6]);
        assert_eq!(static_of(&g, us), vec![1, 2, 3, 4, 1]);
    }

    #[test]
    fn dynamic_shape_input_is_named() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[2, 3]);
        let s = input_i64(&mut g, "s", &[2]);
        g.add(Op::Reshape { allowzero: false }, &[Some(x), Some(s)]);
        let e = run(&mut g).unwrap_err();
        assert!(
            matches!(
                e,
                PassError::DynamicShape {
                    input: 1,
                    what: "shape",
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn declared_type_mismatch_is_reported() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[2, 3]);
        let y = g.add_value("y", TensorType::new(DType::F32, Shape::known(&[3, 2])));
        g.add_node("r", Op::Unary(UnaryOp::Relu), vec![Some(x)], vec![y]);
        let e = run(&mut g).unwrap_err();
        assert!(matches!(e, PassError::TypeMismatch { .. }), "{e}");
    }

    #[test]
    fn concat_mismatch_and_flatten_and_reduce() {
        let mut g = Graph::new("t");
        let a = input(&mut g, "a", &[1, 2, 3, 4]);
        let f = node(&mut g, Op::Flatten { axis: -1 }, &[a]);
        let ax = g.add_const("ax", Tensor::vec_i64(vec![1, -1]));
        let rd = node(
            &mut g,
            Op::Reduce(ReduceAttrs {
                op: gapc_ir::ReduceOp::Mean,
                keepdims: false,
                noop_with_empty_axes: false,
            }),
            &[a, ax],
        );
        let sh = node(
            &mut g,
            Op::Shape {
                start: -3,
                end: Some(-1),
            },
            &[a],
        );
        run(&mut g).unwrap();
        assert_eq!(static_of(&g, f), vec![6, 4]);
        assert_eq!(static_of(&g, rd), vec![1, 3]);
        assert_eq!(static_of(&g, sh), vec![2]);
        let b = input(&mut g, "b", &[1, 3, 3, 4]);
        node(&mut g, Op::Concat { axis: 2 }, &[a, b]);
        let e = run(&mut g).unwrap_err();
        assert!(e.to_string().contains("outside axis 2"), "{e}");
    }

    #[test]
    fn pool_layout_nhwc() {
        let mut g = Graph::new("t");
        let x = input(&mut g, "x", &[1, 8, 6, 3]);
        let mut p: PoolAttrs = pool_attrs(2, 2);
        p.layout = Layout::Nhwc;
        let y = node(&mut g, Op::AveragePool(p), &[x]);
        let w = g.add_const("w", rand_tensor(&[4, 3, 3, 3], 2));
        let c = ConvAttrs {
            layout: Layout::Nhwc,
            ..conv_attrs(3, 1)
        };
        let z = node(&mut g, Op::Conv(c), &[x, w]);
        run(&mut g).unwrap();
        assert_eq!(static_of(&g, y), vec![1, 4, 3, 3]);
        // pads 1 keep 8x6
        assert_eq!(static_of(&g, z), vec![1, 8, 6, 4]);
    }
}
