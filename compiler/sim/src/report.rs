//! The simulation report (serialised as report.json) and its markdown form.

use serde::Serialize;
use std::fmt::Write;

/// Bytes per memory level, serialised as `{"L1": .., "L2": .., "L3": ..}`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct PerLevel {
    #[serde(rename = "L1")]
    pub l1: u64,
    #[serde(rename = "L2")]
    pub l2: u64,
    #[serde(rename = "L3")]
    pub l3: u64,
}

impl PerLevel {
    pub fn get(&self, i: usize) -> u64 {
        match i {
            0 => self.l1,
            1 => self.l2,
            _ => self.l3,
        }
    }
    pub fn set(&mut self, i: usize, v: u64) {
        match i {
            0 => self.l1 = v,
            1 => self.l2 = v,
            _ => self.l3 = v,
        }
    }
}

/// The peak of one level: when it happens and what is live then.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LevelPeak {
    pub level: &'static str,
    pub bytes: u64,
    /// Cycle at which the peak is first reached (issue time of `job`).
    pub cycle: u64,
    pub job: u32,
    /// Layer whose job range contains `job` ("" if none).
    pub layer: String,
    /// Buffers live at the peak, largest first (at most 10).
    pub live: Vec<LiveBuffer>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LiveBuffer {
    pub name: String,
    pub bytes: u64,
}

/// Busy time of one engine.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EngineUsage {
    pub engine: &'static str,
    pub busy_cycles: u64,
    /// busy / total.
    pub utilisation: f64,
    /// Energy of this engine's power increment over its busy time (mJ).
    pub energy_mj: f64,
}

/// How much of the time compute and data movement run together.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Overlap {
    /// Cycles with any compute engine (workers or NE16) busy.
    pub compute_cycles: u64,
    /// Cycles with any DMA engine (cluster DMA or L3) busy.
    pub dma_cycles: u64,
    /// Cycles with both.
    pub overlapped_cycles: u64,
    /// Cycles with neither (controller-only work, fork/barrier outside kernels, waits on nothing).
    pub idle_cycles: u64,
}

/// One layer of the Program, as simulated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LayerReport {
    pub name: String,
    pub op: String,
    pub engine: String,
    pub kernel: String,
    pub block: String,
    /// Controller-timeline window of the layer: from its first job's issue to the
    /// next layer's first issue (the last layer: to the end). Windows partition
    /// the total, so layer cycles sum to `total_cycles`.
    pub start_cycle: u64,
    pub cycles: u64,
    pub macs: u64,
    /// Bytes moved between L3 and L2 by the layer's jobs.
    pub l3_bytes: u64,
    /// Bytes moved between L2 and L1.
    pub l2l1_bytes: u64,
    /// Busy cycles of the compute engines (workers, NE16) on the layer's jobs.
    pub compute_cycles: u64,
    /// Busy cycles of the cluster DMA and the L3 interface on the layer's jobs.
    pub cldma_cycles: u64,
    pub l3_cycles: u64,
    /// max(compute-only, memory-only) time: no schedule can beat it.
    pub roofline_cycles: u64,
    /// "compute" or "memory": which side of the roofline is larger.
    pub bound: &'static str,
    pub tiles: u32,
    pub jobs: u32,
    /// Planner's own estimate, for comparison.
    pub planner_cycles: u64,
    /// Highest bytes live per level during the layer's jobs.
    pub live_peak: PerLevel,
    pub energy_mj: f64,
    /// Smallest L1 / L2 footprint with which the layer can run at all (bytes),
    /// from the planner.
    pub l1_min: u64,
    pub l2_min: u64,
    /// Why the planner put the layer on its engine.
    pub placement_reason: String,
}

/// A named group of layers.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BlockReport {
    pub name: String,
    pub layers: u32,
    pub cycles: u64,
    pub latency_ms: f64,
    pub macs: u64,
    pub l3_bytes: u64,
    pub energy_mj: f64,
    /// energy / latency.
    pub avg_power_mw: f64,
}

/// One complete event of the Chrome/Perfetto trace (cycles; converted to µs on output).
#[derive(Clone, Debug, PartialEq)]
pub struct TraceEvent {
    pub track: usize,
    pub name: String,
    pub start: u64,
    pub dur: u64,
    pub layer: String,
}

/// The result of simulating a Program.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SimReport {
    pub program: String,
    pub target: String,
    pub frequency_hz: u64,
    pub total_cycles: u64,
    pub latency_ms: f64,
    pub energy_mj: f64,
    pub avg_power_mw: f64,
    pub peak_bytes: PerLevel,
    pub peaks: Vec<LevelPeak>,
    pub engines: Vec<EngineUsage>,
    pub overlap: Overlap,
    pub blocks: Vec<BlockReport>,
    pub layers: Vec<LayerReport>,
    pub jobs: u32,
    /// Dynamic-check violations recorded in lenient mode (`SimOptions::strict`
    /// false); always empty in strict mode, where the first one is an error.
    pub violations: Vec<String>,
    /// Track names of the trace, index = `TraceEvent::track`.
    #[serde(skip)]
    pub tracks: Vec<&'static str>,
    #[serde(skip)]
    pub trace: Vec<TraceEvent>,
}

