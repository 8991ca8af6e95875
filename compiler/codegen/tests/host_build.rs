//! Emits C for small planned models, builds it with the generated
//! Makefile.host against runtime-c, runs it with the job log on and checks the
//! log against the Program job by job. Needs gcc and make (fails, not skips,
//! without them).

mod common;
use common::{file, plan_model, repo, tool};

use gapc_codegen::{emit_c, CodegenError, EmitOptions, UnknownWeights, WeightsMode};
use gapc_ir::Graph;
use gapc_program::{EntityRef, Job, Program};
use std::path::{Path, PathBuf};
use std::process::Command;

fn schedule_only(net: &str, weights: WeightsMode) -> EmitOptions {
    EmitOptions {
        unknown_weights: UnknownWeights::Zero,
        ..EmitOptions::new(net, weights)
    }
}

fn write_files(dir: &Path, files: &[(PathBuf, Vec<u8>)]) {
    gapc_codegen::host::write_files(dir, files).unwrap();
}

struct Run {
    log: String,
    outputs: Vec<Vec<u8>>,
    success: bool,
    stdout: String,
}

/// Builds and runs the emitted program.
fn build_and_run(name: &str, p: &Program, g: &Graph, mode: WeightsMode) -> Run {
    tool("gcc", "install gcc and make");
    tool("make", "install gcc and make");
    let files = emit_c(p, g, None, &schedule_only("net", mode)).unwrap();
    let dir = tempfile::Builder::new()
        .prefix(&format!("gapc-codegen-{name}-"))
        .tempdir()
        .unwrap();
    write_files(dir.path(), &files);
    let runtime = repo().join("runtime-c").canonicalize().unwrap();
    let out = Command::new("make")
        .arg("-f")
        .arg("Makefile.host")
        .arg(format!("GAPC_RUNTIME={}", runtime.display()))
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{name}: make -f Makefile.host failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let mut args: Vec<PathBuf> = Vec::new();
    if mode == WeightsMode::Binary {
        args.push(dir.path().join("weights.bin"));
    }
    for (i, io) in p.inputs.iter().enumerate() {
        let bytes = io.shape.iter().product::<u64>() as usize * io.dtype.size_bytes();
        let data: Vec<u8> = (0..bytes).map(|k| (k * 7 + i * 13) as u8).collect();
        let path = dir.path().join(format!("in{i}.raw"));
        std::fs::write(&path, data).unwrap();
        args.push(path);
    }
    let outs: Vec<PathBuf> = (0..p.outputs.len())
        .map(|i| dir.path().join(format!("out{i}.raw")))
        .collect();
    args.extend(outs.iter().cloned());
    let log = dir.path().join("jobs.log");
    let run = Command::new(dir.path().join("main_host"))
        .args(&args)
        .env("GAPC_JOB_LOG", &log)
        .output()
        .unwrap();
    Run {
        log: std::fs::read_to_string(&log).unwrap_or_default(),
        outputs: outs.iter().filter_map(|o| std::fs::read(o).ok()).collect(),
        success: run.status.success(),
        stdout: format!(
            "{}{}",
            String::from_utf8_lossy(&run.stdout),
            String::from_utf8_lossy(&run.stderr)
        ),
    }
}

/// Checks the log against the Program's first `jobs` jobs (library check,
/// the same `--verify` uses).
fn check_log(name: &str, p: &Program, log: &str, jobs: usize) {
    if let Err(e) = gapc_codegen::joblog::check(p, log, jobs) {
        panic!("{name}: the job log differs from the Program: {e}");
    }
}

