//! How each Program kernel job becomes a call into runtime-c: the runtime
//! argument struct and its fields (from the job's operands, tile geometry and
//! the graph node's attributes), or a named stub when the runtime has no
//! function for it yet. The C spelling lives in `templates/c/network.c.tera`.

use crate::numbers::{output_clip, ConvertNumbers, Numbers, NE16_SCALE_BITS};
use gapc_ir::{DType, Graph, Op};
use gapc_program::{Access, Kernel, KernelKind, OperandRole, Program};
use gapc_quant::NodeQuant;
use serde::Serialize;

/// Kernels that have a runtime-c function and the op variants they cover
/// (the rest of the closed [`KernelKind`] set is emitted as stubs).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct MappedKernel {
    pub kernel: &'static str,
    pub runtime: &'static str,
    pub covers: &'static str,
}

pub fn mapped_kernels() -> &'static [MappedKernel] {
    &[
        MappedKernel {
            kernel: "Ne16Conv3x3",
            runtime: "gapc_ne16_enqueue (GAPC_NE16_CONV3X3)",
            covers: "stride 1/2, pads 0/1",
        },
        MappedKernel {
            kernel: "Ne16Depthwise3x3",
            runtime: "gapc_ne16_enqueue (GAPC_NE16_DW3X3)",
            covers: "stride 1/2, pads 0/1",
        },
        MappedKernel {
            kernel: "Ne16Conv1x1",
            runtime: "gapc_ne16_enqueue (GAPC_NE16_CONV1X1)",
            covers: "stride 1",
        },
        MappedKernel {
            kernel: "Ne16Linear",
            runtime: "gapc_ne16_enqueue (GAPC_NE16_LINEAR)",
            covers: "one row",
        },
        MappedKernel {
            kernel: "ClusterConvInt8",
            runtime: "gapc_conv_i8",
            covers: "any kernel/stride/dilation/groups",
        },
        MappedKernel {
            kernel: "ClusterDepthwiseInt8",
            runtime: "gapc_conv_i8",
            covers: "groups = channels",
        },
        MappedKernel {
            kernel: "ClusterFcInt8",
            runtime: "gapc_fc_i8",
            covers: "[m,k] x [n,k]",
        },
        MappedKernel {
            kernel: "ClusterPoolInt8",
            runtime: "gapc_pool_i8",
            covers: "MaxPool only",
        },
        MappedKernel {
            kernel: "ClusterSoftmaxF16",
            runtime: "gapc_softmax_f16_kernel",
            covers: "last axis, contiguous",
        },
        MappedKernel {
            kernel: "ClusterDataMove",
            runtime: "gapc_cg_copy_nd (network_support.c)",
            covers: "Transpose, Reshape/Flatten/Squeeze/Unsqueeze/Identity; ConstantOfShape (gapc_cg_fill)",
        },
        MappedKernel {
            kernel: "ClusterDataMove",
            runtime: "gapc_cg_copy_nd / gapc_concat_i8",
            covers: "Concat, one call per input (int8 inputs on another grid rescaled)",
        },
        MappedKernel {
            kernel: "ClusterDataMove",
            runtime: "gapc_remap_nd",
            covers: "Slice (any steps), Pad (constant/edge/reflect, negative pads)",
        },
    ]
}

/// One field of a runtime argument struct, rendered by the template:
/// `ptr` (level/offset/ctype), `int`/`sym` (value), `helper` (a support
/// function converting the Program's per-channel parameters), `null`.
#[derive(Serialize)]
pub struct Field {
    pub name: &'static str,
    pub kind: &'static str,
    pub ctype: &'static str,
    pub level: &'static str,
    pub offset: u64,
    pub value: String,
    pub count: u64,
    /// `ptr` fields of batched calls: bytes between images.
    pub bstride: u64,
}

pub(crate) fn ptr(
    name: &'static str,
    ctype: &'static str,
    level: &'static str,
    offset: u64,
) -> Field {
    Field {
        name,
        kind: "ptr",
        ctype,
        level,
        offset,
        value: String::new(),
        count: 0,
        bstride: 0,
    }
}

/// A pointer that advances by `bstride` bytes per image of a batched call.
fn bptr(
    name: &'static str,
    ctype: &'static str,
    level: &'static str,
    offset: u64,
    bstride: u64,
) -> Field {
    Field {
        bstride,
        ..ptr(name, ctype, level, offset)
    }
}
pub(crate) fn int(name: &'static str, v: u64) -> Field {
    Field {
        name,
        kind: "int",
        ctype: "",
        level: "",
        offset: 0,
        value: v.to_string(),
        count: 0,
        bstride: 0,
    }
}
fn sym(name: &'static str, v: &str) -> Field {
    Field {
        name,
        kind: "sym",
        ctype: "",
        level: "",
        offset: 0,
        value: v.to_string(),
        count: 0,
        bstride: 0,
    }
}
fn helper(
    name: &'static str,
    func: &str,
    level: &'static str,
    offset: u64,
    count: u64,
    arg: &str,
) -> Field {
    Field {
        name,
        kind: "helper",
        ctype: "",
        level,
        offset,
        value: format!("{func}|{arg}"),
        count,
        bstride: 0,
    }
}
pub(crate) fn array(name: &'static str, values: &[u64]) -> Field {
    let v: Vec<String> = values.iter().map(|x| x.to_string()).collect();
    Field {
        name,
        kind: "array",
        ctype: "",
        level: "",
        offset: 0,
        value: v.join(", "),
        count: 0,
        bstride: 0,
    }
}

/// How a kernel job is emitted.
#[derive(Serialize)]
pub struct KernelCall {
    /// "ne16" (enqueue into `slot`), "fork" (team fork of `entry` on `cores`),
    /// "missing" (stub `missing_fn`), "alias" (a view: nothing to run).
    pub call: &'static str,
    pub args_type: &'static str,
    pub entry: &'static str,
    pub fields: Vec<Field>,
    pub slot: u32,
    pub cores: u32,
    pub missing_fn: String,
    pub reason: String,
    /// Output channels whose parameters the helpers convert.
    pub channels: u64,
    /// NE16 jobs on int8 data: the input tile is fed as `q + 128` (XOR 0x80
    /// in place before the job, undone after its wait).
    pub ne16_shift: Option<Region>,
    /// Requantizer tables the call uses: file-scope static arrays (the
    /// context hoists them, one per distinct table; not part of the job's
    /// render data).
    #[serde(skip)]
    pub tables: Vec<RequantTable>,
    /// Images of a batched tile: the call runs once per image (`bptr`
    /// fields advance), 1 for unbatched calls.
    pub batch: u64,
    /// `call == "copies"`: several calls of `entry` in order, each with its
    /// own fields: one per input of a concat (`gapc_cg_copy_nd`, or
    /// `gapc_concat_i8` when int8 inputs are rescaled), one per leading
    /// index of a gather along a later axis (`gapc_gather_rows`).
    pub copies: Vec<Vec<Field>>,
}

/// A byte region of L1/L2.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Region {
    pub level: &'static str,
    pub offset: u64,
    pub bytes: u64,
}

/// A `static const gapc_requant_t <name>[]`.
#[derive(Serialize)]
pub struct RequantTable {
    pub name: String,
    pub rows: Vec<RequantRow>,
}

#[derive(Clone, PartialEq, Eq, Serialize)]
pub struct RequantRow {
    pub scale: u32,
    pub shift: u8,
    pub zero_point: i32,
    pub qmin: i32,
    pub qmax: i32,
}

impl RequantRow {
    fn of(r: &gapc_numerics::int8::Requant) -> RequantRow {
        RequantRow {
            scale: r.mult.scale,
            shift: r.mult.shift,
            zero_point: r.zero_point,
            qmin: r.qmin,
            qmax: r.qmax,
        }
    }
}

/// The int8 numbers of a conv/linear job: (input zero point, output zero
/// point, qmin, qmax). Without the quantizer's tables (schedule-only builds)
/// zero points are 0 and the clip is the full int8 range.
fn linear_numbers(numbers: Option<&Numbers>, k: &Kernel) -> Result<(i32, i32, i32, i32), String> {
    let Some(num) = numbers else {
        return Ok((0, 0, -128, 127));
    };
    let q = num.node(k.node)?;
    let NodeQuant::Linear { zp_in, .. } = q else {
        return Err("the quantizer did not make this node an int8 conv/linear".into());
    };
    let (zo, lo, hi) = output_clip(q).ok_or("no requantizer")?;
    Ok((*zp_in, zo, lo, hi))
}

/// A C float literal that is exact: the bits through `gapc_f32_from_bits`.
pub(crate) fn f32_bits(name: &'static str, v: f32) -> Field {
    Field {
        name,
        kind: "f32",
        ctype: "",
        level: "",
        offset: 0,
        value: format!("{:#010x}", v.to_bits()),
        count: 0,
        bstride: 0,
    }
}

fn sint(name: &'static str, v: i64) -> Field {
    sym(name, &v.to_string())
}

pub fn missing_fn_name(k: KernelKind) -> String {
    let mut s = String::from("gapc_missing_");
    for (i, c) in k.name().chars().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            s.push('_');
        }
        s.push(c.to_ascii_lowercase());
    }
    s
}

pub(crate) struct Op_<'a> {
    pub(crate) level: &'static str,
    pub(crate) offset: u64,
    pub(crate) dtype: DType,
    pub(crate) shape: &'a [u64],
    pub(crate) strides: &'a [u64],
}

pub(crate) fn operand<'a>(p: &Program, k: &'a Kernel, role: OperandRole) -> Option<Op_<'a>> {
    let o = k.operands.iter().find(|o| o.role == role)?;
    let b = p.buffers.get(o.addr.buffer)?;
    if b.level == gapc_program::Level::L3 {
        return None; // kernels address L1/L2 only
    }
    Some(Op_ {
        level: gapc_program::level_name(b.level),
        offset: b.offset + o.addr.offset,
        dtype: o.dtype,
        shape: &o.shape,
        strides: &o.strides,
    })
}

fn i8type(d: DType) -> Option<&'static str> {
    match d {
        DType::I8 => Some("GAPC_S8"),
        DType::U8 => Some("GAPC_U8"),
        _ => None,
    }
}

/// The C element-type symbols of an int8 kernel's input and output.
fn int8_types(x: &Op_, y: &Op_) -> Result<(&'static str, &'static str), String> {
    Ok((
        i8type(x.dtype).ok_or("input is not int8")?,
        i8type(y.dtype).ok_or("output is not int8")?,
    ))
}

