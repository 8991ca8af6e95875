//! `gapc compile --verify` end to end: the emitted C is built on the host
//! (plain and ASan/UBSan), run, and must equal the quantized reference bit
//! for bit with a job log equal to the Program. Needs gcc and make; fails
//! (does not skip) without them.

use gapc_cli::{compile, load, quantize::QuantFlags};
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs `gapc compile MODEL -o <tmp> --verify ARGS`; returns stdout.
fn compile_verify(model: &str, args: &[&str]) -> String {
    let out = tempfile::tempdir().unwrap();
    let r = Command::new(env!("CARGO_BIN_EXE_gapc"))
        .arg("compile")
        .arg(repo().join(model))
        .arg("-o")
        .arg(out.path())
        .arg("--verify")
        .args(args)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&r.stdout).into_owned();
    assert!(
        r.status.success(),
        "{model}: gapc compile --verify failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(
        out.path().join("c/network.c").is_file()
            && out.path().join("c/runtime/src/numerics.c").is_file(),
        "{model}: OUT/c is incomplete"
    );
    stdout
}

/// Runs `gapc compile MODEL -o <tmp> ARGS` expecting a refusal: asserts it
/// failed and wrote no output directory, and returns its stderr.
fn compile_refused(model: &str, args: &[&str]) -> String {
    let out = tempfile::tempdir().unwrap();
    let target = out.path().join("out");
    let r = Command::new(env!("CARGO_BIN_EXE_gapc"))
        .arg("compile")
        .arg(repo().join(model))
        .arg("-o")
        .arg(&target)
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&r.stderr).into_owned();
    assert!(!r.status.success(), "{stderr}");
    assert!(!target.exists(), "an output directory was written");
    stderr
}

fn verified_line(stdout: &str) -> &str {
    stdout
        .lines()
        .find(|l| l.starts_with("verified: "))
        .unwrap_or_else(|| panic!("no 'verified:' line in:\n{stdout}"))
}

#[test]
fn thirdparty_cnns_verify_bit_exact() {
    for m in [
        "models/thirdparty/tf2onnx_cnn/model.onnx",
        "models/thirdparty/tf2onnx_mlp/model.onnx",
        "models/thirdparty/torch_resnetish_ts/model.onnx",
        "models/thirdparty/torch_resnetish_ts_unfolded/model.onnx",
        // ReLU6 as int8 Clip, depthwise convs.
        "models/thirdparty/torch_mobilenetv2ish_ts/model.onnx",
        // dynamo exports: global average pool as ReduceMean over trailing axes.
        "models/thirdparty/torch_resnetish_dynamo/model.onnx",
        "models/thirdparty/torch_mobilenetv2ish_dynamo/model.onnx",
        // HardSwish and LeakyRelu as int8 lookup tables; the squeeze-excite
        // gate's fp16 Mul with a per-channel broadcast.
        "models/thirdparty/torch_se_mobileish_ts/model.onnx",
        // fp16 Mul/Add whose first operand is the [N,1,1,C] broadcast one.
        "models/thirdparty/torch_gate_first_ts/model.onnx",
    ] {
        let s = compile_verify(m, &["--calib", "random:2"]);
        let line = verified_line(&s);
        assert!(
            line.contains("main_host, main_host_sanitize, rust crate"),
            "{m}: {line}"
        );
    }
}

