//! Reading models and tensors from disk, and binding `--dim` flags.

use anyhow::{bail, Context, Result};
use gapc_ir::{Graph, Tensor};
use gapc_passes::{CanonOptions, Notice};
use std::collections::BTreeMap;
use std::path::Path;

/// A model read from disk, with what the importer wants the user to know.
pub struct LoadedModel {
    pub graph: Graph,
    pub notices: Vec<String>,
}

/// Imports an ONNX file; external-data files are looked up beside it.
pub fn load_model(path: &Path) -> Result<LoadedModel> {
    let bytes =
        std::fs::read(path).with_context(|| format!("cannot read model '{}'", path.display()))?;
    let dir = path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| ".".into());
    let external = gapc_onnx::DirExternalData { dir };
    let imported = gapc_onnx::import(&bytes, &external)
        .with_context(|| format!("cannot import '{}'", path.display()))?;
    Ok(LoadedModel {
        graph: imported.graph,
        notices: imported.notices,
    })
}

/// Parses `NAME=VALUE` dim bindings.
pub fn parse_dims(flags: &[String]) -> Result<BTreeMap<String, usize>> {
    let mut dims = BTreeMap::new();
    for f in flags {
        let Some((name, value)) = f.split_once('=') else {
            bail!("--dim '{f}' is not of the form NAME=VALUE (for example --dim edges=4848)");
        };
        let value: usize = value
            .trim()
            .parse()
            .with_context(|| format!("--dim {f}: '{value}' is not a non-negative integer"))?;
        if value == 0 {
            bail!("--dim {f}: a dimension must be at least 1");
        }
        if dims.insert(name.trim().to_string(), value).is_some() {
            bail!("--dim {name} is given twice");
        }
    }
    Ok(dims)
}

/// Dims recorded in the model's metadata, used where the user gives no
/// `--dim`: gapc's model exports write `gapc.dims` = `{"edges": 4848, ...}`.
///
/// Only names the graph actually uses are kept, so that a recorded value for
/// a dim the graph does not mention is not mistaken for a user typo.
pub fn metadata_dims(g: &Graph) -> BTreeMap<String, usize> {
    let used = used_dim_names(g);
    g.metadata
        .iter()
        .filter(|(k, _)| k == "gapc.dims")
        .filter_map(|(_, v)| serde_json::from_str::<BTreeMap<String, usize>>(v).ok())
        .flatten()
        .filter(|(name, _)| used.contains(name.as_str()))
        .collect()
}

/// The symbolic dim names that appear in the graph's value types.
pub fn used_dim_names(g: &Graph) -> std::collections::BTreeSet<String> {
    g.values
        .values()
        .filter_map(|v| v.ty.shape.dims())
        .flatten()
        .filter_map(|d| match d {
            gapc_ir::Dim::Named(n) => Some(n.clone()),
            _ => None,
        })
        .collect()
}

/// Reads `NAME=FILE.npy` input flags.
pub fn read_inputs(flags: &[String]) -> Result<Vec<(String, Tensor)>> {
    let mut out: Vec<(String, Tensor)> = Vec::new();
    for f in flags {
        let Some((name, file)) = f.split_once('=') else {
            bail!("--input '{f}' is not of the form NAME=FILE.npy");
        };
        if out.iter().any(|(n, _)| n == name) {
            bail!("--input {name} is given twice");
        }
        let bytes =
            std::fs::read(file).with_context(|| format!("cannot read input file '{file}'"))?;
        let t = gapc_tensorio::read_npy(&bytes)
            .with_context(|| format!("input '{name}' from '{file}'"))?;
        out.push((name.to_string(), t));
    }
    Ok(out)
}

/// Canonicalization options for a CLI invocation.
pub fn canon_options(dims: BTreeMap<String, usize>, layout: gapc_ir::Layout) -> CanonOptions {
    CanonOptions {
        dims,
        layout,
        verify: cfg!(debug_assertions),
        ..CanonOptions::default()
    }
}

/// Formats pass notices for stderr.
pub fn format_notices(notices: &[Notice]) -> Vec<String> {
    notices
        .iter()
        .map(|n| format!("note ({}): {}", n.pass, n.message))
        .collect()
}

/// The first stages of canonicalization only (dims bound, shapes inferred,
/// constants folded): the graph "as it is", with static shapes, which is what
/// `gapc inspect` reports on.
pub fn prepare(g: &mut Graph, opts: &CanonOptions) -> Result<Vec<Notice>, gapc_passes::PassError> {
    let notices = gapc_passes::bind_dims::run(g, &opts.dims)?;
    gapc_passes::fold_constants::run_to_fixpoint(g)?;
    if opts.verify {
        gapc_ir::verify(g).map_err(|error| gapc_passes::PassError::Verifier {
            pass: "fold_constants",
            error,
        })?;
    }
    Ok(notices)
}

/// Matches one sample of a stacked data set (`.npz`, keys = input names,
/// leading axis = sample) to the graph's inputs: arrays for inputs the graph
/// does not have are dropped (data sets are shared between model variants,
/// and exporters drop unused inputs), and where the sample axis stood in for a
/// batch dim of 1 the dim is put back.
pub fn fit_sample_to_inputs(g: &Graph, sample: Vec<(String, Tensor)>) -> Vec<(String, Tensor)> {
    sample
        .into_iter()
        .filter_map(|(name, t)| {
            let input = g.inputs.iter().find(|&&v| g.value(v).name == name)?;
            let rank = g.value(*input).ty.shape.rank();
            if rank == Some(t.rank() + 1) {
                let mut dims = vec![1];
                dims.extend_from_slice(t.dims());
                let t = t.clone().reshaped(dims).unwrap_or(t);
                Some((name, t))
            } else {
                Some((name, t))
            }
        })
        .collect()
}
