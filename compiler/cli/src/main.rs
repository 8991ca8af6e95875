//! `gapc`: compile ONNX models for the GreenWaves GAP9.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use gapc_cli::{compile, inspect, load, output, run};
use gapc_ir::Layout;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "gapc",
    version,
    about = "Ahead-of-time compiler for neural networks on the GreenWaves GAP9",
    long_about = "gapc imports an ONNX model, canonicalizes it, quantizes it (int8 with fp16/bf16 \
where int8 does not fit), places every layer on NE16 or the cluster, tiles it across L3/L2/L1, \
plans every byte, and predicts latency, energy and peak memory with a cycle-approximate model of \
the target (all such numbers are modeled, not measured).\n\n\
Symbolic dims (ONNX dim_param) are bound with --dim NAME=VALUE; models exported by gapc's \
model scripts carry default values in their metadata.",
    after_help = "Examples:\n  gapc inspect models/onnx/tinydevo_346x260_patchifier.onnx\n  \
gapc inspect models/onnx/tinydevo_update.onnx --dim edges=4848 --json\n  \
gapc compile models/onnx/tinydevo_update.onnx --target gap9 -o out/upd --max-latency-ms 500\n  \
gapc quantize MODEL.onnx --calib calib.npz --test test.npz --report q.md\n  \
gapc run model.onnx --input x=x.npy --out out/\n\nExit status: 0 ok, 1 error, 2 budget missed or usage error. Docs: docs/cli.md"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print every node's op, output shapes, parameters and MACs, with totals.
    Inspect {
        /// The ONNX model.
        model: PathBuf,
        /// Bind a symbolic dim: NAME=VALUE (repeatable).
        #[arg(long = "dim", value_name = "NAME=VALUE")]
        dims: Vec<String>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Run a model with the f32 reference interpreter and write its outputs.
    Run {
        /// The ONNX model.
        model: PathBuf,
        /// Bind a symbolic dim: NAME=VALUE (repeatable).
        #[arg(long = "dim", value_name = "NAME=VALUE")]
        dims: Vec<String>,
        /// A graph input: NAME=FILE.npy (repeat for every input).
        #[arg(long = "input", value_name = "NAME=FILE.npy")]
        inputs: Vec<String>,
        /// Directory for the outputs, one NAME.npy each (created).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Activation layout to canonicalize to before running.
        #[arg(long, value_enum, default_value = "nhwc")]
        layout: LayoutArg,
        /// Print the text IR after this canonicalization pass (or "all").
        #[arg(long, value_name = "PASS")]
        dump_after: Option<String>,
        /// Run the quantized graph with the bit-exact reference executor
        /// (needs --calib); outputs are dequantized to f32.
        #[arg(long)]
        quantized: bool,
        #[command(flatten)]
        quant: gapc_cli::quantize::QuantFlags,
    },
    /// Calibrate, quantize (int8/fp16/bf16 per node) and report the accuracy cost
    /// (SQNR per output and per layer, on samples not used for calibration).
    Quantize(gapc_cli::quantize::QuantizeArgs),
    /// Compile a model for a target: placement, tiling, memory plan, Program,
    /// and a simulated latency/memory/energy report.
    Compile(CompileArgs),
    /// Re-simulate a compiled output directory (e.g. with other budgets or blocks).
    Simulate {
        /// A directory written by `gapc compile`.
        dir: PathBuf,
        #[command(flatten)]
        sim: SimArgs,
    },
}