#[test]
fn conv_host_build_logs_the_program() {
    let (g, p) = plan_model("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]);
    for mode in [WeightsMode::CArrays, WeightsMode::Binary] {
        let r = build_and_run("conv", &p, &g, mode);
        assert!(r.success, "conv: main_host failed:\n{}", r.stdout);
        check_log("conv", &p, &r.log, p.jobs.len());
        assert_eq!(r.outputs.len(), 1);
        assert_eq!(r.outputs[0].len(), 6 * 8 * 8);
    }
}

#[test]
fn thirdparty_cnn_host_build_logs_the_program() {
    let (g, p) = plan_model(
        "models/thirdparty/tf2onnx_cnn/model.onnx",
        &[("unk__617", 1)],
    );
    // Its int8 -> fp16 Convert before the Softmax needs the dequantization
    // scale (quantizer output) and is a stub: the run must follow the Program
    // up to that job and stop there naming the kernel.
    let files = emit_c(&p, &g, None, &schedule_only("net", WeightsMode::Binary)).unwrap();
    let c = file(&files, "network.c");
    let stub = p
        .jobs
        .iter()
        .find(|(id, _)| c.contains(&format!("gapc_missing_convert({}u,", id.index())))
        .map(|(id, _)| id.index())
        .expect("the Convert job is emitted as a stub");
    assert!(
        matches!(&p.jobs[gapc_program::JobId::new(stub)], Job::Kernel(k) if k.kernel == gapc_program::KernelKind::Convert)
    );
    let r = build_and_run("tf2onnx_cnn", &p, &g, WeightsMode::Binary);
    assert!(!r.success, "the stub must abort");
    assert!(
        r.stdout.contains(&format!("job {stub}: kernel Convert")),
        "{}",
        r.stdout
    );
    check_log("tf2onnx_cnn", &p, &r.log, stub + 1);
    assert!(
        stub > 40,
        "conv, pool, NE16 conv, FC layers ran first (stub at j{stub})"
    );
}

#[test]
fn conv_headers_snapshot() {
    let (g, p) = plan_model("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]);
    let files = emit_c(&p, &g, None, &schedule_only("conv", WeightsMode::CArrays)).unwrap();
    insta::assert_snapshot!("conv_network_h", file(&files, "network.h"));
    insta::assert_snapshot!("conv_memory_map_h", file(&files, "memory_map.h"));
}

#[test]
fn emit_is_deterministic() {
    let (g, p) = plan_model("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]);
    for mode in [WeightsMode::CArrays, WeightsMode::Binary] {
        let a = emit_c(&p, &g, None, &schedule_only("conv", mode)).unwrap();
        let (g2, p2) = plan_model("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]);
        let b = emit_c(&p2, &g2, None, &schedule_only("conv", mode)).unwrap();
        assert_eq!(a, b);
    }
}

/// The loop invariant on real programs: expanding the compressed schedule
/// gives back every job's render data in Program order; and the loops pay.
#[test]
fn loops_expand_to_the_program_jobs() {
    let cases: &[(&str, &[(&str, usize)])] = &[
        ("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]),
        (
            "models/thirdparty/tf2onnx_cnn/model.onnx",
            &[("unk__617", 1)],
        ),
        ("models/onnx/tinydevo_240x180_patchifier.onnx", &[]),
    ];
    for (model, dims) in cases {
        let (g, p) = plan_model(model, dims);
        let opts = schedule_only("net", WeightsMode::Binary);
        let (jobs, statements, loops) = gapc_codegen::check_c_schedule(&p, &g, None, &opts)
            .unwrap_or_else(|e| panic!("{model}: {e}"));
        assert_eq!(jobs, p.jobs.len());
        eprintln!("{model}: {jobs} jobs -> {statements} statements in {loops} loops");
        if jobs > 10_000 {
            // Schedule-only TinyDEVO: 13,615 jobs in about 6,000 statements.
            assert!(
                statements * 2 < jobs,
                "{model}: {statements} statements for {jobs} jobs"
            );
        }
        // Every job-log call either names a job or is in a loop.
        let files = emit_c(&p, &g, None, &opts).unwrap();
        let c = file(&files, "network.c");
        let logs = c.matches("GAPC_CG_LOG_JOB(").count();
        assert_eq!(logs, statements, "{model}");
        assert_eq!(
            c.matches("    for (uint32_t gapc_k").count(),
            loops,
            "{model}"
        );
    }
}

#[test]
fn unknown_weights_are_an_error_naming_the_buffer() {
    let (g, p) = plan_model("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]);
    let err = emit_c(&p, &g, None, &EmitOptions::new("conv", WeightsMode::Binary)).unwrap_err();
    match &err {
        CodegenError::UnknownWeights { name, .. } => assert!(name.contains("Conv_0"), "{err}"),
        other => panic!("unexpected error {other}"),
    }
    assert!(err.to_string().contains("quantize"), "{err}");
    let bad = emit_c(&p, &g, None, &schedule_only("1net", WeightsMode::Binary)).unwrap_err();
    assert!(matches!(bad, CodegenError::BadNetName(_)));
}

#[test]
fn template_directory_overrides_one_template() {
    let (g, p) = plan_model("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]);
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("memory_map.h.tera"),
        "/* {{ net }}: {{ buffers | length }} buffers */\n",
    )
    .unwrap();
    let opts = EmitOptions {
        template_dir: Some(dir.path().to_path_buf()),
        ..schedule_only("conv", WeightsMode::Binary)
    };
    let files = emit_c(&p, &g, None, &opts).unwrap();
    assert_eq!(
        file(&files, "memory_map.h"),
        format!("/* conv: {} buffers */\n", p.buffers.len())
    );
    assert!(file(&files, "network.h").contains("int conv_run("));
}
