//! The C emitter: renders a planned [`Program`] into the files of `OUT/c/`
//! (see `docs/codegen.md`). Rust code here only prepares a serializable
//! context ([`context`]); every byte of C comes from the tera templates in
//! `templates/c/`, embedded at build time and overridable by a directory.
//!
//! The emitted `network.c` runs the Program's jobs in job order, each
//! preceded by a job-log call (`job <index> <kind>`), so the host build's
//! log can be compared line by line with the Program. Repeated tiles are
//! `for` loops whose fields are affine in the iteration ([`schedule`]);
//! expanding them gives back the Program's job sequence exactly.

mod context;
pub mod host;
pub mod joblog;
mod kernels;
mod kernels_custom;
mod names;
mod ne16_layout;
mod numbers;
mod render;
mod runtime;
mod runtime_rs;
mod rust;
pub mod schedule;
mod weights;

use gapc_ir::Graph;
use gapc_program::Program;
use gapc_quant::QuantizedGraph;
use std::path::PathBuf;

pub use context::MAX_OPERAND_RANK;
pub use kernels::{mapped_kernels, MappedKernel};
pub use numbers::ne16_exact;

/// How constant data reaches the device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightsMode {
    /// `weights.c`: one `const uint8_t` blob compiled into the image.
    CArrays,
    /// `weights.bin` plus a loader: `<net>_init(blob, bytes)` copies it into place.
    Binary,
}

/// What to do with a Weights buffer whose bytes the emitter cannot produce
/// from the Program and the Graph (packed NE16 weights, int8 weights and
/// requantization parameters: the quantizer's output).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnknownWeights {
    /// Fail with [`CodegenError::UnknownWeights`] naming the buffer.
    Error,
    /// Fill them with zeros. The emitted schedule is exact (same jobs,
    /// addresses and sizes); the numbers it computes are not. For testing the
    /// schedule before quantization lands.
    Zero,
}

#[derive(Clone, Debug)]
pub struct EmitOptions {
    /// C identifier prefix of the API (`<net>_init`, `<net>_run`, `<net>_free`).
    pub net_name: String,
    pub weights: WeightsMode,
    pub unknown_weights: UnknownWeights,
    /// Read templates from this directory instead of the embedded ones
    /// (files named like `templates/c/*.tera`; missing files fall back).
    pub template_dir: Option<PathBuf>,
    /// The simulator's latency of one run, printed by `main_gap9.c` next to
    /// the measured cycles (without it: the Program's sum of layer estimates).
    pub modeled: Option<Modeled>,
}

/// A modeled run: cycles at the cluster clock `frequency_hz` (`gapc_sim`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Modeled {
    pub cycles: u64,
    pub frequency_hz: u64,
}

impl EmitOptions {
    pub fn new(net_name: &str, weights: WeightsMode) -> EmitOptions {
        EmitOptions {
            net_name: net_name.to_string(),
            weights,
            unknown_weights: UnknownWeights::Error,
            template_dir: None,
            modeled: None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CodegenError {
    #[error(
        "net name '{0}' is not a C identifier (letters, digits, '_', not starting with a digit)"
    )]
    BadNetName(String),
    #[error(
        "buffer {buffer} '{name}' ({kind}): cannot produce its bytes: {reason} \
         (help: quantize the model first, or emit with UnknownWeights::Zero for a schedule-only build)"
    )]
    UnknownWeights {
        buffer: String,
        name: String,
        kind: String,
        reason: String,
    },
    #[error(
        "job {job}: {reason} (gapc bug: the planner produced a job the emitter cannot express)"
    )]
    UnsupportedJob { job: String, reason: String },
    #[error("buffer {buffer}: {reason} (gapc bug: invalid Program)")]
    BadBuffer { buffer: String, reason: String },
    #[error("the quantized graph does not belong to this program: {0}")]
    Quant(String),
    #[error("template '{name}': {message}")]
    Template { name: String, message: String },
    #[error("cannot read template directory '{path}': {message}")]
    TemplateDir { path: String, message: String },
}

/// Kernel jobs emitted as aborting stubs in `files` (the output of
/// [`emit_c`]): calls of `gapc_missing_*` in network.c.
pub fn stubbed_jobs(files: &[(PathBuf, Vec<u8>)]) -> usize {
    files
        .iter()
        .find(|(p, _)| p.as_os_str() == "network.c")
        .map(|(_, b)| {
            String::from_utf8_lossy(b)
                .lines()
                .filter(|l| l.trim_start().starts_with("gapc_missing_"))
                .count()
        })
        .unwrap_or(0)
}

