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

const PATCH: &str = "models/onnx/tinydevo_240x180_patchifier.onnx";
const OUTPUTS: [&str; 6] = [
    "report.json",
    "report.md",
    "trace.json",
    "memory_map.json",
    "program.txt",
    "compile.json",
];

#[test]
fn compile_writes_every_output_and_is_byte_identical_across_runs() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    let b = dir.path().join("b");
    for out in [&a, &b] {
        let o = gapc(&[
            "compile",
            PATCH,
            "--target",
            "gap9",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    for f in OUTPUTS {
        let x = std::fs::read(a.join(f)).unwrap();
        let y = std::fs::read(b.join(f)).unwrap();
        // compile.json records the output-independent invocation only.
        assert!(x == y, "{f} differs between two identical compiles");
    }
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("report.json")).unwrap()).unwrap();
    for key in [
        "target",
        "frequency_hz",
        "total_cycles",
        "latency_ms",
        "energy_mj",
    ] {
        assert!(r.get(key).is_some(), "report.json lacks '{key}'");
    }
    for level in ["L1", "L2", "L3"] {
        assert!(
            r["peak_bytes"][level].as_u64().unwrap() > 0,
            "no {level} peak"
        );
    }
    let layer = &r["layers"][0];
    for key in ["name", "op", "engine", "cycles", "macs", "l3_bytes"] {
        assert!(layer.get(key).is_some(), "layer lacks '{key}'");
    }
    let trace: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("trace.json")).unwrap()).unwrap();
    assert!(!trace["traceEvents"].as_array().unwrap().is_empty());
}

#[test]
fn a_missed_budget_exits_2_with_the_worst_layers() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let o = gapc(&[
        "compile",
        PATCH,
        "-o",
        out.to_str().unwrap(),
        "--max-latency-ms",
        "1",
        "--max-l2",
        "100k",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("budget missed: latency_ms"), "{e}");
    assert!(e.contains("budget missed: L2"), "{e}");
    assert!(e.contains("worst layers"), "{e}");
    // The outputs are still written, and simulate reproduces the verdict.
    assert!(out.join("report.json").exists());
    let o = gapc(&["simulate", out.to_str().unwrap(), "--max-latency-ms", "1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = gapc(&["simulate", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_model_that_does_not_fit_names_layer_level_and_shortfall() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let o = gapc(&[
        "compile",
        PATCH,
        "-o",
        out.to_str().unwrap(),
        "--l3-bytes",
        "1M",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("does not fit L3") && e.contains("short by"),
        "{e}"
    );
    assert!(!out.exists(), "a failed compile left {}", out.display());
}

#[test]
fn quantize_reports_sqnr_and_run_quantized_needs_calibration() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("q.json");
    let model = "models/thirdparty/tf2onnx_mlp/model.onnx";
    let o = gapc(&[
        "quantize",
        model,
        "--calib",
        "random:4",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("SQNR"), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert!(!r["outputs"].as_array().unwrap().is_empty());

    let case = repo().join("models/ops/cases/conv_3x3_pad1_bias");
    let arg = format!("x={}", case.join("in.x.npy").display());
    let out = dir.path().join("o");
    let o = gapc(&[
        "run",
        CONV,
        "--input",
        &arg,
        "--out",
        out.to_str().unwrap(),
        "--quantized",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--calib"), "{}", stderr(&o));
    let o = gapc(&[
        "run",
        CONV,
        "--input",
        &arg,
        "--out",
        out.to_str().unwrap(),
        "--quantized",
        "--calib",
        "random:3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn compile_with_calib_plans_the_quantizers_precisions() {
    let dir = tempfile::tempdir().unwrap();
    let int8 = dir.path().join("int8");
    let fp16 = dir.path().join("fp16");
    let calib = "models/data/evg_240x180/calib.npz";
    let o = gapc(&[
        "compile",
        PATCH,
        "-o",
        int8.to_str().unwrap(),
        "--calib",
        calib,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = gapc(&[
        "compile",
        PATCH,
        "-o",
        fp16.to_str().unwrap(),
        "--calib",
        calib,
        "--precision",
        "/fnet/*=fp16",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // (name, engine, placement reason, kernel) per layer of report.json.
    let layers = |d: &std::path::Path| -> Vec<(String, String, String, String)> {
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join("report.json")).unwrap()).unwrap();
        r["layers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| {
                let s = |k: &str| l[k].as_str().unwrap_or_default().to_string();
                (s("name"), s("engine"), s("placement_reason"), s("kernel"))
            })
            .collect()
    };
    let fnet_convs =
        |v: &[(String, String, String, String)]| -> Vec<(String, String, String, String)> {
            v.iter()
                .filter(|l| l.0.starts_with("/fnet/") && l.0.ends_with("/Conv"))
                .cloned()
                .collect()
        };
    let (a, b) = (fnet_convs(&layers(&int8)), fnet_convs(&layers(&fp16)));
    assert_eq!(a.len(), 10, "{a:?}");
    assert_eq!(b.len(), 10, "{b:?}");
    // The planner runs what the quantizer decided: int8 fnet convs (int8
    // kernels), and fp16 ones under the override, which NE16 cannot take.
    for l in &a {
        // No conv is NE16-exact with 16-bit scales (docs/codegen.md); the
        // reason says so instead of silently choosing the cluster.
        assert!(
            l.1.contains("ne16") || l.2.contains("NE16 keeps 32 bits"),
            "{l:?}"
        );
        assert!(l.3.contains("Int8") || l.3.starts_with("Ne16"), "{l:?}");
    }
    for l in &b {
        assert!(
            !l.1.contains("ne16") && l.2.contains("fp16: NE16 is int8 only"),
            "{l:?}"
        );
        assert!(l.3.contains("F16"), "{l:?}");
    }
    // Without --calib, compile calibrates on seeded random samples and says so.
    let o = gapc(&[
        "compile",
        PATCH,
        "-o",
        int8.to_str().unwrap(),
        "--precision",
        "/fnet/*=fp16",
        "--emit",
        "none",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no --calib: calibrating on random:4"),
        "{}",
        stderr(&o)
    );
}