pub(crate) fn contiguous(shape: &[u64], strides: &[u64], elem: u64) -> bool {
    let mut expect = elem;
    for (n, s) in shape.iter().zip(strides).rev() {
        if *n > 1 && *s != expect {
            return false;
        }
        expect *= n;
    }
    true
}

/// Whether `x` and `y` are contiguous tiles of the same element count: what
/// every elementwise runtime kernel (convert, relu, clip, copy, fp16 ops) takes.
fn same_flat(x: &Op_, y: &Op_) -> bool {
    x.shape.iter().product::<u64>() == y.shape.iter().product::<u64>()
        && contiguous(x.shape, x.strides, x.dtype.size_bytes() as u64)
        && contiguous(y.shape, y.strides, y.dtype.size_bytes() as u64)
}

/// `[1, h, w, c]` of an NHWC operand.
fn hwc(o: &Op_) -> Option<(u64, u64, u64)> {
    match nhwc(o)? {
        (1, h, w, c) => Some((h, w, c)),
        _ => None,
    }
}

/// `[n, h, w, c]` of a contiguous NHWC operand.
fn nhwc(o: &Op_) -> Option<(u64, u64, u64, u64)> {
    match o.shape {
        [n, h, w, c] if contiguous(o.shape, o.strides, o.dtype.size_bytes() as u64) => {
            Some((*n, *h, *w, *c))
        }
        _ => None,
    }
}

/// A batched NHWC pair: (n, (h, w, c) in, (h, w, c) out, in and out image bytes).
type Batched = (u64, (u64, u64, u64), (u64, u64, u64), u64, u64);
fn batched(x: &Op_, y: &Op_) -> Result<Batched, String> {
    let (n, ih, iw, ic) = nhwc(x).ok_or("input is not a contiguous [N,H,W,C] tile")?;
    let (m, oh, ow, oc) = nhwc(y).ok_or("output is not a contiguous [N,H,W,C] tile")?;
    if n != m {
        return Err(format!("{n} input images, {m} output images"));
    }
    let ex = x.dtype.size_bytes() as u64;
    let ey = y.dtype.size_bytes() as u64;
    Ok((
        n,
        (ih, iw, ic),
        (oh, ow, oc),
        ih * iw * ic * ex,
        oh * ow * oc * ey,
    ))
}

/// `[m, k]`: the last dim and the product of the others (contiguous).
fn rows_cols(o: &Op_) -> Option<(u64, u64)> {
    let (last, rest) = o.shape.split_last()?;
    if !contiguous(o.shape, o.strides, o.dtype.size_bytes() as u64) {
        return None;
    }
    Some((rest.iter().product(), *last))
}

pub fn plan_call(p: &Program, g: &Graph, numbers: Option<&Numbers>, k: &Kernel) -> KernelCall {
    let mut call = KernelCall {
        call: "missing",
        args_type: "",
        entry: "",
        fields: Vec::new(),
        slot: k.ne16_slot.unwrap_or(0),
        cores: match k.engine {
            gapc_program::Engine::Cluster { cores } => cores,
            _ => 0,
        },
        missing_fn: missing_fn_name(k.kernel),
        reason: String::new(),
        channels: 0,
        ne16_shift: None,
        tables: Vec::new(),
        batch: 1,
        copies: Vec::new(),
    };
    if k.engine == gapc_program::Engine::Alias {
        call.call = "alias";
        return call;
    }
    match map(p, g, numbers, k, &mut call) {
        Ok(()) => {}
        Err(reason) => {
            call.call = "missing";
            call.fields.clear();
            call.reason = reason;
        }
    }
    call
}

