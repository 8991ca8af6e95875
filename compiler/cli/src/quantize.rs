//! `gapc quantize` and `gapc run --quantized`: calibrate, quantize, report.

use crate::load;
use anyhow::{bail, Context, Result};
use gapc_ir::{Graph, Layout, Tensor};
use gapc_quant::{Observer, QuantOptions, QuantizedGraph};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Quantization flags shared by `gapc quantize` and `gapc run --quantized`.
#[derive(clap::Args, Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct QuantFlags {
    /// Calibration data: FILE.npz (keys = input names, leading axis = sample)
    /// or random:N (N samples of N(0,1) for every float input).
    #[arg(long, value_name = "FILE.npz|random:N")]
    pub calib: Option<String>,
    /// Per-node precision override GLOB=TYPE (int8, fp16, bf16, f32); repeatable, later wins.
    #[arg(long = "precision", value_name = "GLOB=TYPE")]
    pub precision: Vec<String>,
    /// TOML policy file with [[override]] nodes = "GLOB", precision = "TYPE" entries.
    #[arg(long, value_name = "FILE.toml")]
    pub policy: Option<PathBuf>,
    /// Weight bit width (2..=8), symmetric per output channel.
    #[arg(long, default_value_t = 8)]
    pub weight_bits: u8,
    /// Activation range observer: minmax, mse, percentile[:P].
    #[arg(long, default_value = "minmax")]
    pub observer: String,
}

/// `gapc quantize MODEL --calib ... --report FILE`.
#[derive(clap::Args, Clone, Debug)]
pub struct QuantizeArgs {
    /// The ONNX model.
    pub model: PathBuf,
    /// Bind a symbolic dim: NAME=VALUE (repeatable).
    #[arg(long = "dim", value_name = "NAME=VALUE")]
    pub dims: Vec<String>,
    #[command(flatten)]
    pub quant: QuantFlags,
    /// Held-out evaluation data (.npz, same layout as --calib). Required with a
    /// calibration file; with --calib random:N, fresh random samples are used.
    #[arg(long, value_name = "FILE.npz")]
    pub test: Option<PathBuf>,
    /// Write the report here: .json for JSON, anything else markdown.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
}

fn progress(what: &'static str) -> impl FnMut(usize, usize) {
    move |done, total| {
        let width = 30;
        let filled = (done * width).checked_div(total).unwrap_or(width);
        eprint!(
            "\r{what} [{}{}] {done}/{total}",
            "#".repeat(filled),
            " ".repeat(width - filled)
        );
        if done == total {
            eprintln!();
        }
        let _ = std::io::stderr().flush();
    }
}

/// Loads and canonicalizes (NHWC) with the user's dims over the model's defaults.
fn load_canonical(model: &Path, dim_flags: &[String]) -> Result<Graph> {
    let loaded = load::load_model(model)?;
    for n in &loaded.notices {
        eprintln!("note: {n}");
    }
    canonical_at(model, loaded.graph, dim_flags, &BTreeMap::new())
}

/// Canonicalizes an imported graph with the user's dims over the model's
/// defaults, and `data_dims` over both.
fn canonical_at(
    model: &Path,
    mut g: Graph,
    dim_flags: &[String],
    data_dims: &BTreeMap<String, usize>,
) -> Result<Graph> {
    let mut dims = load::metadata_dims(&g);
    dims.extend(load::parse_dims(dim_flags)?);
    dims.extend(data_dims.clone());
    let opts = load::canon_options(dims, Layout::Nhwc);
    let notices = gapc_passes::canonicalize(&mut g, &opts, &mut |_, _| {})
        .with_context(|| format!("cannot canonicalize '{}'", model.display()))?;
    for n in load::format_notices(&notices) {
        eprintln!("{n}");
    }
    Ok(g)
}

/// The model canonicalized at the dims `samples` bind, when they differ from
/// the ones `dim_flags` (over the model's metadata dims) bind; `None` when
/// the graph canonicalized at `dim_flags` runs them as it is.
fn graph_for_samples(
    model: &Path,
    dim_flags: &[String],
    samples: &[Vec<(String, Tensor)>],
    what: &str,
) -> Result<Option<Graph>> {
    let imported = load::load_model(model)?.graph;
    let data_dims =
        gapc_quant::dims_of_samples(&imported, samples).with_context(|| format!("{what} data"))?;
    let mut bound = load::metadata_dims(&imported);
    bound.extend(load::parse_dims(dim_flags)?);
    let differ: Vec<String> = data_dims
        .iter()
        .filter(|(k, v)| bound.get(*k) != Some(*v))
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    if differ.is_empty() {
        return Ok(None);
    }
    eprintln!(
        "note: the {what} data has {}: it runs on the model canonicalized at those dims",
        differ.join(", ")
    );
    Ok(Some(canonical_at(model, imported, dim_flags, &data_dims)?))
}

