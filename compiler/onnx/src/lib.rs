//! ONNX import into gapc-ir.
pub mod proto;
