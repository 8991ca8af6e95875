//! The Rust emitter: renders a planned [`Program`] into the `OUT/rust/`
//! crate, a `no_std` library over the pure-Rust runtime `gapc-rt`, with
//! the same schedule as the emitted C. It starts from the C emitter's
//! context ([`crate::context`]: jobs, DMA, NE16 shifts, kernel calls with
//! their fields) and re-expresses each runtime-c call as a gapc-rt call:
//! argument struct, operand spans borrowed out of the memory levels, and
//! the fields in Rust's types. Every byte of Rust comes from the tera
//! templates in `templates/rust/`.

use crate::context::{self, Context, JobCtx};
use crate::kernels::{Field, KernelCall, Region};
use crate::numbers::Numbers;
use crate::schedule::{Event, Schedule};
use crate::weights::{self, Blob};
use crate::{names, CodegenError, EmitOptions, WeightsMode};
use gapc_ir::Graph;
use gapc_program::{level_name, Job, Kernel, Program};
use gapc_quant::QuantizedGraph;
use serde::Serialize;
use std::collections::HashMap;
use std::path::PathBuf;

/// Kernels lib.rs.tera defines itself (emitted only when called).
const LOCAL_KERNELS: &[&str] = &[
    "relu_i8",
    "clip_i8",
    "relu16",
    "instancenorm_f16",
    "fc_f16_packed",
    "scatter_elements_f16",
    "fill",
];

/// Jobs per generated function (keeps each function small for rustc).
const JOBS_PER_FN: usize = 64;

/// (template name, embedded text).
const EMBEDDED: &[(&str, &str)] = &[
    (
        "Cargo.toml.tera",
        include_str!("../../../templates/rust/Cargo.toml.tera"),
    ),
    (
        "lib.rs.tera",
        include_str!("../../../templates/rust/lib.rs.tera"),
    ),
    (
        "host.rs.tera",
        include_str!("../../../templates/rust/host.rs.tera"),
    ),
];

/// (output file, template), in the order `emit_rust` returns them.
const OUTPUTS: &[(&str, &str)] = &[
    ("Cargo.toml", "Cargo.toml.tera"),
    ("src/lib.rs", "lib.rs.tera"),
    ("examples/host.rs", "host.rs.tera"),
];

#[derive(Serialize)]
struct RustCtx {
    net: String,
    program_name: String,
    target: String,
    /// TOML basic-string bodies of the program's name and the runtime's path.
    program_toml: String,
    rt_path: String,
    embed_weights: bool,
    job_count: usize,
    l1_bytes: u64,
    l2_bytes: u64,
    l3_bytes: u64,
    weights_bytes: u64,
    weights: Vec<WeightRs>,
    inputs: Vec<IoRs>,
    outputs: Vec<IoRs>,
    chunks: Vec<Chunk>,
    /// Job statements and loops of the schedule.
    statements: usize,
    loops: usize,
    /// Every distinct requantizer table, module-level `static`s.
    tables: Vec<TableRs>,
    stubbed: usize,
    /// Kernels of the template's own (gapc-rt has none) this schedule calls.
    support: Vec<&'static str>,
}

#[derive(Serialize)]
struct WeightRs {
    buffer: String,
    name: String,
    level: &'static str,
    offset: u64,
    blob_offset: u64,
    bytes: u64,
}

#[derive(Serialize)]
struct IoRs {
    /// A Rust string literal.
    name: String,
    comment: String,
    level: &'static str,
    offset: u64,
    bytes: u64,
    dtype: String,
    shape: String,
}

#[derive(Serialize)]
struct TableRs {
    name: String,
    rows: Vec<crate::kernels::RequantRow>,
}

/// Consecutive top-level statements (loops whole) of one generated function.
#[derive(Serialize)]
struct Chunk {
    index: usize,
    events: Vec<Event>,
}

/// Key names of [`JobRs`] whose integers may vary inside a loop (rendered
/// through the `ix`/`hex` filters of lib.rs.tera).
const RUST_VARY: &[&str] = &["index", "src_offset", "dst_offset", "offset", "ne16_slot"];

#[derive(Serialize)]
struct JobRs {
    index: usize,
    kind: &'static str,
    text: String,
    dma: Option<DmaRs>,
    ne16_slot: u32,
    unshift: Vec<Region>,
    kernel: Option<KernelRs>,
}

#[derive(Serialize)]
struct DmaRs {
    src_level: &'static str,
    src_offset: u64,
    dst_level: &'static str,
    dst_offset: u64,
    bytes: u64,
    rows: u64,
    src_stride: u64,
    dst_stride: u64,
}

/// One operand region a kernel borrows: `bytes` at `offset` of `level`,
/// plus `bstride` per image of a batched call.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
struct Span {
    level: &'static str,
    offset: u64,
    bytes: u64,
    bstride: u64,
}

