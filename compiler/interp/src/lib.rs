//! Reference executors for gapc graphs.
//!
//! The f32 interpreter defines what a float graph computes; it is checked
//! against onnxruntime goldens and is also what constant folding and
//! calibration run.
//!
//! API contract (used by gapc-passes and the CLI; keep it):
//! - [`eval_op`]: one op on concrete tensors (constant folding uses it).
//! - [`run`]: a whole graph on named inputs; outputs in graph-output order.
//! - [`run_traced`]: like `run`, calling `observe` with every node's outputs
//!   as they are produced (calibration uses it).
//!
//! Semantics are ONNX's, in the normalised form the IR documents on [`Op`].
//! Nothing here panics on user data: every shape/type/index problem is an
//! [`OpError`], attributed to its node by [`run`].
//!
//! Determinism: every kernel computes each output element with one
//! sequential loop in a fixed order (see `matmul.rs`), so results do not
//! depend on blocking or thread count.

#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used))]

mod broadcast;
mod cast;
mod conv;
mod custom;
mod elementwise;
mod exec;
mod index;
mod matmul;
mod movement;
mod norm;
mod pool;
mod reduce;
mod shape_ops;
mod spatial;
mod util;

use gapc_ir::{Graph, NodeId, Op, Tensor};
use util::{opt, req};

#[derive(Debug, thiserror::Error)]
pub enum InterpError {
    /// An op failed on the data it got; `node` is `Graph::describe_node`.
    #[error("{node}: {message}")]
    Node { node: String, message: String },
    #[error("graph input '{0}' was not given")]
    MissingInput(String),
    #[error("graph input '{name}' expects {expected}, got {got}")]
    InputMismatch {
        name: String,
        expected: String,
        got: String,
    },
    #[error("{0} is not implemented by the interpreter")]
    Unsupported(String),
}

/// Error of a single op evaluation, before it is attributed to a node.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("{0}")]
pub struct OpError(pub String);