/// Renders `program` (planned from `graph`, the planner's graph with its
/// conversions: `gapc_plan::Planned`) into the files of `OUT/c/`, as
/// (relative path, contents) pairs in a fixed order. Deterministic.
///
/// `quant` is the quantized form of the canonical graph `graph` extends:
/// it supplies the int8 weights, biases, requantizers, zero points and
/// conversion scales. Without it only a schedule-only build is possible
/// (`UnknownWeights::Zero`, kernels needing parameters become stubs).
pub fn emit_c(
    program: &Program,
    graph: &Graph,
    quant: Option<&QuantizedGraph>,
    opts: &EmitOptions,
) -> Result<Vec<(PathBuf, Vec<u8>)>, CodegenError> {
    if !names::is_c_identifier(&opts.net_name) {
        return Err(CodegenError::BadNetName(opts.net_name.clone()));
    }
    let (ctx, blob, _) = scheduled_context(program, graph, quant, opts, None)?;
    let templates = render::Templates::load(opts.template_dir.as_deref())?;
    let mut files = Vec::new();
    for (path, template) in render::OUTPUTS {
        if !render::wanted(path, opts.weights) {
            continue;
        }
        files.push((PathBuf::from(path), templates.render(template, &ctx)?));
    }
    if opts.weights == WeightsMode::Binary {
        files.push((PathBuf::from("weights.bin"), blob.bytes.clone()));
    }
    for (path, text) in runtime::FILES {
        files.push((PathBuf::from(path), text.as_bytes().to_vec()));
    }
    Ok(files)
}

/// The C template context of `program` with its schedule folded into loops
/// (and the weight blob it addresses); `record` receives every job's render
/// data in job order, for the loop invariant check.
fn scheduled_context(
    program: &Program,
    graph: &Graph,
    quant: Option<&QuantizedGraph>,
    opts: &EmitOptions,
    mut record: Option<&mut Vec<tera::Value>>,
) -> Result<(context::Context, weights::Blob, schedule::Schedule), CodegenError> {
    let numbers = match quant {
        Some(q) => Some(numbers::Numbers::new(q, graph).map_err(CodegenError::Quant)?),
        None => None,
    };
    let blob = weights::build_blob(program, graph, numbers.as_ref(), opts.unknown_weights)?;
    let mut sched = schedule::Schedule::new(context::C_VARY);
    let mut ctx = context::build(
        program,
        graph,
        numbers.as_ref(),
        opts,
        &blob,
        &mut |_, j| {
            let loopable = context::loopable(&j);
            let (v, text) = context::job_value(&j)?;
            if let Some(r) = record.as_mut() {
                r.push(v.clone());
            }
            sched.push(v, text, loopable);
            Ok(())
        },
    )?;
    context::set_steps(&mut ctx, &mut sched);
    Ok((ctx, blob, sched))
}

/// The C schedule of `program` (see [`schedule`]): (jobs, job statements,
/// loops), after checking the invariant that expanding the loops gives back
/// every job's render data in order. For tests and measurements.
pub fn check_c_schedule(
    program: &Program,
    graph: &Graph,
    quant: Option<&QuantizedGraph>,
    opts: &EmitOptions,
) -> Result<(usize, usize, usize), String> {
    let mut want = Vec::new();
    let (ctx, _, sched) = scheduled_context(program, graph, quant, opts, Some(&mut want))
        .map_err(|e| e.to_string())?;
    let got = sched.expand();
    if got.len() != want.len() {
        return Err(format!(
            "{} jobs expanded, {} pushed",
            got.len(),
            want.len()
        ));
    }
    for (i, ((shape, holes), w)) in got.iter().zip(&want).enumerate() {
        let v = sched.rebuild(*shape, holes);
        if &v != w {
            return Err(format!("job {i}: expanded {v}, the Program's is {w}"));
        }
    }
    Ok((want.len(), ctx.statements, ctx.loops))
}

/// Renders `program` into the files of the `OUT/rust/` crate: a `no_std`
/// library with the same schedule as [`emit_c`]'s network.c over the
/// pure-Rust runtime gapc-rt (a path dependency on `rt_path`), a host
/// runner (`examples/host.rs`) and `weights.bin`. Same inputs and the same
/// determinism as [`emit_c`]; jobs the C emitter stubs return
/// `Error::Unsupported` naming the job.
pub fn emit_rust(
    program: &Program,
    graph: &Graph,
    quant: Option<&QuantizedGraph>,
    opts: &EmitOptions,
    rt_path: &str,
) -> Result<Vec<(PathBuf, Vec<u8>)>, CodegenError> {
    rust::emit(program, graph, quant, opts, rt_path)
}

/// [`emit_rust`] with the gapc-rt sources shipped in `gapc-rt/` next to the
/// crate (its dependency path), so `OUT/rust/` builds offline on its own.
pub fn emit_rust_standalone(
    program: &Program,
    graph: &Graph,
    quant: Option<&QuantizedGraph>,
    opts: &EmitOptions,
) -> Result<Vec<(PathBuf, Vec<u8>)>, CodegenError> {
    let mut files = rust::emit(program, graph, quant, opts, "gapc-rt")?;
    for (path, text) in runtime_rs::FILES {
        files.push((PathBuf::from(path), text.as_bytes().to_vec()));
    }
    Ok(files)
}
