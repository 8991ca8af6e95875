//! ONNX import into gapc-ir: the only gapc code that knows protobuf.
//!
//! [`import`] decodes a model ([`proto`] holds the prost message types,
//! written by hand once) and maps every supported default-domain node to the
//! normalised [`gapc_ir::Op`] form. It never panics on any input and never
//! allocates from a declared size before checking it against the bytes that
//! are present; errors name the node as `node #12 '/conv1/Conv' (Conv)`.

#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]
// Import errors are the cold path and carry the names that make messages
// useful; boxing them would buy nothing measurable.
#![allow(clippy::result_large_err)]

mod attrs;
mod error;
pub mod external;
mod import;
mod ops;
pub mod proto;
mod tensor;

pub use error::{ImportError, NodeRef};
pub use external::{DirExternalData, ExternalData, NoExternalData};
pub use import::{import, import_model, Imported, GAPC_DOMAIN, MAX_OPSET, MIN_OPSET};
pub use ops::SUPPORTED_OPS;
