//! `gapc`: compile ONNX models for the GreenWaves GAP9.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use gapc_cli::{inspect, load, output, run};
use gapc_ir::Layout;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "gapc",
    version,
    about = "Ahead-of-time compiler for neural networks on the GreenWaves GAP9",
    long_about = "gapc imports an ONNX model, canonicalizes it, and (in later stages) quantizes, \
places, tiles and plans it for GAP9, emitting C and Rust with a predicted latency and memory map.\n\n\
Symbolic dims (ONNX dim_param) are bound with --dim NAME=VALUE; models exported by gapc's \
model scripts carry default values in their metadata.",
    after_help = "Examples:\n  gapc inspect models/onnx/tinydevo_patchifier_346x260.onnx\n  \
gapc inspect models/onnx/tinydevo_update.onnx --dim edges=4848 --json\n  \
gapc run model.onnx --input x=x.npy --out out/\n\nDocs: docs/cli.md"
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
    },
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
        } => cmd_run(model, dims, inputs, out, layout.into(), dump_after),
    }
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
) -> Result<ExitCode> {
    if let Some(p) = &dump_after {
        if p != "all" && !gapc_passes::PASS_NAMES.contains(&p.as_str()) {
            bail!(
                "--dump-after {p}: no such pass; passes are: all, {}",
                gapc_passes::PASS_NAMES.join(", ")
            );
        }
    }
    let loaded = load::load_model(&model)?;
    let mut g = loaded.graph;
    for n in &loaded.notices {
        eprintln!("note: {n}");
    }
    let inputs = load::read_inputs(&input_flags)?;
    run::check_input_names(&g, &inputs)?;
    let opts = load::canon_options(dims_for(&g, &dim_flags)?, layout);
    let notices = gapc_passes::canonicalize(&mut g, &opts, &mut |pass, g| {
        if dump_after.as_deref() == Some("all") || dump_after.as_deref() == Some(pass) {
            eprintln!("; after {pass}\n{}", gapc_ir::print_graph(g));
        }
    })
    .with_context(|| format!("cannot canonicalize '{}'", model.display()))?;
    for n in load::format_notices(&notices) {
        eprintln!("{n}");
    }
    let outputs = gapc_interp::run(&g, &inputs)
        .with_context(|| format!("running '{}' failed", model.display()))?;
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
