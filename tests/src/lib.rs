//! Shared helpers for the end-to-end tests in `tests/tests/`.
//!
//! The tests are data-driven: they walk the manifests that the model scripts
//! commit (`models/manifest.json`, `models/ops/manifest.json`,
//! `models/thirdparty/manifest.json`) and compare gapc with the onnxruntime
//! goldens stored beside each model.

use anyhow::{bail, Context, Result};
use gapc_ir::{Data, Tensor};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The repository root (this crate lives in `tests/`).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".."))
}

/// One case of an ops/thirdparty manifest.
#[derive(Debug, Deserialize)]
pub struct Case {
    pub case: String,
    pub model: String,
    #[serde(default)]
    pub dims: BTreeMap<String, usize>,
    pub inputs: BTreeMap<String, String>,
    pub outputs: BTreeMap<String, String>,
    #[serde(default)]
    pub op: String,
}

/// Reads a manifest (a JSON list of cases) relative to the repo root.
pub fn read_cases(manifest: &str) -> Result<(PathBuf, Vec<Case>)> {
    let path = repo_root().join(manifest);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let cases: Vec<Case> =
        serde_json::from_str(&text).with_context(|| format!("cannot parse {}", path.display()))?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    Ok((dir, cases))
}

pub fn read_npy(path: &Path) -> Result<Tensor> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    gapc_tensorio::read_npy(&bytes).with_context(|| format!("bad npy {}", path.display()))
}

/// How far `got` is from `want`.
#[derive(Debug, Clone, Copy)]
pub struct Distance {
    /// max |got - want|
    pub max_abs: f64,
    /// max |want|
    pub max_ref: f64,
    /// max over elements of |got - want| / (atol + rtol |want|); ≤ 1 passes.
    pub worst_ratio: f64,
}

impl Distance {
    /// max|got − want| / max|want|: the "max relative error" the issues quote.
    pub fn relative(&self) -> f64 {
        if self.max_ref == 0.0 {
            self.max_abs
        } else {
            self.max_abs / self.max_ref
        }
    }
}

/// Compares two tensors: shapes and dtype families must agree, ints and bools
/// exactly, floats element-wise within `atol + rtol·|want|`.
pub fn compare(got: &Tensor, want: &Tensor, atol: f64, rtol: f64) -> Result<Distance> {
    if got.dims() != want.dims() {
        bail!("shape {:?}, expected {:?}", got.dims(), want.dims());
    }
    let float = |d: &Data| d.dtype().is_float();
    if float(got.data()) != float(want.data()) {
        bail!("dtype {}, expected {}", got.dtype(), want.dtype());
    }
    let g = got.data().to_f64_vec();
    let w = want.data().to_f64_vec();
    let mut d = Distance {
        max_abs: 0.0,
        max_ref: 0.0,
        worst_ratio: 0.0,
    };
    for (i, (&a, &b)) in g.iter().zip(&w).enumerate() {
        if a.is_nan() && b.is_nan() {
            continue;
        }
        let err = (a - b).abs();
        if !float(want.data()) && err != 0.0 {
            bail!("element {i}: {a}, expected {b} (integer outputs must match exactly)");
        }
        if err.is_nan() {
            bail!("element {i}: {a}, expected {b}");
        }
        d.max_abs = d.max_abs.max(err);
        d.max_ref = d.max_ref.max(b.abs());
        d.worst_ratio = d.worst_ratio.max(err / (atol + rtol * b.abs()));
    }
    Ok(d)
}

/// Imports, canonicalizes (with `dims`) and runs a model on the inputs of a
/// case, returning outputs by name.
pub fn run_model(
    model: &Path,
    dims: &BTreeMap<String, usize>,
    inputs: &[(String, Tensor)],
    layout: gapc_ir::Layout,
) -> Result<BTreeMap<String, Tensor>> {
    let loaded = gapc_cli::load::load_model(model)?;
    let mut g = loaded.graph;
    let inputs = gapc_cli::load::fit_sample_to_inputs(&g, inputs.to_vec());
    let mut all_dims = gapc_cli::load::metadata_dims(&g);
    // Manifests record every dim of a configuration, also those (group
    // counts) that no tensor of this graph uses.
    let used = gapc_cli::load::used_dim_names(&g);
    // `INPUT[AXIS]` keys bind unnamed dims and are always kept.
    all_dims.extend(
        dims.clone()
            .into_iter()
            .filter(|(k, _)| used.contains(k) || k.ends_with(']')),
    );
    let opts = gapc_passes::CanonOptions {
        dims: all_dims,
        layout,
        verify: true,
    };
    gapc_passes::canonicalize(&mut g, &opts, &mut |_, _| {})?;
    let outs = gapc_interp::run(&g, &inputs)?;
    Ok(outs.into_iter().collect())
}

/// Reads the inputs of a case.
pub fn case_inputs(dir: &Path, case: &Case) -> Result<Vec<(String, Tensor)>> {
    case.inputs
        .iter()
        .map(|(name, file)| Ok((name.clone(), read_npy(&dir.join(file))?)))
        .collect()
}

/// One entry of `models/manifest.json` (the TinyDEVO family).
#[derive(Debug, Deserialize)]
pub struct ModelEntry {
    pub file: String,
    pub kind: String,
    /// The configured dims (the paper's edge counts).
    #[serde(default)]
    pub dims: BTreeMap<String, usize>,
    /// Dims of the committed data sets ("test", "calib").
    #[serde(default)]
    pub data_dims: BTreeMap<String, BTreeMap<String, usize>>,
    pub test: Option<String>,
    pub calib: Option<String>,
    #[serde(default)]
    pub golden: BTreeMap<String, String>,
}

#[derive(Debug, Deserialize)]
struct ModelManifest {
    models: BTreeMap<String, ModelEntry>,
}

/// The committed TinyDEVO-family models, by name, and the `models/` dir.
pub fn read_models() -> Result<(PathBuf, BTreeMap<String, ModelEntry>)> {
    let dir = repo_root().join("models");
    let path = dir.join("manifest.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let m: ModelManifest =
        serde_json::from_str(&text).with_context(|| format!("cannot parse {}", path.display()))?;
    Ok((dir, m.models))
}

/// Sample `i` of every array of a stacked `.npz` (keys = graph input names).
pub fn npz_sample(path: &Path, i: usize) -> Result<Vec<(String, Tensor)>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    gapc_tensorio::read_npz(&bytes)?
        .into_iter()
        .map(|(name, t)| {
            let s = t
                .sample(i)
                .with_context(|| format!("{}: '{name}' has no sample {i}", path.display()))?;
            Ok((name, s))
        })
        .collect()
}
