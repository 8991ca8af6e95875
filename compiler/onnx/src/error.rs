//! Everything that can make an import fail. Messages name the node as
//! `node #<index in file> '<name>' (<op_type>)`, the value or the initializer
//! involved, and what would be needed instead.

use std::fmt;

/// A node as the user sees it in the file: its index in `graph.node`, its
/// name (possibly empty) and its op type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeRef {
    pub index: usize,
    pub name: String,
    pub op_type: String,
}

impl fmt::Display for NodeRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "node #{} '{}' ({})", self.index, self.name, self.op_type)
    }
}

/// The way users write a domain: the default one is `ai.onnx`.
pub(crate) fn domain_display(domain: &str) -> &str {
    if domain.is_empty() {
        "ai.onnx"
    } else {
        domain
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ImportError {
    #[error("not a valid ONNX model: {0} (the file is truncated or not an ONNX model)")]
    Decode(String),

    #[error("the ONNX model has no graph")]
    NoGraph,

    #[error(
        "the model imports no default-domain opset (ai.onnx); gapc supports opsets {min}..={max}"
    )]
    NoDefaultOpset { min: i64, max: i64 },

    #[error("the model uses ai.onnx opset {opset}; gapc supports opsets {min}..={max} (convert the model, e.g. with onnx.version_converter)")]
    UnsupportedOpset { opset: i64, min: i64, max: i64 },

    #[error("node #{node_index} '{node_name}' ({op_type}, domain {}, opset {opset}) is not supported by gapc; supported ops: {}",
        domain_display(domain), crate::ops::SUPPORTED_OPS.join(", "))]
    UnsupportedOp {
        node_index: usize,
        node_name: String,
        op_type: String,
        domain: String,
        opset: i64,
    },

    #[error("{node}: op {} of domain '{domain}' (opset {opset}) is not supported by gapc; gapc knows the domains ai.onnx and ai.gapc", node.op_type)]
    UnsupportedDomain {
        node: NodeRef,
        domain: String,
        /// The opset the model imports for the domain, or "not imported".
        opset: String,
    },

    #[error("{node}: attribute '{attr}' should be {expected} but is {found}")]
    AttributeType {
        node: NodeRef,
        attr: String,
        expected: &'static str,
        found: String,
    },

    #[error("{node}: required attribute '{attr}' is missing")]
    MissingAttribute { node: NodeRef, attr: &'static str },

    #[error("{node}: attribute '{attr}' {reason}")]
    InvalidAttribute {
        node: NodeRef,
        attr: String,
        reason: String,
    },

    #[error("{node}: required input #{index} ({what}) is missing")]
    MissingInput {
        node: NodeRef,
        index: usize,
        what: &'static str,
    },

    #[error("{node}: has {got} inputs, the op takes at most {max}")]
    TooManyInputs {
        node: NodeRef,
        got: usize,
        max: usize,
    },

    #[error("{node}: {reason}")]
    UnsupportedOutputs { node: NodeRef, reason: String },

    #[error("{node}: {reason}")]
    InvalidNode { node: NodeRef, reason: String },

    #[error(
        "{node}: input '{value}' is not a graph input, an initializer or the output of any node"
    )]
    DanglingInput { node: NodeRef, value: String },

    #[error("value '{value}' is defined twice: by {first} and by {second}")]
    DuplicateDefinition {
        value: String,
        first: String,
        second: String,
    },

    #[error("{node} is on a cycle: the graph is not a DAG")]
    Cycle { node: NodeRef },

    #[error("the graph has no outputs")]
    NoOutputs,

    #[error("graph output '{name}' is not defined by any node, input or initializer")]
    UndefinedOutput { name: String },

    #[error("initializer '{name}': {reason}")]
    Initializer { name: String, reason: String },

    #[error("sparse initializer '{name}': sparse tensors are not supported by gapc (densify the model first)")]
    SparseInitializer { name: String },

    #[error("{what} '{name}': {reason}")]
    ValueInfo {
        /// "graph input", "graph output" or "value_info".
        what: &'static str,
        name: String,
        reason: String,
    },

    #[error("internal error (gapc bug): the imported graph fails verification: {0}")]
    Internal(String),
}