/// One field of a gapc-rt argument struct, formatted by the template by `kind`:
/// `lit` (value as it is), `slice` (input `slot`), `input`/`inplace`
/// (`Input::Bytes`/`Input::InPlace`), `some`/`none` (optional slice), `f32`
/// (bits), `u32s` (array literal, also of signed values), `ne16w` (NE16 bit-plane weights in `slot`),
/// `params`/`ne16params` (packed parameter operand
/// in `slot`, `values`: zero point, qmin, qmax resp. the output type and
/// scale bits),
/// `struct` (`value` names the type, `sub` its fields), `table` / `table0`
/// (the call's requantizer table, whole or its first row).
#[derive(Serialize)]
struct FieldRs {
    name: &'static str,
    kind: &'static str,
    value: String,
    slot: usize,
    values: Vec<String>,
    sub: Vec<(&'static str, String)>,
}

fn field(name: &'static str, kind: &'static str, value: impl Into<String>) -> FieldRs {
    FieldRs {
        name,
        kind,
        value: value.into(),
        slot: 0,
        values: Vec::new(),
        sub: Vec::new(),
    }
}

#[derive(Serialize)]
struct KernelRs {
    /// "ne16", "fork", "missing", "alias".
    call: &'static str,
    /// Rust string literals naming the kernel and why it is missing.
    kernel_name: String,
    reason: String,
    cores: u32,
    ne16_slot: u32,
    batch: u64,
    /// The runtime calls of the job, in order (several for a concat).
    calls: Vec<CallRs>,
    /// The call's requantizer table (hoisted as `table_name`).
    #[serde(skip)]
    table: Vec<crate::kernels::RequantRow>,
    table_name: String,
    shift: Option<Region>,
}

/// One gapc-rt call: its argument struct, the operand spans it borrows
/// (`ins` as `i0, i1, ..`, `out`) and the struct's fields.
#[derive(Serialize)]
struct CallRs {
    args_type: &'static str,
    entry: &'static str,
    ins: Vec<Span>,
    out: Span,
    fields: Vec<FieldRs>,
    /// The kernel returns `Result<bool, _>` (an index was out of range;
    /// ignored like the C build's NULL `bad_index`).
    returns_bad: bool,
}

/// Text for a `//` comment: one line.
fn line_text(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect()
}

/// A Rust string literal of `s`.
fn rust_str(s: &str) -> String {
    format!("{s:?}")
}

fn toml_str(s: &str) -> String {
    let mut o = String::new();
    for c in s.chars() {
        match c {
            '"' | '\\' => {
                o.push('\\');
                o.push(c);
            }
            c if c.is_control() => o.push_str(&format!("\\u{:04X}", c as u32)),
            c => o.push(c),
        }
    }
    o
}

/// Renders the `OUT/rust/` crate: (relative path, contents) in a fixed
/// order. The crate depends on gapc-rt at `rt_path`. Deterministic.
pub fn emit(
    program: &Program,
    graph: &Graph,
    quant: Option<&QuantizedGraph>,
    opts: &EmitOptions,
    rt_path: &str,
) -> Result<Vec<(PathBuf, Vec<u8>)>, CodegenError> {
    if !names::is_c_identifier(&opts.net_name) {
        return Err(CodegenError::BadNetName(opts.net_name.clone()));
    }
    let numbers = match quant {
        Some(q) => Some(Numbers::new(q, graph).map_err(CodegenError::Quant)?),
        None => None,
    };
    let blob = weights::build_blob(program, graph, numbers.as_ref(), opts.unknown_weights)?;
    let rctx = build(program, graph, numbers.as_ref(), &blob, opts, rt_path)?;
    let tera = load_templates(opts)?;
    let c = tera::Context::from_serialize(&rctx).map_err(|e| template_err("context", &e))?;
    let mut files = Vec::new();
    for (path, name) in OUTPUTS {
        let text = tera.render(name, &c).map_err(|e| template_err(name, &e))?;
        files.push((PathBuf::from(path), text.into_bytes()));
    }
    files.push((PathBuf::from("weights.bin"), blob.bytes.clone()));
    Ok(files)
}

fn template_err(name: &str, e: &tera::Error) -> CodegenError {
    let mut message = e.to_string();
    let mut src = std::error::Error::source(e);
    while let Some(c) = src {
        message.push_str(": ");
        message.push_str(&c.to_string());
        src = c.source();
    }
    CodegenError::Template {
        name: name.to_string(),
        message,
    }
}

/// `{{ n | hex }}`: a `u64` in hex (`0x100`, or a loop expression over the
/// `u32` counters `k<depth>`).
fn hex_filter(v: &tera::Value, _: &HashMap<String, tera::Value>) -> tera::Result<tera::Value> {
    crate::render::affine(
        v,
        "hex",
        &|n| format!("{n:#x}"),
        &|d| format!("k{d} as u64"),
        false,
    )
}

/// `{{ n | ix }}`: a `u32` in decimal (`12`, or a loop expression).
fn ix_filter(v: &tera::Value, _: &HashMap<String, tera::Value>) -> tera::Result<tera::Value> {
    crate::render::affine(v, "ix", &|n| n.to_string(), &|d| format!("k{d}"), false)
}

fn load_templates(opts: &EmitOptions) -> Result<tera::Tera, CodegenError> {
    let mut tera = tera::Tera::default();
    tera.autoescape_on(vec![]);
    tera.register_filter("hex", hex_filter);
    tera.register_filter("ix", ix_filter);
    for (name, text) in EMBEDDED {
        let over = match &opts.template_dir {
            Some(d) => {
                let p = d.join("rust").join(name);
                match std::fs::read_to_string(&p) {
                    Ok(t) => Some(t),
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
                    Err(e) => {
                        return Err(CodegenError::TemplateDir {
                            path: p.display().to_string(),
                            message: e.to_string(),
                        })
                    }
                }
            }
            None => None,
        };
        tera.add_raw_template(name, over.as_deref().unwrap_or(text))
            .map_err(|e| template_err(name, &e))?;
    }
    Ok(tera)
}

fn build(
    p: &Program,
    g: &Graph,
    numbers: Option<&Numbers>,
    blob: &Blob,
    opts: &EmitOptions,
    rt_path: &str,
) -> Result<RustCtx, CodegenError> {
    let mut sched = Schedule::new(RUST_VARY);
    let mut stubbed = 0;
    let mut support: Vec<&'static str> = Vec::new();
    let mut tables: Vec<TableRs> = Vec::new();
    let ctx: Context = context::build(p, g, numbers, opts, blob, &mut |job, j| {
        let mut r = job_rs(p, job, &j)?;
        let mut loopable = true;
        if let Some(k) = r.kernel.as_mut() {
            if k.call == "missing" {
                stubbed += 1;
                loopable = false;
            }
            if k.call == "fork" {
                support.extend(
                    k.calls
                        .iter()
                        .map(|c| c.entry)
                        .filter(|e| LOCAL_KERNELS.contains(e)),
                );
            }
            if !k.table.is_empty() {
                let n = match tables.iter().position(|t| t.rows == k.table) {
                    Some(n) => n,
                    None => {
                        tables.push(TableRs {
                            name: format!("RQ_{}", tables.len()),
                            rows: k.table.clone(),
                        });
                        tables.len() - 1
                    }
                };
                k.table_name = tables[n].name.clone();
            }
        }
        let text = std::mem::take(&mut r.text);
        let v = tera::to_value(&r).map_err(|e| CodegenError::Template {
            name: "lib.rs.tera".into(),
            message: format!("job j{}: {e}", j.index),
        })?;
        let mut v = v;
        if let Some(m) = v.as_object_mut() {
            m.remove("text");
        }
        sched.push(v, text, loopable);
        Ok(())
    })?;
    sched.compress();
    let events = sched.events();
    drop(sched);
    let statements = events.iter().filter(|e| e.what == "job").count();
    let loops = events.iter().filter(|e| e.what == "open").count();
    let level_bytes = |name: &str| {
        ctx.levels
            .iter()
            .find(|l| l.name == name)
            .map(|l| l.bytes)
            .unwrap_or(0)
    };
    let io = |list: &[context::IoCtx]| -> Vec<IoRs> {
        list.iter()
            .map(|i| IoRs {
                name: rust_str(&i.name),
                comment: line_text(&i.name),
                level: i.level,
                offset: i.offset,
                bytes: i.bytes,
                dtype: i.dtype.clone(),
                shape: i.shape.clone(),
            })
            .collect()
    };
    let weights = blob
        .entries
        .iter()
        .map(|e| {
            let b = &p.buffers[e.buffer];
            WeightRs {
                buffer: e.buffer.to_string(),
                name: line_text(&b.name),
                level: level_name(b.level),
                offset: b.offset,
                blob_offset: e.blob_offset,
                bytes: e.bytes,
            }
        })
        .collect();
    support.sort_unstable();
    support.dedup();
    // Functions of about JOBS_PER_FN job statements, split between top-level
    // statements.
    let mut chunks: Vec<Chunk> = Vec::new();
    let mut cur: Vec<Event> = Vec::new();
    let mut in_chunk = 0;
    let mut depth = 0usize;
    for e in events {
        match e.what {
            "open" => depth += 1,
            "close" => depth -= 1,
            _ => in_chunk += 1,
        }
        cur.push(e);
        if depth == 0 && in_chunk >= JOBS_PER_FN {
            chunks.push(Chunk {
                index: chunks.len(),
                events: std::mem::take(&mut cur),
            });
            in_chunk = 0;
        }
    }
    if !cur.is_empty() {
        chunks.push(Chunk {
            index: chunks.len(),
            events: cur,
        });
    }
    Ok(RustCtx {
        net: opts.net_name.clone(),
        program_name: line_text(&p.name),
        target: line_text(&p.target),
        program_toml: toml_str(&p.name),
        rt_path: toml_str(rt_path),
        embed_weights: opts.weights == WeightsMode::CArrays,
        job_count: p.jobs.len(),
        l1_bytes: level_bytes("L1"),
        l2_bytes: level_bytes("L2"),
        l3_bytes: level_bytes("L3"),
        weights_bytes: blob.bytes.len() as u64,
        weights,
        inputs: io(&ctx.inputs),
        outputs: io(&ctx.outputs),
        chunks,
        statements,
        loops,
        tables,
        stubbed,
        support,
    })
}

fn job_rs(p: &Program, job: &Job, j: &JobCtx) -> Result<JobRs, CodegenError> {
    let mut r = JobRs {
        index: j.index,
        kind: j.kind,
        text: line_text(&j.text),
        dma: None,
        ne16_slot: j.ne16_slot,
        unshift: j.unshift.clone(),
        kernel: None,
    };
    match (job, &j.kernel) {
        (Job::Dma(d), _) => {
            let at = |a: gapc_program::Addr| {
                p.buffers
                    .get(a.buffer)
                    .map(|b| (level_name(b.level), b.offset + a.offset))
                    .ok_or_else(|| CodegenError::UnsupportedJob {
                        job: format!("j{}", j.index),
                        reason: format!("missing buffer {}", a.buffer),
                    })
            };
            let (src, dst) = (at(d.src)?, at(d.dst)?);
            r.dma = Some(DmaRs {
                src_level: src.0,
                src_offset: src.1,
                dst_level: dst.0,
                dst_offset: dst.1,
                bytes: d.bytes,
                rows: d.rows,
                src_stride: d.src_stride,
                dst_stride: d.dst_stride,
            });
        }
        (Job::Kernel(k), Some(call)) => r.kernel = Some(kernel_rs(p, k, call)),
        _ => {}
    }
    Ok(r)
}

fn kernel_rs(p: &Program, k: &Kernel, call: &KernelCall) -> KernelRs {
    let mut r = KernelRs {
        call: call.call,
        kernel_name: rust_str(k.kernel.name()),
        reason: rust_str(&call.reason),
        cores: call.cores,
        ne16_slot: call.slot,
        batch: call.batch,
        calls: Vec::new(),
        table: Vec::new(),
        table_name: String::new(),
        shift: call.ne16_shift.clone(),
    };
    let calls: Result<Vec<CallRs>, String> = match call.call {
        // gapc-rt's BundleAdjust leaves its results in the scratch; two
        // copies move them to the outputs (runtime-c writes them directly).
        "fork" if call.args_type == "gapc_bundle_adjust_f32_args_t" => {
            crate::kernels_custom::bundle_adjust_rs_copies(&call.fields).and_then(|copies| {
                let mut v = vec![translate(p, k, call, &call.fields, 1, &mut r.table)?];
                for f in &copies {
                    v.push(translate(
                        p,
                        k,
                        &crate::kernels_custom::copy_call(),
                        f,
                        1,
                        &mut r.table,
                    )?);
                }
                Ok(v)
            })
        }
        "ne16" | "fork" => {
            translate(p, k, call, &call.fields, call.batch, &mut r.table).map(|c| vec![c])
        }
        // Several copies in order, each a copy_nd of its own.
        "copies" => {
            r.call = "fork";
            call.copies
                .iter()
                .map(|f| translate(p, k, call, f, 1, &mut r.table))
                .collect()
        }
        _ => return r,
    };
    match calls {
        Ok(c) => r.calls = c,
        Err(reason) => {
            r.call = "missing";
            r.reason = rust_str(&reason);
            r.table.clear();
            r.shift = None;
        }
    }
    r
}

/// The bytes a field addresses: from its offset to the end of the job's
/// operand holding it (one image of a batched call).
fn span_of(p: &Program, k: &Kernel, f: &Field, batch: u64) -> Result<Span, String> {
    let mut best: Option<u64> = None;
    for o in &k.operands {
        let Some(b) = p.buffers.get(o.addr.buffer) else {
            continue;
        };
        let start = b.offset + o.addr.offset;
        let end = start + o.span_bytes();
        if level_name(b.level) == f.level && start <= f.offset && f.offset <= end {
            let len = end - f.offset;
            best = Some(best.map_or(len, |l| l.max(len)));
        }
    }
    let bytes = best.ok_or_else(|| {
        format!(
            "field '{}' at {}@{:#x} lies in no operand of the job",
            f.name, f.level, f.offset
        )
    })?;
    let bstride = if batch > 1 { f.bstride } else { 0 };
    Ok(Span {
        level: f.level,
        offset: f.offset,
        bytes: if bstride > 0 {
            bstride.min(bytes)
        } else {
            bytes
        },
        bstride,
    })
}

fn overlap(a: &Span, b: &Span) -> bool {
    a.level == b.level
        && a.bytes > 0
        && b.bytes > 0
        && a.offset < b.offset + b.bytes
        && b.offset < a.offset + a.bytes
}

/// Re-expresses a runtime-c call (`call.args_type` and its fields) as a
/// gapc-rt one. An error names what cannot be expressed (the job becomes
/// an `Err` at run time, like the C stubs).
fn translate(
    p: &Program,
    k: &Kernel,
    call: &KernelCall,
    c_fields: &[Field],
    batch: u64,
    table: &mut Vec<crate::kernels::RequantRow>,
) -> Result<CallRs, String> {
    let get = |name: &str| c_fields.iter().find(|f| f.name == name);
    let need = |name: &str| get(name).ok_or_else(|| format!("no field '{name}' in the C call"));
    let val = |name: &str| need(name).map(|f| f.value.clone());
    let lit_or = |name: &str, default: &str| {
        get(name)
            .map(|f| f.value.clone())
            .unwrap_or_else(|| default.to_string())
    };
    let (args_type, entry, out_name) = match call.args_type {
        "gapc_ne16_job_t" => ("Ne16Job", "", "out"),
        "gapc_conv_i8_args_t" => ("ConvI8", "conv_i8", "out"),
        "gapc_fc_i8_args_t" => ("FcI8", "fc_i8", "out"),
        "gapc_pool_i8_args_t" => ("PoolI8", "pool_i8", "out"),
        "gapc_add_i8_args_t" => ("AddI8", "add_i8_kernel", "out"),
        "gapc_add_i8_bcast_args_t" => ("AddI8Bcast", "add_i8_bcast_kernel", "out"),
        "gapc_convert_args_t" => ("Convert", "convert", "y"),
        "gapc_softmax_f16_args_t" => ("SoftmaxF16", "softmax_f16_kernel", "y"),
        "gapc_batchnorm_f16_args_t" => ("BatchNormF16", "batchnorm_f16_kernel", "y"),
        "gapc_softmax_axis_f16_args_t" => ("SoftmaxAxisF16", "softmax_axis_f16_kernel", "y"),
        "gapc_instancenorm_f16_args_t" => ("InstanceNormF16", "instancenorm_f16", "y"),
        "gapc_elementwise_args_t" if get("op").is_some_and(|f| f.value == "GAPC_EW_RELU") => {
            ("Relu16", "relu16", "y")
        }
        "gapc_elementwise_args_t" => ("Elementwise", "elementwise_f16", "y"),
        "gapc_elementwise_bcast_args_t" => ("ElementwiseBcast", "elementwise_bcast_f16", "y"),
        "gapc_reduce_f16_args_t" => ("ReduceF16", "reduce_f16", "y"),
        "gapc_relu_i8_args_t" => ("ReluI8", "relu_i8", "y"),
        "gapc_clip_i8_args_t" => ("ClipI8", "clip_i8", "y"),
        "gapc_lut_i8_args_t" => ("LutI8", "lut_i8", "y"),
        "gapc_cg_copy_args_t" => ("CopyNd", "copy_nd", "dst"),
        "gapc_remap_args_t" => ("Remap", "remap_nd", "dst"),
        "gapc_concat_i8_args_t" => ("ConcatI8", "concat_i8", "out"),
        "gapc_layernorm_f16_args_t" => ("LayerNormF16", "layernorm_f16_kernel", "y"),
        "gapc_fc_f16_args_t" => ("FcF16Packed", "fc_f16_packed", "y"),
        "gapc_gather_args_t" => ("Gather", "gather_rows", "y"),
        "gapc_cg_fill_args_t" => ("Fill", "fill", "dst"),
        "gapc_scatter_elements_f16_args_t" => ("ScatterElementsF16", "scatter_elements_f16", "y"),
        "gapc_patchcorr_f16_args_t" => ("PatchCorrF16", "patchcorr_f16", "y"),
        "gapc_bundle_adjust_f32_args_t" => ("BundleAdjustF32", "bundle_adjust_f32", "scratch"),
        other => return Err(format!("no gapc-rt mapping for {other}")),
    };
    let out = span_of(p, k, need(out_name)?, batch)?;
    // Input slices, deduplicated; an input equal to the output is read in
    // place where the kernel allows it.
    let mut ins: Vec<Span> = Vec::new();
    let mut slot = |name: &str, in_place_ok: bool| -> Result<Option<usize>, String> {
        let s = span_of(p, k, need(name)?, batch)?;
        if s == out && in_place_ok {
            return Ok(None);
        }
        if overlap(&s, &out) {
            return Err(format!(
                "operand '{name}' overlaps the output ({}@{:#x}+{:#x})",
                out.level, out.offset, out.bytes
            ));
        }
        Ok(Some(match ins.iter().position(|i| *i == s) {
            Some(i) => i,
            None => {
                ins.push(s);
                ins.len() - 1
            }
        }))
    };
    let mut fields = Vec::new();
    let slice = |name: &'static str, s: usize| FieldRs {
        slot: s,
        ..field(name, "slice", "")
    };
    let ints = |names: &[&'static str], fields: &mut Vec<FieldRs>| -> Result<(), String> {
        for n in names {
            fields.push(field(n, "lit", val(n)?));
        }
        Ok(())
    };
    let i8t = |name: &str| -> Result<&'static str, String> {
        match val(name)?.as_str() {
            "GAPC_S8" => Ok("I8Type::S8"),
            "GAPC_U8" => Ok("I8Type::U8"),
            v => Err(format!("element type {v}")),
        }
    };
    let params = |name: &'static str, s: usize, helper: &str| -> Result<FieldRs, String> {
        let (_, args) = helper.split_once('|').unwrap_or((helper, ""));
        let values: Vec<String> = args.split(',').map(|a| a.trim().to_string()).collect();
        if values.len() != 3 {
            return Err(format!("requantizer arguments '{args}'"));
        }
        Ok(FieldRs {
            slot: s,
            values,
            ..field(name, "params", "")
        })
    };
    let must = |s: Option<usize>, name: &str| s.ok_or_else(|| format!("'{name}' is the output"));
    match args_type {
        "Ne16Job" => {
            let mode = match val("mode")?.as_str() {
                "GAPC_NE16_CONV3X3" => "Ne16Mode::Conv3x3",
                "GAPC_NE16_DW3X3" => "Ne16Mode::Dw3x3",
                "GAPC_NE16_CONV1X1" => "Ne16Mode::Conv1x1",
                "GAPC_NE16_LINEAR" => "Ne16Mode::Linear",
                m => return Err(format!("NE16 mode {m}")),
            };
            let outt = match val("out_type")?.as_str() {
                "GAPC_NE16_OUT_S8" => "S8",
                "GAPC_NE16_OUT_U8" => "U8",
                o => return Err(format!("NE16 output type '{o}'")),
            };
            let bits = match val("scale_bits")?.as_str() {
                b @ ("8" | "16" | "32") => b.to_string(),
                b => return Err(format!("NE16 scale bits '{b}'")),
            };
            fields.push(field("mode", "lit", mode));
            fields.push(slice("input", must(slot("in", false)?, "in")?));
            fields.push(FieldRs {
                slot: must(slot("w", false)?, "w")?,
                ..field("weights", "ne16w", "")
            });
            fields.push(FieldRs {
                slot: must(slot("norm", false)?, "norm")?,
                values: vec![outt.to_string(), bits],
                ..field("norm", "ne16params", "")
            });
            ints(
                &["in_h", "in_w", "in_c", "out_h", "out_w", "out_c", "stride"],
                &mut fields,
            )?;
            for n in [
                "pad_top",
                "pad_left",
                "pad_bottom",
                "pad_right",
                "pad_value",
            ] {
                fields.push(field(n, "lit", lit_or(n, "0")));
            }
            fields.push(field("w_stride", "lit", val("w_stride")?));
        }
        "ConvI8" | "FcI8" => {
            fields.push(slice("input", must(slot("in", false)?, "in")?));
            fields.push(slice("weights", must(slot("w", false)?, "w")?));
            let s = must(slot("rq", false)?, "rq")?;
            fields.push(params("params", s, &val("rq")?)?);
            if args_type == "ConvI8" {
                ints(
                    &[
                        "in_h",
                        "in_w",
                        "in_c",
                        "out_h",
                        "out_w",
                        "out_c",
                        "k_h",
                        "k_w",
                        "stride_h",
                        "stride_w",
                        "dil_h",
                        "dil_w",
                        "pad_top",
                        "pad_left",
                        "groups",
                        "pad_value",
                    ],
                    &mut fields,
                )?;
            } else {
                ints(&["m", "k", "n"], &mut fields)?;
            }
            fields.push(field("in_type", "lit", i8t("in_type")?));
            fields.push(field("out_type", "lit", i8t("out_type")?));
        }
        "PoolI8" => {
            fields.push(slice("input", must(slot("in", false)?, "in")?));
            ints(
                &[
                    "in_h", "in_w", "c", "out_h", "out_w", "k_h", "k_w", "stride_h", "stride_w",
                    "pad_top", "pad_left",
                ],
                &mut fields,
            )?;
            let kind = match val("kind")?.as_str() {
                "GAPC_POOL_MAX" => field("kind", "lit", "PoolKind::Max"),
                "GAPC_POOL_AVG" => {
                    let zp = val("zp_in")?;
                    let t = call.tables.first().ok_or("average pool without a table")?;
                    *table = t
                        .rows
                        .iter()
                        .map(|x| crate::kernels::RequantRow {
                            scale: x.scale,
                            shift: x.shift,
                            zero_point: x.zero_point,
                            qmin: x.qmin,
                            qmax: x.qmax,
                        })
                        .collect();
                    if get("rq_by_count").is_some() {
                        FieldRs {
                            values: vec![zp],
                            ..field("kind", "pool_by_count", "")
                        }
                    } else {
                        FieldRs {
                            values: vec![zp],
                            ..field("kind", "pool_avg", "")
                        }
                    }
                }
                v => return Err(format!("pool kind {v}")),
            };
            fields.push(kind);
        }
        "AddI8" | "AddI8Bcast" => {
            fields.push(slice("a", must(slot("a", false)?, "a")?));
            fields.push(slice("b", must(slot("b", false)?, "b")?));
            if args_type == "AddI8" {
                fields.push(field("n", "lit", val("n")?));
            } else {
                bcast_fields(&mut fields, &val)?;
            }
            let mut sub = Vec::new();
            for (n, c) in [
                ("scale_a", "p.scale_a"),
                ("scale_b", "p.scale_b"),
                ("shift", "p.shift"),
                ("zero_a", "p.zero_a"),
                ("zero_b", "p.zero_b"),
                ("zero_out", "p.zero_out"),
                ("qmin", "p.qmin"),
                ("qmax", "p.qmax"),
            ] {
                sub.push((n, val(c)?));
            }
            fields.push(FieldRs {
                sub,
                ..field("p", "struct", "AddParams")
            });
        }
        "Convert" => {
            fields.push(slice("x", must(slot("x", false)?, "x")?));
            fields.push(field("n", "lit", val("n")?));
            fields.push(field("kind", "lit", cvt(&val("kind")?)?));
            fields.push(field("scale", "f32", val("scale")?));
            fields.push(field("inv_scale", "f32", val("inv_scale")?));
            fields.push(field("zero_point", "lit", val("zero_point")?));
        }
        "SoftmaxF16" => {
            fields.push(input("x", slot("x", true)?));
            ints(&["rows", "n"], &mut fields)?;
        }
        "BatchNormF16" => {
            fields.push(input("x", slot("x", true)?));
            for n in ["scale", "bias", "mean", "var"] {
                fields.push(slice(n, must(slot(n, false)?, n)?));
            }
            ints(&["pixels", "channels"], &mut fields)?;
            fields.push(field("eps", "f32", val("eps")?));
        }
        "SoftmaxAxisF16" => {
            fields.push(input("x", slot("x", true)?));
            ints(&["outer", "n", "inner"], &mut fields)?;
        }
        "InstanceNormF16" => {
            fields.push(slice("x", must(slot("x", false)?, "x")?));
            fields.push(slice("gamma", must(slot("gamma", false)?, "gamma")?));
            fields.push(slice("beta", must(slot("beta", false)?, "beta")?));
            ints(&["hw", "channels"], &mut fields)?;
            fields.push(field("eps", "f32", val("eps")?));
        }
        "Elementwise" | "Relu16" => {
            let ty = match val("type")?.as_str() {
                "GAPC_FT_F16" => "FloatType::F16",
                "GAPC_FT_BF16" => "FloatType::Bf16",
                t => return Err(format!("float type {t}")),
            };
            fields.push(input("a", slot("a", true)?));
            fields.push(field("n", "lit", val("n")?));
            if args_type == "Elementwise" {
                match get("b") {
                    Some(_) => fields.push(FieldRs {
                        slot: must(slot("b", false)?, "b")?,
                        ..field("b", "some", "")
                    }),
                    None => fields.push(field("b", "none", "")),
                }
                fields.push(field("b_len", "lit", lit_or("b_len", "0")));
                fields.push(field("op", "lit", ew_op(&val("op")?)?));
            }
            fields.push(field("ty", "lit", ty));
        }
        "ElementwiseBcast" => {
            let ty = match val("type")?.as_str() {
                "GAPC_FT_F16" => "FloatType::F16",
                "GAPC_FT_BF16" => "FloatType::Bf16",
                t => return Err(format!("float type {t}")),
            };
            fields.push(input("a", slot("a", true)?));
            fields.push(slice("b", must(slot("b", false)?, "b")?));
            bcast_fields(&mut fields, &val)?;
            fields.push(field("op", "lit", ew_op(&val("op")?)?));
            fields.push(field("ty", "lit", ty));
        }
        "ReduceF16" => {
            fields.push(slice("x", must(slot("x", false)?, "x")?));
            fields.push(field("shape", "u32s", val("shape")?));
            fields.push(field("reduced", "lit", val("reduced")?));
            let kind = match val("kind")?.as_str() {
                "GAPC_REDUCE_SUM" => "ReduceKind::Sum",
                "GAPC_REDUCE_MEAN" => "ReduceKind::Mean",
                "GAPC_REDUCE_MAX" => "ReduceKind::Max",
                v => return Err(format!("reduce kind {v}")),
            };
            fields.push(field("kind", "lit", kind));
        }
        "ReluI8" => {
            fields.push(slice("x", must(slot("x", false)?, "x")?));
            fields.push(field("n", "lit", val("n")?));
            fields.push(field("zero_point", "lit", val("zero_point")?));
        }
        "ClipI8" => {
            fields.push(input("x", slot("x", true)?));
            fields.push(field("n", "lit", val("n")?));
            fields.push(field("lo", "lit", val("lo")?));
            fields.push(field("hi", "lit", val("hi")?));
        }
        "LutI8" => {
            fields.push(input("x", slot("x", true)?));
            fields.push(field("n", "lit", val("n")?));
            fields.push(field("table", "lit", format!("&[{}]", val("table")?)));
        }
        "CopyNd" => {
            fields.push(slice("src", must(slot("src", false)?, "src")?));
            fields.push(field("elem_bytes", "lit", val("elem_bytes")?));
            for n in ["shape", "dst_strides", "src_strides"] {
                fields.push(field(n, "u32s", val(n)?));
            }
        }
        "ConcatI8" => {
            fields.push(slice("input", must(slot("in", false)?, "in")?));
            ints(
                &["pixels", "in_c", "out_c", "c_offset", "zp_in"],
                &mut fields,
            )?;
            let mut sub = Vec::new();
            for (n, c) in [
                ("scale", "rq.scale"),
                ("shift", "rq.shift"),
                ("zero_point", "rq.zero_point"),
                ("qmin", "rq.qmin"),
                ("qmax", "rq.qmax"),
            ] {
                sub.push((n, val(c)?));
            }
            fields.push(FieldRs {
                sub,
                ..field("rq", "struct", "Requant")
            });
        }
        "Remap" => {
            fields.push(slice("src", must(slot("src", false)?, "src")?));
            fields.push(field("elem_bytes", "lit", val("elem_bytes")?));
            for n in [
                "shape",
                "dst_strides",
                "src_strides",
                "first",
                "step",
                "extent",
                "origin",
            ] {
                fields.push(field(n, "u32s", val(n)?));
            }
            let border = match val("border")?.as_str() {
                "GAPC_BORDER_CONSTANT" => "Border::Constant",
                "GAPC_BORDER_EDGE" => "Border::Edge",
                "GAPC_BORDER_REFLECT" => "Border::Reflect",
                b => return Err(format!("border {b}")),
            };
            fields.push(field("border", "lit", border));
            fields.push(field("value", "lit", val("value")?));
        }
        "LayerNormF16" => {
            fields.push(input("x", slot("x", true)?));
            fields.push(slice("gamma", must(slot("gamma", false)?, "gamma")?));
            fields.push(slice("beta", must(slot("beta", false)?, "beta")?));
            ints(&["rows", "n"], &mut fields)?;
            fields.push(field("eps", "f32", val("eps")?));
        }
        "FcF16Packed" => {
            fields.push(slice("x", must(slot("x", false)?, "x")?));
            fields.push(slice("w", must(slot("w", false)?, "w")?));
            fields.push(slice("params", must(slot("bias", false)?, "bias")?));
            ints(&["m", "k", "n"], &mut fields)?;
        }
        "Fill" => ints(&["n", "elem_bytes", "bits"], &mut fields)?,
        "Gather" => {
            fields.push(slice("table", must(slot("table", false)?, "table")?));
            fields.push(slice("idx", must(slot("idx", false)?, "idx")?));
            ints(&["n_idx", "n_rows", "row_len", "elem_bytes"], &mut fields)?;
        }
        "ScatterElementsF16" => {
            fields.push(slice("src", must(slot("src", false)?, "src")?));
            fields.push(slice("idx", must(slot("idx", false)?, "idx")?));
            ints(&["n_src", "n_rows", "row_len"], &mut fields)?;
            let kind = match val("kind")?.as_str() {
                "GAPC_SCATTER_EL_ADD" => "ScatterEl::Add",
                "GAPC_SCATTER_EL_MAX" => "ScatterEl::Max",
                "GAPC_SCATTER_EL_NONE" => "ScatterEl::None",
                "GAPC_SCATTER_EL_MUL" => "ScatterEl::Mul",
                v => return Err(format!("scatter kind {v}")),
            };
            fields.push(field("kind", "lit", kind));
        }
        "BundleAdjustF32" => {
            for n in [
                "poses",
                "patches",
                "intrinsics",
                "target",
                "weight",
                "ii",
                "jj",
                "kk",
            ] {
                fields.push(slice(n, must(slot(n, false)?, n)?));
            }
            ints(
                &["n_poses", "n_patches", "edges", "t0", "iterations"],
                &mut fields,
            )?;
            fields.push(field("lmbda", "f32", val("lmbda")?));
            fields.push(field("ep", "f32", val("ep")?));
        }
        "PatchCorrF16" => {
            for n in ["gmap", "fmap", "coords", "kk", "jj"] {
                fields.push(slice(n, must(slot(n, false)?, n)?));
            }
            ints(
                &[
                    "edges", "patches", "frames", "channels", "height", "width", "radius",
                ],
                &mut fields,
            )?;
        }
        _ => return Err(format!("no gapc-rt mapping for {args_type}")),
    }
    Ok(CallRs {
        args_type,
        entry,
        ins,
        out,
        fields,
        returns_bad: matches!(entry, "gather_rows" | "patchcorr_f16" | "bundle_adjust_f32"),
    })
}