/// Arguments of `gapc compile`.
#[derive(clap::Args)]
struct CompileArgs {
    /// The ONNX model.
    model: PathBuf,
    /// Target: a builtin name (gap9, gap8) or a target TOML file.
    #[arg(long, default_value = "gap9")]
    target: String,
    /// Output directory (created; replaced files are written atomically).
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    out: PathBuf,
    /// Bind a symbolic dim: NAME=VALUE (repeatable).
    #[arg(long = "dim", value_name = "NAME=VALUE")]
    dims: Vec<String>,
    /// Force an engine for nodes whose ONNX name matches GLOB: GLOB=ne16|cluster (repeatable).
    #[arg(long = "engine", value_name = "GLOB=ENGINE")]
    engines: Vec<String>,
    /// Usable L1 bytes for the planner (default: the target's), e.g. 64k.
    #[arg(long, value_name = "BYTES")]
    l1_usable: Option<String>,
    /// Usable L2 bytes for the planner (default: the target's), e.g. 1.25M.
    #[arg(long, value_name = "BYTES")]
    l2_usable: Option<String>,
    /// L3 size of the board (default: the target's), e.g. 32M.
    #[arg(long, value_name = "BYTES")]
    l3_bytes: Option<String>,
    /// Print the text IR after this canonicalization pass (or "all").
    #[arg(long, value_name = "PASS")]
    dump_after: Option<String>,
    #[command(flatten)]
    sim: SimArgs,
    /// Quantization: calibrated PTQ sets every node's precision (and
    /// --precision/--policy override it). Without --calib, gapc calibrates on
    /// 4 seeded random N(0,1) samples (fine for the schedule and the code,
    /// not for accuracy: pass real data for that).
    #[command(flatten)]
    quant: gapc_cli::quantize::QuantFlags,
    /// Code to write: `c` (OUT/c/: network.c/.h, memory_map.h, weights,
    /// runtime-c copy, host, RISC-V and GAP SDK makefiles), `rust` (OUT/rust/:
    /// a no_std crate over a gapc-rt copy), `all` (both) or `none`.
    #[arg(long, value_enum, default_value = "all")]
    emit: EmitArg,
    /// How the weights reach the device: a binary image (OUT/c/weights.bin,
    /// copied by <net>_init) or C arrays compiled in (small models).
    #[arg(long, value_enum, default_value = "binary")]
    weights: WeightsArg,
    /// C identifier prefix of the API (<net>_init/_run/_free); default: the
    /// model file name made into an identifier.
    #[arg(long, value_name = "IDENT")]
    net_name: Option<String>,
    /// Build the emitted C on the host (gcc, -Wall -Wextra -Werror), run it,
    /// and require bit-exact outputs against the quantized reference
    /// interpreter and a job log equal to the Program; again under
    /// AddressSanitizer/UBSan. Needs gcc and make.
    #[arg(long)]
    verify: bool,
    /// Inputs for --verify (.npz, first sample; default: one seeded random
    /// N(0,1) sample).
    #[arg(long, value_name = "FILE.npz", requires = "verify")]
    verify_input: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum EmitArg {
    C,
    Rust,
    All,
    None,
}

impl EmitArg {
    fn c(self) -> bool {
        matches!(self, EmitArg::C | EmitArg::All)
    }
    fn rust(self) -> bool {
        matches!(self, EmitArg::Rust | EmitArg::All)
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum WeightsArg {
    Binary,
    CArrays,
}

/// Calibration used when `gapc compile` is given no --calib.
const DEFAULT_COMPILE_CALIB: &str = "random:4";

/// Simulation and budget flags (shared by `compile` and `simulate`).
#[derive(clap::Args, Clone, Default)]
struct SimArgs {
    /// Group layers into a report block: NAME=PATTERN (glob or ONNX name prefix; repeatable).
    /// Unmatched layers are grouped by the first component of their ONNX name.
    #[arg(long = "block", value_name = "NAME=PATTERN")]
    blocks: Vec<String>,
    /// Latency budget in milliseconds (exit status 2 when missed).
    #[arg(long, value_name = "MS")]
    max_latency_ms: Option<f64>,
    /// L1 budget in bytes (e.g. 64k); exit status 2 when the modeled peak exceeds it.
    #[arg(long, value_name = "BYTES")]
    max_l1: Option<String>,
    /// L2 budget in bytes (e.g. 1M).
    #[arg(long, value_name = "BYTES")]
    max_l2: Option<String>,
    /// L3 budget in bytes (e.g. 8M).
    #[arg(long, value_name = "BYTES")]
    max_l3: Option<String>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum LayoutArg {
    Nchw,
    Nhwc,
}

impl From<LayoutArg> for Layout {
    fn from(l: LayoutArg) -> Layout {
        match l {
            LayoutArg::Nchw => Layout::Nchw,
            LayoutArg::Nhwc => Layout::Nhwc,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::from(1)
        }
    }
}

fn dispatch(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Inspect { model, dims, json } => cmd_inspect(model, dims, json),
        Command::Run {
            model,
            dims,
            inputs,
            out,
            layout,
            dump_after,
            quantized,
            quant,
        } => {
            let quant = quantized.then_some(quant);
            cmd_run(model, dims, inputs, out, layout.into(), dump_after, quant)
        }
        Command::Quantize(a) => gapc_cli::quantize::cmd_quantize(a),
        Command::Compile(args) => cmd_compile(args),
        Command::Simulate { dir, sim } => cmd_simulate(dir, sim),
    }
}

fn check_dump_after(dump_after: &Option<String>) -> Result<()> {
    if let Some(p) = dump_after {
        if p != "all" && !gapc_passes::PASS_NAMES.contains(&p.as_str()) {
            bail!(
                "--dump-after {p}: no such pass; passes are: all, {}",
                gapc_passes::PASS_NAMES.join(", ")
            );
        }
    }
    Ok(())
}

/// Import + canonicalize, printing notices and `--dump-after` output.
fn load_canonical(
    model: &std::path::Path,
    dim_flags: &[String],
    layout: Layout,
    dump_after: &Option<String>,
) -> Result<gapc_ir::Graph> {
    check_dump_after(dump_after)?;
    let loaded = load::load_model(model)?;
    let mut g = loaded.graph;
    for n in &loaded.notices {
        eprintln!("note: {n}");
    }
    let opts = load::canon_options(dims_for(&g, dim_flags)?, layout);
    let notices = gapc_passes::canonicalize(&mut g, &opts, &mut |pass, g| {
        if dump_after.as_deref() == Some("all") || dump_after.as_deref() == Some(pass) {
            eprintln!("; after {pass}\n{}", gapc_ir::print_graph(g));
        }
    })
    .with_context(|| format!("cannot canonicalize '{}'", model.display()))?;
    for n in load::format_notices(&notices) {
        eprintln!("{n}");
    }
    Ok(g)
}

fn load_target(spec: &str) -> Result<gapc_target::Target> {
    if gapc_target::BUILTIN_TARGETS.contains(&spec) {
        return Ok(gapc_target::Target::builtin(spec)?);
    }
    let path = std::path::Path::new(spec);
    if path.extension().is_some_and(|e| e == "toml") || path.exists() {
        return gapc_target::Target::from_file(path)
            .with_context(|| format!("cannot load target description '{spec}'"));
    }
    bail!(
        "--target {spec}: not a builtin target ({}) nor a .toml file",
        gapc_target::BUILTIN_TARGETS.join(", ")
    )
}

/// `--dim` flags for the dims the model leaves open and neither `--dim` nor
/// its metadata binds, read off the shapes of the `--verify-input` data
/// (else the `--calib` file): the data says what size the user means.
fn data_dim_flags(a: &CompileArgs) -> Result<Vec<String>> {
    let data = match (&a.verify_input, &a.quant.calib) {
        (Some(p), _) => p.clone(),
        (None, Some(c)) if !c.starts_with("random:") => PathBuf::from(c),
        _ => return Ok(vec![]),
    };
    let imported = load::load_model(&a.model)?.graph;
    let samples = gapc_cli::quantize::read_samples(&imported, &data)?;
    let of_data = gapc_quant::dims_of_samples(&imported, &samples[..1])
        .with_context(|| format!("'{}'", data.display()))?;
    let bound = dims_for(&imported, &a.dims)?;
    let open = load::used_dim_names(&imported);
    let flags: Vec<String> = of_data
        .into_iter()
        .filter(|(k, _)| open.contains(k) && !bound.contains_key(k))
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    if !flags.is_empty() {
        eprintln!(
            "note: binding {} from the shapes in '{}' (override with --dim)",
            flags.join(", "),
            data.display()
        );
    }
    Ok(flags)
}

fn cmd_compile(a: CompileArgs) -> Result<ExitCode> {
    let target = load_target(&a.target)?;
    let mut dim_flags = a.dims.clone();
    dim_flags.extend(data_dim_flags(&a)?);
    let g = load_canonical(&a.model, &dim_flags, Layout::Nhwc, &a.dump_after)?;
    compile::check_canonical(&g)?;
    let mut quant = a.quant.clone();
    if quant.calib.is_none() {
        eprintln!(
            "note: no --calib: calibrating on {DEFAULT_COMPILE_CALIB} (seeded N(0,1) inputs); \
             pass --calib FILE.npz for representative activation ranges"
        );
        quant.calib = Some(DEFAULT_COMPILE_CALIB.into());
    }
    if !target.fp16_available() && quant.precision.is_empty() && quant.policy.is_none() {
        // No FPU: the int8 policy (what Precisions::default_policy_for picks).
        quant.precision.push("*=int8".into());
    }
    // Calibration data may be bound to other dims than the compile (fewer
    // edges): statistics transfer by value name.
    let (qg, _, ncal) = gapc_cli::quantize::quantize_model(&a.model, &dim_flags, &g, &quant)?;
    eprintln!("quantized with {ncal} calibration samples");
    let precisions = compile::precisions_for_graph(&g, gapc_quant::precisions(&qg));
    let opts = gapc_plan::PlanOptions {
        engine_overrides: compile::parse_engine_overrides(&a.engines)?,
        l1_usable: a
            .l1_usable
            .as_deref()
            .map(compile::parse_bytes)
            .transpose()?,
        l2_usable: a
            .l2_usable
            .as_deref()
            .map(compile::parse_bytes)
            .transpose()?,
        l3_bytes: a
            .l3_bytes
            .as_deref()
            .map(compile::parse_bytes)
            .transpose()?,
        // NE16 runs a layer only where it computes the quantized layer exactly.
        ne16_inexact: compile::ne16_inexact(&g, &qg),
    };
    let planned = gapc_plan::plan_full(&g, &precisions, &target, &opts)
        .with_context(|| format!("cannot plan '{}' for {}", a.model.display(), a.target))?;
    let program = &planned.program;
    if let Err(errors) = gapc_program::validate_program(program, &target) {
        let list: Vec<String> = errors.iter().take(10).map(|e| format!("  {e}")).collect();
        bail!(
            "internal error (gapc bug): the planned Program is invalid ({} problems):\n{}",
            errors.len(),
            list.join("\n")
        );
    }
    // One trace event per job: for multi-million-job Programs (DEVO's update)
    // the trace alone would need tens of GB, so it is left out with a note.
    let trace = program.jobs.len() <= TRACE_MAX_JOBS;
    if !trace {
        eprintln!(
            "note: {} jobs: trace.json is written without events (more than {} jobs)",
            program.jobs.len(),
            TRACE_MAX_JOBS
        );
    }
    let sim_opts = gapc_sim::SimOptions {
        blocks: parse_blocks(&a.sim.blocks)?,
        trace,
        ..gapc_sim::SimOptions::default()
    };
    let report = gapc_sim::simulate(program, &target, &sim_opts).map_err(|e| {
        anyhow::anyhow!("internal error (gapc bug): the simulator rejects the planned Program: {e}")
    })?;
    let recorded = compile::Recorded {
        model: a.model.clone(),
        target: a.target.clone(),
        dims: dim_flags.clone(),
        engines: a.engines.clone(),
        l1_usable: a.l1_usable.clone(),
        l2_usable: a.l2_usable.clone(),
        l3_bytes: a.l3_bytes.clone(),
        quant: Some(quant.clone()),
    };
    let mut files = vec![
        (
            PathBuf::from("program.txt"),
            gapc_program::print_program(program).into_bytes(),
        ),
        (
            PathBuf::from("memory_map.json"),
            serde_json::to_vec_pretty(&compile::memory_map(program))?,
        ),
        (PathBuf::from("report.json"), report.to_json().into_bytes()),
        (
            PathBuf::from("report.md"),
            gapc_sim::render_markdown(&report).into_bytes(),
        ),
        (
            PathBuf::from("trace.json"),
            gapc_sim::chrome_trace(&report).into_bytes(),
        ),
        (
            PathBuf::from("compile.json"),
            serde_json::to_vec_pretty(&recorded)?,
        ),
    ];
    let mut code = Vec::new();
    let mut rust_code = Vec::new();
    if a.emit != EmitArg::None {
        let net = match &a.net_name {
            Some(n) => n.clone(),
            None => gapc_cli::compile::net_name_of(&a.model),
        };
        let mut eo = gapc_codegen::EmitOptions::new(
            &net,
            match a.weights {
                WeightsArg::Binary => gapc_codegen::WeightsMode::Binary,
                WeightsArg::CArrays => gapc_codegen::WeightsMode::CArrays,
            },
        );
        // A kernel the runtime lacks is emitted as a stub that aborts naming
        // the job; --verify then fails on it, plain compiles say so below.
        eo.unknown_weights = gapc_codegen::UnknownWeights::Error;
        // main_gap9.c prints the simulator's latency next to the measured one.
        eo.modeled = Some(gapc_codegen::Modeled {
            cycles: report.total_cycles,
            frequency_hz: report.frequency_hz,
        });
        if a.emit.c() {
            code = gapc_codegen::emit_c(program, &planned.graph, Some(&qg), &eo)
                .context("code generation (C) failed")?;
            files.extend(
                code.iter()
                    .map(|(p, b)| (PathBuf::from("c").join(p), b.clone())),
            );
        }
        if a.emit.rust() {
            rust_code = gapc_codegen::emit_rust_standalone(program, &planned.graph, Some(&qg), &eo)
                .context("code generation (Rust) failed")?;
            files.extend(
                rust_code
                    .iter()
                    .map(|(p, b)| (PathBuf::from("rust").join(p), b.clone())),
            );
        }
    }
    output::write_files_atomically(&a.out, &files)?;
    print_summary(&a.model.display().to_string(), program, &report);
    eprintln!(
        "wrote {}/{{report.json,report.md,trace.json,memory_map.json,program.txt{}}}",
        a.out.display(),
        match a.emit {
            EmitArg::All => ",c/,rust/",
            EmitArg::C => ",c/",
            EmitArg::Rust => ",rust/",
            EmitArg::None => "",
        }
    );
    if a.emit.c() {
        let stubs = gapc_codegen::stubbed_jobs(&code);
        if stubs > 0 {
            eprintln!(
                "warning: {stubs} kernel jobs have no runtime-c implementation yet and abort \
                 when reached (see {}/c/kernels_missing.c)",
                a.out.display()
            );
        }
    }
    if a.verify {
        if a.emit == EmitArg::None {
            bail!("--verify needs code: --emit c, rust or all");
        }
        let inputs = match &a.verify_input {
            Some(f) => gapc_cli::quantize::read_samples(&g, f)?
                .into_iter()
                .next()
                .with_context(|| format!("'{}' holds no sample", f.display()))?,
            None => gapc_quant::random_samples(&g, 1)?
                .into_iter()
                .next()
                .context("no random sample")?,
        };
        eprintln!("verifying: building the emitted code on the host and running it against the quantized reference...");
        let v = gapc_cli::verify::verify_all(
            program,
            &qg,
            a.emit.c().then_some(code.as_slice()),
            a.emit.rust().then_some(rust_code.as_slice()),
            &inputs,
            true,
        )
        .context("--verify failed")?;
        println!(
            "verified: {} outputs bit-exact with the quantized reference ({} bytes), job log equal to the Program ({} jobs), builds: {}",
            v.outputs.len(),
            v.outputs.iter().map(|o| o.1).sum::<usize>(),
            v.jobs,
            v.builds.join(", ")
        );
    }
    check_budgets(&report, &a.sim)
}

/// Programs with more jobs than this get an event-less trace.json.
const TRACE_MAX_JOBS: usize = 2_000_000;

fn parse_blocks(flags: &[String]) -> Result<Vec<(String, String)>> {
    flags
        .iter()
        .map(|f| match f.split_once('=') {
            Some((n, p)) if !n.is_empty() && !p.is_empty() => Ok((n.to_string(), p.to_string())),
            _ => bail!(
                "--block '{f}' is not of the form NAME=PATTERN (e.g. --block encoder='/fnet*')"
            ),
        })
        .collect()
}

fn print_summary(model: &str, program: &gapc_program::Program, r: &gapc_sim::SimReport) {
    println!(
        "{model} on {}: {:.2} ms ({} cycles at {} MHz), {:.2} mJ, {} layers, {} jobs (modeled)",
        r.target,
        r.latency_ms,
        inspect::group_digits(r.total_cycles),
        r.frequency_hz / 1_000_000,
        r.energy_mj,
        program.layers.len(),
        program.jobs.len()
    );
    for u in &program.memory {
        println!(
            "  {}: peak {:>11} B of {:>11} B usable (lower bound {})",
            gapc_program::level_name(u.level),
            inspect::group_digits(u.peak),
            inspect::group_digits(u.usable),
            inspect::group_digits(u.lower_bound)
        );
    }
    for b in &r.blocks {
        println!(
            "  block {:<14} {:>10.2} ms",
            b.name,
            b.cycles as f64 * 1e3 / r.frequency_hz.max(1) as f64
        );
    }
}

/// Exit status 2 with a table of the worst offenders when a budget is missed.
fn check_budgets(r: &gapc_sim::SimReport, s: &SimArgs) -> Result<ExitCode> {
    let budgets = gapc_sim::Budgets {
        max_latency_ms: s.max_latency_ms,
        max_l1: s.max_l1.as_deref().map(compile::parse_bytes).transpose()?,
        max_l2: s.max_l2.as_deref().map(compile::parse_bytes).transpose()?,
        max_l3: s.max_l3.as_deref().map(compile::parse_bytes).transpose()?,
    };
    let misses = gapc_sim::check_budgets(r, &budgets);
    if misses.is_empty() {
        return Ok(ExitCode::SUCCESS);
    }
    eprint!("{}", compile::render_budget_misses(&misses));
    Ok(ExitCode::from(2))
}

fn cmd_simulate(dir: PathBuf, sim: SimArgs) -> Result<ExitCode> {
    let path = dir.join("compile.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "cannot read '{}': is '{}' a directory written by gapc compile?",
            path.display(),
            dir.display()
        )
    })?;
    let rec: compile::Recorded = serde_json::from_str(&text)
        .with_context(|| format!("'{}' is not a gapc compile record", path.display()))?;
    let args = CompileArgs {
        model: rec.model,
        target: rec.target,
        out: dir,
        dims: rec.dims,
        engines: rec.engines,
        l1_usable: rec.l1_usable,
        l2_usable: rec.l2_usable,
        l3_bytes: rec.l3_bytes,
        dump_after: None,
        sim,
        quant: rec.quant.unwrap_or(gapc_cli::quantize::QuantFlags {
            calib: None,
            precision: Vec::new(),
            policy: None,
            weight_bits: 8,
            observer: "minmax".into(),
        }),
        // Re-simulation rewrites the reports only; OUT/c is left as compiled.
        emit: EmitArg::None,
        weights: WeightsArg::Binary,
        net_name: None,
        verify: false,
        verify_input: None,
    };
    cmd_compile(args)
}

/// User dims, falling back to the defaults recorded in the model.
fn dims_for(
    g: &gapc_ir::Graph,
    flags: &[String],
) -> Result<std::collections::BTreeMap<String, usize>> {
    let mut dims = load::metadata_dims(g);
    dims.extend(load::parse_dims(flags)?);
    Ok(dims)
}

fn cmd_inspect(model: PathBuf, dim_flags: Vec<String>, json: bool) -> Result<ExitCode> {
    let loaded = load::load_model(&model)?;
    let mut g = loaded.graph;
    for n in &loaded.notices {
        eprintln!("note: {n}");
    }
    let opts = load::canon_options(dims_for(&g, &dim_flags)?, Layout::Nchw);
    let notices = load::prepare(&mut g, &opts)
        .with_context(|| format!("cannot infer the shapes of '{}'", model.display()))?;
    for n in load::format_notices(&notices) {
        eprintln!("{n}");
    }
    let report = inspect::inspect(&g);
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", inspect::render_table(&report));
    }
    Ok(ExitCode::SUCCESS)
}

