//! `gapc compile`: canonicalize, assign precisions, plan for a target, and
//! write the Program with its memory map (and, with the simulator, the
//! latency/energy report and trace).

use anyhow::{bail, Context, Result};
use gapc_ir::{EntityRef, Graph};
use gapc_program::{level_name, Program};
use serde::Serialize;

/// One buffer of `memory_map.json`.
#[derive(Debug, Serialize)]
pub struct MapEntry {
    pub name: String,
    pub level: &'static str,
    pub offset: u64,
    pub bytes: u64,
    pub end: u64,
    pub kind: String,
    pub align: u64,
    pub first_job: usize,
    pub last_job: usize,
}

/// Per-level usage in `memory_map.json`.
#[derive(Debug, Serialize)]
pub struct LevelEntry {
    pub level: &'static str,
    pub usable: u64,
    pub lower_bound: u64,
    pub peak: u64,
}

#[derive(Debug, Serialize)]
pub struct MemoryMap {
    pub program: String,
    pub target: String,
    pub levels: Vec<LevelEntry>,
    pub buffers: Vec<MapEntry>,
}

/// The static memory map of a Program: every buffer with its level, offset
/// and lifetime, buffers sorted by (level, offset, name) so the file reads
/// like a linker map.
pub fn memory_map(p: &Program) -> MemoryMap {
    let mut buffers: Vec<MapEntry> = p
        .buffers
        .values()
        .map(|b| MapEntry {
            name: b.name.clone(),
            level: level_name(b.level),
            offset: b.offset,
            bytes: b.bytes,
            end: b.offset + b.bytes,
            kind: format!("{:?}", b.kind),
            align: b.align,
            first_job: b.live.0.index(),
            last_job: b.live.1.index(),
        })
        .collect();
    buffers.sort_by(|a, b| (a.level, a.offset, &a.name).cmp(&(b.level, b.offset, &b.name)));
    MemoryMap {
        program: p.name.clone(),
        target: p.target.clone(),
        levels: p
            .memory
            .iter()
            .map(|u| LevelEntry {
                level: level_name(u.level),
                usable: u.usable,
                lower_bound: u.lower_bound,
                peak: u.peak,
            })
            .collect(),
        buffers,
    }
}

/// What `gapc compile` was asked, kept as `OUT/compile.json` so that
/// `gapc simulate OUT` can rebuild the same Program (planning is
/// deterministic) and simulate it with other budgets or blocks.
#[derive(Debug, Serialize, serde::Deserialize)]
pub struct Recorded {
    pub model: std::path::PathBuf,
    pub target: String,
    pub dims: Vec<String>,
    pub engines: Vec<String>,
    pub l1_usable: Option<String>,
    pub l2_usable: Option<String>,
    pub l3_bytes: Option<String>,
    /// Quantization flags (`--calib` and friends); without `--calib` the
    /// default precision policy is used.
    #[serde(default)]
    pub quant: Option<crate::quantize::QuantFlags>,
}

/// The planner's precision table restricted to the canonical graph `g`.
///
/// The quantized graph is `g` plus explicit conversion nodes (ids appended
/// after `g`'s), so `g`'s nodes and values keep their ids; the planner plans
/// `g` and inserts its own conversion layers wherever a kernel reads a value
/// stored in another type.
pub fn precisions_for_graph(g: &Graph, p: gapc_program::Precisions) -> gapc_program::Precisions {
    let mut out = gapc_program::Precisions::default();
    for &n in g.order() {
        if let Some(&e) = p.node.get(&n) {
            out.node.insert(n, e);
        }
    }
    for (v, _) in g.values.iter() {
        if let Some(&d) = p.value.get(&v) {
            out.value.insert(v, d);
        }
    }
    out
}

/// int8 conv/linear nodes whose quantized parameters NE16 cannot compute
/// exactly (its normquant keeps 32 bits of `acc·scale`), by ONNX name, with
/// the reason; the planner keeps them on the cluster.
pub fn ne16_inexact(
    g: &Graph,
    qg: &gapc_quant::QuantizedGraph,
) -> std::collections::BTreeMap<String, String> {
    g.order()
        .iter()
        .filter(|&&n| matches!(qg.nodes.get(n), Some(gapc_quant::NodeQuant::Linear { .. })))
        .filter_map(|&n| {
            gapc_codegen::ne16_exact(qg, n)
                .err()
                .map(|why| (g.node(n).name.clone(), why))
        })
        .collect()
}