impl SimReport {
    /// report.json (deterministic: struct field order, Vec order, ryu floats).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

fn ms(r: &SimReport, cycles: u64) -> f64 {
    cycles as f64 * 1e3 / r.frequency_hz.max(1) as f64
}

fn kb(b: u64) -> String {
    format!("{:.1}", b as f64 / 1024.0)
}

/// report.md: summary, engine utilisation, blocks, top-10 layers, all layers.
pub fn render_markdown(r: &SimReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Simulation: {} on {}\n", r.program, r.target);
    let _ = writeln!(s, "| metric | value |\n|---|---|");
    let _ = writeln!(s, "| clock | {:.0} MHz |", r.frequency_hz as f64 / 1e6);
    let _ = writeln!(s, "| total cycles | {} |", r.total_cycles);
    let _ = writeln!(s, "| latency | {:.3} ms |", r.latency_ms);
    let _ = writeln!(s, "| energy | {:.3} mJ |", r.energy_mj);
    let _ = writeln!(s, "| average power | {:.1} mW |", r.avg_power_mw);
    for p in &r.peaks {
        let _ = writeln!(
            s,
            "| peak {} | {} kB at cycle {} (job {}, layer `{}`) |",
            p.level,
            kb(p.bytes),
            p.cycle,
            p.job,
            p.layer
        );
    }
    let o = &r.overlap;
    let _ = writeln!(
        s,
        "| compute / DMA / overlapped / idle cycles | {} / {} / {} / {} |",
        o.compute_cycles, o.dma_cycles, o.overlapped_cycles, o.idle_cycles
    );
    let _ = writeln!(s, "| jobs | {} |\n", r.jobs);
    if !r.violations.is_empty() {
        let _ = writeln!(s, "## Violations ({})\n", r.violations.len());
        for v in &r.violations {
            let _ = writeln!(s, "- {v}");
        }
        let _ = writeln!(s);
    }

    let _ = writeln!(s, "## Engine utilisation\n");
    let _ = writeln!(
        s,
        "| engine | busy cycles | utilisation | energy mJ |\n|---|---:|---:|---:|"
    );
    for e in &r.engines {
        let _ = writeln!(
            s,
            "| {} | {} | {:.1} % | {:.3} |",
            e.engine,
            e.busy_cycles,
            100.0 * e.utilisation,
            e.energy_mj
        );
    }

    let _ = writeln!(s, "\n## Blocks\n");
    let _ = writeln!(
        s,
        "| block | layers | cycles | ms | MMAC | L3 MB | mJ | mW |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for b in &r.blocks {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {:.3} | {:.2} | {:.3} | {:.3} | {:.1} |",
            b.name,
            b.layers,
            b.cycles,
            b.latency_ms,
            b.macs as f64 / 1e6,
            b.l3_bytes as f64 / 1e6,
            b.energy_mj,
            b.avg_power_mw
        );
    }

    let _ = writeln!(s, "\n## Top 10 layers by cycles\n");
    let _ = writeln!(
        s,
        "| # | layer | op | engine | cycles | % | bound |\n|---:|---|---|---|---:|---:|---|"
    );
    let mut idx: Vec<usize> = (0..r.layers.len()).collect();
    idx.sort_by(|&a, &b| r.layers[b].cycles.cmp(&r.layers[a].cycles).then(a.cmp(&b)));
    for (rank, &i) in idx.iter().take(10).enumerate() {
        let l = &r.layers[i];
        let _ = writeln!(
            s,
            "| {} | `{}` | {} | {} | {} | {:.1} | {} |",
            rank + 1,
            l.name,
            l.op,
            l.engine,
            l.cycles,
            100.0 * l.cycles as f64 / r.total_cycles.max(1) as f64,
            l.bound
        );
    }

    let _ = writeln!(s, "\n## Layers (program order)\n");
    let _ = writeln!(
        s,
        "| layer | op | engine | kernel | tiles | cycles | ms | MMAC | roofline | bound | L3 kB | L2↔L1 kB | planner |\n|---|---|---|---|---:|---:|---:|---:|---:|---|---:|---:|---:|"
    );
    for l in &r.layers {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} | {:.3} | {:.2} | {} | {} | {} | {} | {} |",
            l.name,
            l.op,
            l.engine,
            l.kernel,
            l.tiles,
            l.cycles,
            ms(r, l.cycles),
            l.macs as f64 / 1e6,
            l.roofline_cycles,
            l.bound,
            kb(l.l3_bytes),
            kb(l.l2l1_bytes),
            l.planner_cycles
        );
    }

    let _ = writeln!(s, "\n## Placement and minimum memory per layer\n");
    let _ = writeln!(
        s,
        "| layer | engine | min L1 kB | min L2 kB | why |\n|---|---|---:|---:|---|"
    );
    for l in &r.layers {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} |",
            l.name,
            l.engine,
            kb(l.l1_min),
            kb(l.l2_min),
            l.placement_reason.replace('|', "/")
        );
    }
    s
}
