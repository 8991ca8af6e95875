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

/// What one end-to-end check compared.
struct Checked {
    jobs: usize,
    bytes: usize,
    /// gapc-rt entry points the emitted schedule calls, sorted.
    kernels: Vec<String>,
    /// Jobs emitted as unsupported (the run stops at the first).
    stubbed: Vec<usize>,
    /// Kernel calls looping over the images of a batched tile.
    batched: usize,
}

/// `cargo run --offline --release --example host -- ARGS` in the emitted
/// crate `dir`, with the target directory `sub` under `GAPC_RUST_EMIT_TARGET`
/// (default: this test target's scratch directory), kept between runs so gapc-rt
/// builds once per model.
fn run_host(dir: &Path, sub: &str, args: &[PathBuf]) -> std::process::Output {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let target = std::env::var("GAPC_RUST_EMIT_TARGET")
        .unwrap_or_else(|_| format!("{}/rust-emit", env!("CARGO_TARGET_TMPDIR")));
    Command::new(cargo)
        .current_dir(dir)
        .env("CARGO_TARGET_DIR", Path::new(&target).join(sub))
        .args(["run", "--offline", "--release", "--quiet"])
        .args(["--example", "host", "--"])
        .args(args)
        .output()
        .unwrap()
}

/// Job indices of the stub calls (`<prefix>...(<job>...`) in emitted code.
fn stub_jobs(code: &str, prefix: &str) -> Vec<usize> {
    code.lines()
        .filter_map(|l| {
            let rest = l.trim_start().strip_prefix(prefix)?;
            let args = rest.split_once('(')?.1;
            let n: String = args.chars().take_while(char::is_ascii_digit).collect();
            n.parse().ok()
        })
        .collect()
}

/// The kernels a generated lib.rs calls (`ne16` for NE16 jobs), sorted.
fn called_kernels(lib: &str) -> Vec<String> {
    let mut k: Vec<String> = lib
        .lines()
        .filter_map(|l| {
            let l = l.trim_start();
            if l.starts_with("ne16.enqueue(") {
                return Some("ne16".to_string());
            }
            let (f, _) = l.split_once("(&args, out, s)")?;
            Some(f.trim_start_matches("let _bad_index = ").to_string())
        })
        .collect();
    k.sort();
    k.dedup();
    k
}

/// How a model is compiled for a check.
#[derive(Default)]
struct Setup<'a> {
    /// Every layer on the cluster (`--engine '*=cluster'`).
    cluster_only: bool,
    /// `--dim NAME=N` flags.
    dims: &'a [&'a str],
    /// An operator test case: its weights need not reach the outputs (or
    /// there are none), so no corrupted-weight check.
    op_case: bool,
    /// An .npz sample file for calibration and as the run's input
    /// (`--calib F --verify-input F`); default: `random:2` and one random sample.
    data: Option<&'a str>,
}

