//! gapc-rt: the run-time half of gapc in pure Rust, for emitted `no_std`
//! crates (`OUT/rust/`) and host runs. The same numerics contract and
//! kernels as runtime-c, bit for bit, with slices instead of pointers:
//!
//! - [`numerics`]: the contract (docs/numerics.md; reference crate
//!   `gapc-numerics`): f16/bf16 conversions, approximations, requantization,
//!   NE16 normquant and fold, residual add, row functions;
//! - [`kernels_i8`], [`kernels_f16`], [`convert`], [`datamove`]: cluster
//!   kernels on byte slices, each callable per core with a [`Split`];
//! - [`ne16`]: the NE16 functional model and its two job slots;
//! - [`memory`]: L1/L2/L3 byte arenas, DMA transfers, operand borrows;
//!   [`le`]: typed little-endian elements in bytes.
//!
//! No allocation, no dependencies, no `unsafe`. Kernels check every slice
//! against their shape first and return an [`Error`] (nothing written)
//! instead of panicking.

#![no_std]
#![forbid(unsafe_code)]

// Sizes are u32 in the argument structs and become indices as usize.
const _: () = assert!(usize::BITS >= 32);

mod check;
pub mod convert;
pub mod datamove;
pub mod error;
pub mod kernels_f16;
pub mod kernels_i8;
pub mod le;
pub mod memory;
pub mod ne16;
pub mod numerics;
pub mod split;

pub use error::{Error, FoldError, Level, Ne16Error};
pub use split::{team, Split};