/// Evaluates one op on concrete inputs (`None` = absent optional input).
///
/// Returns every output the op defines (Dropout: the data and its mask),
/// which may be more than a node uses.
pub fn eval_op(op: &Op, inputs: &[Option<&Tensor>]) -> Result<Vec<Tensor>, OpError> {
    let (min, max) = op.input_arity();
    if inputs.len() < min || max.is_some_and(|m| inputs.len() > m) {
        let want = match max {
            Some(m) if m == min => format!("{min}"),
            Some(m) => format!("{min}..={m}"),
            None => format!("at least {min}"),
        };
        return Err(OpError(format!(
            "{} takes {want} inputs, got {}",
            op.name(),
            inputs.len()
        )));
    }
    let x = || req(inputs, 0, "input");
    let one = |t: Result<Tensor, OpError>| t.map(|t| vec![t]);
    match op {
        Op::Conv(c) => one(conv::conv(c, inputs)),
        Op::MatMul => one(matmul::matmul(x()?, req(inputs, 1, "B")?)),
        Op::Gemm(g) => one(matmul::gemm_op(g, inputs)),
        Op::FullyConnected { activation } => one(matmul::fully_connected(*activation, inputs)),
        Op::Binary(b) => one(elementwise::binary(*b, x()?, req(inputs, 1, "B")?)),
        Op::Unary(u) => one(elementwise::unary(*u, x()?)),
        Op::LeakyRelu { alpha } => one(elementwise::leaky_relu(*alpha, x()?)),
        Op::HardSigmoid { alpha, beta } => one(elementwise::hard_sigmoid(*alpha, *beta, x()?)),
        Op::HardSwish => one(elementwise::hard_swish(x()?)),
        Op::Clip => one(elementwise::clip(inputs)),
        Op::MaxPool(p) => one(pool::pool(pool::PoolKind::Max, p, x()?)),
        Op::AveragePool(p) => one(pool::pool(pool::PoolKind::Average, p, x()?)),
        Op::GlobalAveragePool { layout } => one(pool::global_average_pool(*layout, x()?)),
        Op::BatchNorm { epsilon, layout } => one(norm::batch_norm(*epsilon, *layout, inputs)),
        Op::InstanceNorm { epsilon, layout } => one(norm::instance_norm(*epsilon, *layout, inputs)),
        Op::LayerNorm { axis, epsilon } => one(norm::layer_norm(*axis, *epsilon, inputs)),
        Op::Softmax { axis, legacy_2d } => one(norm::softmax(*axis, *legacy_2d, x()?)),
        Op::Reshape { allowzero } => one(shape_ops::reshape(
            *allowzero,
            x()?,
            req(inputs, 1, "shape")?,
        )),
        Op::Flatten { axis } => one(shape_ops::flatten(*axis, x()?)),
        Op::Transpose { perm } => one(movement::transpose(perm.as_deref(), x()?)),
        Op::Concat { axis } => one(movement::concat(*axis, inputs)),
        Op::Slice => one(movement::slice(inputs)),
        Op::Squeeze => one(shape_ops::squeeze(inputs)),
        Op::Unsqueeze => one(shape_ops::unsqueeze(x()?, req(inputs, 1, "axes")?)),
        Op::Gather { axis } => one(index::gather(*axis, x()?, req(inputs, 1, "indices")?)),
        Op::ScatterElements { axis, reduction } => one(index::scatter_elements(
            *axis,
            *reduction,
            x()?,
            req(inputs, 1, "indices")?,
            req(inputs, 2, "updates")?,
        )),
        Op::Shape { start, end } => one(shape_ops::shape(*start, *end, x()?)),
        Op::ConstantOfShape { value } => one(shape_ops::constant_of_shape(value, x()?)),
        Op::Expand => one(movement::expand(x()?, req(inputs, 1, "shape")?)),
        Op::Where => one(elementwise::where_(
            x()?,
            req(inputs, 1, "X")?,
            req(inputs, 2, "Y")?,
        )),
        Op::Reduce(r) => one(reduce::reduce(r, inputs)),
        Op::Cast { to } => one(cast::cast(x()?, *to)),
        Op::Pad { mode } => one(movement::pad(*mode, inputs)),
        Op::Identity => one(x().cloned()),
        Op::Dropout => {
            if let Some(t) = opt(inputs, 2) {
                if t.data()
                    .to_i64_vec()
                    .is_some_and(|v| v.iter().any(|&b| b != 0))
                {
                    return Err(OpError(
                        "Dropout with training_mode=true is not supported by inference".into(),
                    ));
                }
            }
            shape_ops::dropout(x()?)
        }
        Op::Quantize {
            scale,
            zero_point,
            to,
        } => one(cast::quantize(x()?, *scale, *zero_point, *to)),
        Op::Dequantize {
            scale,
            zero_point,
            to,
        } => one(cast::dequantize(x()?, *scale, *zero_point, *to)),
        Op::PatchCorr { radius } => one(custom::patch_corr(
            *radius,
            req(inputs, 0, "gmap")?,
            req(inputs, 1, "fmap")?,
            req(inputs, 2, "coords")?,
            req(inputs, 3, "kk")?,
            req(inputs, 4, "jj")?,
        )),
        Op::BundleAdjust {
            t0,
            iterations,
            lmbda,
            ep,
        } => {
            let ins = custom::BA_INPUTS
                .iter()
                .enumerate()
                .map(|(i, name)| req(inputs, i, name))
                .collect::<Result<Vec<_>, _>>()?;
            let params = custom::BaParams {
                t0: *t0,
                iterations: *iterations,
                lmbda: f64::from(*lmbda),
                ep: f64::from(*ep),
            };
            custom::bundle_adjust(&params, &ins)
        }
    }
}

/// Runs the graph; `inputs` are matched to graph inputs by name.
pub fn run(
    graph: &Graph,
    inputs: &[(String, Tensor)],
) -> Result<Vec<(String, Tensor)>, InterpError> {
    run_traced(graph, inputs, &mut |_, _| {})
}

/// Runs the graph, showing every node's outputs to `observe`.
pub fn run_traced(
    graph: &Graph,
    inputs: &[(String, Tensor)],
    observe: &mut dyn FnMut(NodeId, &[Tensor]),
) -> Result<Vec<(String, Tensor)>, InterpError> {
    exec::execute(graph, inputs, observe)
}
