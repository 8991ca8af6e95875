//! Plans and simulates the committed TinyDEVO/DEVO models; prints the numbers
//! of docs/cycle-model.md's validation table (run with `--nocapture`).

use gapc_ir::{Dim, Graph};
use gapc_plan::{plan, PlanOptions};
use gapc_program::Precisions;
use gapc_sim::{chrome_trace, render_markdown, simulate, SimOptions, SimReport};
use gapc_target::Target;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

fn load(file: &str) -> Graph {
    let path = format!(
        "{}/../../models/onnx/{file}.onnx",
        env!("CARGO_MANIFEST_DIR")
    );
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut g = gapc_onnx::import(&bytes, &gapc_onnx::NoExternalData)
        .unwrap()
        .graph;
    // Dims from the model's own metadata, restricted to names its inputs use.
    let used: BTreeSet<String> = g
        .inputs
        .iter()
        .filter_map(|&v| g.value(v).ty.shape.dims().map(|d| d.to_vec()))
        .flatten()
        .filter_map(|d| match d {
            Dim::Named(n) => Some(n),
            _ => None,
        })
        .collect();
    let meta: BTreeMap<String, usize> = g
        .metadata
        .iter()
        .find(|(k, _)| k == "gapc.dims")
        .map(|(_, v)| serde_json::from_str(v).unwrap())
        .unwrap_or_default();
    let dims = meta.into_iter().filter(|(k, _)| used.contains(k)).collect();
    let opts = gapc_passes::CanonOptions {
        dims,
        layout: gapc_ir::Layout::Nhwc,
        verify: true,
    };
    gapc_passes::canonicalize(&mut g, &opts, &mut |_, _| {}).unwrap();
    g
}

/// Strict simulation; on a dynamic-check violation the Program is timed
/// leniently (so the numbers still print) and the violation is returned.
fn run(g: &Graph, target: &str, opts: &PlanOptions) -> (SimReport, Option<String>) {
    let t = Target::builtin(target).unwrap();
    let prec = Precisions::default_policy_for(g, &t);
    let p = plan(g, &prec, &t, opts).unwrap_or_else(|e| panic!("{} on {target}: {e}", g.name));
    let t0 = Instant::now();
    let (so, failure) = match simulate(&p, &t, &SimOptions::default()) {
        Ok(_) => (SimOptions::default(), None),
        Err(e) => {
            let msg = format!("{} ({}) on {target}: {e}", g.name, p.name);
            println!("VIOLATION {msg}");
            let lenient = SimOptions {
                strict: false,
                ..SimOptions::default()
            };
            (lenient, Some(msg))
        }
    };
    let r = simulate(&p, &t, &so).unwrap_or_else(|e| panic!("{} on {target}: {e}", g.name));
    let dt = t0.elapsed();
    let again = simulate(&p, &t, &so).unwrap();
    assert_eq!(r.to_json(), again.to_json(), "report is deterministic");
    assert_eq!(
        chrome_trace(&r),
        chrome_trace(&again),
        "trace is deterministic"
    );
    assert!(r.total_cycles > 0 && r.latency_ms > 0.0 && r.energy_mj > 0.0);
    assert_eq!(
        r.layers.iter().map(|l| l.cycles).sum::<u64>(),
        r.total_cycles,
        "layer windows partition the total"
    );
    let md = render_markdown(&r);
    assert!(md.contains("## Blocks"));
    println!(
        "SIM {:<28} {:<5} cycles {:>12} ms {:>10.2} mJ {:>8.2} mW {:>6.1} | peak L1 {} L2 {} L3 {} | jobs {} layers {} | compute {} dma {} overlap {} | planner {} | sim {:.0} ms",
        g.name,
        target,
        r.total_cycles,
        r.latency_ms,
        r.energy_mj,
        r.avg_power_mw,
        r.peak_bytes.l1,
        r.peak_bytes.l2,
        r.peak_bytes.l3,
        r.jobs,
        r.layers.len(),
        r.overlap.compute_cycles,
        r.overlap.dma_cycles,
        r.overlap.overlapped_cycles,
        p.modeled_cycles,
        dt.as_secs_f64() * 1e3,
    );
    for b in &r.blocks {
        println!(
            "  block {:<20} {:>10.2} ms {:>8.2} mJ {:>6.1} mW L3 {:>8.2} MB",
            b.name,
            b.latency_ms,
            b.energy_mj,
            b.avg_power_mw,
            b.l3_bytes as f64 / 1e6
        );
    }
    for e in &r.engines {
        println!("  engine {:<12} {:>5.1} %", e.engine, 100.0 * e.utilisation);
    }
    let mut top: Vec<_> = r.layers.iter().collect();
    top.sort_by_key(|l| std::cmp::Reverse(l.cycles));
    for l in top.iter().take(8) {
        println!(
            "  top {:<45} {:<22} {:<12} {:>8.2} ms roof {:>8.2} ms {} L3 {:.2} MB",
            l.name,
            l.kernel,
            l.engine,
            l.cycles as f64 * 1e3 / r.frequency_hz as f64,
            l.roofline_cycles as f64 * 1e3 / r.frequency_hz as f64,
            l.bound,
            l.l3_bytes as f64 / 1e6
        );
    }
    if failure.is_some() {
        println!("  ({} violations recorded leniently)", r.violations.len());
    }
    (r, failure)
}

/// (paper Table 4 seconds, modelled seconds) -> ratio line.
fn compare(what: &str, paper_s: f64, r: &SimReport) {
    let model_s = r.latency_ms / 1e3;
    println!(
        "TABLE {what:<24} paper {paper_s:>7.2} s model {model_s:>9.4} s ratio model/paper {:>6.3}",
        model_s / paper_s
    );
}

#[test]
fn tinydevo_on_gap9_and_gap8() {
    let p346 = load("tinydevo_346x260_patchifier");
    let p240 = load("tinydevo_240x180_patchifier");
    let upd = load("tinydevo_update");
    let o = PlanOptions::default();
    let mut failures = Vec::new();
    let (a, f) = run(&p346, "gap9", &o);
    failures.extend(f);
    let (b, f) = run(&p240, "gap9", &o);
    failures.extend(f);
    let (c, f) = run(&upd, "gap9", &o);
    failures.extend(f);
    compare("TinyDEVO PATCH 346x260", 0.15, &a);
    compare("TinyDEVO PATCH 240x180", 0.06, &b);
    compare("TinyDEVO UPD", 0.35, &c);
    assert!(
        a.total_cycles > b.total_cycles,
        "the larger input takes longer"
    );
    for g in [&p346, &p240, &upd] {
        failures.extend(run(g, "gap8", &o).1);
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
#[ignore = "DEVO's update Program has millions of jobs: minutes in the dev profile; run with --release -- --ignored"]
fn devo_on_gap9() {
    let patch = load("devo_patchifier");
    let upd = load("devo_update");
    // DEVO does not fit the 8 MB EVK (paper: 252 MB peak); model a larger L3.
    let big = PlanOptions {
        l3_bytes: Some(512 << 20),
        ..PlanOptions::default()
    };
    let mut failures = Vec::new();
    let (a, f) = run(&patch, "gap9", &big);
    failures.extend(f);
    compare("DEVO PATCH 346x260", 0.18, &a);
    let (c, f) = run(&upd, "gap9", &big);
    failures.extend(f);
    compare("DEVO UPD", 39.76, &c);
    assert!(failures.is_empty(), "{failures:#?}");
}
