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

pub mod bcast;
pub mod bundle;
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

/// Everything a generated schedule calls: kernels and their argument
/// types, the machine, splits, errors and the parameter structs. The
/// scalar numerics stay in [`numerics`] (their names are not kernels').
pub mod prelude {
    pub use crate::bundle::{bundle_adjust_f32, BundleAdjustF32};
    pub use crate::convert::{convert, Convert, Cvt};
    pub use crate::datamove::{copy_nd, remap_nd, Border, CopyNd, Remap};
    pub use crate::error::{Error, Level};
    pub use crate::kernels_f16::{
        batchnorm_f16_kernel, elementwise_bcast_f16, elementwise_f16, fc_f16_kernel, gather_rows,
        layernorm_f16_kernel, patchcorr_f16, reduce_f16, scatter_f16, softmax_axis_f16_kernel,
        softmax_f16_kernel, BatchNormF16, Elementwise, ElementwiseBcast, EwOp, FcF16, FloatType,
        Gather, Input, LayerNormF16, PatchCorrF16, ReduceF16, ReduceKind, ScatterF16, ScatterKind,
        SoftmaxAxisF16, SoftmaxF16,
    };
    pub use crate::kernels_i8::{
        add_i8_bcast_kernel, add_i8_kernel, concat_i8, conv_i8, fc_i8, lut_i8, pool_i8, AddI8,
        AddI8Bcast, ChannelParams, ConcatI8, ConvI8, FcI8, I8Type, LutI8, PoolI8, PoolKind,
    };
    pub use crate::memory::{split_io, Dma, Memory};
    pub use crate::ne16::{
        ne16_check, ne16_pack_norm, ne16_pack_weights, ne16_run, ne16_shift_input,
        ne16_shift_input_in_place, ne16_weight_slot_bytes, Ne16Job, Ne16Mode, Ne16Params,
        Ne16Slots, Ne16Weights,
    };
    pub use crate::numerics::{AddParams, Bf16, Ne16Norm, Ne16Out, Requant, ScaleBits, F16};
    pub use crate::split::{team, Split};
}