/// Plans and quantizes `model` as `gapc compile` does (without `data`: as
/// the corrupted-weight test of verify.rs, `--calib random:2`), emits the
/// Rust crate, builds and runs it, and compares with the reference.
fn check_model(model: &str, setup: &Setup) -> Checked {
    let model = repo().join(model);
    let mut g = load::load_model(&model).unwrap().graph;
    let dim_flags: Vec<String> = setup.dims.iter().map(|d| d.to_string()).collect();
    let mut dims = load::metadata_dims(&g);
    dims.extend(load::parse_dims(&dim_flags).unwrap());
    let opts = load::canon_options(dims, gapc_ir::Layout::Nhwc);
    gapc_passes::canonicalize(&mut g, &opts, &mut |_, _| {}).unwrap();
    let data = setup.data.map(|d| repo().join(d));
    let flags = QuantFlags {
        calib: Some(match &data {
            Some(d) => d.to_str().unwrap().to_string(),
            None => "random:2".into(),
        }),
        precision: vec![],
        policy: None,
        weight_bits: 8,
        observer: "minmax".into(),
    };
    let (qg, _, _) = match &data {
        Some(_) => gapc_cli::quantize::quantize_model(&model, &dim_flags, &g, &flags).unwrap(),
        None => gapc_cli::quantize::quantize_graph(&g, &flags).unwrap(),
    };
    let precs = compile::precisions_for_graph(&g, gapc_quant::precisions(&qg));
    let target = gapc_target::Target::builtin("gap9").unwrap();
    let popts = gapc_plan::PlanOptions {
        ne16_inexact: compile::ne16_inexact(&g, &qg),
        engine_overrides: if setup.cluster_only {
            vec![("*".to_string(), gapc_plan::EngineChoice::Cluster)]
        } else {
            Vec::new()
        },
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
    // Jobs without a runtime kernel: exactly the C emitter's stubs.
    let c_files = gapc_codegen::emit_c(p, &planned.graph, Some(&qg), &eo).unwrap();
    let stubbed = stub_jobs(&lib, "unsupported");
    let c_network = c_files
        .iter()
        .find(|(f, _)| f.as_os_str() == "network.c")
        .map(|(_, b)| String::from_utf8_lossy(b).into_owned())
        .unwrap();
    assert_eq!(
        stubbed,
        stub_jobs(&c_network, "gapc_missing_"),
        "stubbed jobs"
    );
    assert_eq!(stubbed.len(), gapc_codegen::stubbed_jobs(&c_files));

    // A name per model (and engine choice): its own inner target directory
    // (tests run in parallel; each crate's binary lands at the same path
    // of a target directory) and its GAPC_RUST_EMIT_KEEP copy.
    let stem = model.with_extension("");
    let name = stem.iter().rev().take(2).collect::<Vec<_>>();
    let sub = format!(
        "{}-{}{}",
        name[1].to_string_lossy(),
        name[0].to_string_lossy(),
        if setup.cluster_only { "-cluster" } else { "" }
    );
    let dir = tempfile::tempdir().unwrap();
    if let Ok(keep) = std::env::var("GAPC_RUST_EMIT_KEEP") {
        // Debugging aid: a copy of the emitted crate and C.
        for (f, b) in files.iter().chain(&c_files) {
            let path = Path::new(&keep).join(&sub).join(f);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, b).unwrap();
        }
    }
    for (f, b) in &files {
        let path = dir.path().join(f);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, b).unwrap();
    }
    let inputs = match &data {
        Some(d) => gapc_cli::quantize::read_samples(&g, d).unwrap().remove(0),
        None => gapc_quant::random_samples(&g, 1).unwrap().remove(0),
    };
    let mut args: Vec<PathBuf> = vec![dir.path().join("weights.bin"), dir.path().join("job.log")];
    for (i, io) in p.inputs.iter().enumerate() {
        let (_, t) = inputs.iter().find(|(n, _)| *n == io.name).unwrap();
        // Index inputs: the program stores 64-bit indices as int32 (as verify.rs).
        let bytes = match (t.data(), io.dtype) {
            (gapc_ir::Data::I64(x), gapc_ir::DType::I32) => x
                .iter()
                .flat_map(|&v| i32::try_from(v).unwrap().to_le_bytes())
                .collect(),
            _ => {
                assert_eq!(t.dtype(), io.dtype, "input '{}'", io.name);
                tensor_bytes(t)
            }
        };
        let f = dir.path().join(format!("in{i}.bin"));
        std::fs::write(&f, bytes).unwrap();
        args.push(f);
    }
    let outs: Vec<PathBuf> = (0..p.outputs.len())
        .map(|i| dir.path().join(format!("out{i}.bin")))
        .collect();
    args.extend(outs.iter().cloned());
    let r = run_host(dir.path(), &sub, &args);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(!stderr.contains("warning"), "warnings:\n{stderr}");
    let log = std::fs::read_to_string(dir.path().join("job.log")).unwrap_or_default();
    let (want_jobs, _) = gapc_codegen::joblog::expected(p, p.jobs.len());
    let got_jobs: Vec<&str> = log.lines().collect();
    if let Some(first) = stubbed.first() {
        // The run stops at the first stub, naming it; every job before it ran.
        assert!(!r.status.success(), "ran past the stub of job {first}");
        assert!(
            stderr.contains(&format!("job {first}: ")) && stderr.contains("is not supported"),
            "{stderr}"
        );
        assert_eq!(got_jobs.len(), first + 1, "jobs logged up to the stub");
        assert_eq!(got_jobs[..], want_jobs[..=*first], "job log");
        return Checked {
            jobs: p.jobs.len(),
            bytes: 0,
            kernels: called_kernels(&lib),
            stubbed,
            batched: 0,
        };
    }
    assert!(
        r.status.success(),
        "the emitted crate failed to build or run:\n{}\n{stderr}",
        String::from_utf8_lossy(&r.stdout),
    );
    // The job log is the Program's job sequence.
    assert_eq!(got_jobs, want_jobs, "job log");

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

    if setup.op_case {
        return Checked {
            jobs: p.jobs.len(),
            bytes: compared,
            kernels: called_kernels(&lib),
            stubbed,
            batched: lib.matches("for b in 0..").count(),
        };
    }
    // The comparison can fail: with the last weights buffer (the final
    // layer's parameters) corrupted, some output differs (or NE16 refuses
    // the parameters).
    let blob = dir.path().join("weights.bin");
    let mut w = std::fs::read(&blob).unwrap();
    let n = w.len();
    for b in w.iter_mut().skip(n.saturating_sub(64)) {
        *b ^= 0x5a;
    }
    std::fs::write(&blob, w).unwrap();
    let r = run_host(dir.path(), &sub, &args);
    let changed = !r.status.success()
        || p.outputs
            .iter()
            .zip(&expected)
            .zip(&outs)
            .any(|((_, want), f)| std::fs::read(f).unwrap() != tensor_bytes(want));
    assert!(changed, "corrupted weights gave the reference's outputs");

    Checked {
        jobs: p.jobs.len(),
        bytes: compared,
        kernels: called_kernels(&lib),
        stubbed,
        batched: lib.matches("for b in 0..").count(),
    }
}