fn map(
    p: &Program,
    g: &Graph,
    numbers: Option<&Numbers>,
    k: &Kernel,
    c: &mut KernelCall,
) -> Result<(), String> {
    let op = if g.is_live(k.node) {
        Some(&g.node(k.node).op)
    } else {
        None
    };
    let op_name = op.map(|o| o.name()).unwrap_or("?");
    let need =
        |role: OperandRole| operand(p, k, role).ok_or_else(|| format!("no {role:?} operand"));
    // Input, weights, per-channel parameters and output: what every
    // weighted kernel (NE16 and cluster conv/FC) reads and writes.
    let weighted = || -> Result<_, String> {
        Ok((
            need(OperandRole::Input(0))?,
            need(OperandRole::Weights)?,
            need(OperandRole::Params)?,
            need(OperandRole::Output(0))?,
        ))
    };
    match k.kernel {
        KernelKind::Ne16Conv3x3 | KernelKind::Ne16Depthwise3x3 | KernelKind::Ne16Conv1x1 => {
            let (x, w, par, y) = weighted()?;
            let (ih, iw, ic) = hwc(&x).ok_or("input is not a contiguous [1,H,W,C] tile")?;
            let (oh, ow, oc) = hwc(&y).ok_or("output is not a contiguous [1,H,W,C] tile")?;
            let Some(Op::Conv(a)) = op else {
                return Err(format!("node is {op_name}, not Conv"));
            };
            if a.strides[0] != a.strides[1] {
                return Err("unequal strides".into());
            }
            let mode = match k.kernel {
                KernelKind::Ne16Conv3x3 => "GAPC_NE16_CONV3X3",
                KernelKind::Ne16Depthwise3x3 => "GAPC_NE16_DW3X3",
                _ => "GAPC_NE16_CONV1X1",
            };
            let out = if y.dtype == DType::U8 {
                "GAPC_NE16_OUT_U8"
            } else {
                "GAPC_NE16_OUT_S8"
            };
            let mut pad = k.geometry.pad;
            // Bottom/right padding is what the output rows need beyond the
            // tile's input (the planner's geometry may count a full tile).
            let kk = if k.kernel == KernelKind::Ne16Conv1x1 {
                1
            } else {
                3
            };
            let st = a.strides[0] as u64;
            pad[2] = ((oh.max(1) - 1) * st + kk).saturating_sub(ih + pad[0]);
            pad[3] = ((ow.max(1) - 1) * st + kk).saturating_sub(iw + pad[1]);
            let (zp_in, _, _, _) = linear_numbers(numbers, k)?;
            let w_stride = w.shape.get(1).copied().unwrap_or(0);
            c.call = "ne16";
            c.args_type = "gapc_ne16_job_t";
            c.channels = oc;
            c.ne16_shift = ne16_shift(&x, ih * iw * ic);
            c.fields = vec![
                sym("mode", mode),
                ptr("in", "const uint8_t", x.level, x.offset),
                ptr("w", "const uint8_t", w.level, w.offset),
                ptr("norm", "const uint8_t", par.level, par.offset),
                int("scale_bits", u64::from(NE16_SCALE_BITS.bits())),
                sym("out_type", out),
                ptr("out", "void", y.level, y.offset),
                int("in_h", ih),
                int("in_w", iw),
                int("in_c", ic),
                int("out_h", oh),
                int("out_w", ow),
                int("out_c", oc),
                int("stride", a.strides[0] as u64),
                int("pad_top", pad[0]),
                int("pad_left", pad[1]),
                int("pad_bottom", pad[2]),
                int("pad_right", pad[3]),
                int("pad_value", ne16_pad(x.dtype, zp_in)),
                int("w_stride", w_stride),
            ];
        }
        KernelKind::Ne16Linear => {
            let (x, w, par, y) = weighted()?;
            let (m, kk) = rows_cols(&x).ok_or("input is not contiguous")?;
            let (_, n) = rows_cols(&y).ok_or("output is not contiguous")?;
            if m != 1 {
                return Err(format!("{m} rows (the NE16 linear job takes one)"));
            }
            let out = if y.dtype == DType::U8 {
                "GAPC_NE16_OUT_U8"
            } else {
                "GAPC_NE16_OUT_S8"
            };
            let w_stride = w.shape.get(1).copied().unwrap_or(0);
            c.call = "ne16";
            c.args_type = "gapc_ne16_job_t";
            c.channels = n;
            c.ne16_shift = ne16_shift(&x, kk);
            c.fields = vec![
                int("w_stride", w_stride),
                sym("mode", "GAPC_NE16_LINEAR"),
                ptr("in", "const uint8_t", x.level, x.offset),
                ptr("w", "const uint8_t", w.level, w.offset),
                ptr("norm", "const uint8_t", par.level, par.offset),
                int("scale_bits", u64::from(NE16_SCALE_BITS.bits())),
                sym("out_type", out),
                ptr("out", "void", y.level, y.offset),
                int("in_h", 1),
                int("in_w", 1),
                int("in_c", kk),
                int("out_h", 1),
                int("out_w", 1),
                int("out_c", n),
                int("stride", 1),
            ];
        }
        KernelKind::ClusterConvInt8 | KernelKind::ClusterDepthwiseInt8 => {
            let (x, w, par, y) = weighted()?;
            let (nb, (ih, iw, ic), (oh, ow, oc), xb, yb) = batched(&x, &y)?;
            let Some(Op::Conv(a)) = op else {
                return Err(format!("node is {op_name}, not Conv"));
            };
            let (it, ot) = int8_types(&x, &y)?;
            c.batch = nb;
            let pad = k.geometry.pad;
            let (zp_in, zo, lo, hi) = linear_numbers(numbers, k)?;
            let rq_args = format!("{zo}, {lo}, {hi}");
            c.call = "fork";
            c.args_type = "gapc_conv_i8_args_t";
            c.entry = "gapc_conv_i8";
            c.channels = oc;
            c.fields = vec![
                bptr("in", "const void", x.level, x.offset, xb),
                ptr("w", "const int8_t", w.level, w.offset),
                helper("bias", "gapc_cg_bias", par.level, par.offset, oc, ""),
                helper("rq", "gapc_cg_requant", par.level, par.offset, oc, &rq_args),
                bptr("out", "void", y.level, y.offset, yb),
                int("in_h", ih),
                int("in_w", iw),
                int("in_c", ic),
                int("out_h", oh),
                int("out_w", ow),
                int("out_c", oc),
                int("k_h", a.kernel[0] as u64),
                int("k_w", a.kernel[1] as u64),
                int("stride_h", a.strides[0] as u64),
                int("stride_w", a.strides[1] as u64),
                int("dil_h", a.dilations[0] as u64),
                int("dil_w", a.dilations[1] as u64),
                int("pad_top", pad[0]),
                int("pad_left", pad[1]),
                int("groups", a.group as u64),
                sint("pad_value", i64::from(zp_in)),
                sym("in_type", it),
                sym("out_type", ot),
            ];
        }
        KernelKind::ClusterFcInt8 => {
            let (x, w, par, y) = weighted()?;
            let (m, kk) = rows_cols(&x).ok_or("input is not contiguous")?;
            let (_, n) = rows_cols(&y).ok_or("output is not contiguous")?;
            let (it, ot) = int8_types(&x, &y)?;
            let (_, zo, lo, hi) = linear_numbers(numbers, k)?;
            let rq_args = format!("{zo}, {lo}, {hi}");
            c.call = "fork";
            c.args_type = "gapc_fc_i8_args_t";
            c.entry = "gapc_fc_i8";
            c.channels = n;
            c.fields = vec![
                ptr("in", "const void", x.level, x.offset),
                ptr("w", "const int8_t", w.level, w.offset),
                helper("bias", "gapc_cg_bias", par.level, par.offset, n, ""),
                helper("rq", "gapc_cg_requant", par.level, par.offset, n, &rq_args),
                ptr("out", "void", y.level, y.offset),
                int("m", m),
                int("k", kk),
                int("n", n),
                sym("in_type", it),
                sym("out_type", ot),
            ];
        }
        KernelKind::ClusterPoolInt8 => {
            let (x, y) = (need(OperandRole::Input(0))?, need(OperandRole::Output(0))?);
            let (nb, (ih, iw, ch), (oh, ow, _), xb, yb) = batched(&x, &y)?;
            if x.dtype != DType::I8 || y.dtype != DType::I8 {
                return Err("pool operands are not int8".into());
            }
            c.batch = nb;
            let pad = k.geometry.pad;
            let (kernel, strides, include_pad, avg) = match op {
                Some(Op::MaxPool(a)) if a.dilations == [1, 1] => {
                    (a.kernel, a.strides, false, false)
                }
                Some(Op::MaxPool(_)) => return Err("dilated max pool".into()),
                Some(Op::AveragePool(a)) => {
                    if a.ceil_mode {
                        return Err("average pool with ceil_mode".into());
                    }
                    (a.kernel, a.strides, a.count_include_pad, true)
                }
                Some(Op::GlobalAveragePool { .. }) => {
                    let full = in_full_hw(g, k);
                    if full != Some((ih, iw)) {
                        return Err(format!(
                            "global average pool over a {ih}x{iw} tile of a {full:?} input"
                        ));
                    }
                    ([ih as usize, iw as usize], [1, 1], false, true)
                }
                _ => return Err(format!("{op_name} on the int8 pool kernel")),
            };
            c.call = "fork";
            c.args_type = "gapc_pool_i8_args_t";
            c.entry = "gapc_pool_i8";
            c.fields = vec![
                bptr("in", "const int8_t", x.level, x.offset, xb),
                bptr("out", "int8_t", y.level, y.offset, yb),
                int("in_h", ih),
                int("in_w", iw),
                int("c", ch),
                int("out_h", oh),
                int("out_w", ow),
                int("k_h", kernel[0] as u64),
                int("k_w", kernel[1] as u64),
                int("stride_h", strides[0] as u64),
                int("stride_w", strides[1] as u64),
                int("pad_top", pad[0]),
                int("pad_left", pad[1]),
                sym(
                    "kind",
                    if avg {
                        "GAPC_POOL_AVG"
                    } else {
                        "GAPC_POOL_MAX"
                    },
                ),
            ];
            if avg {
                let num = numbers.ok_or("average pool needs the quantizer's parameters")?;
                let NodeQuant::AvgPool { zp_in, by_count } = num.node(k.node)? else {
                    return Err("the quantizer did not make this pool int8".into());
                };
                let window = (kernel[0] * kernel[1]) as u32;
                let any = by_count.values().next().ok_or("no reciprocal table")?;
                // Block-scoped in the emitted statement: one name suffices.
                let name = "gapc_rq".to_string();
                c.fields.push(sint("zp_in", i64::from(*zp_in)));
                if include_pad {
                    let r = by_count
                        .get(&window)
                        .ok_or("no reciprocal for the full window")?;
                    c.tables.push(RequantTable {
                        name: name.clone(),
                        rows: vec![RequantRow::of(r)],
                    });
                    c.fields.push(sym("rq", &name));
                } else {
                    // Indexed by the in-bounds count; counts that cannot occur
                    // hold a valid requantizer so the table is total.
                    let rows = (0..=window)
                        .map(|n| RequantRow::of(by_count.get(&n).unwrap_or(any)))
                        .collect();
                    c.tables.push(RequantTable {
                        name: name.clone(),
                        rows,
                    });
                    c.fields.push(sym("rq_by_count", &name));
                }
            }
        }
        KernelKind::ClusterAddInt8 => {
            let (a, b, y) = (
                need(OperandRole::Input(0))?,
                need(OperandRole::Input(1))?,
                need(OperandRole::Output(0))?,
            );
            let (m, n) = rows_cols(&y).ok_or("output is not contiguous")?;
            if [a.dtype, b.dtype, y.dtype] != [DType::I8; 3] {
                return Err("add operands are not int8".into());
            }
            let num = numbers.ok_or("an int8 add needs the quantizer's parameters")?;
            let NodeQuant::Add(q) = num.node(k.node)? else {
                return Err("the quantizer did not make this add int8".into());
            };
            c.call = "fork";
            if rows_cols(&a) == Some((m, n)) && rows_cols(&b) == Some((m, n)) {
                c.args_type = "gapc_add_i8_args_t";
                c.entry = "gapc_add_i8_kernel";
                c.fields = vec![
                    ptr("a", "const int8_t", a.level, a.offset),
                    ptr("b", "const int8_t", b.level, b.offset),
                    ptr("out", "int8_t", y.level, y.offset),
                    int("n", m * n),
                ];
            } else {
                // Operands of different shapes: numpy broadcasting.
                let (ao, bo, walk) = bcast_walk(g, k, &a, &b, &y)?;
                c.args_type = "gapc_add_i8_bcast_args_t";
                c.entry = "gapc_add_i8_bcast_kernel";
                c.fields = vec![
                    ptr("a", "const int8_t", a.level, a.offset + ao),
                    ptr("b", "const int8_t", b.level, b.offset + bo),
                    ptr("out", "int8_t", y.level, y.offset),
                ];
                c.fields.extend(walk);
            }
            c.fields.extend([
                int("p.scale_a", u64::from(q.scale_a)),
                int("p.scale_b", u64::from(q.scale_b)),
                int("p.shift", u64::from(q.shift)),
                sint("p.zero_a", i64::from(q.zero_a)),
                sint("p.zero_b", i64::from(q.zero_b)),
                sint("p.zero_out", i64::from(q.zero_out)),
                sint("p.qmin", i64::from(q.qmin)),
                sint("p.qmax", i64::from(q.qmax)),
            ]);
        }
        KernelKind::Convert => {
            let (x, y) = (need(OperandRole::Input(0))?, need(OperandRole::Output(0))?);
            let n: u64 = x.shape.iter().product();
            if !same_flat(&x, &y) {
                return Err("conversion of a non-contiguous tile".into());
            }
            let conv = match numbers {
                Some(num) => num.convert(k.node, x.dtype, y.dtype)?,
                None => return Err("a conversion needs the quantizer's parameters".into()),
            };
            let kind = convert_kind(x.dtype, y.dtype)?;
            let (scale, inv_scale, zp) = match conv {
                ConvertNumbers::Quantize {
                    inv_scale,
                    zero_point,
                } => (0.0, inv_scale, zero_point),
                ConvertNumbers::Dequantize { scale, zero_point } => (scale, 0.0, zero_point),
                ConvertNumbers::Float => (0.0, 0.0, 0),
            };
            c.call = "fork";
            c.args_type = "gapc_convert_args_t";
            c.entry = "gapc_convert";
            c.fields = vec![
                ptr("x", "const void", x.level, x.offset),
                ptr("y", "void", y.level, y.offset),
                int("n", n),
                sym("kind", kind),
                f32_bits("scale", scale),
                f32_bits("inv_scale", inv_scale),
                sint("zero_point", i64::from(zp)),
            ];
        }
        KernelKind::ClusterSoftmaxF16 => {
            let (x, y) = (need(OperandRole::Input(0))?, need(OperandRole::Output(0))?);
            let (rows, n) = rows_cols(&x).ok_or("input is not contiguous")?;
            if rows_cols(&y) != Some((rows, n)) || x.dtype != DType::F16 || y.dtype != DType::F16 {
                return Err("softmax operands are not matching contiguous f16 rows".into());
            }
            let Some(Op::Softmax { axis, legacy_2d }) = op else {
                return Err(format!("{op_name} on the fp16 softmax kernel"));
            };
            let dims: Vec<usize> = x.shape.iter().map(|&d| d as usize).collect();
            let (outer, an, inner) =
                gapc_quant::reference::softmax_geometry(&dims, *axis, *legacy_2d)?;
            c.call = "fork";
            if inner > 1 {
                // A non-last axis: columns at stride `inner` (the tile holds
                // the whole axis: the planner never splits it).
                c.args_type = "gapc_softmax_axis_f16_args_t";
                c.entry = "gapc_softmax_axis_f16_kernel";
                c.fields = vec![
                    ptr("x", "const gapc_f16_t", x.level, x.offset),
                    ptr("y", "gapc_f16_t", y.level, y.offset),
                    int("outer", outer as u64),
                    int("n", an as u64),
                    int("inner", inner as u64),
                ];
                return Ok(());
            }
            let (rows, n) = (outer as u64, an as u64);
            c.args_type = "gapc_softmax_f16_args_t";
            c.entry = "gapc_softmax_f16_kernel";
            c.fields = vec![
                ptr("x", "const gapc_f16_t", x.level, x.offset),
                ptr("y", "gapc_f16_t", y.level, y.offset),
                int("rows", rows),
                int("n", n),
            ];
        }
        KernelKind::ClusterNormF16 if matches!(op, Some(Op::BatchNorm { .. })) => {
            let Some(Op::BatchNorm { epsilon, .. }) = op else {
                return Err(format!("{op_name} on the fp16 BatchNorm kernel"));
            };
            let x = need(OperandRole::Input(0))?;
            let y = need(OperandRole::Output(0))?;
            let (pixels, ch) = rows_cols(&x).ok_or("input is not contiguous")?;
            if rows_cols(&y) != Some((pixels, ch)) {
                return Err("BatchNorm output tile differs from its input tile".into());
            }
            let mut ps = Vec::new();
            for i in 1..5 {
                let o = need(OperandRole::Input(i))?;
                if o.dtype != DType::F16 || o.shape.iter().product::<u64>() != ch {
                    return Err(
                        "BatchNorm parameters are not f16 vectors of the tile's channels".into(),
                    );
                }
                ps.push(o);
            }
            if x.dtype != DType::F16 || y.dtype != DType::F16 {
                return Err("BatchNorm operands are not f16".into());
            }
            c.call = "fork";
            c.args_type = "gapc_batchnorm_f16_args_t";
            c.entry = "gapc_batchnorm_f16_kernel";
            c.fields = vec![ptr("x", "const gapc_f16_t", x.level, x.offset)];
            for (name, o) in ["scale", "bias", "mean", "var"].into_iter().zip(&ps) {
                c.fields
                    .push(ptr(name, "const gapc_f16_t", o.level, o.offset));
            }
            c.fields.extend([
                ptr("y", "gapc_f16_t", y.level, y.offset),
                int("pixels", pixels),
                int("channels", ch),
                f32_bits("eps", *epsilon),
            ]);
        }
        KernelKind::ClusterNormF16 => {
            let Some(Op::InstanceNorm { epsilon, .. }) = op else {
                return Err(format!("{op_name} on the fp16 norm kernel"));
            };
            let (x, gm, bt, y) = (
                need(OperandRole::Input(0))?,
                need(OperandRole::Input(1))?,
                need(OperandRole::Input(2))?,
                need(OperandRole::Output(0))?,
            );
            let (ih, iw, ch) = hwc(&x).ok_or("input is not a contiguous [1,H,W,C] tile")?;
            if hwc(&y) != Some((ih, iw, ch)) || in_full_hw(g, k) != Some((ih, iw)) {
                return Err("the norm tile does not hold whole channels".into());
            }
            if [x.dtype, gm.dtype, bt.dtype, y.dtype] != [DType::F16; 4] {
                return Err("InstanceNorm operands are not f16".into());
            }
            let c0 = k.geometry.out_origin.last().copied().unwrap_or(0);
            let full_c = gm.shape.iter().product::<u64>();
            if c0 + ch > full_c {
                return Err("scale/bias operand does not cover the tile's channels".into());
            }
            c.call = "fork";
            c.args_type = "gapc_instancenorm_f16_args_t";
            c.entry = "gapc_instancenorm_f16_kernel";
            c.fields = vec![
                ptr("x", "const gapc_f16_t", x.level, x.offset),
                ptr("gamma", "const gapc_f16_t", gm.level, gm.offset + 2 * c0),
                ptr("beta", "const gapc_f16_t", bt.level, bt.offset + 2 * c0),
                ptr("y", "gapc_f16_t", y.level, y.offset),
                int("hw", ih * iw),
                int("channels", ch),
                f32_bits("eps", *epsilon),
            ];
        }
        KernelKind::ClusterElementwiseF16 if matches!(op, Some(Op::Reduce(_))) => reduce(
            g,
            k,
            op,
            need(OperandRole::Input(0))?,
            need(OperandRole::Output(0))?,
            c,
        )?,
        KernelKind::ClusterElementwiseF16 => {
            let (ew, binary) = match op {
                Some(Op::Unary(u)) => (
                    match u {
                        gapc_ir::UnaryOp::Relu => "GAPC_EW_RELU",
                        gapc_ir::UnaryOp::Sigmoid => "GAPC_EW_SIGMOID",
                        gapc_ir::UnaryOp::Exp => "GAPC_EW_EXP",
                        gapc_ir::UnaryOp::Tanh => "GAPC_EW_TANH",
                        gapc_ir::UnaryOp::Sqrt => "GAPC_EW_SQRT",
                        other => return Err(format!("{other:?}: no fp16 elementwise kernel")),
                    },
                    false,
                ),
                // Pow with a constant exponent of 2 or 0.5 is a unary kernel
                // on the base (gapc_quant::reference::pow_kernel).
                Some(Op::Binary(gapc_ir::BinaryOp::Pow)) => {
                    let e = g
                        .node(k.node)
                        .input(1)
                        .and_then(|v| g.const_data(v))
                        .ok_or("Pow with a run-time exponent has no fp16 kernel")?;
                    let ev: Vec<f32> = e.data().to_f64_vec().iter().map(|&v| v as f32).collect();
                    match gapc_quant::reference::pow_kernel(&ev) {
                        Some(gapc_quant::reference::PowKernel::Square) => ("GAPC_EW_SQUARE", false),
                        Some(gapc_quant::reference::PowKernel::Sqrt) => ("GAPC_EW_SQRT", false),
                        None => {
                            return Err(
                                "Pow has an fp16 kernel for a constant exponent of 2 or 0.5 only"
                                    .into(),
                            )
                        }
                    }
                }
                Some(Op::Binary(b)) => (
                    match b {
                        gapc_ir::BinaryOp::Add => "GAPC_EW_ADD",
                        gapc_ir::BinaryOp::Sub => "GAPC_EW_SUB",
                        gapc_ir::BinaryOp::Mul => "GAPC_EW_MUL",
                        gapc_ir::BinaryOp::Div => "GAPC_EW_DIV",
                        other => return Err(format!("{other:?}: no fp16 elementwise kernel")),
                    },
                    true,
                ),
                _ => return Err(format!("{op_name}: no fp16 elementwise kernel")),
            };
            let mut x = need(OperandRole::Input(0))?;
            let y = need(OperandRole::Output(0))?;
            let commutes = matches!(ew, "GAPC_EW_ADD" | "GAPC_EW_MUL");
            if binary && !flat_binary(&x, &need(OperandRole::Input(1))?, &y, commutes) {
                return elementwise_bcast(g, k, ew, x, need(OperandRole::Input(1))?, y, c);
            }
            let mut second = OperandRole::Input(1);
            // A commutative op whose first operand is the broadcast one
            // (`w * x` of a squeeze-excite gate): the kernel broadcasts its
            // second operand, so swap them (fp16 a·b and b·a round the same).
            if matches!(ew, "GAPC_EW_ADD" | "GAPC_EW_MUL") {
                let b = need(OperandRole::Input(1))?;
                let (na, nb, ny): (u64, u64, u64) = (
                    x.shape.iter().product(),
                    b.shape.iter().product(),
                    y.shape.iter().product(),
                );
                if na != ny && nb == ny {
                    second = OperandRole::Input(0);
                    x = b;
                }
            }
            let ftype = match (x.dtype, y.dtype) {
                (DType::F16, DType::F16) => "GAPC_FT_F16",
                (DType::BF16, DType::BF16) => "GAPC_FT_BF16",
                _ => return Err("elementwise operands are not f16/bf16".into()),
            };
            let n: u64 = y.shape.iter().product();
            if !same_flat(&x, &y) {
                return Err("elementwise tiles are not contiguous and equal in size".into());
            }
            c.call = "fork";
            c.args_type = "gapc_elementwise_args_t";
            c.entry = "gapc_elementwise_f16";
            c.fields = vec![
                ptr("a", "const uint16_t", x.level, x.offset),
                ptr("y", "uint16_t", y.level, y.offset),
                int("n", n),
                sym("op", ew),
                sym("type", ftype),
            ];
            if binary {
                let b = need(second)?;
                let nb: u64 = b.shape.iter().product();
                if b.dtype != x.dtype || !contiguous(b.shape, b.strides, 2) {
                    return Err("second operand is not a contiguous tile of the same type".into());
                }
                // Same size, or a trailing-dims broadcast (b[i % len]).
                let trailing = nb > 0 && n % nb == 0 && {
                    let bs: Vec<u64> = b.shape.iter().copied().skip_while(|&d| d == 1).collect();
                    y.shape.ends_with(&bs)
                };
                if nb != n && !trailing {
                    return Err(format!("broadcast of {:?} to {:?}", b.shape, y.shape));
                }
                c.fields.push(ptr("b", "const uint16_t", b.level, b.offset));
                c.fields.push(int("b_len", if nb == n { 0 } else { nb }));
            }
        }
        KernelKind::ClusterDataMove if matches!(op, Some(Op::Concat { .. })) => {
            concat(p, g, numbers, k, op, c)?
        }
        KernelKind::ClusterDataMove if matches!(op, Some(Op::Gather { .. })) => {
            gather(p, g, k, op, c)?
        }
        KernelKind::ClusterDataMove if matches!(op, Some(Op::ConstantOfShape { .. })) => {
            fill(p, k, op, c)?
        }
        KernelKind::ClusterDataMove if matches!(op, Some(Op::Slice | Op::Pad { .. })) => {
            remap(p, g, numbers, k, op, c)?
        }
        KernelKind::ClusterDataMove => data_move(p, k, op, c)?,
        KernelKind::ClusterFcF16 => {
            let (x, w, par, y) = weighted()?;
            if !matches!(
                op,
                Some(Op::FullyConnected {
                    activation: gapc_ir::Activation::None
                })
            ) {
                return Err(format!(
                    "{op_name}: only FullyConnected without activation has an fp16 kernel"
                ));
            }
            let (m, kk) = rows_cols(&x).ok_or("input is not contiguous")?;
            let (my, n) = rows_cols(&y).ok_or("output is not contiguous")?;
            if my != m || x.dtype != DType::F16 || y.dtype != DType::F16 {
                return Err("fp16 FC operands are not matching f16 rows".into());
            }
            if w.shape.get(1).copied() != Some(2 * kk) {
                return Err("fp16 FC weights are not dense [n][k] f16".into());
            }
            c.call = "fork";
            c.args_type = "gapc_fc_f16_args_t";
            c.entry = "gapc_fc_f16_kernel";
            c.channels = n;
            c.fields = vec![
                ptr("x", "const gapc_f16_t", x.level, x.offset),
                ptr("w", "const gapc_f16_t", w.level, w.offset),
                helper("bias", "gapc_cg_bias_f16", par.level, par.offset, n, ""),
                ptr("y", "gapc_f16_t", y.level, y.offset),
                int("m", m),
                int("k", kk),
                int("n", n),
            ];
        }
        KernelKind::ClusterLayerNormF16 => {
            let Some(Op::LayerNorm { axis, epsilon }) = op else {
                return Err(format!("{op_name} on the fp16 LayerNorm kernel"));
            };
            let (x, gm, y) = (
                need(OperandRole::Input(0))?,
                need(OperandRole::Input(1))?,
                need(OperandRole::Output(0))?,
            );
            let bt = operand(p, k, OperandRole::Input(2));
            let (rows, n) = rows_cols(&x).ok_or("input is not contiguous")?;
            let full = g
                .value(g.node(k.node).input(0).ok_or("no input")?)
                .ty
                .shape
                .static_dims()
                .ok_or("dynamic shape")?;
            let rank = full.len() as i64;
            let ax = if *axis < 0 { axis + rank } else { *axis };
            let row: usize = full
                .get(ax.max(0) as usize..)
                .map_or(0, |d| d.iter().product());
            if row as u64 != n || rows_cols(&y) != Some((rows, n)) {
                return Err(format!(
                    "LayerNorm rows of {row} over a tile of rows of {n}"
                ));
            }
            if gm.shape.iter().product::<u64>() != n
                || [x.dtype, gm.dtype, y.dtype] != [DType::F16; 3]
            {
                return Err("LayerNorm operands are not f16 rows".into());
            }
            let Some(bt) = bt else {
                return Err("LayerNorm without a bias input".into());
            };
            c.call = "fork";
            c.args_type = "gapc_layernorm_f16_args_t";
            c.entry = "gapc_layernorm_f16_kernel";
            c.fields = vec![
                ptr("x", "const gapc_f16_t", x.level, x.offset),
                ptr("gamma", "const gapc_f16_t", gm.level, gm.offset),
                ptr("beta", "const gapc_f16_t", bt.level, bt.offset),
                ptr("y", "gapc_f16_t", y.level, y.offset),
                int("rows", rows),
                int("n", n),
                f32_bits("eps", *epsilon),
            ];
        }
        KernelKind::ClusterGatherF16 => gather(p, g, k, op, c)?,
        KernelKind::ClusterPatchCorrF16 => crate::kernels_custom::patch_corr(p, g, k, op, c)?,
        KernelKind::ClusterBundleAdjustF32 => crate::kernels_custom::bundle_adjust(p, k, op, c)?,
        KernelKind::ClusterScatterF16 => {
            let Some(Op::ScatterElements { axis, reduction }) = op else {
                return Err(format!("{op_name} on the scatter kernel"));
            };
            let (d, ix, u, y) = (
                need(OperandRole::Input(0))?,
                need(OperandRole::Input(1))?,
                need(OperandRole::Input(2))?,
                need(OperandRole::Output(0))?,
            );
            if (d.level, d.offset) != (y.level, y.offset) {
                return Err("scatter data and output are not the same (in-place) tile".into());
            }
            let full = g
                .value(g.node(k.node).input(0).ok_or("no data")?)
                .ty
                .shape
                .static_dims()
                .ok_or("dynamic shape")?;
            let rank = full.len() as i64;
            let ax = (if *axis < 0 { axis + rank } else { *axis }) as usize;
            let lead: u64 = y.shape.get(..ax).map_or(0, |d| d.iter().product());
            let n_rows = *y.shape.get(ax).ok_or("scatter axis beyond the data")?;
            let row_len: u64 = y.shape.get(ax + 1..).map_or(0, |d| d.iter().product());
            let n_src = *u.shape.get(ax).ok_or("scatter axis beyond the updates")?;
            let ulead: u64 = u.shape.get(..ax).map_or(0, |d| d.iter().product());
            let urow: u64 = u.shape.get(ax + 1..).map_or(0, |d| d.iter().product());
            if lead != 1 || ulead != 1 || n_rows != full[ax] as u64 || urow != row_len {
                return Err("the scatter tile does not hold every destination row".into());
            }
            if [d.dtype, u.dtype, y.dtype] != [DType::F16; 3]
                || ix.dtype != DType::I32
                || ix.shape != u.shape
            {
                return Err("scatter operands are not f16 with per-element int32 indices".into());
            }
            for o in [&y, &u] {
                if !contiguous(o.shape, o.strides, 2) {
                    return Err("scatter tiles are not contiguous".into());
                }
            }
            if !contiguous(ix.shape, ix.strides, 4) {
                return Err("scatter indices are not contiguous".into());
            }
            let kind = match reduction {
                gapc_ir::ScatterReduction::Add => "GAPC_SCATTER_EL_ADD",
                gapc_ir::ScatterReduction::Max => "GAPC_SCATTER_EL_MAX",
                gapc_ir::ScatterReduction::None => "GAPC_SCATTER_EL_NONE",
                gapc_ir::ScatterReduction::Mul => "GAPC_SCATTER_EL_MUL",
                other => return Err(format!("scatter reduction {other:?}")),
            };
            c.call = "fork";
            c.args_type = "gapc_scatter_elements_f16_args_t";
            c.entry = "gapc_scatter_elements_f16";
            c.fields = vec![
                ptr("src", "const gapc_f16_t", u.level, u.offset),
                ptr("idx", "const int32_t", ix.level, ix.offset),
                ptr("y", "gapc_f16_t", y.level, y.offset),
                int("n_src", n_src),
                int("n_rows", n_rows),
                int("row_len", row_len),
                sym("kind", kind),
            ];
        }
        KernelKind::ClusterElementwiseInt8 => {
            let num = numbers.ok_or("int8 elementwise needs the quantizer's parameters")?;
            let y = need(OperandRole::Output(0))?;
            let n: u64 = y.shape.iter().product();
            let elem = y.dtype.size_bytes() as u64;
            match num.node(k.node)? {
                // Mean of rows: an average pool with a 1×n window over [rows][n][1].
                NodeQuant::Mean {
                    zp_in,
                    n: len,
                    requant,
                } => {
                    let x = need(OperandRole::Input(0))?;
                    let len = u64::from(*len);
                    let total: u64 = x.shape.iter().product();
                    if len == 0
                        || total % len != 0
                        || total / len != n
                        || !contiguous(x.shape, x.strides, elem)
                        || !contiguous(y.shape, y.strides, elem)
                    {
                        return Err("mean tile does not hold whole contiguous rows".into());
                    }
                    c.call = "fork";
                    c.args_type = "gapc_pool_i8_args_t";
                    c.entry = "gapc_pool_i8";
                    c.tables.push(RequantTable {
                        name: "gapc_rq".into(),
                        rows: vec![RequantRow::of(requant)],
                    });
                    c.fields = vec![
                        ptr("in", "const int8_t", x.level, x.offset),
                        ptr("out", "int8_t", y.level, y.offset),
                        int("in_h", n),
                        int("in_w", len),
                        int("c", 1),
                        int("out_h", n),
                        int("out_w", 1),
                        int("k_h", 1),
                        int("k_w", len),
                        int("stride_h", 1),
                        int("stride_w", 1),
                        int("pad_top", 0),
                        int("pad_left", 0),
                        sym("kind", "GAPC_POOL_AVG"),
                        sint("zp_in", i64::from(*zp_in)),
                        sym("rq", "gapc_rq"),
                    ];
                }
                NodeQuant::Clip { lo, hi } => {
                    let x = need(OperandRole::Input(0))?;
                    if !same_flat(&x, &y) {
                        return Err("clip of a non-contiguous tile".into());
                    }
                    c.call = "fork";
                    c.args_type = "gapc_clip_i8_args_t";
                    c.entry = "gapc_clip_i8";
                    c.fields = vec![
                        ptr("x", "const int8_t", x.level, x.offset),
                        ptr("y", "int8_t", y.level, y.offset),
                        int("n", n),
                        sint("lo", i64::from(*lo)),
                        sint("hi", i64::from((*hi).max(*lo))),
                    ];
                }
                NodeQuant::Lut { table } => {
                    let x = need(OperandRole::Input(0))?;
                    if !same_flat(&x, &y) {
                        return Err("table lookup of a non-contiguous tile".into());
                    }
                    if table.len() != 256 {
                        return Err(format!("lookup table of {} entries", table.len()));
                    }
                    let entries: Vec<String> = table.iter().map(|v| v.to_string()).collect();
                    c.call = "fork";
                    c.args_type = "gapc_lut_i8_args_t";
                    c.entry = "gapc_lut_i8";
                    c.fields = vec![
                        ptr("x", "const int8_t", x.level, x.offset),
                        ptr("y", "int8_t", y.level, y.offset),
                        int("n", n),
                        // The 256 entries inline in the args struct (the table is
                        // the layer's only parameter; no params operand needed).
                        Field {
                            value: entries.join(", "),
                            ..array("table", &[])
                        },
                    ];
                }
                NodeQuant::Relu { zero_point } => {
                    let x = need(OperandRole::Input(0))?;
                    if !same_flat(&x, &y) {
                        return Err("relu of a non-contiguous tile".into());
                    }
                    c.call = "fork";
                    c.args_type = "gapc_relu_i8_args_t";
                    c.entry = "gapc_relu_i8";
                    c.fields = vec![
                        ptr("x", "const int8_t", x.level, x.offset),
                        ptr("y", "int8_t", y.level, y.offset),
                        int("n", n),
                        sint("zero_point", i64::from(*zero_point)),
                    ];
                }
                // Multiplication by a positive constant folded into the
                // output scale: the integers pass through (a copy).
                NodeQuant::Passthrough => {
                    let slot = num.passthrough_slot(k.node);
                    let x = need(OperandRole::Input(slot as u32))?;
                    if !same_flat(&x, &y) {
                        return Err("copy of a non-contiguous tile".into());
                    }
                    c.call = "fork";
                    c.args_type = "gapc_cg_copy_args_t";
                    c.entry = "gapc_cg_copy_nd";
                    c.fields = vec![
                        ptr("dst", "uint8_t", y.level, y.offset),
                        ptr("src", "const uint8_t", x.level, x.offset),
                        int("rank", 1),
                        int("elem_bytes", elem),
                        array("shape", &[n]),
                        array("dst_strides", &[elem]),
                        array("src_strides", &[elem]),
                    ];
                }
                other => return Err(format!("{op_name}: no int8 kernel for {other:?}")),
            }
        }
        other => {
            return Err(format!(
                "{op_name}: runtime-c has no {} kernel yet",
                other.name()
            ))
        }
    }
    Ok(())
}

