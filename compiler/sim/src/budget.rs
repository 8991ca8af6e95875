//! Latency and memory budgets: which are missed, by how much, and which
//! layers are to blame.

use crate::SimReport;
use serde::Serialize;

/// Limits to check; `None` means no budget for that quantity.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Budgets {
    pub max_latency_ms: Option<f64>,
    pub max_l1: Option<u64>,
    pub max_l2: Option<u64>,
    pub max_l3: Option<u64>,
}

/// A layer that contributes to a missed budget.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Offender {
    pub layer: String,
    /// Cycles (latency) or bytes live during the layer (memory).
    pub value: f64,
    /// Share of the achieved total (latency) or of the peak (memory), 0..1.
    pub share: f64,
}

/// One missed budget.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BudgetMiss {
    /// `latency_ms`, `L1`, `L2` or `L3`.
    pub budget: &'static str,
    /// `ms` or `bytes`.
    pub unit: &'static str,
    pub limit: f64,
    pub achieved: f64,
    /// achieved − limit (> 0).
    pub shortfall: f64,
    /// Top 5: by cycles for latency, by bytes live at the level for memory.
    pub offenders: Vec<Offender>,
}

fn top5(mut v: Vec<(usize, f64, String)>, total: f64) -> Vec<Offender> {
    v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    v.into_iter()
        .take(5)
        .map(|(_, value, layer)| Offender {
            layer,
            value,
            share: if total > 0.0 { value / total } else { 0.0 },
        })
        .collect()
}

/// Every budget of `b` that `r` misses, in the order latency, L1, L2, L3.
pub fn check_budgets(r: &SimReport, b: &Budgets) -> Vec<BudgetMiss> {
    let mut out = Vec::new();
    if let Some(limit) = b.max_latency_ms {
        if r.latency_ms > limit {
            let v = r
                .layers
                .iter()
                .enumerate()
                .map(|(i, l)| (i, l.cycles as f64, l.name.clone()))
                .collect();
            out.push(BudgetMiss {
                budget: "latency_ms",
                unit: "ms",
                limit,
                achieved: r.latency_ms,
                shortfall: r.latency_ms - limit,
                offenders: top5(v, r.total_cycles as f64),
            });
        }
    }
    for (i, (name, limit)) in [("L1", b.max_l1), ("L2", b.max_l2), ("L3", b.max_l3)]
        .into_iter()
        .enumerate()
    {
        let Some(limit) = limit else { continue };
        let achieved = r.peak_bytes.get(i);
        if achieved > limit {
            let v = r
                .layers
                .iter()
                .enumerate()
                .map(|(k, l)| (k, l.live_peak.get(i) as f64, l.name.clone()))
                .collect();
            out.push(BudgetMiss {
                budget: name,
                unit: "bytes",
                limit: limit as f64,
                achieved: achieved as f64,
                shortfall: (achieved - limit) as f64,
                offenders: top5(v, achieved as f64),
            });
        }
    }
    out
}