/// A C identifier from a model path: the file stem with every other
/// character replaced by '_' (and a leading '_' before a digit).
pub fn net_name_of(model: &std::path::Path) -> String {
    let stem = model
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut s: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert(0, '_');
    }
    s
}

/// The budget table printed when `--max-*` limits are missed.
pub fn render_budget_misses(misses: &[gapc_sim::BudgetMiss]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    for m in misses {
        let fmt = |v: f64| {
            if m.unit == "ms" {
                format!("{v:.2} ms")
            } else {
                format!("{} B", crate::inspect::group_digits(v.round() as u64))
            }
        };
        let _ = writeln!(
            s,
            "budget missed: {} is {}, limit {} (over by {})",
            m.budget,
            fmt(m.achieved),
            fmt(m.limit),
            fmt(m.shortfall)
        );
        let what = if m.unit == "ms" {
            "cycles"
        } else {
            "bytes live"
        };
        let _ = writeln!(s, "  {:<48} {:>16} {:>7}", "worst layers", what, "share");
        for o in &m.offenders {
            let _ = writeln!(
                s,
                "  {:<48} {:>16} {:>6.1}%",
                o.layer,
                crate::inspect::group_digits(o.value.round() as u64),
                o.share * 100.0
            );
        }
    }
    s
}

/// Parses `GLOB=ne16|cluster` engine overrides.
pub fn parse_engine_overrides(flags: &[String]) -> Result<Vec<(String, gapc_plan::EngineChoice)>> {
    flags
        .iter()
        .map(|f| {
            let Some((glob, engine)) = f.rsplit_once('=') else {
                bail!("--engine '{f}' is not of the form GLOB=ne16|cluster");
            };
            let e = match engine.trim() {
                "ne16" | "NE16" => gapc_plan::EngineChoice::Ne16,
                "cluster" => gapc_plan::EngineChoice::Cluster,
                other => bail!("--engine {f}: unknown engine '{other}' (ne16 or cluster)"),
            };
            Ok((glob.to_string(), e))
        })
        .collect()
}

/// Parses a byte size: `92160`, `90k`/`90kB`/`90KiB` (×1024), `1.5M`/`1.5MB` (×1024²).
pub fn parse_bytes(s: &str) -> Result<u64> {
    let t = s.trim();
    let lower = t.to_ascii_lowercase();
    let (num, mul) = if let Some(n) = lower
        .strip_suffix("kib")
        .or_else(|| lower.strip_suffix("kb"))
        .or_else(|| lower.strip_suffix('k'))
    {
        (n, 1024.0)
    } else if let Some(n) = lower
        .strip_suffix("mib")
        .or_else(|| lower.strip_suffix("mb"))
        .or_else(|| lower.strip_suffix('m'))
    {
        (n, 1024.0 * 1024.0)
    } else {
        (lower.strip_suffix('b').unwrap_or(&lower), 1.0)
    };
    let v: f64 = num
        .trim()
        .parse()
        .with_context(|| format!("'{s}' is not a size (examples: 92160, 90k, 1.5M)"))?;
    if !(v.is_finite() && v >= 0.0) {
        bail!("'{s}' is not a size");
    }
    Ok((v * mul).round() as u64)
}

/// Graph-level sanity before planning: the back end needs a canonical graph.
pub fn check_canonical(g: &Graph) -> Result<()> {
    for &n in g.order() {
        for &o in &g.node(n).outputs {
            if !g.value(o).ty.shape.is_static() {
                bail!(
                    "internal error (gapc bug): {} has a non-static output shape after canonicalization",
                    g.describe_node(n)
                );
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_bytes("92160").unwrap(), 92160);
        assert_eq!(parse_bytes("90k").unwrap(), 92160);
        assert_eq!(parse_bytes("90KiB").unwrap(), 92160);
        assert_eq!(parse_bytes("1.5M").unwrap(), 1572864);
        assert!(parse_bytes("lots").is_err());
        assert!(parse_bytes("-1k").is_err());
    }
}
