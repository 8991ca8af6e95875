//! The graph IR every gapc phase works on.
//!
//! A [`Graph`] owns two arenas: [`Value`]s (tensors: graph inputs, constants,
//! node outputs) and [`Node`]s (operations). Both are addressed by typed ids
//! ([`ValueId`], [`NodeId`]). The node *order* is a separate list that is kept
//! topological; passes that need per-node facts (shapes, quantization,
//! placement, cost) keep them in side tables keyed by these ids
//! ([`SecondaryMap`]) instead of growing the nodes.
//!
//! The op set is a closed enum ([`Op`]) so that adding an op makes every pass,
//! the interpreter and the back end say what they do with it.

mod dtype;
mod graph;
pub mod movement;
mod op;
mod printer;
mod shape;
mod tensor;
mod verify;

pub use cranelift_entity::{EntityRef, PrimaryMap, SecondaryMap};
pub use dtype::DType;
pub use graph::{CycleAt, Graph, Node, NodeId, Value, ValueId};
pub use op::Op;
pub use op::{
    Activation, AutoPad, BinaryOp, ConvAttrs, GemmAttrs, Layout, PadMode, PoolAttrs, ReduceAttrs,
    ReduceOp, ScatterReduction, UnaryOp,
};
pub use printer::print_graph;
pub use shape::{Dim, Shape, TensorType};
pub use tensor::{Data, Tensor, TensorError};
pub use verify::{verify, VerifyError};
