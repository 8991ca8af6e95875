//! The numerics contract (docs/numerics.md; Rust reference `gapc-numerics`,
//! C mirror `runtime-c/src/numerics.c`), function for function and bit for
//! bit. Storage floats are bit patterns ([`F16`], [`Bf16`]); int32
//! accumulators wrap; no libm, no fused multiply-add.

pub mod approx;
pub mod float;
pub mod int8;
pub mod rows;

pub use approx::*;
pub use float::*;
pub use int8::*;
pub use rows::*;
