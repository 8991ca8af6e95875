//! `gapc inspect`: per-node shapes, parameters and MACs of a model as written.

use gapc_ir::Graph;
use gapc_passes::stats;
use serde::Serialize;
use std::fmt::Write;

#[derive(Debug, Serialize)]
pub struct InspectReport {
    pub model: String,
    pub nodes: Vec<NodeRow>,
    pub totals: Totals,
}

#[derive(Debug, Serialize)]
pub struct NodeRow {
    pub name: String,
    pub op: String,
    pub output_shapes: Vec<Vec<usize>>,
    pub params: u64,
    pub macs: u64,
}

#[derive(Debug, Serialize)]
pub struct Totals {
    pub params: u64,
    pub macs: u64,
    pub activation_bytes_peak: u64,
}

/// Builds the report for a graph whose shapes are static (after the
/// `fold_constants` stage of canonicalization).
pub fn inspect(g: &Graph) -> InspectReport {
    let nodes: Vec<NodeRow> = g
        .order()
        .iter()
        .map(|&n| {
            let node = g.node(n);
            NodeRow {
                name: node.name.clone(),
                op: node.op.name().to_string(),
                output_shapes: node
                    .outputs
                    .iter()
                    .map(|&o| g.value(o).ty.shape.static_dims().unwrap_or_default())
                    .collect(),
                params: stats::node_params(g, n),
                macs: stats::node_macs(g, n),
            }
        })
        .collect();
    let totals = Totals {
        params: nodes.iter().map(|r| r.params).sum(),
        macs: nodes.iter().map(|r| r.macs).sum(),
        activation_bytes_peak: stats::peak_activation_bytes(g),
    };
    InspectReport {
        model: g.name.clone(),
        nodes,
        totals,
    }
}

/// Human-readable table.
pub fn render_table(r: &InspectReport) -> String {
    let mut s = String::new();
    let name_w = r
        .nodes
        .iter()
        .map(|n| n.name.chars().count())
        .max()
        .unwrap_or(4)
        .clamp(4, 48);
    let op_w = r.nodes.iter().map(|n| n.op.len()).max().unwrap_or(2).max(2);
    let _ = writeln!(
        s,
        "{:>4}  {:<name_w$}  {:<op_w$}  {:<22}  {:>10}  {:>14}",
        "#", "node", "op", "output shape", "params", "MACs"
    );
    for (i, n) in r.nodes.iter().enumerate() {
        let shapes: Vec<String> = n
            .output_shapes
            .iter()
            .map(|d| {
                let parts: Vec<String> = d.iter().map(usize::to_string).collect();
                format!("[{}]", parts.join(","))
            })
            .collect();
        let _ = writeln!(
            s,
            "{:>4}  {:<name_w$}  {:<op_w$}  {:<22}  {:>10}  {:>14}",
            i,
            truncate(&n.name, name_w),
            n.op,
            shapes.join(" "),
            group_digits(n.params),
            group_digits(n.macs)
        );
    }
    let _ = writeln!(
        s,
        "\ntotal: {} nodes, {} params, {} MACs ({:.3} GMAC), peak live activations {} bytes ({:.1} kB)",
        r.nodes.len(),
        group_digits(r.totals.params),
        group_digits(r.totals.macs),
        r.totals.macs as f64 / 1e9,
        group_digits(r.totals.activation_bytes_peak),
        r.totals.activation_bytes_peak as f64 / 1024.0
    );
    s
}

fn truncate(s: &str, w: usize) -> String {
    if s.chars().count() <= w {
        s.to_string()
    } else {
        let tail: String = s
            .chars()
            .rev()
            .take(w - 1)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        format!("…{tail}")
    }
}

/// 1234567 → "1,234,567".
pub fn group_digits(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::with_capacity(s.len() + s.len() / 3);
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}
