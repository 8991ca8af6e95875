//! Every case of models/ops (ONNX model + onnxruntime goldens): import it,
//! run it with the interpreter, compare. Floats: max|a−b| / max(max|b|, tiny)
//! ≤ 1e-4 per output; ints and bools exactly.

use gapc_ir::{Data, Tensor};
use std::path::{Path, PathBuf};

fn ops_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/ops")
}

fn load_npy(path: &Path) -> Result<Tensor, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    gapc_tensorio::read_npy(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

fn compare(name: &str, got: &Tensor, want: &Tensor) -> Result<(), String> {
    if got.dims() != want.dims() {
        return Err(format!(
            "output '{name}': shape {:?}, want {:?}",
            got.dims(),
            want.dims()
        ));
    }
    if got.dtype() != want.dtype() {
        return Err(format!(
            "output '{name}': type {}, want {}",
            got.dtype(),
            want.dtype()
        ));
    }
    if want.dtype().is_float() {
        let (g, w) = (got.data().to_f64_vec(), want.data().to_f64_vec());
        let scale = w.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
        let mut err = 0.0f64;
        for (a, b) in g.iter().zip(&w) {
            if a.is_nan() != b.is_nan() {
                return Err(format!("output '{name}': NaN mismatch ({a} vs {b})"));
            }
            if a.is_finite() && b.is_finite() {
                err = err.max((a - b).abs());
            } else if a != b && !a.is_nan() {
                return Err(format!("output '{name}': {a} vs {b}"));
            }
        }
        if err / scale > 1e-4 {
            return Err(format!(
                "output '{name}': max |a-b| = {err:e}, relative {:e}",
                err / scale
            ));
        }
        Ok(())
    } else if got.data() != want.data() {
        let show = |d: &Data| format!("{:?}", d).chars().take(200).collect::<String>();
        Err(format!(
            "output '{name}': {} vs want {}",
            show(got.data()),
            show(want.data())
        ))
    } else {
        Ok(())
    }
}

/// Cases gapc-onnx rejects on purpose (not interpreter failures). Listed so a
/// change on either side shows up here: importing one of these must fail,
/// importing anything else must succeed.
const IMPORT_REJECTS: &[&str] = &[
    // the IR's Conv is 2-D; 1-D kernel_shape is refused at import
    "conv1d",
];

enum Outcome {
    Pass,
    ImportRejected(String),
}

fn run_case(dir: &Path, case: &serde_json::Value) -> Result<Outcome, String> {
    let field = |k: &str| {
        case.get(k)
            .and_then(|v| v.as_str())
            .ok_or(format!("manifest entry lacks '{k}'"))
    };
    let model_path = dir.join(field("model")?);
    let bytes = std::fs::read(&model_path).map_err(|e| format!("{}: {e}", model_path.display()))?;
    let ext = gapc_onnx::DirExternalData::new(model_path.parent().unwrap_or(dir));
    let imported = match gapc_onnx::import(&bytes, &ext) {
        Ok(i) => i,
        Err(e) => return Ok(Outcome::ImportRejected(e.to_string())),
    };
    let mut inputs = Vec::new();
    for (name, p) in case
        .get("inputs")
        .and_then(|v| v.as_object())
        .into_iter()
        .flatten()
    {
        inputs.push((
            name.clone(),
            load_npy(&dir.join(p.as_str().unwrap_or_default()))?,
        ));
    }
    let outs = gapc_interp::run(&imported.graph, &inputs).map_err(|e| format!("run: {e}"))?;
    let want = case
        .get("outputs")
        .and_then(|v| v.as_object())
        .ok_or("manifest entry lacks outputs")?;
    for (name, p) in want {
        let w = load_npy(&dir.join(p.as_str().unwrap_or_default()))?;
        let Some((_, g)) = outs.iter().find(|(n, _)| n == name) else {
            return Err(format!("no output named '{name}'"));
        };
        compare(name, g, &w)?;
    }
    Ok(Outcome::Pass)
}

#[test]
fn every_op_case_matches_onnxruntime() {
    let dir = ops_dir();
    let manifest =
        std::fs::read_to_string(dir.join("manifest.json")).expect("models/ops/manifest.json");
    let cases: Vec<serde_json::Value> = serde_json::from_str(&manifest).expect("manifest is JSON");
    assert!(!cases.is_empty());
    let mut failures = Vec::new();
    let mut passed = 0;
    for case in &cases {
        let name = case.get("case").and_then(|v| v.as_str()).unwrap_or("?");
        let expect_reject = IMPORT_REJECTS.contains(&name);
        match run_case(&dir, case) {
            Ok(Outcome::Pass) if !expect_reject => passed += 1,
            Ok(Outcome::Pass) => {
                failures.push(format!("{name}: imports now; drop it from IMPORT_REJECTS"))
            }
            Ok(Outcome::ImportRejected(_)) if expect_reject => {}
            Ok(Outcome::ImportRejected(e)) => failures.push(format!("{name}: import: {e}")),
            Err(e) => failures.push(format!("{name}: {e}")),
        }
    }
    println!(
        "{passed} of {} cases match onnxruntime ({} rejected by the importer as expected)",
        cases.len(),
        IMPORT_REJECTS.len()
    );
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
