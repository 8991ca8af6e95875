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

use gapc_ir::{Graph, NodeId, Op, Tensor};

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
pub fn eval_op(op: &Op, inputs: &[Option<&Tensor>]) -> Result<Vec<Tensor>, OpError> {
    let _ = inputs;
    Err(OpError(format!("{} is not implemented yet", op.name())))
}

/// Runs the graph; `inputs` are matched to graph inputs by name.
pub fn run(graph: &Graph, inputs: &[(String, Tensor)]) -> Result<Vec<(String, Tensor)>, InterpError> {
    run_traced(graph, inputs, &mut |_, _| {})
}

/// Runs the graph, showing every node's outputs to `observe`.
pub fn run_traced(
    graph: &Graph,
    inputs: &[(String, Tensor)],
    observe: &mut dyn FnMut(NodeId, &[Tensor]),
) -> Result<Vec<(String, Tensor)>, InterpError> {
    let _ = (graph, inputs, observe);
    Err(InterpError::Unsupported("run".into()))
}
