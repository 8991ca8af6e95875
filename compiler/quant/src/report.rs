//! Accuracy report: per-layer and per-output SQNR, max abs error and storage
//! type, measured against the f32 interpreter on held-out samples.

use crate::ptq::{QuantizedGraph, Storage};
use crate::reference::{run_reference, to_f32};
use crate::QuantError;
use gapc_ir::{EntityRef, Graph, NodeId, Tensor, ValueId};
use half::bf16;
use std::collections::BTreeMap;
use std::fmt::Write;

/// Error statistics of one value over all evaluation samples.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ErrorStats {
    pub name: String,
    pub node: String,
    pub op: String,
    pub precision: String,
    pub storage: String,
    /// 10·log10(Σref² / Σ(ref − q)²); `None` when the error is exactly 0.
    pub sqnr_db: Option<f64>,
    pub max_abs_err: f64,
    pub max_abs_ref: f64,
    /// Elements whose reference lies beyond the storage type's finite range
    /// and whose quantized value is the infinity of the same sign (a −FLT_MAX
    /// sentinel in fp16: the init of a max-scatter). Left out of the SQNR.
    pub saturated: usize,
    /// Largest finite magnitude of the storage type (∞ for f32/int8).
    #[serde(skip)]
    finite_max: f64,
    #[serde(skip)]
    sig: f64,
    #[serde(skip)]
    noise: f64,
}

impl ErrorStats {
    fn add(&mut self, r: &[f32], q: &[f32]) {
        for (&a, &b) in r.iter().zip(q) {
            let (a, b) = (a as f64, b as f64);
            if !a.is_finite() {
                continue;
            }
            if b.is_infinite() && b.signum() == a.signum() && a.abs() > self.finite_max {
                self.saturated += 1;
                continue;
            }
            let d = if b.is_finite() { a - b } else { f64::INFINITY };
            self.sig += a * a;
            self.noise += d * d;
            self.max_abs_err = self.max_abs_err.max(d.abs());
            self.max_abs_ref = self.max_abs_ref.max(a.abs());
        }
    }
    fn finish(&mut self) {
        self.sqnr_db = if self.noise > 0.0 {
            Some(10.0 * (self.sig / self.noise).log10())
        } else {
            None
        };
    }
}

#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct QuantReport {
    pub model: String,
    pub observer: String,
    pub weight_bits: u8,
    pub calib_samples: usize,
    pub eval_samples: usize,
    pub conversions: usize,
    pub outputs: Vec<ErrorStats>,
    /// Node outputs in graph order (cumulative error: upstream loss included).
    pub layers: Vec<ErrorStats>,
    pub notices: Vec<String>,
}