#[test]
fn thirdparty_cnns_rust_crates_equal_the_reference() {
    for m in [
        "models/thirdparty/tf2onnx_cnn/model.onnx",
        "models/thirdparty/tf2onnx_mlp/model.onnx",
        "models/thirdparty/torch_resnetish_ts/model.onnx",
        "models/thirdparty/torch_resnetish_ts_unfolded/model.onnx",
    ] {
        let c = check_model(m, &Setup::default());
        if m.contains("tf2onnx_cnn") {
            assert!(
                c.stubbed.is_empty() && c.bytes > 0,
                "{m}: stubs {:?}",
                c.stubbed
            );
        }
        eprintln!(
            "{m}: {} jobs, {} output bytes equal, stubbed jobs {:?}; kernels {:?}",
            c.jobs, c.bytes, c.stubbed, c.kernels
        );
    }
}

/// The unfolded ResNet-ish on the cluster only: no NE16 stubs, batched
/// calls (one call per image of a tile) and count-excluding average pools.
#[test]
fn batched_cluster_calls_equal_the_reference() {
    let m = "models/thirdparty/torch_resnetish_ts_unfolded/model.onnx";
    let c = check_model(
        m,
        &Setup {
            cluster_only: true,
            ..Setup::default()
        },
    );
    assert!(c.stubbed.is_empty(), "stubs {:?}", c.stubbed);
    assert!(c.batched > 0, "no batched call");
    eprintln!(
        "{m} (cluster): {} jobs, {} batched calls, {} output bytes equal; kernels {:?}",
        c.jobs, c.batched, c.bytes, c.kernels
    );
}

/// 12k jobs, three outputs, InstanceNorm (the crate's own kernel over
/// gapc-rt's row numerics), fp16 elementwise, int8 convs, all on the
/// cluster (the default plan puts an edge tile on NE16 with a bottom pad of
/// 3, which NE16 refuses, in the C build too).
#[test]
fn tinydevo_patchifier_rust_crate_equals_the_reference() {
    let c = check_model(
        "models/onnx/tinydevo_240x180_patchifier.onnx",
        &Setup {
            cluster_only: true,
            ..Setup::default()
        },
    );
    assert!(c.stubbed.is_empty(), "stubs {:?}", c.stubbed);
    eprintln!(
        "tinydevo: {} jobs, {} output bytes equal; kernels {:?}",
        c.jobs, c.bytes, c.kernels
    );
}

/// The TinyDEVO update graph on its committed 424-edge sample: fp16
/// LayerNorm and FC, gathers, per-element scatters, concats (several copies
/// in one job), int32 index inputs; three outputs.
#[test]
fn tinydevo_update_rust_crate_equals_the_reference() {
    let c = check_model(
        "models/onnx/tinydevo_update.onnx",
        &Setup {
            dims: &["edges=424"],
            data: Some("models/data/tinydevo_update/calib.npz"),
            ..Setup::default()
        },
    );
    assert!(c.stubbed.is_empty(), "stubs {:?}", c.stubbed);
    eprintln!(
        "tinydevo_update: {} jobs, {} output bytes equal; kernels {:?}",
        c.jobs, c.bytes, c.kernels
    );
}

/// Operator cases (models/ops/cases) covering conv variants, pools, fp16
/// LayerNorm, int8 Clip, unary ops and transposes: each equals the
/// reference, or stops at the same stubs as the C build.
#[test]
fn op_cases_equal_the_reference() {
    let mut ran = 0;
    for c in [
        "avgpool_2x2_s2",
        "avgpool_pads_exclude_pad",
        "avgpool_pads_include_pad",
        "clip_only_min",
        "clip_relu6",
        "constant_value_floats",
        "conv_1x1",
        "conv_3x3_nobias",
        "conv_7x7_stride2_pad3",
        "conv_autopad_same_lower",
        "conv_autopad_valid",
        "conv_depthwise",
        "conv_depthwise_mult2_stride2",
        "conv_dilation2",
        "conv_group2",
        "conv_pads_asymmetric",
        "conv_rect_kernel_stride",
        "conv_stride2",
        "exp",
        "gemm_alpha_beta_scalar_c",
        "globalavgpool",
        "init_float16_typed_cast",
        "layernorm_axis1",
        "layernorm_axis_last",
        "maxpool_3x3_s2_pad1",
        "relu",
        "sigmoid",
        "softmax_op13_default",
        "tanh",
        "transpose_nchw_to_nhwc",
    ] {
        let m = format!("models/ops/cases/{c}/model.onnx");
        let k = check_model(
            &m,
            &Setup {
                op_case: true,
                ..Setup::default()
            },
        );
        if k.stubbed.is_empty() {
            ran += 1;
        }
        eprintln!(
            "{c}: {} jobs, {} output bytes equal, stubbed {:?}; kernels {:?}",
            k.jobs, k.bytes, k.stubbed, k.kernels
        );
    }
    assert!(ran >= 20, "only {ran} op cases ran to the end");
}
