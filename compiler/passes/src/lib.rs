//! Canonicalization: turns an imported graph (f32, named dims, ONNX spellings)
//! into the form the quantizer and planner expect.
//!
//! The passes run in an explicit sequence ([`PASS_NAMES`]); with
//! [`CanonOptions::verify`] the IR verifier runs after every one of them and a
//! failure is reported as a gapc bug ([`PassError::Verifier`]).
//!
//! 1. [`bind_dims`]: `--dim NAME=VALUE` bindings; a graph input's unnamed or
//!    unbound batch dim becomes 1 (with a [`Notice`]).
//! 2. `fold_constants`: [`infer_shapes`] and [`fold_constants`] alternate to a
//!    fixpoint so that shape subgraphs (`Shape→Gather→Concat→Reshape`) vanish.
//! 3. [`remove_identities`]: Identity and inference Dropout.
//! 4. [`fold_batchnorm`]: BatchNorm (and constant per-channel Mul/Add) after a
//!    Conv folded into its weights and bias.
//! 5. [`fuse_fc`]: MatMul/Gemm with constant weights → FullyConnected.
//! 6. [`fuse_activation`]: Conv/FullyConnected + Relu → `activation=Relu`.
//! 7. [`to_layout`]: spatial ops to NHWC, with transposes cancelled and pushed
//!    through layout-agnostic ops.
//! 8. [`eliminate_dead`]: nodes no graph output depends on.
//! 9. `infer_shapes` once more.
//!
//! **Invariant after [`canonicalize`]**: every value read or written by a live
//! node, and every graph input and output, has a static shape (all dims
//! [`gapc_ir::Dim::Known`]) and a dtype that agrees with what the op computes;
//! no `auto_pad` is left (`AutoPad::NotSet`, explicit pads); every node with
//! all-constant inputs has been folded (except large `ConstantOfShape`/`Expand`
//! results); no Identity or inference Dropout is left; with
//! `layout == Nhwc`, every Conv/pool/BatchNorm/InstanceNorm is `Nhwc`.
//!
//! Nothing here prints: `after_pass` gets the graph after each pass (that is
//! how the CLI implements `--dump-after PASS`).

pub mod bind_dims;
pub mod eliminate_dead;
pub mod fold_batchnorm;
pub mod fold_constants;
pub mod fuse_activation;
pub mod fuse_fc;
pub mod infer_shapes;
pub mod remove_identities;
pub mod stats;
pub mod to_layout;
mod util;

#[cfg(test)]
mod testutil;

use gapc_ir::{Graph, Layout, VerifyError};
use std::collections::BTreeMap;

/// What [`canonicalize`] should do.
#[derive(Clone, Debug)]
pub struct CanonOptions {
    /// `--dim NAME=VALUE` bindings for the model's symbolic dims.
    pub dims: BTreeMap<String, usize>,
    /// Target activation layout (`Nhwc` for the GAP9 back end; `Nchw` keeps
    /// ONNX's layout).
    pub layout: Layout,
    /// Run the IR verifier after every pass.
    pub verify: bool,
}

impl Default for CanonOptions {
    fn default() -> Self {
        CanonOptions {
            dims: BTreeMap::new(),
            layout: Layout::Nhwc,
            verify: cfg!(debug_assertions),
        }
    }
}

/// Something a pass decided on the user's behalf that they should know about.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Notice {
    pub pass: &'static str,
    pub message: String,
}

#[derive(Debug, thiserror::Error)]
pub enum PassError {
    #[error(
        "--dim {name}=... names no dim of the model; its dims are: {}",
        list_or_none(known)
    )]
    UnknownDimName { name: String, known: Vec<String> },
    #[error("input '{input}' dim {axis} ('{dim}') has no value; pass --dim {dim}=VALUE")]
    UnboundDim {
        input: String,
        axis: usize,
        /// The dim's name, or `INPUT[AXIS]` if the model left it unnamed.
        dim: String,
    },
    #[error("input '{input}' has unknown rank; the model must declare its shape")]
    UnknownRank { input: String },
    #[error("{node}: input #{input} ({what}) is not a constant, so the output shape is dynamic; gapc needs static shapes")]
    DynamicShape {
        node: String,
        input: usize,
        what: &'static str,
    },
    #[error("{node}: {message}")]
    Shape { node: String, message: String },
    #[error(
        "{node}: the model declares output '{value}' as {declared} but the op computes {inferred}"
    )]
    TypeMismatch {
        node: String,
        value: String,
        declared: String,
        inferred: String,
    },
    #[error("{node}: constant folding failed: {message}")]
    Fold { node: String, message: String },
    #[error("internal error (gapc bug) after pass {pass}: {error}")]
    Verifier {
        pass: &'static str,
        error: VerifyError,
    },
}

fn list_or_none(v: &[String]) -> String {
    if v.is_empty() {
        "(none)".to_string()
    } else {
        v.join(", ")
    }
}