/// Runs f32 and quantized graphs on `samples` and compares every float
/// value of the canonical graph `g` (ids shared with `qg.graph`).
pub fn evaluate(
    g: &Graph,
    qg: &QuantizedGraph,
    samples: &[Vec<(String, Tensor)>],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<QuantReport, QuantError> {
    let mut layer: BTreeMap<ValueId, ErrorStats> = BTreeMap::new();
    let mut outs: Vec<ErrorStats> = g
        .outputs
        .iter()
        .map(|&o| ErrorStats {
            name: g.value(o).name.clone(),
            storage: qg.values[o].name(),
            finite_max: finite_max(&qg.values[o]),
            ..ErrorStats::default()
        })
        .collect();
    for (i, sample) in samples.iter().enumerate() {
        let mut reference: BTreeMap<ValueId, Vec<f32>> = BTreeMap::new();
        let f = gapc_interp::run_traced(g, sample, &mut |n: NodeId, ts: &[Tensor]| {
            for (&v, t) in g.node(n).outputs.iter().zip(ts) {
                if let Some(x) = t.as_f32() {
                    reference.insert(v, x.to_vec());
                }
            }
        })?;
        let q = run_reference(qg, sample, &mut |n: NodeId, ts: &[Tensor]| {
            for (&v, t) in qg.graph.node(n).outputs.iter().zip(ts) {
                if v.index() >= qg.original_values {
                    continue;
                }
                let (Some(r), Some(x)) = (reference.get(&v), to_f32(t, &qg.values[v])) else {
                    continue;
                };
                let e = layer.entry(v).or_insert_with(|| ErrorStats {
                    name: g.value(v).name.clone(),
                    node: g.node(n).name.clone(),
                    op: g.node(n).op.name().to_string(),
                    precision: qg
                        .prec
                        .get(&n)
                        .map(|p| p.name())
                        .unwrap_or("f32")
                        .to_string(),
                    storage: qg.values[v].name(),
                    finite_max: finite_max(&qg.values[v]),
                    ..ErrorStats::default()
                });
                e.add(r, &x);
            }
        })?;
        for (k, &o) in g.outputs.iter().enumerate() {
            let (Some((_, ft)), Some((_, qt))) = (f.get(k), q.get(k)) else {
                continue;
            };
            if let (Some(r), Some(x)) = (ft.as_f32(), to_f32(qt, &qg.values[o])) {
                outs[k].add(r, &x);
            }
        }
        progress(i + 1, samples.len());
    }
    for o in outs.iter_mut() {
        o.finish();
    }
    let mut layers: Vec<ErrorStats> = Vec::new();
    for &n in g.order() {
        for v in &g.node(n).outputs {
            if let Some(mut e) = layer.remove(v) {
                e.finish();
                layers.push(e);
            }
        }
    }
    Ok(QuantReport {
        model: g.name.clone(),
        eval_samples: samples.len(),
        conversions: qg.conversions,
        outputs: outs,
        layers,
        notices: qg.notices.clone(),
        weight_bits: qg.weight_bits,
        ..QuantReport::default()
    })
}

fn finite_max(s: &Storage) -> f64 {
    match s {
        Storage::F16 => 65504.0,
        Storage::BF16 => bf16::MAX.to_f64(),
        _ => f64::INFINITY,
    }
}

fn db(x: Option<f64>) -> String {
    match x {
        Some(v) => format!("{v:.2}"),
        None => "exact".into(),
    }
}

impl QuantReport {
    /// The `n` layers with the lowest SQNR.
    pub fn worst_layers(&self, n: usize) -> Vec<&ErrorStats> {
        let mut v: Vec<&ErrorStats> = self.layers.iter().filter(|e| e.sqnr_db.is_some()).collect();
        v.sort_by(|a, b| {
            a.sqnr_db
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.sqnr_db.unwrap_or(f64::INFINITY))
                .then(a.name.cmp(&b.name))
        });
        v.truncate(n);
        v
    }

    /// Markdown with numbers rounded to 0.01 dB (deterministic).
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# Quantization report: {}\n", self.model);
        let _ = writeln!(
            s,
            "observer {}, weights {} bit, {} calibration / {} evaluation samples, {} conversion nodes\n",
            self.observer, self.weight_bits, self.calib_samples, self.eval_samples, self.conversions
        );
        let _ = writeln!(s, "## Outputs\n\n| output | storage | SQNR dB | max abs err | max abs ref |\n|---|---|---|---|---|");
        for o in &self.outputs {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.4} | {:.4} |",
                o.name,
                o.storage,
                db(o.sqnr_db),
                o.max_abs_err,
                o.max_abs_ref
            );
        }
        let _ = writeln!(s, "\n## Worst layers\n\n| value | node | op | precision | SQNR dB |\n|---|---|---|---|---|");
        for e in self.worst_layers(5) {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} |",
                e.name,
                e.node,
                e.op,
                e.precision,
                db(e.sqnr_db)
            );
        }
        let _ = writeln!(s, "\n## Layers (cumulative error)\n\n| value | op | precision | storage | SQNR dB | max abs err |\n|---|---|---|---|---|---|");
        for e in &self.layers {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {:.4} |",
                e.name,
                e.op,
                e.precision,
                e.storage,
                db(e.sqnr_db),
                e.max_abs_err
            );
        }
        let saturated: Vec<&ErrorStats> = self
            .outputs
            .iter()
            .chain(&self.layers)
            .filter(|e| e.saturated > 0)
            .collect();
        if !saturated.is_empty() {
            let _ = writeln!(
                s,
                "\n## Saturated sentinels (left out of the SQNR)\n\n| value | storage | elements |\n|---|---|---|"
            );
            for e in saturated {
                let _ = writeln!(s, "| {} | {} | {} |", e.name, e.storage, e.saturated);
            }
        }
        if !self.notices.is_empty() {
            let _ = writeln!(s, "\n## Notices\n");
            for n in &self.notices {
                let _ = writeln!(s, "- {n}");
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_sign_infinity_beyond_the_storage_range_is_a_saturated_sentinel() {
        let mut e = ErrorStats {
            finite_max: finite_max(&Storage::F16),
            ..ErrorStats::default()
        };
        e.add(&[-3.4e38, 1.0], &[f32::NEG_INFINITY, 1.0]);
        e.finish();
        assert_eq!((e.saturated, e.sqnr_db), (1, None));
        // The wrong sign, or a reference the storage can hold, is an error.
        e.add(&[-3.4e38, 100.0], &[f32::INFINITY, f32::INFINITY]);
        e.finish();
        assert_eq!(e.saturated, 1);
        assert_eq!(e.sqnr_db, Some(f64::NEG_INFINITY));
        // f32/int8 storage has no sentinel rule.
        let mut e = ErrorStats {
            finite_max: finite_max(&Storage::F32),
            ..ErrorStats::default()
        };
        e.add(&[-3.4e38], &[f32::NEG_INFINITY]);
        e.finish();
        assert_eq!((e.saturated, e.sqnr_db), (0, Some(f64::NEG_INFINITY)));
    }
}
