//! The GAP9 side of the emitted C, checked without a GAP SDK: every source
//! `Makefile.gapsdk` builds (main_gap9.c, network.c, runtime-c) is compiled
//! for rv32imafc with -Wall -Wextra -Werror against the PMSIS/BSP
//! declarations in runtime-c/gap9-decls (written after the public gap_sdk
//! headers). A declaration check, not an SDK build: it catches typos, wrong
//! types and missing includes or sources in what gapc emits, not wrong
//! assumptions about the SDK. Needs riscv64-unknown-elf-gcc (fails, not
//! skips, without it).

mod common;
use common::{file, plan_model, repo, tool};

use gapc_codegen::{emit_c, EmitOptions, Modeled, UnknownWeights, WeightsMode};
use gapc_ir::Graph;
use gapc_program::Program;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

const RV_CC: &str = "riscv64-unknown-elf-gcc";
const RV_NM: &str = "riscv64-unknown-elf-nm";

fn opts(net: &str, weights: WeightsMode) -> EmitOptions {
    EmitOptions {
        unknown_weights: UnknownWeights::Zero,
        modeled: Some(Modeled {
            cycles: 123_456,
            frequency_hz: 370_000_000,
        }),
        ..EmitOptions::new(net, weights)
    }
}

/// The C sources of `APP_SRCS` in the emitted Makefile.gapsdk, with
/// `$(GAPC_RUNTIME)` and `$(APP_MAIN)` at their defaults.
fn gapsdk_sources(makefile: &str) -> Vec<String> {
    let mut srcs = Vec::new();
    let mut in_srcs = false;
    for line in makefile.lines() {
        let line = line.trim();
        let rest = if let Some(r) = line.strip_prefix("APP_SRCS +=") {
            r
        } else if in_srcs {
            line
        } else {
            continue;
        };
        in_srcs = rest.ends_with('\\');
        for w in rest.trim_end_matches('\\').split_whitespace() {
            srcs.push(
                w.replace("$(GAPC_RUNTIME)", "runtime")
                    .replace("$(APP_MAIN)", "main_gap9.c"),
            );
        }
    }
    srcs
}

/// Frame sizes (bytes) per function from gcc's `-fstack-usage` files.
fn stack_usage(dir: &Path) -> BTreeMap<String, u64> {
    let mut frames = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_some_and(|x| x == "su") {
            for line in std::fs::read_to_string(&path).unwrap().lines() {
                // "file.c:12:6:name\t48\tstatic"
                let mut cols = line.split('\t');
                let (Some(loc), Some(bytes)) = (cols.next(), cols.next()) else {
                    continue;
                };
                let name = loc.rsplit(':').next().unwrap_or(loc).to_string();
                frames.insert(name, bytes.parse().unwrap());
            }
        }
    }
    frames
}

struct Checked {
    frames: BTreeMap<String, u64>,
    /// Entries `network.c` forks onto the workers.
    entries: BTreeSet<String>,
    /// `GAPC_SLAVE_STACK_BYTES` as main_gap9.c defaults it.
    slave_stack: u64,
}

/// The stacks main_gap9.c gives must hold the frames gcc reports: each
/// forked entry twice over plus 256 B of callees on a worker, and net_run
/// (with the NE16 driver it calls) in the controller's extra 1024 B.
fn check_stacks(name: &str, c: &Checked) {
    for e in &c.entries {
        let f = *c
            .frames
            .get(e)
            .unwrap_or_else(|| panic!("{name}: no -fstack-usage line for {e}"));
        assert!(
            2 * f + 256 <= c.slave_stack,
            "{name}: {e} has a {f} B frame, the worker stack is {} B",
            c.slave_stack
        );
    }
    let run = c.frames["net_run"] + c.frames.get("gapc_ne16_enqueue").copied().unwrap_or(0);
    assert!(run <= 1024, "{name}: net_run + NE16 driver frames {run} B");
}

