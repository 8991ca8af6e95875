//! The Rust emitter's output without building it (the build-and-run check
//! against the quantized reference is compiler/cli/tests/rust_emit.rs):
//! file set, one logged statement per job in order, stubs equal to the C
//! emitter's, determinism, escaping of the runtime path, template override.

mod common;
use common::{file, plan_model, repo};

use gapc_codegen::{emit_c, emit_rust, CodegenError, EmitOptions, UnknownWeights, WeightsMode};
use std::path::{Path, PathBuf};

fn schedule_only(net: &str) -> EmitOptions {
    EmitOptions {
        unknown_weights: UnknownWeights::Zero,
        ..EmitOptions::new(net, WeightsMode::Binary)
    }
}

const CNN: &str = "models/thirdparty/tf2onnx_cnn/model.onnx";

#[test]
fn one_logged_statement_per_job_and_the_c_stubs() {
    let (g, p) = plan_model(CNN, &[("unk__617", 1)]);
    let files = emit_rust(&p, &g, None, &schedule_only("cnn"), "/rt").unwrap();
    let names: Vec<&Path> = files.iter().map(|(f, _)| f.as_path()).collect();
    assert_eq!(
        names,
        [
            "Cargo.toml",
            "src/lib.rs",
            "examples/host.rs",
            "weights.bin"
        ]
        .map(Path::new)
    );
    let lib = file(&files, "src/lib.rs");
    assert!(lib.contains("#![no_std]") && lib.contains("#![forbid(unsafe_code)]"));
    let logged: Vec<String> = lib
        .lines()
        .filter_map(|l| l.trim().strip_prefix("log("))
        .map(|l| l.trim_end_matches(");").replace(", ", " "))
        .collect();
    let (want, _) = gapc_codegen::joblog::expected(&p, p.jobs.len());
    let want: Vec<String> = want
        .iter()
        .map(|l| {
            let (n, kind) = l.trim_start_matches("job ").split_once(' ').unwrap();
            format!("{n} \"{kind}\"")
        })
        .collect();
    assert_eq!(logged, want);
    // Schedule-only: the Convert before the softmax needs the quantizer's
    // scale, so it is a stub in both emitters.
    let stubs = |code: &str, prefix: &str| -> Vec<String> {
        code.lines()
            .filter_map(|l| l.trim().strip_prefix(prefix))
            .filter_map(|l| l.split_once('(').map(|x| x.1))
            .map(|l| l.chars().take_while(char::is_ascii_digit).collect())
            .collect()
    };
    let c = emit_c(&p, &g, None, &schedule_only("cnn")).unwrap();
    let rust_stubs = stubs(lib, "unsupported");
    assert!(!rust_stubs.is_empty());
    assert_eq!(rust_stubs, stubs(file(&c, "network.c"), "gapc_missing_"));
    assert!(lib.contains("\"Convert\""), "the stub names its kernel");
    assert!(lib.contains(&format!(
        "pub const WEIGHTS_BYTES: usize = {};",
        file_bytes(&files, "weights.bin")
    )));
}

fn file_bytes(files: &[(PathBuf, Vec<u8>)], name: &str) -> usize {
    files
        .iter()
        .find(|(p, _)| p == Path::new(name))
        .map(|(_, b)| b.len())
        .unwrap()
}

