//! Shared helpers of the integration tests: load a committed model,
//! canonicalize it with its metadata dims, read npz samples.

#![allow(dead_code)]

use gapc_ir::{Graph, Tensor};
use std::collections::BTreeMap;
use std::path::PathBuf;

pub fn models_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

pub fn load(file: &str, dims: &[(&str, usize)]) -> Graph {
    let path = models_dir().join(file);
    let bytes = std::fs::read(&path).unwrap();
    let ext = gapc_onnx::DirExternalData {
        dir: path.parent().unwrap().to_path_buf(),
    };
    let mut g = gapc_onnx::import(&bytes, &ext).unwrap().graph;
    let opts = gapc_passes::CanonOptions {
        dims: dims
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect::<BTreeMap<_, _>>(),
        ..Default::default()
    };
    gapc_passes::canonicalize(&mut g, &opts, &mut |_, _| {}).unwrap();
    g
}

/// Samples of an npz (leading axis = sample), fitted to the graph's inputs.
pub fn samples(g: &Graph, file: &str) -> Vec<Vec<(String, Tensor)>> {
    let bytes = std::fs::read(models_dir().join(file)).unwrap();
    let arrays = gapc_tensorio::read_npz(&bytes).unwrap();
    let n = arrays.first().map(|(_, t)| t.dims()[0]).unwrap_or(0);
    (0..n)
        .map(|i| {
            arrays
                .iter()
                .filter_map(|(name, t)| {
                    let input = g.inputs.iter().find(|&&v| g.value(v).name == *name)?;
                    let s = t.sample(i).unwrap();
                    let rank = g.value(*input).ty.shape.rank().unwrap();
                    let s = if rank == s.rank() + 1 {
                        let mut d = vec![1];
                        d.extend_from_slice(s.dims());
                        s.reshaped(d).unwrap()
                    } else {
                        s
                    };
                    Some((name.clone(), s))
                })
                .collect()
        })
        .collect()
}

pub fn quantize_and_report(
    g: &Graph,
    calib: &[Vec<(String, Tensor)>],
    test: &[Vec<(String, Tensor)>],
    opts: &gapc_quant::QuantOptions,
) -> (gapc_quant::QuantizedGraph, gapc_quant::QuantReport) {
    let cal = gapc_quant::calibrate(g, calib, &mut |_, _| {}).unwrap();
    let a = gapc_quant::policy::assign(g, &opts.overrides).unwrap();
    let qg = gapc_quant::quantize(g, &cal, &a, opts).unwrap();
    let mut r = gapc_quant::evaluate(g, &qg, test, &mut |_, _| {}).unwrap();
    r.observer = opts.observer.to_string();
    r.calib_samples = calib.len();
    (qg, r)
}

/// The imported graph, before canonicalization (symbolic dims kept).
pub fn import(file: &str) -> Graph {
    let path = models_dir().join(file);
    let bytes = std::fs::read(&path).unwrap();
    let ext = gapc_onnx::DirExternalData {
        dir: path.parent().unwrap().to_path_buf(),
    };
    gapc_onnx::import(&bytes, &ext).unwrap().graph
}