/// NE16 modes no verified model places, forced onto NE16: depthwise 3x3
/// in 2-channel jobs (NE16's channel groups start at each job's first
/// channel), 1x1 and 3x3 without bias, through the register path.
#[test]
fn forced_ne16_modes_verify_bit_exact() {
    for (case, mode) in [
        ("conv_depthwise", "GAPC_NE16_DW3X3"),
        ("conv_1x1", "GAPC_NE16_CONV1X1"),
        ("conv_3x3_nobias", "GAPC_NE16_CONV3X3"),
    ] {
        let out = tempfile::tempdir().unwrap();
        let model = repo().join(format!("models/ops/cases/{case}/model.onnx"));
        let r = Command::new(env!("CARGO_BIN_EXE_gapc"))
            .arg("compile")
            .arg(&model)
            .arg("-o")
            .arg(out.path())
            .args(["--verify", "--calib", "random:2", "--engine", "*=ne16"])
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&r.stdout);
        assert!(
            r.status.success(),
            "{case}: {stdout}\n{}",
            String::from_utf8_lossy(&r.stderr)
        );
        assert!(verified_line(&stdout).contains("rust crate"), "{case}");
        let c = std::fs::read_to_string(out.path().join("c/network.c")).unwrap();
        assert!(c.contains(mode), "{case}: no {mode} job");
    }
}

#[test]
fn c_arrays_weights_verify_too() {
    let s = compile_verify(
        "models/thirdparty/tf2onnx_cnn/model.onnx",
        &["--calib", "random:2", "--weights", "c-arrays"],
    );
    verified_line(&s);
}

/// The biggest check CI runs: 12k jobs, three outputs, InstanceNorm, NE16-free
/// int8 convs, fp16 elementwise. Takes minutes (gcc on a 3.6 MB network.c).
#[test]
fn tinydevo_patchifier_verifies_bit_exact() {
    let s = compile_verify(
        "models/onnx/tinydevo_240x180_patchifier.onnx",
        &["--calib", "random:2"],
    );
    let line = verified_line(&s);
    assert!(line.contains("3 outputs"), "{line}");
}

/// The update graph: fp16 LayerNorm/FC/softmax-style scatter aggregation,
/// gathers, concats, int32 index inputs; calibrated and verified on the
/// committed 424-edge sample.
#[test]
fn tinydevo_update_verifies_bit_exact() {
    let data = "models/data/tinydevo_update/calib.npz";
    let d = repo().join(data);
    let d = d.to_str().unwrap();
    let s = compile_verify(
        "models/onnx/tinydevo_update.onnx",
        &["--dim", "edges=424", "--calib", d, "--verify-input", d],
    );
    let line = verified_line(&s);
    assert!(line.contains("3 outputs"), "{line}");
}

/// One sample of an update graph at its real size: the committed patch graph
/// (`models/data/<name>/graph_<edges>.npz`, index arrays without a sample
/// axis) and seeded uniform [-2, 2) features `net`/`inp` [1,E,d] and `corr`
/// [1,E,c], written as a verify-input npz into `dir`.
fn full_graph_sample(name: &str, edges: usize, d: usize, c: usize, dir: &Path) -> PathBuf {
    let graph =
        std::fs::read(repo().join(format!("models/data/{name}/graph_{edges}.npz"))).unwrap();
    let mut arrays = Vec::new();
    for (k, t) in gapc_tensorio::read_npz(&graph).unwrap() {
        if ["nbr_prev", "nbr_next", "grp_patch", "grp_pair"].contains(&k.as_str()) {
            arrays.push((k, t.reshaped(vec![1, edges]).unwrap()));
        }
    }
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 40) as f32 / (1u64 << 24) as f32) * 4.0 - 2.0
    };
    for (k, width) in [("net", d), ("inp", d), ("corr", c)] {
        let v: Vec<f32> = (0..edges * width).map(|_| uniform()).collect();
        arrays.push((
            k.into(),
            gapc_ir::Tensor::from_f32(vec![1, edges, width], v).unwrap(),
        ));
    }
    let path = dir.join(format!("{name}_{edges}.npz"));
    std::fs::write(&path, gapc_tensorio::write_npz(&arrays).unwrap()).unwrap();
    path
}

