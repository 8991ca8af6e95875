//! Plans the committed TinyDEVO/DEVO graphs for gap9 and gap8 and validates
//! every Program.

use gapc_ir::Graph;
use gapc_plan::{plan, PlanError, PlanOptions};
use gapc_program::{validate_program, Engine, Precisions, Program};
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

fn plan_ok(g: &Graph, t: &Target, opts: &PlanOptions) -> Program {
    let p = Precisions::default_policy_for(g, t);
    let prog = plan(g, &p, t, opts).unwrap_or_else(|e| panic!("{} on {}: {e}", g.name, t.name));
    if let Err(errs) = validate_program(&prog, t) {
        panic!(
            "{} on {}: {} errors, first: {}",
            g.name,
            t.name,
            errs.len(),
            errs[0]
        );
    }
    prog
}

fn summary(name: &str, p: &Program) {
    let ne16 = p
        .layers
        .values()
        .filter(|l| l.engine == Engine::Ne16)
        .count();
    let cl = p
        .layers
        .values()
        .filter(|l| matches!(l.engine, Engine::Cluster { .. }))
        .count();
    print!(
        "{name} {}: layers {} (ne16 {ne16}, cluster {cl}) jobs {} cycles {}",
        p.target,
        p.layers.len(),
        p.jobs.len(),
        p.modeled_cycles
    );
    for u in &p.memory {
        print!(" | {:?} lb {} peak {}", u.level, u.lower_bound, u.peak);
    }
    println!();
}

fn tinydevo() -> Vec<(&'static str, Graph)> {
    vec![
        ("patch346", load("tinydevo_346x260_patchifier", None)),
        ("patch240", load("tinydevo_240x180_patchifier", None)),
        ("update4848", load("tinydevo_update", Some(4848))),
    ]
}

#[test]
fn tinydevo_plans_and_validates_on_gap9_and_gap8() {
    for t in ["gap9", "gap8"] {
        let t = Target::builtin(t).unwrap();
        for (name, g) in tinydevo() {
            let p = plan_ok(&g, &t, &PlanOptions::default());
            summary(name, &p);
            for l in p.layers.values() {
                assert!(
                    l.l1_min <= t.l1_usable_bytes(),
                    "{}: l1_min {}",
                    l.name,
                    l.l1_min
                );
            }
            if t.name == "gap8" {
                assert!(p.layers.values().all(|l| l.engine != Engine::Ne16));
            }
        }
    }
}

#[test]
fn tinydevo_l1_sweep_16k_to_128k() {
    let t = Target::builtin("gap9").unwrap();
    for (name, g) in tinydevo() {
        for kb in (16..=128).step_by(16) {
            // 128 kB is the physical L1; the target's usable bytes cap the option.
            let l1 = (kb as u64 * 1024).min(t.l1_usable_bytes());
            let opts = PlanOptions {
                l1_usable: Some(l1),
                ..PlanOptions::default()
            };
            eprintln!("{name} {kb}");
            let p = plan_ok(&g, &t, &opts);
            assert!(
                p.usage(gapc_target::Level::L1).unwrap().peak <= l1,
                "{name} at {kb} kB"
            );
        }
    }
}

#[test]
fn devo_overflows_8mb_l3_and_plans_with_a_large_one() {
    let graphs = [
        ("devo_patch", load("devo_patchifier", None)),
        ("devo_update", load("devo_update", Some(47712))),
    ];
    for t in ["gap9", "gap8"] {
        let t = Target::builtin(t).unwrap();
        for (name, g) in &graphs {
            // The paper's DEVO needs far more than the EVK's 8 MB: a clear error.
            match plan(
                g,
                &Precisions::default_policy_for(g, &t),
                &t,
                &PlanOptions::default(),
            ) {
                Err(PlanError::DoesNotFit {
                    level: "L3",
                    shortfall,
                    ..
                }) => assert!(shortfall > 0),
                other => panic!(
                    "{name}: expected an L3 overflow at 8 MB, got {:?}",
                    other.map(|p| p.memory)
                ),
            }
            let big = PlanOptions {
                l3_bytes: Some(512 << 20),
                ..PlanOptions::default()
            };
            let p = plan_ok(g, &t, &big);
            summary(name, &p);
        }
    }
}

#[test]
#[ignore]
fn debug_dump() {
    let t = Target::builtin(&std::env::var("T").unwrap_or("gap9".into())).unwrap();
    let m = std::env::var("M").unwrap_or("tinydevo_346x260_patchifier".into());
    let g = load(&m, m.contains("update").then_some(4848));
    let p = match plan(
        &g,
        &Precisions::default_policy_for(&g, &t),
        &t,
        &PlanOptions {
            l1_usable: std::env::var("L1").ok().and_then(|s| s.parse().ok()),
            ..PlanOptions::default()
        },
    ) {
        Ok(p) => p,
        Err(e) => {
            println!("{e}");
            return;
        }
    };
    std::fs::write("/tmp/program.txt", gapc_program::print_program(&p)).unwrap();
    if let Err(e) = validate_program(&p, &t) {
        for x in e.iter().take(5) {
            println!("{x}");
        }
    }
}

/// `cargo test --release -p gapc-plan --test models plan_time -- --ignored --nocapture`
#[test]
#[ignore]
fn plan_time() {
    let t = Target::builtin("gap9").unwrap();
    let gs = [
        load("tinydevo_346x260_patchifier", None),
        load("tinydevo_update", Some(4848)),
    ];
    let ps: Vec<Precisions> = gs
        .iter()
        .map(|g| Precisions::default_policy_for(g, &t))
        .collect();
    let start = std::time::Instant::now();
    for (g, p) in gs.iter().zip(&ps) {
        let prog = plan(g, p, &t, &PlanOptions::default()).unwrap();
        std::hint::black_box(&prog);
    }
    println!(
        "planning TinyDEVO patchifier + update: {:?}",
        start.elapsed()
    );
}
