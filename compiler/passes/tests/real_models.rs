//! Canonicalizes the committed real models (models/onnx, models/thirdparty)
//! and checks the invariants: the pipeline succeeds (or the importer rejects
//! the model first), every value a live node touches is static, and no
//! spatial op is left NCHW.

use gapc_ir::{Dim, Layout, Op};
use gapc_passes::{canonicalize, CanonOptions};
use std::path::{Path, PathBuf};

fn models() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
    let mut out = Vec::new();
    for dir in ["onnx", "thirdparty"] {
        let Ok(rd) = std::fs::read_dir(root.join(dir)) else {
            continue;
        };
        let mut entries: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
        entries.sort();
        for p in entries {
            if p.extension().is_some_and(|e| e == "onnx") {
                out.push(p);
            } else if p.join("model.onnx").is_file() {
                out.push(p.join("model.onnx"));
            }
        }
    }
    out
}

#[test]
fn real_models_canonicalize() {
    let mut failures = Vec::new();
    let mut checked = 0;
    for path in models() {
        let bytes = std::fs::read(&path).unwrap();
        let ext = gapc_onnx::DirExternalData::new(path.parent().unwrap());
        let Ok(imported) = gapc_onnx::import(&bytes, &ext) else {
            eprintln!("{}: not imported", path.display());
            continue;
        };
        let mut g = imported.graph;
        // Bind every symbolic non-batch input dim (edge counts, feature
        // map sizes) to a small value; the batch defaults to 1.
        let mut opts = CanonOptions {
            verify: true,
            ..CanonOptions::default()
        };
        for &v in &g.inputs {
            for d in g.value(v).ty.shape.dims().unwrap_or(&[]).iter().skip(1) {
                if let Dim::Named(n) = d {
                    let value = if n == "edges" { 24 } else { 16 };
                    opts.dims.insert(n.clone(), value);
                }
            }
        }
        match canonicalize(&mut g, &opts, &mut |_, _| {}) {
            Err(e) => failures.push(format!("{}: {e}", path.display())),
            Ok(_) => {
                checked += 1;
                for &n in g.order() {
                    let node = g.node(n);
                    let nchw = match &node.op {
                        Op::Conv(c) => c.layout == Layout::Nchw,
                        Op::MaxPool(p) | Op::AveragePool(p) => p.layout == Layout::Nchw,
                        _ => false,
                    };
                    if nchw {
                        failures.push(format!(
                            "{}: {} left NCHW",
                            path.display(),
                            g.describe_node(n)
                        ));
                    }
                    for v in node.inputs.iter().flatten().chain(&node.outputs) {
                        if !g.value(*v).ty.shape.is_static() {
                            failures.push(format!("{}: {v} not static", path.display()));
                        }
                    }
                }
                let ops: Vec<&str> = g.order().iter().map(|&n| g.node(n).op.name()).collect();
                let t = ops.iter().filter(|&&o| o == "Transpose").count();
                eprintln!("{}: {} nodes, {t} transposes", path.display(), ops.len());
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(checked >= 20, "only {checked} models canonicalized");
}