/// TinyDEVO's update graph at its real size (4,848 edges, 70,414 jobs in
/// about 5,000 loop statements; its ConstantOfShape buffers are too big to
/// fold and run as fills), calibrated on the committed 424-edge samples.
/// Measured: 6 min on this machine (2 shared cores, loaded; plain, ASan/UBSan
/// and the Rust crate; peak RSS 0.8 GB).
#[test]
#[ignore = "minutes; run with --ignored"]
fn tinydevo_update_full_graph_verifies_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let input = full_graph_sample("tinydevo_update", 4848, 96, 441, dir.path());
    let calib = repo().join("models/data/tinydevo_update/calib.npz");
    let s = compile_verify(
        "models/onnx/tinydevo_update.onnx",
        &[
            "--l3-bytes",
            "32M",
            "--calib",
            calib.to_str().unwrap(),
            "--verify-input",
            input.to_str().unwrap(),
        ],
    );
    let line = verified_line(&s);
    assert!(
        line.contains("3 outputs") && line.contains("70414 jobs"),
        "{line}"
    );
}

/// DEVO's update graph at its real size: 47,712 edges, 3,586,620 jobs in
/// 8,585 loop statements (2.5 MB network.c), L3 of 512 MB (336 MB used).
/// Calibrated and verified on one full-size sample (the real patch graph,
/// seeded features). Measured on this machine (2 cores shared with other
/// jobs): plan + calibration + emission 13 min (2 GB peak RSS), reference and
/// plain build 6 min, plain run 19 min (bit-exact, job log equal); the
/// ASan/UBSan build/run and the Rust crate (8 min release build) add well
/// over half an hour. Run with
/// `cargo test --release -p gapc-cli --test verify -- --ignored devo_update_full`.
#[test]
#[ignore = "over an hour; run with --ignored"]
fn devo_update_full_graph_verifies_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let input = full_graph_sample("devo_update", 47712, 384, 882, dir.path());
    let s = compile_verify(
        "models/onnx/devo_update.onnx",
        &[
            "--l3-bytes",
            "512M",
            "--calib",
            input.to_str().unwrap(),
            "--verify-input",
            input.to_str().unwrap(),
        ],
    );
    let line = verified_line(&s);
    assert!(
        line.contains("3 outputs") && line.contains("3586620 jobs"),
        "{line}"
    );
}

/// The checker itself can fail: one flipped weight byte must be reported as
/// an output mismatch naming the output.
#[test]
fn verify_reports_a_corrupted_weight() {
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
    let eo = gapc_codegen::EmitOptions::new("net", gapc_codegen::WeightsMode::Binary);
    let mut files = gapc_codegen::emit_c(&planned.program, &planned.graph, Some(&qg), &eo).unwrap();
    let inputs = gapc_quant::random_samples(&g, 1).unwrap().remove(0);
    // Unmodified: passes (plain build only, to keep the test short).
    gapc_cli::verify::verify(&planned.program, &qg, &files, &inputs, false).unwrap();
    let blob = files
        .iter_mut()
        .find(|(p, _)| p.as_os_str() == "weights.bin")
        .unwrap();
    // The last weights buffer is the final FC's parameters; flip its first bias byte.
    let n = blob.1.len();
    for b in blob.1.iter_mut().take(n).skip(n.saturating_sub(64)) {
        *b ^= 0x5a;
    }
    let err = gapc_cli::verify::verify(&planned.program, &qg, &files, &inputs, false)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("differs from the quantized reference"),
        "{err}"
    );
}

