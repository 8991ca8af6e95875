//! The committed TinyDEVO-family models: `gapc run` equals onnxruntime, and
//! `gapc inspect` MAC totals equal the accounting script's.

use gapc_ir::Layout;
use gapc_tests::{compare, npz_sample, read_models, read_npy, run_model};
use std::collections::BTreeMap;

/// Neural-network graphs (MAC accounting applies to these).
fn is_network(kind: &str) -> bool {
    kind == "patchifier" || kind == "update"
}

/// Every graph kind `gapc run` must handle: the networks and the ai.gapc
/// correlation / bundle-adjustment graphs (goldens from the NumPy reference).
fn is_runnable(kind: &str) -> bool {
    is_network(kind) || kind == "corr" || kind == "ba"
}

#[test]
fn committed_models_match_onnxruntime_goldens() {
    let (dir, models) = read_models().unwrap();
    let mut failures = Vec::new();
    let mut report = Vec::new();
    let mut ran = 0;
    for (name, m) in models.iter().filter(|(_, m)| is_runnable(&m.kind)) {
        let Some(test) = &m.test else {
            failures.push(format!("{name}: no test inputs in the manifest"));
            continue;
        };
        let inputs = npz_sample(&dir.join(test), 0).unwrap();
        let dims = m.data_dims.get("test").cloned().unwrap_or_default();
        let outs = match run_model(&dir.join(&m.file), &dims, &inputs, Layout::Nhwc) {
            Ok(o) => o,
            Err(e) => {
                failures.push(format!("{name}: {e:#}"));
                continue;
            }
        };
        ran += 1;
        for (out, file) in &m.golden {
            let want = read_npy(&dir.join(file)).unwrap();
            let Some(got) = outs.get(out) else {
                failures.push(format!("{name}: no output '{out}'"));
                continue;
            };
            match compare(got, &want, 0.0, 1.0) {
                Ok(d) => {
                    report.push(format!("{name}.{out}: max rel err {:.2e}", d.relative()));
                    if d.relative() > 1e-4 {
                        failures.push(format!(
                            "{name}.{out}: max relative error {:.3e} > 1e-4",
                            d.relative()
                        ));
                    }
                }
                Err(e) => failures.push(format!("{name}.{out}: {e:#}")),
            }
        }
    }
    println!("{}", report.join("\n"));
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(ran >= 23, "only {ran} models ran");
}

#[test]
fn inspect_totals_match_the_accounting_script() {
    let (dir, models) = read_models().unwrap();
    let text = std::fs::read_to_string(dir.join("accounting.json")).unwrap();
    let accounting: BTreeMap<String, BTreeMap<String, u64>> = serde_json::from_str(&text).unwrap();
    let mut failures = Vec::new();
    let mut checked = 0;
    for (name, m) in models.iter().filter(|(_, m)| is_network(&m.kind)) {
        // The graph at its configured dims, and at the test data's dims.
        let mut variants = vec![(name.clone(), m.dims.clone())];
        if let Some(d) = m.data_dims.get("test") {
            variants.push((format!("{name}@test"), d.clone()));
        }
        for (key, dims) in variants {
            let Some(expected) = accounting.get(&key).and_then(|a| a.get("total")) else {
                continue;
            };
            let loaded = gapc_cli::load::load_model(&dir.join(&m.file)).unwrap();
            let mut g = loaded.graph;
            let used = gapc_cli::load::used_dim_names(&g);
            let dims = dims.into_iter().filter(|(k, _)| used.contains(k)).collect();
            let opts = gapc_cli::load::canon_options(dims, Layout::Nchw);
            gapc_cli::load::prepare(&mut g, &opts).unwrap();
            let report = gapc_cli::inspect::inspect(&g);
            checked += 1;
            if report.totals.macs != *expected {
                failures.push(format!(
                    "{key}: inspect counts {} MACs, accounting.json {expected}",
                    report.totals.macs
                ));
            }
        }
    }
    assert!(checked >= 10, "only {checked} graphs checked");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
