//! The `gapc` binary as a user runs it: exit codes, messages, files written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn gapc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gapc"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("run gapc")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const CONV: &str = "models/ops/cases/conv_3x3_pad1_bias/model.onnx";

#[test]
fn inspect_json_has_the_documented_shape() {
    let o = gapc(&["inspect", CONV, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let nodes = v["nodes"].as_array().unwrap();
    assert!(!nodes.is_empty());
    for key in ["name", "op", "output_shapes", "params", "macs"] {
        assert!(nodes[0].get(key).is_some(), "node lacks '{key}'");
    }
    for key in ["params", "macs", "activation_bytes_peak"] {
        assert!(v["totals"][key].as_u64().is_some(), "totals lack '{key}'");
    }
    assert!(v["totals"]["macs"].as_u64().unwrap() > 0);
}

#[test]
fn run_writes_one_npy_per_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let case = repo().join("models/ops/cases/conv_3x3_pad1_bias");
    let input = std::fs::read_dir(&case)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .find(|f| f.starts_with("in."))
        .unwrap();
    let name = input.trim_start_matches("in.").trim_end_matches(".npy");
    let arg = format!("{name}={}", case.join(&input).display());
    let o = gapc(&["run", CONV, "--input", &arg, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let written: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
    assert_eq!(written.len(), 1);
}

#[test]
fn errors_exit_1_name_the_problem_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // Missing input.
    let o = gapc(&["run", CONV, "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("missing --input"), "{}", stderr(&o));
    assert!(!out.exists(), "a failed run left {}", out.display());

    // Malformed model.
    let o = gapc(&[
        "inspect",
        "tests/corpus/malformed/truncated_in_first_node.onnx",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).starts_with("error: "), "{}", stderr(&o));

    // Bad --dim syntax.
    let o = gapc(&["inspect", CONV, "--dim", "edges"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("NAME=VALUE"), "{}", stderr(&o));
}

#[test]
fn help_lists_the_commands() {
    let o = gapc(&["--help"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for cmd in ["inspect", "run"] {
        assert!(text.contains(cmd), "--help does not mention {cmd}");
    }
}