/// The runtime conversion between two storage types.
fn convert_kind(from: DType, to: DType) -> Result<&'static str, String> {
    Ok(match (from, to) {
        (DType::I8, DType::F16) => "GAPC_CVT_I8_TO_F16",
        (DType::U8, DType::F16) => "GAPC_CVT_U8_TO_F16",
        (DType::F16, DType::I8) => "GAPC_CVT_F16_TO_I8",
        (DType::F16, DType::U8) => "GAPC_CVT_F16_TO_U8",
        (DType::I8, DType::BF16) => "GAPC_CVT_I8_TO_BF16",
        (DType::BF16, DType::I8) => "GAPC_CVT_BF16_TO_I8",
        (DType::F32, DType::F16) => "GAPC_CVT_F32_TO_F16",
        (DType::F16, DType::F32) => "GAPC_CVT_F16_TO_F32",
        (DType::F32, DType::BF16) => "GAPC_CVT_F32_TO_BF16",
        (DType::BF16, DType::F32) => "GAPC_CVT_BF16_TO_F32",
        (DType::F16, DType::BF16) => "GAPC_CVT_F16_TO_BF16",
        (DType::BF16, DType::F16) => "GAPC_CVT_BF16_TO_F16",
        (DType::F32, DType::I8) => "GAPC_CVT_F32_TO_I8",
        (DType::I8, DType::F32) => "GAPC_CVT_I8_TO_F32",
        (f, t) => return Err(format!("no runtime conversion {f} -> {t}")),
    })
}

