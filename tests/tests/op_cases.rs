//! Every per-op case and every third-party export: gapc (import →
//! canonicalize → f32 interpreter) against onnxruntime's goldens, in both
//! layouts.

use gapc_ir::Layout;
use gapc_tests::{case_inputs, compare, read_cases, read_npy, run_model};

/// Cases gapc rejects on purpose, with the message that must say why.
const EXPECTED_UNSUPPORTED: &[(&str, &str)] = &[("conv1d", "supports only 2-D")];

/// Runs every case of a manifest; collects all failures before failing so one
/// run shows everything that is wrong.
fn check_manifest(manifest: &str, atol: f64, rtol: f64, layouts: &[Layout]) {
    let (dir, cases) = read_cases(manifest).unwrap();
    assert!(!cases.is_empty(), "{manifest} lists no cases");
    let mut failures = Vec::new();
    let mut checked = 0;
    for case in &cases {
        let inputs = match case_inputs(&dir, case) {
            Ok(i) => i,
            Err(e) => {
                failures.push(format!("{}: inputs: {e:#}", case.case));
                continue;
            }
        };
        for &layout in layouts {
            let result = run_model(&dir.join(&case.model), &case.dims, &inputs, layout);
            if let Some((_, why)) = EXPECTED_UNSUPPORTED.iter().find(|(c, _)| *c == case.case) {
                match result {
                    Err(e) if format!("{e:#}").contains(why) => {}
                    Err(e) => failures.push(format!("{}: expected '{why}', got: {e:#}", case.case)),
                    Ok(_) => failures.push(format!(
                        "{}: now supported; update EXPECTED_UNSUPPORTED",
                        case.case
                    )),
                }
                continue;
            }
            let outs = match result {
                Ok(o) => o,
                Err(e) => {
                    failures.push(format!("{} ({layout}): {e:#}", case.case));
                    continue;
                }
            };
            for (name, file) in &case.outputs {
                let want = read_npy(&dir.join(file)).unwrap();
                let Some(got) = outs.get(name) else {
                    failures.push(format!("{} ({layout}): no output '{name}'", case.case));
                    continue;
                };
                match compare(got, &want, atol, rtol) {
                    Ok(d) if d.worst_ratio <= 1.0 => checked += 1,
                    Ok(d) => failures.push(format!(
                        "{} ({layout}) output '{name}': max abs err {:.3e}, max |ref| {:.3e}",
                        case.case, d.max_abs, d.max_ref
                    )),
                    Err(e) => {
                        failures.push(format!("{} ({layout}) output '{name}': {e:#}", case.case))
                    }
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed ({checked} outputs matched):\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

#[test]
fn every_op_case_matches_onnxruntime() {
    check_manifest(
        "models/ops/manifest.json",
        1e-5,
        1e-4,
        &[Layout::Nchw, Layout::Nhwc],
    );
}

#[test]
fn third_party_exports_match_onnxruntime() {
    // Whole networks: accumulated float error, so an absolute floor relative
    // to the output magnitude (the outputs are logits of order 1).
    check_manifest(
        "models/thirdparty/manifest.json",
        1e-4,
        1e-4,
        &[Layout::Nchw, Layout::Nhwc],
    );
}
