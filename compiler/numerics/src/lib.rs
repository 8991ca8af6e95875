//! The gapc numerics contract: the single definition of the scalar
//! arithmetic that the reference interpreter, the emitted C kernels and the
//! Rust kernels all compute, bit for bit.
//!
//! Every function here is written as a fixed sequence of integer or IEEE-754
//! storage-type operations (f32 add/sub/mul, comparisons, bit casts) so that
//! C can reproduce it line by line; `docs/numerics.md` is the prose version.
//! Rules the code follows (and the C side must follow too):
//! - no libm, no fused multiply-add (C: `-ffp-contract=off`, no fast-math),
//!   f32 arithmetic evaluated in f32 (`FLT_EVAL_METHOD == 0`), subnormals on;
//! - rounding to storage (f16/bf16) is explicit, in [`float`];
//! - float to integer conversions never rely on Rust's saturating `as`
//!   (C's is undefined out of range): values are made integral and in range
//!   first, see [`float::round_half_even_f32`].
//!
//! Modules: [`int8`] (NE16 requantization, multipliers), [`elementwise`]
//! (int8 add, pools, concat), [`float`] (f16/bf16 conversions and ops),
//! [`approx`] (exp, sigmoid, tanh, rsqrt, reciprocal), [`kernels`] (dot
//! products, LayerNorm, softmax), [`patchcorr`] (the fp16 PatchCorr custom op), [`bundle`] (f32 BundleAdjust, sin/cos).

pub mod approx;
pub mod bundle;
pub mod elementwise;
pub mod float;
pub mod int8;
pub mod kernels;
pub mod patchcorr;

pub use half::{bf16, f16};

/// Errors of the compile-time helpers (choosing multipliers, folding biases).
/// The run-time arithmetic itself is total and never fails.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NumericsError {
    #[error("real multiplier {value} is not finite and positive; help: requantization multipliers are ratios of positive scales")]
    MultiplierNotPositive { value: f64 },
    #[error("real multiplier {value} does not fit a {bits}-bit scale with shift >= 0 (max {max}); help: use a wider scale or split the rescale")]
    MultiplierTooLarge { value: f64, bits: u32, max: f64 },
    #[error("scale {scale} does not fit {bits} bits")]
    ScaleTooWide { scale: u32, bits: u32 },
    #[error("shift {shift} exceeds the NE16 maximum of 31")]
    ShiftTooLarge { shift: u8 },
    #[error("folded NE16 bias {value} does not fit int32; help: lower the scale bits or the bias magnitude")]
    BiasOverflow { value: i64 },
    #[error("slice lengths differ: {what} has {got}, expected {expected}")]
    LengthMismatch {
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("NE16 cannot clip to [{qmin}, {qmax}] with zero point {zero_point}; help: NE16 clips to [-128, 127] (signed) or [0, 255] (unsigned), so run this layer's activation on the cluster or use a uint8 output with zero point 0 for ReLU")]
    Ne16UnsupportedClip {
        qmin: i32,
        qmax: i32,
        zero_point: i32,
    },
    #[error(
        "output range [{qmin}, {qmax}] with zero point {zero_point} is not a valid {ty} range"
    )]
    BadOutputRange {
        qmin: i32,
        qmax: i32,
        zero_point: i32,
        ty: &'static str,
    },
    #[error("empty input to {what}")]
    Empty { what: &'static str },
}