fn cmd_run(
    model: PathBuf,
    dim_flags: Vec<String>,
    input_flags: Vec<String>,
    out: PathBuf,
    layout: Layout,
    dump_after: Option<String>,
    quant: Option<gapc_cli::quantize::QuantFlags>,
) -> Result<ExitCode> {
    let inputs = load::read_inputs(&input_flags)?;
    let outputs = match &quant {
        Some(q) => gapc_cli::quantize::run_quantized(&model, &dim_flags, q, &inputs)?,
        None => {
            let g = load_canonical(&model, &dim_flags, layout, &dump_after)?;
            run::check_input_names(&g, &inputs)?;
            gapc_interp::run(&g, &inputs)
                .with_context(|| format!("running '{}' failed", model.display()))?
        }
    };
    let mut files = Vec::new();
    for (name, t) in &outputs {
        let bytes = gapc_tensorio::write_npy(t)?;
        files.push((PathBuf::from(run::output_file_name(name)), bytes));
    }
    output::write_files_atomically(&out, &files)?;
    for (name, t) in &outputs {
        eprintln!(
            "wrote {} ({} {:?})",
            out.join(run::output_file_name(name)).display(),
            t.dtype(),
            t.dims()
        );
    }
    Ok(ExitCode::SUCCESS)
}