/// Reads an npz of stacked samples and fits each to the graph's inputs.
pub fn read_samples(g: &Graph, path: &Path) -> Result<Vec<Vec<(String, Tensor)>>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read '{}'", path.display()))?;
    let arrays =
        gapc_tensorio::read_npz(&bytes).with_context(|| format!("'{}'", path.display()))?;
    let n = arrays
        .first()
        .map(|(_, t)| t.dims().first().copied().unwrap_or(0))
        .unwrap_or(0);
    if n == 0 {
        bail!(
            "'{}' holds no samples (leading axis = sample)",
            path.display()
        );
    }
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut sample = Vec::new();
        for (name, t) in &arrays {
            let s = t.sample(i).with_context(|| {
                format!(
                    "'{}': array '{name}' has fewer than {n} samples",
                    path.display()
                )
            })?;
            sample.push((name.clone(), s));
        }
        let fitted = load::fit_sample_to_inputs(g, sample);
        crate::run::check_input_names(g, &fitted)
            .with_context(|| format!("sample {i} of '{}'", path.display()))?;
        out.push(fitted);
    }
    Ok(out)
}

fn calib_samples(g: &Graph, calib: &str) -> Result<Vec<Vec<(String, Tensor)>>> {
    if let Some(n) = calib.strip_prefix("random:") {
        let n: usize = n
            .parse()
            .ok()
            .filter(|&n| n > 0)
            .with_context(|| format!("--calib {calib}: N must be a positive integer"))?;
        Ok(gapc_quant::random_samples(g, n)?)
    } else {
        read_samples(g, Path::new(calib))
    }
}

fn quant_options(flags: &QuantFlags) -> Result<QuantOptions> {
    let observer: Observer = flags.observer.parse()?;
    let mut overrides = Vec::new();
    if let Some(p) = &flags.policy {
        let text = std::fs::read_to_string(p)
            .with_context(|| format!("cannot read policy file '{}'", p.display()))?;
        overrides.extend(gapc_quant::policy::parse_policy_toml(
            &text,
            &p.display().to_string(),
        )?);
    }
    for s in &flags.precision {
        overrides.push(gapc_quant::policy::parse_override(s)?);
    }
    Ok(QuantOptions {
        weight_bits: flags.weight_bits,
        observer,
        overrides,
    })
}

fn calib_flag(flags: &QuantFlags) -> Result<&str> {
    flags.calib.as_deref().context(
        "--calib FILE.npz|random:N is required to quantize (calibration data sets the activation ranges)",
    )
}

/// Calibrates and quantizes `g` as the flags say (the calibration data must
/// have `g`'s dims; see [`quantize_model`] otherwise).
pub fn quantize_graph(
    g: &Graph,
    flags: &QuantFlags,
) -> Result<(QuantizedGraph, QuantOptions, usize)> {
    let opts = quant_options(flags)?;
    let samples = calib_samples(g, calib_flag(flags)?)?;
    let cal = gapc_quant::calibrate(g, &samples, &mut progress("calibrating"))?;
    let assignment = gapc_quant::policy::assign(g, &opts.overrides)?;
    for n in &assignment.notices {
        eprintln!("warning: {n}");
    }
    let qg = gapc_quant::quantize(g, &cal, &assignment, &opts)?;
    Ok((qg, opts, samples.len()))
}

/// Calibration statistics and the graph they were taken on (`None`: the
/// graph canonicalized at the user's dims).
struct Calibrated {
    graph: Option<Graph>,
    cal: gapc_quant::Calibration,
    samples: usize,
}

impl Calibrated {
    /// Quantizes `g` (the same model, any dims) with these statistics.
    fn quantize(&self, g: &Graph, opts: &QuantOptions) -> Result<QuantizedGraph> {
        let from = self.graph.as_ref().unwrap_or(g);
        Ok(gapc_quant::quantize_transferred(g, from, &self.cal, opts)?)
    }
}

/// Calibrates `model` for `g` (its canonical graph at `dim_flags`): on `g`
/// itself when the data has `g`'s dims, else on the model canonicalized at
/// the data's dims.
fn calibrate_model(
    model: &Path,
    dim_flags: &[String],
    g: &Graph,
    flags: &QuantFlags,
) -> Result<Calibrated> {
    let calib = calib_flag(flags)?;
    let samples = calib_samples(g, calib)?;
    let graph = if calib.starts_with("random:") {
        None
    } else {
        graph_for_samples(model, dim_flags, &samples, "calibration")?
    };
    let cal = gapc_quant::calibrate(
        graph.as_ref().unwrap_or(g),
        &samples,
        &mut progress("calibrating"),
    )?;
    Ok(Calibrated {
        graph,
        cal,
        samples: samples.len(),
    })
}