/// NE16 reads uint8: an int8 input tile is shifted in place (`q + 128`).
fn ne16_shift(x: &Op_, bytes: u64) -> Option<Region> {
    (x.dtype == DType::I8).then_some(Region {
        level: x.level,
        offset: x.offset,
        bytes,
    })
}

/// NE16 pad value: the input zero point in the representation NE16 reads.
fn ne16_pad(d: DType, zp_in: i32) -> u64 {
    let v = if d == DType::I8 { zp_in + 128 } else { zp_in };
    v.clamp(0, 255) as u64
}

/// Spatial dims of the full input 0 of the job's node (NHWC).
fn in_full_hw(g: &Graph, k: &Kernel) -> Option<(u64, u64)> {
    let v = g.node(k.node).input(0)?;
    let d = g.value(v).ty.shape.static_dims()?;
    match d.as_slice() {
        [_, h, w, _] => Some((*h as u64, *w as u64)),
        _ => None,
    }
}

/// Gather of whole rows (any element type): `y[i] = table[idx[i]]`.
fn gather(
    p: &Program,
    g: &Graph,
    k: &Kernel,
    op: Option<&Op>,
    c: &mut KernelCall,
) -> Result<(), String> {
    let need =
        |role: OperandRole| operand(p, k, role).ok_or_else(|| format!("no {role:?} operand"));
    let Some(Op::Gather { axis }) = op else {
        return Err("not a gather".into());
    };
    let (t, ix, y) = (
        need(OperandRole::Input(0))?,
        need(OperandRole::Input(1))?,
        need(OperandRole::Output(0))?,
    );
    let full = g
        .value(g.node(k.node).input(0).ok_or("no table")?)
        .ty
        .shape
        .static_dims()
        .ok_or("dynamic shape")?;
    let rank = full.len() as i64;
    let ax = (if *axis < 0 { axis + rank } else { *axis }) as usize;
    // Rows = the gathered axis; the dims before it lead (one row gather
    // per leading index), the row is the (contiguous) rest of the tile.
    let lead: u64 = t.shape.get(..ax).map_or(0, |d| d.iter().product());
    let n_rows = *t.shape.get(ax).ok_or("gather axis beyond the table")?;
    let row_len: u64 = t.shape.get(ax + 1..).map_or(0, |d| d.iter().product());
    let elem = t.dtype.size_bytes() as u64;
    if n_rows != full[ax] as u64 || !contiguous(t.shape, t.strides, elem) {
        return Err("the table tile does not hold every row contiguously".into());
    }
    let n_idx: u64 = ix.shape.iter().product();
    if ix.dtype != DType::I32 || !contiguous(ix.shape, ix.strides, 4) {
        return Err("indices are not contiguous int32".into());
    }
    // A gather along a later axis is one row gather per leading index
    // (`y[l] = table[l][idx]`), over the same leading range of both tiles.
    if y.shape.iter().product::<u64>() != lead * n_idx * row_len
        || !contiguous(y.shape, y.strides, elem)
    {
        return Err("output tile is not the gathered rows of the table tile".into());
    }
    let call = |l: u64| {
        vec![
            ptr(
                "table",
                "const void",
                t.level,
                t.offset + l * n_rows * row_len * elem,
            ),
            ptr("idx", "const int32_t", ix.level, ix.offset),
            ptr("y", "void", y.level, y.offset + l * n_idx * row_len * elem),
            int("n_idx", n_idx),
            int("n_rows", n_rows),
            int("row_len", row_len),
            int("elem_bytes", elem),
        ]
    };
    c.args_type = "gapc_gather_args_t";
    c.entry = "gapc_gather_rows";
    if lead == 1 {
        c.call = "fork";
        c.fields = call(0);
    } else {
        c.call = "copies";
        c.copies = (0..lead).map(call).collect();
    }
    Ok(())
}