fn input(name: &'static str, s: Option<usize>) -> FieldRs {
    match s {
        Some(s) => FieldRs {
            slot: s,
            ..field(name, "input", "")
        },
        None => field(name, "inplace", ""),
    }
}

/// gapc-rt's `shape`/`a_strides`/`b_strides` of a C `gapc_bcast_t` (`bc.*`).
fn bcast_fields(
    fields: &mut Vec<FieldRs>,
    val: &dyn Fn(&str) -> Result<String, String>,
) -> Result<(), String> {
    for (rs, c) in [
        ("shape", "bc.shape"),
        ("a_strides", "bc.a_strides"),
        ("b_strides", "bc.b_strides"),
    ] {
        fields.push(field(rs, "u32s", val(c)?));
    }
    Ok(())
}

fn ew_op(c: &str) -> Result<&'static str, String> {
    Ok(match c {
        "GAPC_EW_ADD" => "EwOp::Add",
        "GAPC_EW_SUB" => "EwOp::Sub",
        "GAPC_EW_MUL" => "EwOp::Mul",
        "GAPC_EW_DIV" => "EwOp::Div",
        "GAPC_EW_EXP" => "EwOp::Exp",
        "GAPC_EW_SIGMOID" => "EwOp::Sigmoid",
        "GAPC_EW_TANH" => "EwOp::Tanh",
        "GAPC_EW_RSQRT" => "EwOp::Rsqrt",
        "GAPC_EW_RECIP" => "EwOp::Recip",
        "GAPC_EW_SQRT" => "EwOp::Sqrt",
        "GAPC_EW_SQUARE" => "EwOp::Square",
        other => return Err(format!("elementwise op {other}")),
    })
}