/// Calibrates and quantizes `g`, the canonical graph of `model` at
/// `dim_flags` (over the model's metadata dims). Calibration data that binds
/// the model's symbolic dims differently (TinyDEVO's update graph calibrated
/// with 424 edges, compiled for 4848) runs on the model canonicalized at the
/// data's dims; its statistics move to `g` by value name
/// (`gapc_quant::quantize_transferred`).
pub fn quantize_model(
    model: &Path,
    dim_flags: &[String],
    g: &Graph,
    flags: &QuantFlags,
) -> Result<(QuantizedGraph, QuantOptions, usize)> {
    let opts = quant_options(flags)?;
    let c = calibrate_model(model, dim_flags, g, flags)?;
    let qg = c.quantize(g, &opts)?;
    for n in &qg.notices {
        eprintln!("warning: {n}");
    }
    Ok((qg, opts, c.samples))
}

pub fn cmd_quantize(args: QuantizeArgs) -> Result<ExitCode> {
    let g = load_canonical(&args.model, &args.dims)?;
    let opts = quant_options(&args.quant)?;
    let c = calibrate_model(&args.model, &args.dims, &g, &args.quant)?;
    // Quantizing at --dim is what `compile` uses: it must work even when the
    // report is measured at other dims.
    let qg = c.quantize(&g, &opts)?;
    for n in &qg.notices {
        eprintln!("warning: {n}");
    }
    let ncal = c.samples;
    let (g, qg, test) = match &args.test {
        Some(t) => {
            let test = read_samples(&g, t)?;
            // Test data at other dims: the report is measured on the model
            // canonicalized at those, quantized with the same statistics.
            match graph_for_samples(&args.model, &args.dims, &test, "test")? {
                Some(gt) => {
                    let qt = c.quantize(&gt, &opts)?;
                    (gt, qt, test)
                }
                None => (g, qg, test),
            }
        }
        None if args
            .quant
            .calib
            .as_deref()
            .is_some_and(|c| c.starts_with("random:")) =>
        {
            // Held-out random samples: a different seed range than calibration.
            let test = gapc_quant::random_samples(&g, ncal + 2)?.split_off(ncal);
            (g, qg, test)
        }
        None => bail!("--test FILE.npz is required: the report is measured on samples not used for calibration"),
    };
    let mut report = gapc_quant::evaluate(&g, &qg, &test, &mut progress("evaluating"))?;
    report.observer = opts.observer.to_string();
    report.calib_samples = ncal;
    for o in &report.outputs {
        let db = o
            .sqnr_db
            .map(|d| format!("{d:.2} dB"))
            .unwrap_or_else(|| "exact".into());
        eprintln!(
            "{}: {} SQNR {db}, max abs err {:.4}",
            o.name, o.storage, o.max_abs_err
        );
    }
    for e in report.worst_layers(3) {
        eprintln!(
            "worst: {} ({}, {}) {:.2} dB",
            e.node,
            e.op,
            e.precision,
            e.sqnr_db.unwrap_or(f64::INFINITY)
        );
    }
    if let Some(path) = &args.report {
        let text = if path.extension().is_some_and(|e| e == "json") {
            serde_json::to_string_pretty(&report)?
        } else {
            report.to_markdown()
        };
        std::fs::write(path, text).with_context(|| format!("cannot write '{}'", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `gapc run --quantized`: runs the bit-exact reference executor; outputs are
/// dequantized to f32 for writing.
pub fn run_quantized(
    model: &Path,
    dim_flags: &[String],
    flags: &QuantFlags,
    inputs: &[(String, Tensor)],
) -> Result<Vec<(String, Tensor)>> {
    let g = load_canonical(model, dim_flags)?;
    crate::run::check_input_names(&g, inputs)?;
    let (qg, _, _) = quantize_model(model, dim_flags, &g, flags)?;
    let outs = gapc_quant::run_reference(&qg, inputs, &mut |_, _| {})
        .with_context(|| format!("running quantized '{}' failed", model.display()))?;
    outs.into_iter()
        .zip(qg.graph.outputs.iter())
        .map(|((name, t), &v)| {
            let x = gapc_quant::reference::to_f32(&t, &qg.values[v])
                .with_context(|| format!("output '{name}' is not a float tensor"))?;
            Ok((name, Tensor::from_f32(t.dims().to_vec(), x)?))
        })
        .collect()
}