/// Concat of a tile: the tile spans the whole concat axis of the output;
/// each input is copied to its offset along that axis. An input operand is
/// either already sliced to the tile (same extents off the concat axis) or
/// whole (then read at the tile's origin).
fn concat(
    p: &Program,
    g: &Graph,
    numbers: Option<&Numbers>,
    k: &Kernel,
    op: Option<&Op>,
    c: &mut KernelCall,
) -> Result<(), String> {
    let Some(Op::Concat { axis }) = op else {
        return Err("not a concat".into());
    };
    // int8 inputs on other grids than the output's are rescaled
    // (`gapc_concat_i8`, one call per input); otherwise plain copies.
    let rescale = match numbers {
        Some(num)
            if operand(p, k, OperandRole::Output(0)).is_some_and(|y| y.dtype == DType::I8) =>
        {
            match num.node(k.node)? {
                NodeQuant::Concat { zp_in, requant } => {
                    let identity = |(z, r): (&i32, &gapc_numerics::int8::Requant)| {
                        r.mult == gapc_numerics::int8::Multiplier::ONE
                            && *z == r.zero_point
                            && (r.qmin, r.qmax) == (-128, 127)
                    };
                    if zp_in.iter().zip(requant).all(identity) {
                        None
                    } else {
                        Some((zp_in.clone(), requant.clone()))
                    }
                }
                _ => return Err("the quantizer did not make this concat int8".into()),
            }
        }
        _ => None,
    };
    let y = operand(p, k, OperandRole::Output(0)).ok_or("no output operand")?;
    let rank = y.shape.len();
    let ax = (if *axis < 0 { axis + rank as i64 } else { *axis }) as usize;
    let out_full = g
        .value(*g.node(k.node).outputs.first().ok_or("no output")?)
        .ty
        .shape
        .static_dims()
        .ok_or("dynamic shape")?;
    if ax >= rank || y.shape[ax] != out_full[ax] as u64 {
        return Err("the concat tile does not span the concat axis".into());
    }
    let elem = y.dtype.size_bytes() as u64;
    let origin = &k.geometry.out_origin;
    let mut at = 0u64; // offset along the concat axis
    let node = g.node(k.node);
    for (i, v) in node.inputs.iter().enumerate() {
        let Some(v) = v else { continue };
        let x =
            operand(p, k, OperandRole::Input(i as u32)).ok_or_else(|| format!("no input {i}"))?;
        let full = g.value(*v).ty.shape.static_dims().ok_or("dynamic shape")?;
        if x.shape.len() != rank || x.dtype.size_bytes() as u64 != elem {
            return Err(format!("input {i}: rank or element size differs"));
        }
        let len = full[ax] as u64;
        // Source offset: the tile origin on axes where the operand is whole.
        let mut src_off = 0u64;
        let mut shape = Vec::with_capacity(rank);
        for d in 0..rank {
            if d == ax {
                if x.shape[d] != len {
                    return Err(format!("input {i} is sliced along the concat axis"));
                }
                shape.push(len);
            } else if x.shape[d] == y.shape[d] {
                shape.push(y.shape[d]);
            } else if x.shape[d] == full[d] as u64 {
                src_off += origin.get(d).copied().unwrap_or(0) * x.strides[d];
                shape.push(y.shape[d]);
            } else {
                return Err(format!(
                    "input {i}: dim {d} is {} in a tile of {}",
                    x.shape[d], y.shape[d]
                ));
            }
        }
        if shape.len() > crate::context::MAX_OPERAND_RANK {
            return Err(format!(
                "rank {} > {}",
                shape.len(),
                crate::context::MAX_OPERAND_RANK
            ));
        }
        if let Some((zp_in, requant)) = &rescale {
            let slot = node.inputs[..i].iter().flatten().count();
            let (Some(z), Some(r)) = (zp_in.get(slot), requant.get(slot)) else {
                return Err(format!("input {i} has no rescale parameters"));
            };
            if !contiguous(y.shape, y.strides, 1) || !contiguous(&shape, x.strides, 1) {
                return Err(format!(
                    "rescaled concat input {i} is not a contiguous tile"
                ));
            }
            let inner: u64 = y.shape[ax + 1..].iter().product();
            let row = RequantRow::of(r);
            c.copies.push(vec![
                ptr("in", "const int8_t", x.level, x.offset + src_off),
                ptr("out", "int8_t", y.level, y.offset),
                int("pixels", y.shape[..ax].iter().product()),
                int("in_c", len * inner),
                int("out_c", y.shape[ax] * inner),
                int("c_offset", at * inner),
                sint("zp_in", i64::from(*z)),
                int("rq.scale", u64::from(row.scale)),
                int("rq.shift", u64::from(row.shift)),
                sint("rq.zero_point", i64::from(row.zero_point)),
                sint("rq.qmin", i64::from(row.qmin)),
                sint("rq.qmax", i64::from(row.qmax)),
            ]);
        } else {
            c.copies.push(vec![
                ptr("dst", "uint8_t", y.level, y.offset + at * y.strides[ax]),
                ptr("src", "const uint8_t", x.level, x.offset + src_off),
                int("rank", rank as u64),
                int("elem_bytes", elem),
                array("shape", &shape),
                array("dst_strides", y.strides),
                array("src_strides", x.strides),
            ]);
        }
        at += len;
    }
    if at != y.shape[ax] {
        return Err(format!(
            "inputs cover {at} of {} along the concat axis",
            y.shape[ax]
        ));
    }
    c.call = "copies";
    if rescale.is_some() {
        c.entry = "gapc_concat_i8";
        c.args_type = "gapc_concat_i8_args_t";
    } else {
        c.entry = "gapc_cg_copy_nd";
        c.args_type = "gapc_cg_copy_args_t";
    }
    Ok(())
}

