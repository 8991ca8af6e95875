//! The piecewise weight load main_gap9.c uses on GAP9 (`<net>_init_begin` /
//! `_chunk` / `_end`, weights.bin streamed from flash) gives the same network
//! as the one-piece `<net>_init`: main_host loads the quantized weights in
//! pieces of 1, 7 and 4096 bytes (GAPC_WEIGHTS_CHUNK) and must produce the
//! same output bytes; so must main_gap9.c's I/O path (`<net>_io_place` +
//! `<net>_run_in_place`, GAPC_RUN_IN_PLACE). Needs gcc and make (fails, not
//! skips, without them).

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs main_host on `input` (chunked with GAPC_WEIGHTS_CHUNK=`chunk`);
/// returns success, the concatenated output files and stderr.
fn run_main_host(
    dir: &Path,
    env: &[(&str, &str)],
    input: &Path,
    outputs: usize,
) -> (bool, Vec<u8>, String) {
    let outs: Vec<PathBuf> = (0..outputs)
        .map(|i| dir.join(format!("out{i}.raw")))
        .collect();
    for o in &outs {
        let _ = std::fs::remove_file(o);
    }
    let mut cmd = Command::new(dir.join("main_host"));
    cmd.arg(dir.join("weights.bin")).arg(input).args(&outs);
    cmd.envs(env.iter().copied());
    let r = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&r.stderr).into_owned();
    let mut bytes = Vec::new();
    for o in &outs {
        bytes.extend(std::fs::read(o).unwrap_or_default());
    }
    (r.status.success(), bytes, stderr)
}

/// (model, extra flags, chunk sizes): the tf2onnx CNN (cluster and NE16
/// weights and params in L2) and DEVO's patchifier with its largest weights
/// in L3 (`--l3-bytes 512M`; 10 s per run, so one chunk size).
const CASES: &[(&str, &[&str], &[&str])] = &[
    (
        "models/thirdparty/tf2onnx_cnn/model.onnx",
        &[],
        &["1", "7", "4096"],
    ),
    (
        "models/onnx/devo_patchifier.onnx",
        &["--l3-bytes", "512M"],
        &["4093"],
    ),
];

#[test]
fn weights_loaded_in_pieces_give_the_same_outputs() {
    for (model, extra, chunks) in CASES {
        let out = tempfile::tempdir().unwrap();
        let r = Command::new(env!("CARGO_BIN_EXE_gapc"))
            .arg("compile")
            .arg(repo().join(model))
            .args(["--calib", "random:1", "--emit", "c", "-o"])
            .arg(out.path())
            .args(*extra)
            .output()
            .unwrap();
        assert!(
            r.status.success(),
            "gapc compile {model} failed:\n{}",
            String::from_utf8_lossy(&r.stderr)
        );
        let c = out.path().join("c");
        let network_c = std::fs::read_to_string(c.join("network.c")).unwrap();
        let l3_weights = network_c.matches("\n    { 3, ").count();
        assert_eq!(
            l3_weights > 0,
            !extra.is_empty(),
            "{model}: {l3_weights} weight buffers in L3"
        );
        let make = Command::new("make")
            .args(["-f", "Makefile.host", "main_host"])
            .current_dir(&c)
            .output()
            .unwrap();
        assert!(
            make.status.success(),
            "make -f Makefile.host failed:\n{}",
            String::from_utf8_lossy(&make.stderr)
        );
        // Sizes from network.h: `#define <NET>_IN_<X>_BYTES 123u`.
        let network_h = std::fs::read_to_string(c.join("network.h")).unwrap();
        let sizes = |kind: &str| -> Vec<usize> {
            network_h
                .lines()
                .filter(|l| l.starts_with("#define ") && l.contains(kind) && l.contains("_BYTES "))
                .filter_map(|l| l.split_whitespace().nth(2))
                .filter_map(|n| n.trim_end_matches('u').parse().ok())
                .collect()
        };
        let (ins, outs) = (sizes("_IN_"), sizes("_OUT_"));
        assert_eq!(ins.len(), 1, "{model}: one input");
        let input = c.join("in.raw");
        std::fs::write(
            &input,
            (0..ins[0])
                .map(|k| (k * 37 + 11) as u8)
                .collect::<Vec<u8>>(),
        )
        .unwrap();
        let (ok, whole, err) = run_main_host(&c, &[], &input, outs.len());
        assert!(ok, "{model}: main_host failed: {err}");
        assert_eq!(whole.len(), outs.iter().sum::<usize>());
        for chunk in *chunks {
            let (ok, pieces, err) =
                run_main_host(&c, &[("GAPC_WEIGHTS_CHUNK", chunk)], &input, outs.len());
            assert!(
                ok,
                "{model}: GAPC_WEIGHTS_CHUNK={chunk}: main_host failed: {err}"
            );
            assert!(
                pieces == whole,
                "{model}: chunks of {chunk} B give other outputs"
            );
        }
        // main_gap9.c's I/O path: the network's own buffers (L3 for DEVO).
        let (ok, in_place, err) = run_main_host(
            &c,
            &[("GAPC_WEIGHTS_CHUNK", "4096"), ("GAPC_RUN_IN_PLACE", "1")],
            &input,
            outs.len(),
        );
        assert!(ok, "{model}: GAPC_RUN_IN_PLACE: main_host failed: {err}");
        assert!(
            in_place == whole,
            "{model}: run_in_place gives other outputs"
        );
        let (ok, _, err) = run_main_host(&c, &[("GAPC_WEIGHTS_CHUNK", "0")], &input, outs.len());
        assert!(!ok && err.contains("GAPC_WEIGHTS_CHUNK"), "{err}");
    }
}
