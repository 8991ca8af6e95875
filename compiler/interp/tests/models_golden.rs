//! The committed networks of models/ (TinyDEVO/DEVO patchifiers and update
//! operators) on their test inputs, against onnxruntime goldens. Models with
//! gapc custom-domain ops (PatchCorr, BundleAdjust) are not in the IR's op
//! set yet and are skipped by construction (listed from the manifest).

use gapc_ir::Tensor;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// max|a−b| / max|b| allowed per output over a whole network (f32
/// accumulation order differs from onnxruntime's at every layer).
const TOLERANCE: f64 = 1e-4;

fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

fn rel_err(got: &Tensor, want: &Tensor) -> f64 {
    let (g, w) = (got.data().to_f64_vec(), want.data().to_f64_vec());
    let scale = w.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
    g.iter()
        .zip(&w)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / scale
}

#[test]
fn networks_match_onnxruntime() {
    let dir = models_dir();
    let manifest: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("manifest.json")).expect("manifest"),
    )
    .expect("json");
    let models = manifest["models"].as_object().expect("models");
    let mut failures = Vec::new();
    let mut checked = 0;
    for (name, m) in models {
        let custom = m["ops"]
            .as_object()
            .is_some_and(|o| o.keys().any(|k| k.contains('.')));
        if custom {
            continue;
        }
        let file = dir.join(m["file"].as_str().expect("file"));
        let bytes = std::fs::read(&file).expect("model file");
        let ext = gapc_onnx::DirExternalData::new(file.parent().expect("dir"));
        let graph = match gapc_onnx::import(&bytes, &ext) {
            Ok(i) => i.graph,
            Err(e) => {
                failures.push(format!("{name}: import: {e}"));
                continue;
            }
        };
        let npz = std::fs::read(dir.join(m["test"].as_str().expect("test"))).expect("test data");
        let data = gapc_tensorio::read_npz(&npz).expect("npz");
        let inputs: Vec<(String, Tensor)> = graph
            .inputs
            .iter()
            .filter_map(|&v| {
                let val = graph.value(v);
                let (k, t) = data.iter().find(|(k, _)| *k == val.name)?;
                // the npz's leading axis is the sample (README); the graph may lack it
                let t = if val.ty.shape.rank() == Some(t.rank().saturating_sub(1)) {
                    let first = Tensor::from_i64(vec![], vec![0]).expect("scalar");
                    let op = gapc_ir::Op::Gather { axis: 0 };
                    gapc_interp::eval_op(&op, &[Some(t), Some(&first)])
                        .expect("sample 0")
                        .remove(0)
                } else {
                    t.clone()
                };
                Some((k.clone(), t))
            })
            .collect();
        let t0 = Instant::now();
        let outs = match gapc_interp::run(&graph, &inputs) {
            Ok(o) => o,
            Err(e) => {
                failures.push(format!("{name}: run: {e}"));
                continue;
            }
        };
        let secs = t0.elapsed().as_secs_f64();
        let mut worst = 0.0f64;
        for (out, p) in m["golden"].as_object().expect("golden") {
            let want = gapc_tensorio::read_npy(
                &std::fs::read(dir.join(p.as_str().expect("path"))).expect("golden file"),
            )
            .expect("npy");
            match outs.iter().find(|(n, _)| n == out) {
                Some((_, got)) if got.dims() == want.dims() => {
                    let e = rel_err(got, &want);
                    worst = worst.max(e);
                    if e > TOLERANCE {
                        failures.push(format!("{name}: output '{out}' relative error {e:e}"));
                    }
                }
                Some((_, got)) => failures.push(format!(
                    "{name}: output '{out}' shape {:?}, want {:?}",
                    got.dims(),
                    want.dims()
                )),
                None => failures.push(format!("{name}: no output '{out}'")),
            }
        }
        checked += 1;
        println!("{name}: {secs:.2} s, worst relative error {worst:e}");
    }
    assert!(checked > 0);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