/// ConstantOfShape too large to fold (DEVO's scatter buffers at 47,712
/// edges): the output tile filled with the value in its storage type.
fn fill(p: &Program, k: &Kernel, op: Option<&Op>, c: &mut KernelCall) -> Result<(), String> {
    let Some(Op::ConstantOfShape { value }) = op else {
        return Err("not a ConstantOfShape".into());
    };
    let y = operand(p, k, OperandRole::Output(0)).ok_or("no output operand")?;
    let elem = y.dtype.size_bytes() as u64;
    if !contiguous(y.shape, y.strides, elem) {
        return Err("fill of a non-contiguous tile".into());
    }
    let v = match value.data().to_f64_vec().as_slice() {
        [v] => *v,
        _ => return Err("ConstantOfShape value is not one element".into()),
    };
    let bits: u32 = match y.dtype {
        DType::F32 => (v as f32).to_bits(),
        DType::F16 => u32::from(half::f16::from_f32(v as f32).to_bits()),
        DType::BF16 => u32::from(half::bf16::from_f32(v as f32).to_bits()),
        DType::I32 if v.fract() == 0.0 && v.abs() <= f64::from(i32::MAX) => v as i32 as u32,
        d => return Err(format!("fill of {d} storage")),
    };
    c.call = "fork";
    c.args_type = "gapc_cg_fill_args_t";
    c.entry = "gapc_cg_fill";
    c.fields = vec![
        ptr("dst", "uint8_t", y.level, y.offset),
        int("n", y.shape.iter().product()),
        int("elem_bytes", elem),
        int("bits", u64::from(bits)),
    ];
    Ok(())
}

/// Transposes and same-order copies as one strided N-d copy: for every output
/// index, read the input at `sum(index[d] * src_strides[d])`.
/// Whether `gapc_elementwise_f16` computes `y = op(a, b)`: same-size
/// contiguous operands, or a `b` (either operand of a commutative op, which
/// the caller swaps) that repeats along the leading dims (`b[i % b_len]`).
fn flat_binary(a: &Op_, b: &Op_, y: &Op_, commutes: bool) -> bool {
    let n: u64 = y.shape.iter().product();
    let trailing = |o: &Op_| {
        let no: u64 = o.shape.iter().product();
        let os: Vec<u64> = o.shape.iter().copied().skip_while(|&d| d == 1).collect();
        no == n || (no > 0 && n % no == 0 && y.shape.ends_with(&os))
    };
    let flat = |o: &Op_| contiguous(o.shape, o.strides, o.dtype.size_bytes() as u64);
    if !flat(a) || !flat(b) || !flat(y) {
        return false;
    }
    let na: u64 = a.shape.iter().product();
    let nb: u64 = b.shape.iter().product();
    (na == n && trailing(b)) || (commutes && nb == n && trailing(a))
}

/// Element offset and per-dim element strides (0 along broadcast dims) that
/// read operand `o` at the output tile's index: dims are aligned from the
/// right (numpy), a dim of 1 broadcasts, a dim equal to the tile's follows
/// it, and a whole operand dim under a partial output tile is read from the
/// tile's origin.
fn bcast_view(o: &Op_, y: &Op_, origin: &[u64], full: &[u64]) -> Result<(u64, Vec<u64>), String> {
    let (ry, ro) = (y.shape.len(), o.shape.len());
    let elem = o.dtype.size_bytes() as u64;
    if ro > ry {
        return Err(format!("operand of rank {ro} for an output of rank {ry}"));
    }
    let pad = ry - ro;
    let (mut off, mut strides) = (0u64, vec![0u64; ry]);
    for d in pad..ry {
        let (ext, st) = (o.shape[d - pad], o.strides[d - pad]);
        if st % elem != 0 {
            return Err("operand strides are not whole elements".into());
        }
        let st = st / elem;
        let (t, o0) = (y.shape[d], origin.get(d).copied().unwrap_or(0));
        if ext == 1 {
            continue;
        }
        if ext == t {
            strides[d] = st;
        } else if full.get(d) == Some(&ext) && o0 + t <= ext {
            strides[d] = st;
            off += o0 * st;
        } else {
            return Err(format!("broadcast of {:?} to {:?}", o.shape, y.shape));
        }
    }
    Ok((off, strides))
}

/// ReduceSum/Mean/Max in fp16 (`gapc_reduce_f16`): the input tile's dims
/// with the reduced ones marked; the output tile holds the kept dims.
fn reduce(
    g: &Graph,
    k: &Kernel,
    op: Option<&Op>,
    x: Op_,
    y: Op_,
    c: &mut KernelCall,
) -> Result<(), String> {
    let Some(Op::Reduce(r)) = op else {
        return Err("not a Reduce".into());
    };
    if x.dtype != DType::F16 || y.dtype != DType::F16 {
        return Err("Reduce operands are not f16".into());
    }
    if !contiguous(x.shape, x.strides, 2) || !contiguous(y.shape, y.strides, 2) {
        return Err("Reduce tiles are not contiguous".into());
    }
    let rank = x.shape.len();
    if rank == 0 || rank > crate::context::MAX_OPERAND_RANK {
        return Err(format!(
            "Reduce of rank {rank} (1..={})",
            crate::context::MAX_OPERAND_RANK
        ));
    }
    let node = g.node(k.node);
    let axes = match node.input(1) {
        Some(v) => g
            .const_data(v)
            .ok_or("Reduce axes are not a constant")?
            .data()
            .to_i64_vec()
            .ok_or("Reduce axes are not integers")?,
        None => Vec::new(),
    };
    let mask = gapc_quant::reference::reduce_mask(rank, &axes, r.noop_with_empty_axes)?;
    let kept: u64 = x
        .shape
        .iter()
        .zip(&mask)
        .filter(|(_, &m)| !m)
        .map(|(&d, _)| d)
        .product();
    if kept != y.shape.iter().product::<u64>() {
        return Err(format!(
            "Reduce tile {:?} does not match its output tile {:?}",
            x.shape, y.shape
        ));
    }
    let bits = mask
        .iter()
        .enumerate()
        .filter(|(_, &m)| m)
        .fold(0u64, |b, (d, _)| b | 1 << d);
    let kind = match r.op {
        gapc_ir::ReduceOp::Sum => "GAPC_REDUCE_SUM",
        gapc_ir::ReduceOp::Mean => "GAPC_REDUCE_MEAN",
        gapc_ir::ReduceOp::Max => "GAPC_REDUCE_MAX",
    };
    c.call = "fork";
    c.args_type = "gapc_reduce_f16_args_t";
    c.entry = "gapc_reduce_f16";
    c.fields = vec![
        ptr("x", "const gapc_f16_t", x.level, x.offset),
        ptr("y", "gapc_f16_t", y.level, y.offset),
        int("rank", rank as u64),
        array("shape", x.shape),
        int("reduced", bits),
        sym("kind", kind),
    ];
    Ok(())
}

/// The `gapc_bcast_t` fields (`bc.*`) of a broadcasting binary job and the
/// byte offsets of its two operands' first elements.
fn bcast_walk(
    g: &Graph,
    k: &Kernel,
    a: &Op_,
    b: &Op_,
    y: &Op_,
) -> Result<(u64, u64, Vec<Field>), String> {
    let elem = y.dtype.size_bytes() as u64;
    if !contiguous(y.shape, y.strides, elem) {
        return Err("broadcast output tile is not contiguous".into());
    }
    if y.shape.len() > crate::context::MAX_OPERAND_RANK || y.shape.is_empty() {
        return Err(format!(
            "broadcast of rank {} (1..={})",
            y.shape.len(),
            crate::context::MAX_OPERAND_RANK
        ));
    }
    let out_v = *g.node(k.node).outputs.first().ok_or("no output")?;
    let full: Vec<u64> = g
        .value(out_v)
        .ty
        .shape
        .static_dims()
        .ok_or("dynamic output shape")?
        .iter()
        .map(|&d| d as u64)
        .collect();
    let origin = &k.geometry.out_origin;
    let (ao, ast) = bcast_view(a, y, origin, &full)?;
    let (bo, bst) = bcast_view(b, y, origin, &full)?;
    let fields = vec![
        int("bc.rank", y.shape.len() as u64),
        array("bc.shape", y.shape),
        array("bc.a_strides", &ast),
        array("bc.b_strides", &bst),
    ];
    Ok((
        ao * a.dtype.size_bytes() as u64,
        bo * b.dtype.size_bytes() as u64,
        fields,
    ))
}

/// A binary fp16/bf16 op with general numpy broadcasting
/// (`gapc_elementwise_bcast_f16`).
fn elementwise_bcast(
    g: &Graph,
    k: &Kernel,
    ew: &str,
    a: Op_,
    b: Op_,
    y: Op_,
    c: &mut KernelCall,
) -> Result<(), String> {
    let ftype = match (a.dtype, b.dtype, y.dtype) {
        (DType::F16, DType::F16, DType::F16) => "GAPC_FT_F16",
        (DType::BF16, DType::BF16, DType::BF16) => "GAPC_FT_BF16",
        _ => return Err("elementwise operands are not all f16 or all bf16".into()),
    };
    let (ao, bo, walk) = bcast_walk(g, k, &a, &b, &y)?;
    c.call = "fork";
    c.args_type = "gapc_elementwise_bcast_args_t";
    c.entry = "gapc_elementwise_bcast_f16";
    c.fields = vec![
        ptr("a", "const uint16_t", a.level, a.offset + ao),
        ptr("b", "const uint16_t", b.level, b.offset + bo),
        ptr("y", "uint16_t", y.level, y.offset),
    ];
    c.fields.extend(walk);
    c.fields.push(sym("op", ew));
    c.fields.push(sym("type", ftype));
    Ok(())
}

