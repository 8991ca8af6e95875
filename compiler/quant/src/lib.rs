//! Quantization for gapc: calibration over the f32 interpreter, int8
//! post-training quantization with NE16 arithmetic, precision assignment
//! (int8 / fp16 / bf16 / f32 per node, with overrides), and the bit-exact
//! reference executor of the quantized graph.
//!
//! Pipeline position: canonicalize → **quantize** → plan. Input is a
//! canonical graph (static shapes, NHWC, FC weights `[N, K]`, ReLU fused);
//! output is a [`QuantizedGraph`]: the same graph with every float value
//! given a storage type, weights/biases converted, explicit
//! `Quantize`/`Dequantize`/`Cast` nodes at every storage change, and the exact
//! integer parameters of every int8 node. Value ids of the canonical graph
//! stay valid in the quantized graph (conversions only add values), which is
//! how the report compares layer by layer.
//!
//! Modules: [`calibrate`] (observers), [`policy`] (precision assignment),
//! [`ptq`] (building the quantized graph), [`reference`] (the executor that
//! is the oracle for emitted code), [`report`] (SQNR per layer and output),
//! [`transfer`] (calibrating at other dim bindings than the compiled ones).
//! Arithmetic comes from `gapc-numerics`; nothing is reimplemented here.

#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used))]

pub mod calibrate;
pub mod policy;
pub mod ptq;
pub mod reference;
pub mod report;
pub mod transfer;

pub use calibrate::{calibrate, random_samples, Calibration, Observer};
pub use policy::{Override, Prec};
pub use ptq::{quantize, NodeQuant, QuantizedGraph, Storage};
pub use reference::run_reference;
pub use report::{evaluate, QuantReport};
pub use transfer::{dims_of_samples, quantize_transferred, transfer_calibration};

use gapc_ir::Graph;
use gapc_program::{ExecPrecision, Precisions};

#[derive(Debug, thiserror::Error)]
pub enum QuantError {
    #[error("{0}")]
    Options(String),
    #[error("calibration run failed: {0}")]
    Interp(#[from] gapc_interp::InterpError),
    #[error("{node}: {message}")]
    Node { node: String, message: String },
    #[error("{0}")]
    Input(String),
}

/// Everything that steers quantization.
#[derive(Clone, Debug)]
pub struct QuantOptions {
    /// Weight bit width, 2..=8 (symmetric per output channel).
    pub weight_bits: u8,
    /// Activation range observer.
    pub observer: Observer,
    /// Per-node precision overrides, in order (a later match wins).
    pub overrides: Vec<Override>,
}

impl Default for QuantOptions {
    fn default() -> Self {
        QuantOptions {
            weight_bits: 8,
            observer: Observer::MinMax,
            overrides: Vec::new(),
        }
    }
}

/// The planner's side table from the quantizer's decisions: per node its
/// [`ExecPrecision`], per value its storage dtype.
pub fn precisions(qg: &QuantizedGraph) -> Precisions {
    let g: &Graph = &qg.graph;
    let mut p = Precisions::default();
    for &n in g.order() {
        let e = match qg.prec.get(&n).copied().unwrap_or(Prec::F32) {
            Prec::Int8 => ExecPrecision::Int8 {
                weight_bits: qg.weight_bits,
            },
            Prec::Fp16 => ExecPrecision::Fp16,
            Prec::Bf16 => ExecPrecision::Bf16,
            Prec::F32 => ExecPrecision::F32,
        };
        p.node.insert(n, e);
    }
    for (v, val) in g.values.iter() {
        let used = val.producer().is_some() || g.inputs.contains(&v) || val.init.is_some();
        if used {
            p.value.insert(v, p.storage(g, v));
        }
    }
    p
}
