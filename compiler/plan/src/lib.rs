//! gapc-plan: placement (NE16 | cluster), tiling (L3/L2/L1 with double
//! buffering), scheduling and static memory planning into a
//! [`gapc_program::Program`]. See docs/backend.md.
//!
//! `plan` runs: storage conversions (convert.rs) → precision check → placement per node → tiling model per layer
//! → home level per tensor (L2, evicting to L3 what does not fit) → tile
//! choice per layer (minimal modelled cycles that fits L1) → job emission →
//! lifetimes → best-fit offsets per level. No printing, no file IO.

mod convert;
mod cost;
mod custom;
mod emit;
mod memory;
mod model;
mod place;

pub use memory::{assign_offsets, lower_bound, Item};
pub use place::{glob_match, Placement};

use gapc_ir::{Graph, NodeId};
use gapc_program::{Precisions, Program};
use gapc_target::Target;

/// Engine a user can force for nodes whose name matches a glob.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EngineChoice {
    Ne16,
    Cluster,
}

/// Planner options.
#[derive(Clone, Debug, Default)]
pub struct PlanOptions {
    /// `(glob over ONNX node names, engine)`; the last matching entry wins.
    pub engine_overrides: Vec<(String, EngineChoice)>,
    /// Usable L1 bytes (default: the target's; must not exceed it).
    pub l1_usable: Option<u64>,
    /// Usable L2 bytes (default: the target's; must not exceed it).
    pub l2_usable: Option<u64>,
    /// L3 bytes (default: the target's; may be larger to model a bigger board).
    pub l3_bytes: Option<u64>,
    /// Nodes (by ONNX name) whose quantized parameters NE16 cannot compute
    /// exactly, with the reason; they stay on the cluster.
    pub ne16_inexact: std::collections::BTreeMap<String, String>,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    #[error("layer '{layer}' does not fit {level}: needs {needed} bytes, {available} available (short by {shortfall})")]
    DoesNotFit {
        layer: String,
        level: &'static str,
        needed: u64,
        available: u64,
        shortfall: u64,
    },
    #[error("layer '{layer}': {precision} requested but {target} has no fp16/bf16 hardware; use int8 (Precisions::default_policy_for)")]
    PrecisionUnavailable {
        layer: String,
        precision: String,
        target: String,
    },
    #[error("{what}: {value} exceeds the target's {limit}")]
    BadOption {
        what: &'static str,
        value: u64,
        limit: u64,
    },
    #[error("layer '{layer}': {why}")]
    Unsupported { layer: String, why: String },
}

/// Placement of every live node (for reports and tests).
pub fn placements(
    g: &Graph,
    precisions: &Precisions,
    target: &Target,
    opts: &PlanOptions,
) -> Vec<(NodeId, Placement)> {
    g.order()
        .iter()
        .map(|&n| (n, place::place(g, n, precisions.exec(n), target, opts)))
        .collect()
}

/// Plans `graph` for `target`.
pub fn plan(
    graph: &Graph,
    precisions: &Precisions,
    target: &Target,
    opts: &PlanOptions,
) -> Result<Program, PlanError> {
    plan_full(graph, precisions, target, opts).map(|p| p.program)
}

/// A Program with the graph it was planned from: the caller's graph plus the
/// storage conversions the planner inserted (`Op::Cast` nodes appended after
/// the caller's ids, so every caller id stays valid), and the precisions of
/// that graph. Code generation needs the planned graph: the Program's
/// conversion layers name nodes only it has.
#[derive(Clone, Debug)]
pub struct Planned {
    pub program: Program,
    pub graph: Graph,
    pub precisions: Precisions,
    /// Inserted conversion node -> the consumer it serves.
    pub conversions: std::collections::BTreeMap<NodeId, NodeId>,
}

/// [`plan`], keeping the planned graph.
pub fn plan_full(
    graph: &Graph,
    precisions: &Precisions,
    target: &Target,
    opts: &PlanOptions,
) -> Result<Planned, PlanError> {
    custom::check(graph, precisions, target, opts)?;
    match convert::insert_conversions(graph, precisions) {
        Some(c) => {
            let program = emit::plan(&c.graph, &c.precs, target, opts, &c.inserted)?;
            Ok(Planned {
                program,
                conversions: c.inserted.iter().map(|(k, v)| (*k, v.consumer)).collect(),
                graph: c.graph,
                precisions: c.precs,
            })
        }
        None => Ok(Planned {
            program: emit::plan(graph, precisions, target, opts, &Default::default())?,
            graph: graph.clone(),
            precisions: precisions.clone(),
            conversions: Default::default(),
        }),
    }
}