/// The emitted C cross-compiles for rv32imafc (Debian riscv64-unknown-elf
/// gcc + picolibc, DEVELOPERS.md) and gives, under qemu-system-riscv32, the
/// same output bytes as the host build and the quantized reference, and the
/// same job log.
#[test]
fn riscv_build_under_qemu_matches_the_host() {
    let out = tempfile::tempdir().unwrap();
    let model = repo().join("models/thirdparty/tf2onnx_cnn/model.onnx");
    let r = Command::new(env!("CARGO_BIN_EXE_gapc"))
        .arg("compile")
        .arg(&model)
        .args(["--calib", "random:2", "--verify", "-o"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let c = out.path().join("c");
    // The host build of the same directory is the comparison point.
    let host = Command::new("make")
        .args(["-s", "-f", "Makefile.host", "main_host"])
        .current_dir(&c)
        .output()
        .unwrap();
    assert!(
        host.status.success(),
        "{}",
        String::from_utf8_lossy(&host.stderr)
    );
    let rv = Command::new("make")
        .args(["-s", "-f", "Makefile.riscv", "main_riscv.elf"])
        .current_dir(&c)
        .output()
        .unwrap();
    assert!(
        rv.status.success(),
        "RISC-V build failed (needs gcc-riscv64-unknown-elf, picolibc-riscv64-unknown-elf, qemu-system-misc):\n{}",
        String::from_utf8_lossy(&rv.stderr)
    );
    // f32[1, 16, 16, 1] in [-2, 2).
    let input: Vec<u8> = (0..16 * 16)
        .flat_map(|i: usize| (((i * 37 + 11) % 64) as f32 / 16.0 - 2.0).to_le_bytes())
        .collect();
    std::fs::write(c.join("in0.raw"), &input).unwrap();
    let run_host = Command::new(c.join("main_host"))
        .args(["weights.bin", "in0.raw", "out_host.raw"])
        .current_dir(&c)
        .env("GAPC_JOB_LOG", c.join("host.log"))
        .output()
        .unwrap();
    assert!(
        run_host.status.success(),
        "{}",
        String::from_utf8_lossy(&run_host.stderr)
    );
    let run_rv = Command::new("make")
        .args([
            "-s",
            "-f",
            "Makefile.riscv",
            "run",
            "ARGS=weights.bin in0.raw out_rv.raw",
        ])
        .current_dir(&c)
        .env("GAPC_JOB_LOG", "rv.log")
        .output()
        .unwrap();
    assert!(
        run_rv.status.success(),
        "qemu run failed:\n{}{}",
        String::from_utf8_lossy(&run_rv.stdout),
        String::from_utf8_lossy(&run_rv.stderr)
    );
    let a = std::fs::read(c.join("out_host.raw")).unwrap();
    let b = std::fs::read(c.join("out_rv.raw")).unwrap();
    assert!(!a.is_empty());
    assert_eq!(a, b, "RV32 output differs from the host build");
    let la = std::fs::read_to_string(c.join("host.log")).unwrap();
    let lb = std::fs::read_to_string(c.join("rv.log")).unwrap();
    assert!(la.lines().count() > 50);
    assert_eq!(la, lb, "RV32 job log differs from the host build");
}

/// OUT/c of TinyDEVO is byte-identical across runs and thread counts, and
/// its public headers are reviewed as snapshots (`cargo insta review`).
#[test]
fn tinydevo_code_is_deterministic_and_headers_are_snapshotted() {
    let model = repo().join("models/onnx/tinydevo_240x180_patchifier.onnx");
    let run = |threads: &str| -> tempfile::TempDir {
        let out = tempfile::tempdir().unwrap();
        let r = Command::new(env!("CARGO_BIN_EXE_gapc"))
            .arg("compile")
            .arg(&model)
            .args(["--calib", "random:2", "--net-name", "tinydevo", "-o"])
            .arg(out.path())
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        out
    };
    let (a, b) = (run("1"), run("2"));
    let mut files = Vec::new();
    let mut stack = vec![a.path().join("c")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                files.push(p.strip_prefix(a.path()).unwrap().to_path_buf());
            }
        }
    }
    files.sort();
    assert!(files.len() > 15, "{files:?}");
    for f in &files {
        let (x, y) = (
            std::fs::read(a.path().join(f)).unwrap(),
            std::fs::read(b.path().join(f)).unwrap(),
        );
        assert!(x == y, "{} differs between runs", f.display());
    }
    let text = |f: &str| std::fs::read_to_string(a.path().join("c").join(f)).unwrap();
    insta::assert_snapshot!("tinydevo_240x180_network_h", text("network.h"));
    insta::assert_snapshot!("tinydevo_240x180_memory_map_h", text("memory_map.h"));
}

