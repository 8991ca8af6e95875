//! The emitted Rust crate (`OUT/rust/`, `gapc_codegen::emit_rust`) end to
//! end: built on the host with cargo (offline; gapc-rt by path), run by its
//! generated host runner, and required to equal the quantized reference
//! interpreter bit for bit, with a job log equal to the Program's jobs.

use gapc_cli::{compile, load, quantize::QuantFlags, verify::tensor_bytes};
use gapc_ir::{Tensor, ValueId};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The reference's value of every Program output, in its storage type
/// (as `gapc compile --verify` computes it).
fn reference_outputs(
    p: &gapc_program::Program,
    qg: &gapc_quant::QuantizedGraph,
    inputs: &[(String, Tensor)],
) -> Vec<Tensor> {
    let want: Vec<ValueId> = p.outputs.iter().map(|o| o.value).collect();
    let mut got: BTreeMap<ValueId, Tensor> = BTreeMap::new();
    let g = &qg.graph;
    gapc_quant::run_reference(qg, inputs, &mut |n, outs| {
        for (o, t) in g.node(n).outputs.iter().zip(outs) {
            if want.contains(o) {
                got.insert(*o, t.clone());
            }
        }
    })
    .unwrap();
    want.iter()
        .map(|v| got.remove(v).expect("output computed by the reference"))
        .collect()
}

#[test]
fn tf2onnx_cnn_rust_crate_equals_the_reference() {
    let model = repo().join("models/thirdparty/tf2onnx_cnn/model.onnx");
    let mut g = load::load_model(&model).unwrap().graph;
    let opts = load::canon_options(load::metadata_dims(&g), gapc_ir::Layout::Nhwc);
    gapc_passes::canonicalize(&mut g, &opts, &mut |_, _| {}).unwrap();
    let flags = QuantFlags {
        calib: Some("random:2".into()),
        precision: vec![],
        policy: None,
        weight_bits: 8,
        observer: "minmax".into(),
    };
    let (qg, _, _) = gapc_cli::quantize::quantize_graph(&g, &flags).unwrap();
    let precs = compile::precisions_for_graph(&g, gapc_quant::precisions(&qg));
    let target = gapc_target::Target::builtin("gap9").unwrap();
    let popts = gapc_plan::PlanOptions {
        ne16_inexact: compile::ne16_inexact(&g, &qg),
        ..Default::default()
    };
    let planned = gapc_plan::plan_full(&g, &precs, &target, &popts).unwrap();
    let p = &planned.program;
    let eo = gapc_codegen::EmitOptions::new("net", gapc_codegen::WeightsMode::Binary);
    let rt = repo().join("runtime-rs").canonicalize().unwrap();
    let files =
        gapc_codegen::emit_rust(p, &planned.graph, Some(&qg), &eo, rt.to_str().unwrap()).unwrap();
    // Deterministic.
    let again =
        gapc_codegen::emit_rust(p, &planned.graph, Some(&qg), &eo, rt.to_str().unwrap()).unwrap();
    assert!(files == again, "two emissions differ");
    let lib = files
        .iter()
        .find(|(f, _)| f.as_os_str() == "src/lib.rs")
        .map(|(_, b)| String::from_utf8_lossy(b).into_owned())
        .unwrap();
    assert!(lib.contains("#![no_std]"));
    let stubs: Vec<&str> = lib
        .lines()
        .filter(|l| l.trim_start().starts_with("unsupported("))
        .collect();
    assert!(
        stubs.is_empty(),
        "jobs emitted as unsupported:\n{}",
        stubs.join("\n")
    );

    let dir = tempfile::tempdir().unwrap();
    for (f, b) in &files {
        let path = dir.path().join(f);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, b).unwrap();
    }
    let inputs = gapc_quant::random_samples(&g, 1).unwrap().remove(0);
    let mut args: Vec<PathBuf> = vec![dir.path().join("weights.bin"), dir.path().join("job.log")];
    for (i, io) in p.inputs.iter().enumerate() {
        let (_, t) = inputs.iter().find(|(n, _)| *n == io.name).unwrap();
        assert_eq!(t.dtype(), io.dtype, "input '{}'", io.name);
        let f = dir.path().join(format!("in{i}.bin"));
        std::fs::write(&f, tensor_bytes(t)).unwrap();
        args.push(f);
    }
    let outs: Vec<PathBuf> = (0..p.outputs.len())
        .map(|i| dir.path().join(format!("out{i}.bin")))
        .collect();
    args.extend(outs.iter().cloned());
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let r = Command::new(cargo)
        .current_dir(dir.path())
        .env("CARGO_TARGET_DIR", "/work/target-rustemit-inner")
        .args([
            "run",
            "--offline",
            "--release",
            "--quiet",
            "--example",
            "host",
            "--",
        ])
        .args(&args)
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "the emitted crate failed to build or run:\n{}\n{}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(!stderr.contains("warning"), "warnings:\n{stderr}");

    // The job log is the Program's job sequence.
    let log = std::fs::read_to_string(dir.path().join("job.log")).unwrap();
    let (want_jobs, _) = gapc_codegen::joblog::expected(p, p.jobs.len());
    let got_jobs: Vec<&str> = log.lines().collect();
    assert_eq!(got_jobs.len(), want_jobs.len(), "jobs logged");
    for (w, g) in want_jobs.iter().zip(&got_jobs) {
        assert_eq!(w, g);
    }

    let expected = reference_outputs(p, &qg, &inputs);
    let mut compared = 0;
    for ((io, want), f) in p.outputs.iter().zip(&expected).zip(&outs) {
        assert_eq!(want.dtype(), io.dtype, "output '{}'", io.name);
        let want = tensor_bytes(want);
        let got = std::fs::read(f).unwrap();
        assert_eq!(got.len(), want.len(), "output '{}' size", io.name);
        let diff = got.iter().zip(&want).filter(|(a, b)| a != b).count();
        assert_eq!(diff, 0, "output '{}': {diff} bytes differ", io.name);
        compared += want.len();
    }
    assert!(compared > 0);
    eprintln!(
        "rust crate: {} jobs, {} outputs, {compared} bytes equal to the reference",
        p.jobs.len(),
        p.outputs.len()
    );
}
