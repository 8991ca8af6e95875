//! Helpers shared by the codegen integration tests: plan a committed model
//! the way `gapc compile` does (import, canonicalize to NHWC, default
//! precision policy, plan for gap9) and look into the emitted file set.

// Each test binary uses its own subset.
#![allow(dead_code)]

use gapc_ir::Graph;
use gapc_program::Program;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `rel` (repo-relative ONNX) imported, canonicalized with `dims` bound,
/// and planned for gap9 under the default precision policy.
pub fn plan_model(rel: &str, dims: &[(&str, usize)]) -> (Graph, Program) {
    let bytes = std::fs::read(repo().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"));
    let mut g = gapc_onnx::import(&bytes, &gapc_onnx::NoExternalData)
        .unwrap_or_else(|e| panic!("{rel}: {e}"))
        .graph;
    let dims: BTreeMap<String, usize> = dims.iter().map(|(k, v)| (k.to_string(), *v)).collect();
    gapc_passes::canonicalize(
        &mut g,
        &gapc_passes::CanonOptions {
            dims,
            layout: gapc_ir::Layout::Nhwc,
            verify: true,
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("{rel}: {e}"));
    let target = gapc_target::Target::builtin("gap9").unwrap();
    let prec = gapc_program::Precisions::default_policy_for(&g, &target);
    let p = gapc_plan::plan(&g, &prec, &target, &gapc_plan::PlanOptions::default())
        .unwrap_or_else(|e| panic!("{rel}: {e}"));
    (g, p)
}

/// The emitted file `name` as text; panics naming it when it is missing.
pub fn file<'a>(files: &'a [(PathBuf, Vec<u8>)], name: &str) -> &'a str {
    let (_, b) = files
        .iter()
        .find(|(p, _)| p == Path::new(name))
        .unwrap_or_else(|| panic!("{name} not emitted"));
    std::str::from_utf8(b).unwrap()
}

/// Fails (never skips) when the tool `name` is not on PATH; `hint` says how
/// to get it.
pub fn tool(name: &str, hint: &str) {
    let ok = Command::new(name)
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(ok, "this test needs `{name}` on PATH ({hint})");
}
