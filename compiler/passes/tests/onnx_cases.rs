//! Canonicalizes every per-op ONNX case of models/ops and checks that the
//! interpreter computes the same outputs before and after (within 1e-5
//! relative), on the case's own inputs.

use gapc_ir::{Graph, Layout, Op, Tensor};
use gapc_passes::{canonicalize, CanonOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn ops_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/ops")
}

fn read_npy(path: &Path) -> Tensor {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    gapc_tensorio::read_npy(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn close(a: &Tensor, b: &Tensor) -> Result<(), String> {
    if a.dims() != b.dims() || a.dtype() != b.dtype() {
        return Err(format!(
            "{}{:?} vs {}{:?}",
            a.dtype(),
            a.dims(),
            b.dtype(),
            b.dims()
        ));
    }
    let (x, y) = (a.data().to_f64_vec(), b.data().to_f64_vec());
    let scale = x.iter().fold(1e-6f64, |m, v| m.max(v.abs()));
    for (i, (p, q)) in x.iter().zip(&y).enumerate() {
        let both_nan = p.is_nan() && q.is_nan();
        if !both_nan && (p - q).abs() > 1e-5 * scale.max(p.abs()) {
            return Err(format!("element {i}: {p} vs {q}"));
        }
    }
    Ok(())
}

struct Case {
    name: String,
    model: PathBuf,
    dims: BTreeMap<String, usize>,
    inputs: Vec<(String, PathBuf)>,
}

fn cases() -> Vec<Case> {
    let text = std::fs::read_to_string(ops_dir().join("manifest.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    m.as_array()
        .unwrap()
        .iter()
        .map(|c| Case {
            name: c["case"].as_str().unwrap().to_string(),
            model: ops_dir().join(c["model"].as_str().unwrap()),
            dims: c["dims"]
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, v)| (k.clone(), v.as_u64().unwrap() as usize))
                .collect(),
            inputs: c["inputs"]
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, v)| (k.clone(), ops_dir().join(v.as_str().unwrap())))
                .collect(),
        })
        .collect()
}

fn count(g: &Graph, pred: impl Fn(&Op) -> bool) -> usize {
    g.order().iter().filter(|&&n| pred(&g.node(n).op)).count()
}

#[test]
fn every_case_computes_the_same_after_canonicalization() {
    let mut checked = 0;
    let mut failures = Vec::new();
    let mut not_ours = Vec::new();
    for case in cases() {
        let bytes = std::fs::read(&case.model).unwrap();
        let dir = case.model.parent().unwrap().to_path_buf();
        let imported = match gapc_onnx::import(&bytes, &gapc_onnx::DirExternalData::new(dir)) {
            Ok(i) => i,
            Err(e) => {
                not_ours.push(format!("{}: import: {e}", case.name));
                continue;
            }
        };
        let inputs: Vec<(String, Tensor)> = case
            .inputs
            .iter()
            .map(|(n, p)| (n.clone(), read_npy(p)))
            .collect();
        let before = match gapc_interp::run(&imported.graph, &inputs) {
            Ok(o) => o,
            Err(e) => {
                not_ours.push(format!(
                    "{}: interpreter on the imported graph: {e}",
                    case.name
                ));
                continue;
            }
        };
        let mut g = imported.graph.clone();
        let opts = CanonOptions {
            dims: case.dims.clone(),
            layout: Layout::Nhwc,
            verify: true,
        };
        if let Err(e) = canonicalize(&mut g, &opts, &mut |_, _| {}) {
            failures.push(format!("{}: canonicalize: {e}", case.name));
            continue;
        }
        // The invariant: everything a live node touches is static.
        for &n in g.order() {
            let node = g.node(n);
            for v in node.inputs.iter().flatten().chain(&node.outputs) {
                if !g.value(*v).ty.shape.is_static() {
                    failures.push(format!(
                        "{}: {v} is not static after canonicalize",
                        case.name
                    ));
                }
            }
        }
        let nchw = count(&g, |op| match op {
            Op::Conv(c) => c.layout == Layout::Nchw,
            Op::MaxPool(p) | Op::AveragePool(p) => p.layout == Layout::Nchw,
            Op::GlobalAveragePool { layout }
            | Op::BatchNorm { layout, .. }
            | Op::InstanceNorm { layout, .. } => *layout == Layout::Nchw,
            _ => false,
        });
        // 2-D BatchNorm inputs are not spatial and may stay.
        if nchw != 0 && case.name != "batchnorm_2d_input" {
            failures.push(format!("{}: {nchw} spatial ops left in NCHW", case.name));
        }
        if case.name == "shape_subgraph_fold" {
            let left = count(&g, |op| {
                matches!(op, Op::Shape { .. } | Op::Gather { .. } | Op::Concat { .. })
            });
            if left != 0 {
                failures.push(format!(
                    "{}: {left} shape-subgraph nodes left\n{}",
                    case.name,
                    gapc_ir::print_graph(&g)
                ));
            }
        }
        match gapc_interp::run(&g, &inputs) {
            Err(e) => failures.push(format!(
                "{}: interpreter after: {e}\n{}",
                case.name,
                gapc_ir::print_graph(&g)
            )),
            Ok(after) => {
                for ((nb, tb), (na, ta)) in before.iter().zip(&after) {
                    if nb != na {
                        failures.push(format!("{}: output '{nb}' became '{na}'", case.name));
                    } else if let Err(e) = close(tb, ta) {
                        failures.push(format!("{}: output '{nb}': {e}", case.name));
                    }
                }
                if before.len() != after.len() {
                    failures.push(format!("{}: output count changed", case.name));
                }
            }
        }
        checked += 1;
    }
    eprintln!(
        "checked {checked} cases; not checked (importer/interpreter): {}",
        not_ours.len()
    );
    for s in &not_ours {
        eprintln!("  {s}");
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
    // Most cases must actually have been exercised, not skipped.
    assert!(checked >= 150, "only {checked} cases checked");
}