#[test]
fn emit_is_deterministic_and_escapes_the_runtime_path() {
    let (g, p) = plan_model(CNN, &[("unk__617", 1)]);
    let rt = r#"/a "b"\c"#;
    let a = emit_rust(&p, &g, None, &schedule_only("cnn"), rt).unwrap();
    let (g2, p2) = plan_model(CNN, &[("unk__617", 1)]);
    let b = emit_rust(&p2, &g2, None, &schedule_only("cnn"), rt).unwrap();
    assert!(a == b, "two emissions differ");
    let toml = file(&a, "Cargo.toml");
    assert!(
        toml.contains(r#"gapc-rt = { path = "/a \"b\"\\c" }"#),
        "{toml}"
    );
    assert!(toml.contains("name = \"cnn\""));
    // Binary weights: the blob is not compiled in by default.
    assert!(toml.contains("default = []"), "{toml}");
    let carrays = EmitOptions {
        unknown_weights: UnknownWeights::Zero,
        ..EmitOptions::new("cnn", WeightsMode::CArrays)
    };
    let c = emit_rust(&p, &g, None, &carrays, rt).unwrap();
    assert!(file(&c, "Cargo.toml").contains("default = [\"weights\"]"));
}

#[test]
fn bad_net_names_and_template_overrides() {
    let (g, p) = plan_model("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]);
    let bad = emit_rust(&p, &g, None, &schedule_only("1net"), "/rt").unwrap_err();
    assert!(matches!(bad, CodegenError::BadNetName(_)));
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("rust")).unwrap();
    std::fs::write(
        dir.path().join("rust/host.rs.tera"),
        "// custom host for {{ net }}\n",
    )
    .unwrap();
    let opts = EmitOptions {
        template_dir: Some(dir.path().to_path_buf()),
        ..schedule_only("conv")
    };
    let files = emit_rust(&p, &g, None, &opts, "/rt").unwrap();
    assert_eq!(
        file(&files, "examples/host.rs"),
        "// custom host for conv\n"
    );
    assert!(file(&files, "src/lib.rs").contains("pub fn run("));
}

/// Schedule-only (no quantizer): the Convert job is a stub; the built crate
/// runs every job before it, then stops with an error naming the job.
#[test]
fn a_stub_stops_the_run_naming_its_job() {
    let (g, p) = plan_model(CNN, &[("unk__617", 1)]);
    let rt = repo().join("runtime-rs").canonicalize().unwrap();
    let files = emit_rust(&p, &g, None, &schedule_only("cnn"), rt.to_str().unwrap()).unwrap();
    let lib = file(&files, "src/lib.rs");
    let stub: usize = lib
        .lines()
        .find_map(|l| l.trim().strip_prefix("unsupported("))
        .and_then(|l| l.split(',').next())
        .and_then(|n| n.parse().ok())
        .expect("a stub");
    let dir = tempfile::tempdir().unwrap();
    gapc_codegen::host::write_files(dir.path(), &files).unwrap();
    let mut args = vec![dir.path().join("weights.bin"), dir.path().join("job.log")];
    for (i, io) in p.inputs.iter().enumerate() {
        let bytes = io.shape.iter().product::<u64>() as usize * io.dtype.size_bytes();
        let f = dir.path().join(format!("in{i}.bin"));
        std::fs::write(&f, vec![0u8; bytes]).unwrap();
        args.push(f);
    }
    for i in 0..p.outputs.len() {
        args.push(dir.path().join(format!("out{i}.bin")));
    }
    let target = std::env::var("GAPC_RUST_EMIT_TARGET")
        .unwrap_or_else(|_| "/work/target-rustemit-inner".into());
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let r = std::process::Command::new(cargo)
        .current_dir(dir.path())
        .env(
            "CARGO_TARGET_DIR",
            Path::new(&target).join("codegen-schedule-only"),
        )
        .args(["run", "--offline", "--release", "--quiet"])
        .args(["--example", "host", "--"])
        .args(&args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "ran past the stub");
    assert!(
        stderr.contains(&format!("job {stub}: Convert is not supported")),
        "{stderr}"
    );
    assert!(!stderr.contains("warning"), "{stderr}");
    let log = std::fs::read_to_string(dir.path().join("job.log")).unwrap();
    let (want, _) = gapc_codegen::joblog::expected(&p, stub + 1);
    assert_eq!(log.lines().collect::<Vec<_>>(), want);
    assert!(
        stub > 40,
        "conv, pool, NE16, FC jobs ran first (stub at j{stub})"
    );
}
