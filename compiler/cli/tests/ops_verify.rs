//! `gapc compile --verify` on one-op models (models/ops/cases): one case per
//! op family that verifies bit-exact today, so a regression in any kernel
//! mapping, view binding or output path shows here in seconds rather than
//! in the long TinyDEVO runs. The whole sweep (186 cases, with each case's
//! own inputs as calibration) is `models/ops/verify_sweep.py`.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Float-input cases only: `--calib random:2` cannot invent index data.
const CASES: &[&str] = &[
    // arithmetic, activations
    "add_same_shape",
    "mul_scalar",
    "div_scalar",
    "relu",
    "clip_relu6",
    "clip_only_min",
    "sigmoid",
    "tanh",
    "exp",
    "sqrt",
    "pow_scalar_exponent",
    "pow_sqrt_exponent",
    // broadcasting binary ops (fp16 and int8): per-channel, both sides, scalar left
    "mul_channel_broadcast",
    "add_both_broadcast",
    "div_broadcast",
    "sub_scalar_left",
    // convolutions and pools
    "conv_3x3_pad1_bias",
    "conv_1x1",
    "conv_7x7_stride2_pad3",
    "conv_depthwise_mult2_stride2",
    "conv_group2",
    "conv_dilation2",
    "conv_pads_asymmetric",
    "maxpool_3x3_s2_pad1",
    "maxpool_ceil_mode",
    "avgpool_pads_exclude_pad",
    "avgpool_pads_include_pad",
    "globalavgpool",
    "reducemean_attr_op11",
    "reducesum_attr_op11",
    "reducemax_input_op18",
    "reducemean_input_op18_keepdims0",
    "reducesum_no_axes_reduce_all",
    // fp16 norms and softmax
    "layernorm_axis_last",
    "softmax_op13_default",
    "softmax_op13_axis1_3d",
    "softmax_op11_default_axis",
    "batchnorm_default_eps",
    "batchnorm_2d_input",
    // data movement
    "transpose_nchw_to_nhwc",
    "expand_broadcast",
    "gemm_alpha_beta_scalar_c",
    "gemm_transB_bias_vector",
    // Pad (int8 constant on the tensor's grid, reflect, negative crop),
    // Slice (reversal, INT64 extremes), Concat (4 operands on 3 grids, a
    // constant operand)
    "pad_constant_value",
    "pad_reflect",
    "pad_negative_crop",
    "slice_negative_step",
    "slice_int64_max_end",
    "concat_neg_axis",
    "concat_axis0_with_init",
    // outputs that are views of inputs, inputs themselves, or constants
    "flatten_axis1",
    "reshape_minus1",
    "squeeze_attr_op11",
    "unsqueeze_scalar",
    "identity",
    "dropout_op13_plain",
    "graph_output_is_input_passthrough",
    "shape_plain",
    "constant_value_float",
    "constant_value_tensor",
    "dim_param_named_batch",
];

/// `gapc compile CASE --emit c --calib random:2 --verify`; the reason when it
/// does not verify.
fn verify_case(entries: &[serde_json::Value], case: &str) -> Result<(), String> {
    let e = entries
        .iter()
        .find(|e| e["case"] == case)
        .ok_or_else(|| format!("no case '{case}' in models/ops/manifest.json"))?;
    let model = repo()
        .join("models/ops")
        .join(e["model"].as_str().ok_or("no model path")?);
    let out = tempfile::tempdir().map_err(|e| e.to_string())?;
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gapc"));
    cmd.arg("compile")
        .arg(&model)
        .arg("-o")
        .arg(out.path())
        .args(["--emit", "c", "--calib", "random:2", "--verify"]);
    for (k, v) in e["dims"].as_object().ok_or("no dims")? {
        cmd.arg("--dim").arg(format!("{k}={v}"));
    }
    let r = cmd.output().map_err(|e| e.to_string())?;
    let stdout = String::from_utf8_lossy(&r.stdout);
    if r.status.success() && stdout.lines().any(|l| l.starts_with("verified: ")) {
        Ok(())
    } else {
        Err(format!(
            "{}{}",
            stdout.lines().last().unwrap_or(""),
            String::from_utf8_lossy(&r.stderr)
        ))
    }
}

#[test]
fn one_op_models_verify_bit_exact() {
    let manifest: serde_json::Value = serde_json::from_slice(
        &std::fs::read(repo().join("models/ops/manifest.json")).expect("models/ops/manifest.json"),
    )
    .expect("manifest is JSON");
    let entries = manifest.as_array().expect("manifest is a list");
    // Each case is a gcc-bound subprocess: run them on every core.
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let failed = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(&case) = CASES.get(i) else { break };
                if let Err(why) = verify_case(entries, case) {
                    failed.lock().unwrap().push(format!("{case}: {why}"));
                }
            });
        }
    });
    let mut failed = failed.into_inner().unwrap();
    failed.sort();
    assert!(
        failed.is_empty(),
        "{} of {} one-op models do not verify:\n{}",
        failed.len(),
        CASES.len(),
        failed.join("\n")
    );
}

/// The custom-op graphs leave their sizes open (frames, height, edges, ...):
/// with no `--dim`, compile binds them from the shapes of the data it is
/// given, and the result verifies.
#[test]
fn open_dims_are_bound_from_the_verify_data() {
    for op in ["patchcorr", "bundleadjust"] {
        let data = repo().join(format!("models/data/{op}/test.npz"));
        let out = tempfile::tempdir().unwrap();
        let r = Command::new(env!("CARGO_BIN_EXE_gapc"))
            .arg("compile")
            .arg(repo().join(format!("models/onnx/{op}.onnx")))
            .arg("-o")
            .arg(out.path())
            .args(["--emit", "c", "--verify", "--calib"])
            .arg(&data)
            .arg("--verify-input")
            .arg(&data)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&r.stdout);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert!(r.status.success(), "{op}:\n{stdout}\n{stderr}");
        assert!(
            stderr.contains("note: binding ") && stderr.contains("(override with --dim)"),
            "{op}: no note on the dims taken from the data:\n{stderr}"
        );
        assert!(
            stdout.lines().any(|l| l.starts_with("verified: ")),
            "{op}:\n{stdout}"
        );
    }
}