/// Emits `p`, compiles every GAP SDK source against the declarations and
/// checks the objects' undefined symbols: each must be an SDK function
/// (`pi_*`, `eu_*`, `pmsis_*`) or libc/libgcc, never a gapc function no
/// listed source defines.
fn check(name: &str, p: &Program, g: &Graph, mode: WeightsMode, extra: &[&str]) -> Checked {
    tool(RV_CC, "Debian: gcc-riscv64-unknown-elf, see DEVELOPERS.md");
    tool(RV_NM, "Debian: gcc-riscv64-unknown-elf, see DEVELOPERS.md");
    let files = emit_c(p, g, None, &opts("net", mode)).unwrap();
    let dir = tempfile::Builder::new()
        .prefix(&format!("gapc-gap9-{name}-"))
        .tempdir()
        .unwrap();
    gapc_codegen::host::write_files(dir.path(), &files).unwrap();
    let srcs = gapsdk_sources(file(&files, "Makefile.gapsdk"));
    assert!(srcs.contains(&"main_gap9.c".to_string()), "{srcs:?}");
    assert!(srcs.contains(&"network.c".to_string()), "{srcs:?}");
    let decls = repo().join("runtime-c/gap9-decls").canonicalize().unwrap();
    let mut objs = Vec::new();
    for (i, src) in srcs.iter().enumerate() {
        let obj = format!("o{i}.o");
        let out = Command::new(RV_CC)
            .args([
                "-march=rv32imafc",
                "-mabi=ilp32f",
                "--specs=picolibc.specs",
                "-std=c11",
                "-Wall",
                "-Wextra",
                "-Werror",
                "-O2",
                "-ffp-contract=off",
                "-fno-fast-math",
                "-fstack-usage",
                "-DGAPC_HAVE_PMSIS",
            ])
            .args(extra)
            .arg(format!("-I{}", decls.display()))
            .args(["-I.", "-Iruntime/include", "-c", src, "-o", &obj])
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{name}: {RV_CC} {src} against runtime-c/gap9-decls failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        objs.push(obj);
    }
    let nm = |flag: &str| -> BTreeSet<String> {
        let out = Command::new(RV_NM)
            .arg(flag)
            .args(&objs)
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(out.status.success());
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| l.split_whitespace().last().map(str::to_string))
            .filter(|s| !s.ends_with(".o:") && !s.is_empty())
            .collect()
    };
    let defined = nm("--defined-only");
    let undefined: BTreeSet<String> = nm("-u").difference(&defined).cloned().collect();
    const LIBC: &[&str] = &[
        "memcpy",
        "memset",
        "memmove",
        "printf",
        "puts",
        "putchar",
        "exit",
        "abort",
        "fflush",
        "stdout",
        "_impure_ptr",
        "fputs",
        "fwrite",
        "fprintf",
    ];
    let foreign: Vec<&String> = undefined
        .iter()
        .filter(|s| {
            !(s.starts_with("pi_")
                || s.starts_with("eu_")
                || s.starts_with("pmsis_")
                || s.starts_with("__")
                || LIBC.contains(&s.as_str()))
        })
        .collect();
    assert!(
        foreign.is_empty(),
        "{name}: symbols no source in Makefile.gapsdk defines: {foreign:?}"
    );
    for sdk in ["pi_cluster_open", "pi_cluster_send_task", "pi_perf_read"] {
        assert!(
            undefined.contains(sdk),
            "{name}: main_gap9.c never calls {sdk}"
        );
    }
    let c_src = file(&files, "network.c");
    let entries = c_src
        .split("pi_cl_team_fork(")
        .skip(1)
        .filter_map(|s| s.split(',').nth(1).map(|e| e.trim().to_string()))
        .collect();
    let main = file(&files, "main_gap9.c");
    let slave_stack = main
        .split("#define GAPC_SLAVE_STACK_BYTES ")
        .nth(1)
        .and_then(|s| s.split('u').next())
        .and_then(|s| s.parse().ok())
        .expect("main_gap9.c defines GAPC_SLAVE_STACK_BYTES");
    Checked {
        frames: stack_usage(dir.path()),
        entries,
        slave_stack,
    }
}

#[test]
fn conv_gap9_sources_compile_against_the_pmsis_declarations() {
    let (g, p) = plan_model("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]);
    for mode in [WeightsMode::CArrays, WeightsMode::Binary] {
        for extra in [&[][..], &["-DGAPC_APP_INPUTS_FROM_FS"][..]] {
            let c = check("conv", &p, &g, mode, extra);
            assert!(!c.entries.is_empty(), "conv: no fork found");
            check_stacks("conv", &c);
        }
    }
}

#[test]
fn cnn_with_ne16_gap9_sources_compile_against_the_pmsis_declarations() {
    let (g, p) = plan_model(
        "models/thirdparty/tf2onnx_cnn/model.onnx",
        &[("unk__617", 1)],
    );
    let c = check("tf2onnx_cnn", &p, &g, WeightsMode::Binary, &[]);
    assert!(
        c.frames.contains_key("gapc_ne16_enqueue"),
        "the NE16 driver is built"
    );
    check_stacks("tf2onnx_cnn", &c);
}

#[test]
fn l3_program_opens_the_ram_and_uses_cluster_requests() {
    // A tight L2 budget puts buffers in L3: main_gap9.c must open gapc_cg_ram.
    let (g, _) = plan_model("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]);
    let target = gapc_target::Target::builtin("gap9").unwrap();
    let prec = gapc_program::Precisions::default_policy_for(&g, &target);
    let p = gapc_plan::plan(
        &g,
        &prec,
        &target,
        &gapc_plan::PlanOptions {
            l2_usable: Some(1024),
            ..gapc_plan::PlanOptions::default()
        },
    )
    .unwrap();
    assert!(
        p.buffers
            .values()
            .any(|b| b.level == gapc_program::Level::L3),
        "the budget puts something in L3"
    );
    let files = emit_c(&p, &g, None, &opts("net", WeightsMode::Binary)).unwrap();
    let main = file(&files, "main_gap9.c");
    assert!(main.contains("pi_ram_open(&gapc_cg_ram)"), "{main}");
    let c = check("conv_l3", &p, &g, WeightsMode::Binary, &[]);
    check_stacks("conv_l3", &c);
}

#[test]
fn gap9_application_snapshot() {
    let (g, p) = plan_model("models/ops/cases/conv_3x3_pad1_bias/model.onnx", &[]);
    let files = emit_c(&p, &g, None, &opts("conv", WeightsMode::Binary)).unwrap();
    insta::assert_snapshot!("conv_main_gap9_c", file(&files, "main_gap9.c"));
    insta::assert_snapshot!("conv_makefile_gapsdk", file(&files, "Makefile.gapsdk"));
    let again = emit_c(&p, &g, None, &opts("conv", WeightsMode::Binary)).unwrap();
    assert_eq!(files, again);
}

#[test]
fn one_op_programs_without_weights_compile_against_the_pmsis_declarations() {
    // No weights (a zero-byte weights.bin: the streaming loop must still
    // build warning-free) and fp16 kernels.
    for case in ["relu", "sigmoid", "softmax_op13_default"] {
        let (g, p) = plan_model(&format!("models/ops/cases/{case}/model.onnx"), &[]);
        for mode in [WeightsMode::CArrays, WeightsMode::Binary] {
            let c = check(case, &p, &g, mode, &[]);
            check_stacks(case, &c);
        }
    }
}