fn cvt(c: &str) -> Result<&'static str, String> {
    Ok(match c {
        "GAPC_CVT_I8_TO_F16" => "Cvt::I8ToF16",
        "GAPC_CVT_U8_TO_F16" => "Cvt::U8ToF16",
        "GAPC_CVT_F16_TO_I8" => "Cvt::F16ToI8",
        "GAPC_CVT_F16_TO_U8" => "Cvt::F16ToU8",
        "GAPC_CVT_I8_TO_BF16" => "Cvt::I8ToBf16",
        "GAPC_CVT_BF16_TO_I8" => "Cvt::Bf16ToI8",
        "GAPC_CVT_F32_TO_F16" => "Cvt::F32ToF16",
        "GAPC_CVT_F16_TO_F32" => "Cvt::F16ToF32",
        "GAPC_CVT_F32_TO_BF16" => "Cvt::F32ToBf16",
        "GAPC_CVT_BF16_TO_F32" => "Cvt::Bf16ToF32",
        "GAPC_CVT_F16_TO_BF16" => "Cvt::F16ToBf16",
        "GAPC_CVT_BF16_TO_F16" => "Cvt::Bf16ToF16",
        "GAPC_CVT_F32_TO_I8" => "Cvt::F32ToI8",
        "GAPC_CVT_I8_TO_F32" => "Cvt::I8ToF32",
        other => return Err(format!("conversion {other}")),
    })
}
