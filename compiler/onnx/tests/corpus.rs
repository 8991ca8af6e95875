//! Imports every committed model: the per-op cases, the third-party exports
//! and the TinyDEVO family must import (the one-node ai.gapc graphs must fail
//! with the custom-op message), every malformed file must be rejected with an
//! error, never a panic.

use gapc_onnx::{import, DirExternalData, ImportError};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn onnx_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return out;
    };
    let mut entries: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            out.extend(onnx_files(&p));
        } else if p.extension().is_some_and(|e| e == "onnx") {
            out.push(p);
        }
    }
    out
}

fn import_file(p: &Path) -> Result<gapc_onnx::Imported, ImportError> {
    let bytes = std::fs::read(p).unwrap();
    let dir = p.parent().unwrap().to_path_buf();
    import(&bytes, &DirExternalData::new(dir))
}

#[test]
fn every_op_case_and_thirdparty_model_imports() {
    let mut files = onnx_files(&repo().join("models/ops/cases"));
    let n_ops = files.len();
    files.extend(onnx_files(&repo().join("models/thirdparty")));
    assert!(
        n_ops >= 100,
        "expected the models/ops corpus, found {n_ops}"
    );
    let mut failures = Vec::new();
    // Cases whose op form gapc does not import (yet), with the message.
    let expected_failures = [("conv1d", "gapc supports only 2-D")];
    for p in &files {
        let case = p
            .parent()
            .unwrap()
            .file_name()
            .unwrap()
            .to_string_lossy()
            .to_string();
        if let Some((_, msg)) = expected_failures.iter().find(|(c, _)| *c == case) {
            let err = import_file(p)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(
                err.contains(msg),
                "{case}: expected an error containing '{msg}', got '{err}'"
            );
            continue;
        }
        match import_file(p) {
            Ok(imp) => {
                assert!(!imp.graph.outputs.is_empty());
                gapc_ir::verify(&imp.graph).unwrap();
            }
            Err(e) => failures.push(format!("{}: {e}", p.display())),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} failed:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
}

#[test]
fn tinydevo_models_import_including_the_custom_ops() {
    let files = onnx_files(&repo().join("models/onnx"));
    let mut failures = Vec::new();
    for p in &files {
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if let Err(e) = import_file(p) {
            failures.push(format!("{name}: {e}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_malformed_file_is_rejected_with_an_error() {
    let files = onnx_files(&repo().join("tests/corpus/malformed"));
    assert!(
        files.len() >= 20,
        "expected the malformed corpus, found {}",
        files.len()
    );
    let mut accepted = Vec::new();
    for p in &files {
        match import_file(p) {
            Ok(_) => accepted.push(p.display().to_string()),
            Err(e) => {
                let msg = e.to_string();
                assert!(!msg.contains("internal error"), "{}: {msg}", p.display());
                println!("{}: {msg}", p.file_name().unwrap().to_string_lossy());
            }
        }
    }
    assert!(
        accepted.is_empty(),
        "accepted malformed files: {accepted:?}"
    );
}