fn data_move(p: &Program, k: &Kernel, op: Option<&Op>, c: &mut KernelCall) -> Result<(), String> {
    let ins = k
        .operands
        .iter()
        .filter(|o| o.access == Access::Read)
        .count();
    // Expand's second input is its (constant) target shape, not data.
    let want = if matches!(op, Some(Op::Expand)) { 2 } else { 1 };
    if ins != want {
        return Err(format!("data move with {ins} inputs"));
    }
    let x = operand(p, k, OperandRole::Input(0)).ok_or("no input operand")?;
    let y = operand(p, k, OperandRole::Output(0)).ok_or("no output operand")?;
    if x.dtype.size_bytes() != y.dtype.size_bytes() {
        return Err("input and output element sizes differ".into());
    }
    let elem = x.dtype.size_bytes() as u64;
    let (shape, src, dst): (Vec<u64>, Vec<u64>, Vec<u64>) = match op {
        Some(Op::Transpose { perm }) => {
            let r = x.shape.len();
            let perm: Vec<usize> = perm.clone().unwrap_or_else(|| (0..r).rev().collect());
            if perm.len() != r || y.shape.len() != r {
                return Err("transpose rank mismatch".into());
            }
            let mut src = Vec::new();
            for (d, &pd) in perm.iter().enumerate() {
                if x.shape.get(pd) != y.shape.get(d) {
                    return Err("transpose tile shapes do not correspond".into());
                }
                src.push(x.strides[pd]);
            }
            (y.shape.to_vec(), src, y.strides.to_vec())
        }
        Some(
            Op::Reshape { .. }
            | Op::Flatten { .. }
            | Op::Squeeze
            | Op::Unsqueeze
            | Op::Identity
            | Op::Dropout,
        ) => {
            let n: u64 = x.shape.iter().product();
            if n != y.shape.iter().product::<u64>()
                || !contiguous(x.shape, x.strides, elem)
                || !contiguous(y.shape, y.strides, elem)
            {
                return Err("non-contiguous reshape copy".into());
            }
            (vec![n], vec![elem], vec![elem])
        }
        // Broadcast copy: dims where the input is 1 are read with stride 0.
        Some(Op::Expand) => {
            let r = y.shape.len();
            if x.shape.len() > r {
                return Err("expand to a lower rank".into());
            }
            let pad = r - x.shape.len();
            let mut src = Vec::with_capacity(r);
            for d in 0..r {
                if d < pad {
                    src.push(0);
                    continue;
                }
                let (xs, st) = (x.shape[d - pad], x.strides[d - pad]);
                if xs == y.shape[d] {
                    src.push(st);
                } else if xs == 1 {
                    src.push(0);
                } else {
                    return Err(format!("expand of {:?} to {:?}", x.shape, y.shape));
                }
            }
            (y.shape.to_vec(), src, y.strides.to_vec())
        }
        Some(other) => return Err(format!("{} data movement", other.name())),
        None => return Err("data movement of a node not in the graph".into()),
    };
    if shape.len() > crate::context::MAX_OPERAND_RANK {
        return Err(format!(
            "rank {} > {}",
            shape.len(),
            crate::context::MAX_OPERAND_RANK
        ));
    }
    c.call = "fork";
    c.args_type = "gapc_cg_copy_args_t";
    c.entry = "gapc_cg_copy_nd";
    c.fields = vec![
        ptr("dst", "uint8_t", y.level, y.offset),
        ptr("src", "const uint8_t", x.level, x.offset),
        int("rank", shape.len() as u64),
        int("elem_bytes", elem),
        array("shape", &shape),
        array("dst_strides", &dst),
        array("src_strides", &src),
    ];
    Ok(())
}

/// Slice and Pad of a tile (`gapc_remap_nd`): output index `j` of axis `d`
/// reads input index `first + j * step`, Pad's indices outside the input
/// take its mode. Their parameters are compile-time constants (the planner
/// gives them no buffer); the input operand is whole along the axes the op
/// changes and follows the output tile along the others.
fn remap(
    p: &Program,
    g: &Graph,
    numbers: Option<&Numbers>,
    k: &Kernel,
    op: Option<&Op>,
    c: &mut KernelCall,
) -> Result<(), String> {
    let op = op.ok_or("data movement of a node not in the graph")?;
    let node = g.node(k.node);
    let reads = k
        .operands
        .iter()
        .filter(|o| o.access == Access::Read)
        .count();
    if reads != 1 {
        return Err(format!(
            "{} with {} non-constant inputs (its parameters must be constants)",
            op.name(),
            reads
        ));
    }
    let x = operand(p, k, OperandRole::Input(0)).ok_or("no input operand")?;
    let y = operand(p, k, OperandRole::Output(0)).ok_or("no output operand")?;
    let full: Vec<usize> = g
        .value(node.input(0).ok_or("no data input")?)
        .ty
        .shape
        .static_dims()
        .ok_or("dynamic shape")?;
    let rank = y.shape.len();
    let elem = y.dtype.size_bytes() as u64;
    if x.shape.len() != rank || full.len() != rank || x.dtype.size_bytes() as u64 != elem {
        return Err("input and output tiles differ in rank or element size".into());
    }
    if rank == 0 || rank > crate::context::MAX_OPERAND_RANK || !(1..=4).contains(&elem) {
        return Err(format!("rank {rank} / {elem}-byte elements"));
    }
    let ints = |i: usize| -> Result<Option<Vec<i64>>, String> {
        match node.input(i) {
            None => Ok(None),
            Some(v) => g
                .const_data(v)
                .and_then(|t| t.data().to_i64_vec())
                .map(Some)
                .ok_or_else(|| format!("input {i} is not an integer constant")),
        }
    };
    let need = |i: usize| ints(i)?.ok_or_else(|| format!("input {i} is missing"));
    // Per axis: (input index of output index 0, step, unchanged axis).
    let (axes, border, bits): (Vec<(i64, i64, bool)>, &str, u32) = match op {
        Op::Slice => {
            let plan = gapc_ir::movement::slice_axes(
                &full,
                &need(1)?,
                &need(2)?,
                ints(3)?.as_deref(),
                ints(4)?.as_deref(),
            )?;
            let axes = plan
                .iter()
                .zip(&full)
                .map(|(a, &d)| (a.start, a.step, a.is_identity(d)))
                .collect();
            (axes, "GAPC_BORDER_CONSTANT", 0)
        }
        Op::Pad { mode } => {
            let (begin, end) =
                gapc_ir::movement::pad_amounts(rank, &need(1)?, ints(3)?.as_deref())?;
            let axes = begin
                .iter()
                .zip(&end)
                .map(|(&b, &e)| (-b, 1, b == 0 && e == 0))
                .collect();
            let border = match mode {
                gapc_ir::PadMode::Constant => "GAPC_BORDER_CONSTANT",
                gapc_ir::PadMode::Edge => "GAPC_BORDER_EDGE",
                gapc_ir::PadMode::Reflect => "GAPC_BORDER_REFLECT",
            };
            (axes, border, pad_value_bits(g, numbers, k, y.dtype)?)
        }
        other => return Err(format!("{} is not a Slice or Pad", other.name())),
    };
    let origin = &k.geometry.out_origin;
    let fits = |v: i64, what: &str| -> Result<i64, String> {
        i32::try_from(v)
            .map(i64::from)
            .map_err(|_| format!("{what} {v} does not fit the kernel's int32"))
    };
    let (mut first, mut step, mut extent, mut src_origin) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for d in 0..rank {
        let o = origin.get(d).copied().unwrap_or(0) as i64;
        let (s0, st, same) = axes[d];
        // The source tile is the whole axis, or (unchanged axes) the output's.
        let from = if x.shape[d] == full[d] as u64 {
            0
        } else if same && x.shape[d] == y.shape[d] {
            o
        } else {
            return Err(format!(
                "input tile {:?} of {full:?} is cut along axis {d}, which the op changes",
                x.shape
            ));
        };
        first.push(fits(s0 + o * st, "first index")?);
        step.push(fits(st, "step")?);
        extent.push(full[d] as u64);
        src_origin.push(from as u64);
    }
    let signed = |name: &'static str, v: &[i64]| Field {
        value: v
            .iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        ..array(name, &[])
    };
    c.call = "fork";
    c.args_type = "gapc_remap_args_t";
    c.entry = "gapc_remap_nd";
    c.fields = vec![
        ptr("src", "const uint8_t", x.level, x.offset),
        ptr("dst", "uint8_t", y.level, y.offset),
        int("rank", rank as u64),
        int("elem_bytes", elem),
        array("shape", y.shape),
        array("dst_strides", y.strides),
        array("src_strides", x.strides),
        signed("first", &first),
        signed("step", &step),
        array("extent", &extent),
        array("origin", &src_origin),
        sym("border", border),
        int("value", u64::from(bits)),
    ];
    Ok(())
}

/// A constant Pad's value in the output's storage type, as the bits the
/// kernel writes: int8 on the tensor's grid (`gapc_quant::ptq::pad_value_i8`,
/// as the reference), floats rounded to nearest even, integers as they are.
fn pad_value_bits(
    g: &Graph,
    numbers: Option<&Numbers>,
    k: &Kernel,
    storage: DType,
) -> Result<u32, String> {
    let node = g.node(k.node);
    let v = match node.input(2) {
        None => 0.0,
        Some(v) => {
            let t = g.const_data(v).ok_or("the pad value is not a constant")?;
            match t.data().to_f64_vec().as_slice() {
                [] => 0.0,
                [x] => *x,
                _ => return Err("the pad value is not one element".into()),
            }
        }
    };
    Ok(match storage {
        DType::I8 => {
            let out = *node.outputs.first().ok_or("no output")?;
            let num = numbers.ok_or("an int8 pad value needs the quantizer's tables")?;
            let Some(gapc_quant::Storage::Int8 { scale, zero_point }) = num.storage(out) else {
                return Err("the int8 Pad output has no int8 quantization".into());
            };
            u32::from(gapc_quant::ptq::pad_value_i8(v as f32, *scale, *zero_point) as u8)
        }
        DType::F32 => (v as f32).to_bits(),
        DType::F16 => u32::from(half::f16::from_f32(v as f32).to_bits()),
        DType::BF16 => u32::from(half::bf16::from_f32(v as f32).to_bits()),
        DType::I32 if v.fract() == 0.0 && v.abs() <= f64::from(i32::MAX) => v as i32 as u32,
        DType::U8 | DType::Bool if (0.0..=255.0).contains(&v) => v as u8 as u32,
        d => return Err(format!("pad value {v} in {d} storage")),
    })
}