/// Pass names in run order, for `--dump-after PASS` validation.
pub const PASS_NAMES: &[&str] = &[
    "bind_dims",
    "fold_constants",
    "remove_identities",
    "fold_batchnorm",
    "fuse_fc",
    "fuse_activation",
    "to_layout",
    "eliminate_dead",
    "infer_shapes",
];

/// Runs the canonicalization sequence on `g` in place and returns the
/// notices the passes produced. `after_pass(name, g)` is called after every
/// pass in [`PASS_NAMES`] order.
pub fn canonicalize(
    g: &mut Graph,
    opts: &CanonOptions,
    after_pass: &mut dyn FnMut(&'static str, &Graph),
) -> Result<Vec<Notice>, PassError> {
    let mut notices = Vec::new();
    let mut done = |name: &'static str, g: &Graph| -> Result<(), PassError> {
        if opts.verify {
            gapc_ir::verify(g).map_err(|error| PassError::Verifier { pass: name, error })?;
        }
        after_pass(name, g);
        Ok(())
    };

    notices.extend(bind_dims::run(g, &opts.dims)?);
    done("bind_dims", g)?;

    fold_constants::run_to_fixpoint(g)?;
    done("fold_constants", g)?;

    remove_identities::run(g)?;
    done("remove_identities", g)?;

    fold_batchnorm::run(g)?;
    done("fold_batchnorm", g)?;

    fuse_fc::run(g)?;
    done("fuse_fc", g)?;

    fuse_activation::run(g);
    done("fuse_activation", g)?;

    if opts.layout == Layout::Nhwc {
        to_layout::run(g)?;
    }
    done("to_layout", g)?;

    eliminate_dead::run(g);
    done("eliminate_dead", g)?;

    infer_shapes::run(g)?;
    done("infer_shapes", g)?;

    Ok(notices)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use gapc_ir::{BinaryOp, Dim, Op, Shape, Tensor, TensorType, UnaryOp};

    #[test]
    fn pipeline_runs_passes_in_order_and_canonicalizes_a_small_cnn() {
        let mut g = Graph::new("t");
        let x = g.add_input(
            "x",
            TensorType::new(
                gapc_ir::DType::F32,
                Shape::from_dims(vec![
                    Dim::Named("N".into()),
                    Dim::Known(3),
                    Dim::Named("H".into()),
                    Dim::Known(8),
                ]),
            ),
        );
        let (y, _) = conv(&mut g, x, 4, 3, 1, false, conv_attrs(3, 1));
        let c = 4;
        let bn_params: Vec<_> = (0..4)
            .map(|i| {
                let v = rand_vec(c, 40 + i).iter().map(|v| v.abs() + 0.5).collect();
                g.add_const(format!("bn{i}"), Tensor::from_f32(vec![c], v).unwrap())
            })
            .collect();
        let mut ins = vec![y];
        ins.extend(&bn_params);
        let b = node(
            &mut g,
            Op::BatchNorm {
                epsilon: 1e-5,
                layout: Layout::Nchw,
            },
            &ins,
        );
        let r = node(&mut g, Op::Unary(UnaryOp::Relu), &[b]);
        let i = node(&mut g, Op::Identity, &[r]);
        let gp = node(
            &mut g,
            Op::GlobalAveragePool {
                layout: Layout::Nchw,
            },
            &[i],
        );
        let f = node(&mut g, Op::Flatten { axis: 1 }, &[gp]);
        let w = g.add_const("fc.w", rand_tensor(&[4, 2], 3));
        let m = node(&mut g, Op::MatMul, &[f, w]);
        let bias = g.add_const("fc.b", rand_tensor(&[2], 4));
        let out = node(&mut g, Op::Binary(BinaryOp::Add), &[m, bias]);
        g.outputs.push(out);

        let opts = CanonOptions {
            dims: BTreeMap::from([("H".to_string(), 6)]),
            layout: Layout::Nhwc,
            verify: true,
        };
        let mut seen = Vec::new();
        let mut direct = g.clone();
        let notes = canonicalize(&mut direct, &opts, &mut |name, _| seen.push(name)).unwrap();
        assert_eq!(notes.len(), 1);
        assert!(notes[0].message.contains("'N'"), "{}", notes[0].message);
        // Numerics: the interpreter needs static inputs, so bind first.
        let mut bound = g.clone();
        bind_dims::run(&mut bound, &opts.dims).unwrap();
        let rebind = CanonOptions {
            dims: BTreeMap::new(),
            ..opts
        };
        let after = check_pass(&bound, |g| {
            canonicalize(g, &rebind, &mut |_, _| {}).unwrap();
        });
        assert_eq!(gapc_ir::print_graph(&after), gapc_ir::print_graph(&direct));
        assert_eq!(seen, PASS_NAMES);
        let ops: Vec<&str> = after
            .order()
            .iter()
            .map(|&n| after.node(n).op.name())
            .collect();
        assert_eq!(
            ops,
            [
                "Transpose",
                "Conv",
                "GlobalAveragePool",
                "Transpose",
                "Flatten",
                "FullyConnected"
            ]
        );
        assert_eq!(after.value(after.outputs[0]).name, g.value(out).name);
    }
}
