//! gapc-sim: a cycle-approximate, event-driven model of a gapc [`Program`]
//! running on a GAP target (docs/cycle-model.md).
//!
//! [`simulate`] validates the Program (`gapc_program::validate_program`),
//! replays its jobs over the engines (cluster controller, worker team, NE16
//! with its job contexts, cluster DMA, L3 interface) with dynamic checks the
//! static validator cannot do (reads of bytes never written during the
//! buffer's life, reads of data still in flight), and returns a
//! [`SimReport`]: total and per-layer/per-block cycles, engine busy time and
//! compute/DMA overlap, peak live bytes per level, a roofline bound per layer
//! and energy. [`render_markdown`], [`chrome_trace`] and [`check_budgets`]
//! turn it into report.md, trace.json and budget diagnostics.
//!
//! Deterministic: no hashing reaches the output; the same Program gives
//! byte-identical JSON. Nothing here prints or touches files.

mod budget;
pub mod cost;
mod engine;
mod regions;
mod report;
mod trace;

pub use budget::{check_budgets, BudgetMiss, Budgets, Offender};
pub use engine::{default_block, glob_match, simulate, TRACKS};
pub use report::*;
pub use trace::chrome_trace;

use gapc_program::{BufferId, JobId, ProgramError};

/// Simulation options.
#[derive(Clone, Debug)]
pub struct SimOptions {
    /// `(block name, pattern)`: a layer belongs to the first block whose
    /// pattern matches its ONNX name (a glob with `*`/`?`, else a name prefix).
    /// Unmatched layers fall back to the first path component of their name.
    pub blocks: Vec<(String, String)>,
    /// Record trace events (for [`chrome_trace`]).
    pub trace: bool,
    /// Dynamic-check violations are errors (default). When false they are
    /// collected in [`SimReport::violations`] and the replay goes on, so that a
    /// buggy Program can still be timed; static validation is always an error.
    pub strict: bool,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            blocks: Vec::new(),
            trace: true,
            strict: true,
        }
    }
}

/// A Program the simulator refuses: each is a planner bug.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("program was planned for '{program}' but simulated on '{target}'")]
    TargetMismatch { program: String, target: String },
    #[error("program fails validation ({count} errors); first: {first} (layer '{layer}')")]
    Invalid {
        count: usize,
        first: Box<ProgramError>,
        layer: String,
    },
    #[error("job {job} (layer '{layer}') reads buffer {buffer} '{name}' bytes [{start:#x},{end:#x}) that nothing wrote during its live range")]
    ReadUninitialized {
        job: JobId,
        buffer: BufferId,
        name: String,
        start: u64,
        end: u64,
        layer: String,
    },
    #[error("job {job} (layer '{layer}') reads buffer {buffer} '{name}' at cycle {at}, but job {writer} writing it completes only at cycle {ready}")]
    ReadBeforeComplete {
        job: JobId,
        buffer: BufferId,
        name: String,
        writer: JobId,
        ready: u64,
        at: u64,
        layer: String,
    },
    #[error("job {job} (layer '{layer}'): cannot cost: {why}")]
    Cost {
        job: JobId,
        layer: String,
        why: String,
    },
}

#[cfg(test)]
mod tests;
