//! Every Program the planner produces for the committed TinyDEVO/DEVO graphs
//! passes the simulator's strict dynamic checks (no read of bytes nothing
//! wrote, no read of data still in flight) on top of `validate_program`.

use gapc_ir::Graph;
use gapc_plan::{plan, PlanOptions};
use gapc_program::{Precisions, Program};
use gapc_sim::{simulate, SimOptions};
use gapc_target::Target;
use std::collections::BTreeMap;

fn load(file: &str, edges: Option<usize>) -> Graph {
    let path = format!(
        "{}/../../models/onnx/{file}.onnx",
        env!("CARGO_MANIFEST_DIR")
    );
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut g = gapc_onnx::import(&bytes, &gapc_onnx::NoExternalData)
        .unwrap()
        .graph;
    let mut dims = BTreeMap::new();
    if let Some(e) = edges {
        dims.insert("edges".to_string(), e);
    }
    let opts = gapc_passes::CanonOptions {
        dims,
        layout: gapc_ir::Layout::Nhwc,
        verify: true,
    };
    gapc_passes::canonicalize(&mut g, &opts, &mut |_, _| {}).unwrap();
    g
}

/// Plans `g` and simulates it strictly; on failure lists every dynamic
/// violation (a lenient replay) so one run shows the whole picture.
fn plan_and_simulate(name: &str, g: &Graph, t: &Target, opts: &PlanOptions) -> Program {
    let p = Precisions::default_policy_for(g, t);
    let prog = plan(g, &p, t, opts).unwrap_or_else(|e| panic!("{name} on {}: {e}", t.name));
    let quiet = SimOptions {
        trace: false,
        ..SimOptions::default()
    };
    if let Err(e) = simulate(&prog, t, &quiet) {
        let lenient = SimOptions {
            strict: false,
            ..quiet.clone()
        };
        let all = simulate(&prog, t, &lenient)
            .map(|r| r.violations.join("\n  "))
            .unwrap_or_else(|e| e.to_string());
        panic!("{name} on {}: {e}\n  all violations:\n  {all}", t.name);
    }
    prog
}

#[test]
fn tinydevo_programs_pass_the_simulator_on_gap9_and_gap8() {
    let graphs = [
        ("patch346", load("tinydevo_346x260_patchifier", None)),
        ("patch240", load("tinydevo_240x180_patchifier", None)),
        ("update4848", load("tinydevo_update", Some(4848))),
    ];
    for t in ["gap9", "gap8"] {
        let t = Target::builtin(t).unwrap();
        for (name, g) in &graphs {
            plan_and_simulate(name, g, &t, &PlanOptions::default());
        }
    }
}

fn large_l3() -> PlanOptions {
    PlanOptions {
        l3_bytes: Some(512 << 20),
        ..PlanOptions::default()
    }
}

#[test]
fn devo_patchifier_passes_the_simulator_with_512mb_l3() {
    let t = Target::builtin("gap9").unwrap();
    let g = load("devo_patchifier", None);
    plan_and_simulate("devo_patch", &g, &t, &large_l3());
}

/// About 40 s in the dev profile (47712 edges): run with `-- --ignored`.
#[test]
#[ignore]
fn devo_update_passes_the_simulator_with_512mb_l3() {
    let t = Target::builtin("gap9").unwrap();
    let g = load("devo_update", Some(47712));
    plan_and_simulate("devo_update", &g, &t, &large_l3());
}

/// The ai.gapc custom ops at their committed test dims: PatchCorr (fp16,
/// edges tiled) and BundleAdjust (f32, one job, two outputs).
#[test]
fn custom_ops_pass_the_simulator_on_gap9() {
    let t = Target::builtin("gap9").unwrap();
    for (file, dims) in [
        (
            "patchcorr",
            &[
                ("edges", 24),
                ("frames", 2),
                ("height", 24),
                ("width", 32),
                ("patches", 12),
            ][..],
        ),
        (
            "bundleadjust",
            &[("edges", 88), ("patches", 28), ("poses", 7)][..],
        ),
    ] {
        let path = format!(
            "{}/../../models/onnx/{file}.onnx",
            env!("CARGO_MANIFEST_DIR")
        );
        let bytes = std::fs::read(&path).unwrap();
        let mut g = gapc_onnx::import(&bytes, &gapc_onnx::NoExternalData)
            .unwrap()
            .graph;
        let opts = gapc_passes::CanonOptions {
            dims: dims.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            layout: gapc_ir::Layout::Nhwc,
            verify: true,
        };
        gapc_passes::canonicalize(&mut g, &opts, &mut |_, _| {}).unwrap();
        let prog = plan_and_simulate(file, &g, &t, &PlanOptions::default());
        let kinds: Vec<&str> = prog
            .jobs
            .values()
            .filter_map(|j| match j {
                gapc_program::Job::Kernel(k) => Some(k.kernel.name()),
                _ => None,
            })
            .collect();
        let want = if file == "patchcorr" {
            "ClusterPatchCorrF16"
        } else {
            "ClusterBundleAdjustF32"
        };
        assert!(kinds.contains(&want), "{file}: {kinds:?}");
        assert_eq!(prog.outputs.len(), if file == "patchcorr" { 1 } else { 2 });
    }
}