/// The committed PatchCorr instance (24 edges, 2 frames of 64×24×32):
/// fp16 maps, f32 coords, int64 kk/jj narrowed to int32, verified bit-exact
/// in C (plain and sanitized) and Rust.
#[test]
fn patchcorr_verifies_bit_exact() {
    let d = repo().join("models/data/patchcorr/test.npz");
    let d = d.to_str().unwrap();
    let s = compile_verify(
        "models/onnx/patchcorr.onnx",
        &[
            "--dim",
            "edges=24",
            "--dim",
            "frames=2",
            "--dim",
            "height=24",
            "--dim",
            "width=32",
            "--dim",
            "patches=12",
            "--calib",
            d,
            "--verify-input",
            d,
        ],
    );
    let line = verified_line(&s);
    assert!(
        line.contains("21168 bytes") && line.contains("main_host, main_host_sanitize, rust crate"),
        "{line}"
    );
}

/// A PatchCorr whose fmap and gmap do not fit the usable L2 is refused
/// before planning with the bytes it needs and the shortfall, and nothing
/// is written.
#[test]
fn patchcorr_too_big_for_l2_is_a_clear_error() {
    let d = repo().join("models/data/patchcorr/test.npz");
    let stderr = compile_refused(
        "models/onnx/patchcorr.onnx",
        &[
            "--dim",
            "edges=24",
            "--dim",
            "frames=2",
            "--dim",
            "height=24",
            "--dim",
            "width=32",
            "--dim",
            "patches=12",
            "--l2-usable",
            "200000",
            "--calib",
            d.to_str().unwrap(),
        ],
    );
    // fmap f16 [2,64,24,32] = 196,608 B + gmap f16 [12,64,3,3] = 13,824 B.
    assert!(
        stderr.contains("PatchCorr needs fmap and gmap resident in L2")
            && stderr.contains("= 210432 bytes, 200000 available (short by 10432)"),
        "{stderr}"
    );
}

/// The committed BundleAdjust instance (7 poses, 28 patches, 88 edges) in
/// f32 on the cluster: two outputs, verified bit-exact in C and Rust.
#[test]
fn bundleadjust_verifies_bit_exact() {
    let d = repo().join("models/data/bundleadjust/test.npz");
    let d = d.to_str().unwrap();
    let s = compile_verify(
        "models/onnx/bundleadjust.onnx",
        &[
            "--dim",
            "edges=88",
            "--dim",
            "patches=28",
            "--dim",
            "poses=7",
            "--calib",
            d,
            "--verify-input",
            d,
        ],
    );
    let line = verified_line(&s);
    assert!(
        line.contains("2 outputs") && line.contains("(532 bytes)"),
        "{line}"
    );
}

/// BundleAdjust whose work arrays do not fit the usable L1 is refused before
/// planning with the bytes and the shortfall, and nothing is written.
#[test]
fn bundleadjust_too_big_for_l1_is_a_clear_error() {
    let d = repo().join("models/data/bundleadjust/test.npz");
    let stderr = compile_refused(
        "models/onnx/bundleadjust.onnx",
        &[
            "--dim",
            "edges=88",
            "--dim",
            "patches=28",
            "--dim",
            "poses=7",
            "--l1-usable",
            "8000",
            "--calib",
            d.to_str().unwrap(),
        ],
    );
    // 36 unknowns, 28 patches: 36² + 36·28 + 4·28 + 2·36 + 7·7 + 3·28 = 2,621 words.
    assert!(
        stderr.contains("BundleAdjust runs as one job with its work arrays in L1")
            && stderr.contains("need 10484 bytes, 8000 available (short by 2484)"),
        "{stderr}"
    );
}
