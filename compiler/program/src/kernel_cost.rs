//! Instruction counts of the runtime's custom-op kernels, shared by the
//! planner (tile choice) and the simulator (modeled time), so both charge
//! the same: software properties of runtime-c/gapc-rt's loops, converted to
//! cycles with the target's FPU count, worker count and L2 latency
//! (docs/cycle-model.md "Custom ops").

use gapc_target::Target;

/// One PatchCorr dot-product MAC (`acc += f32(g)·f32(f)` of the contract):
/// 2 halfword loads (the stacked gmap column, fmap; channels are strided,
/// no SIMD) on the integer pipeline, 2 `fcvt.s.h` + 1 `fmadd.s` on the
/// shared FPU. (The column copy, one load + store per channel and patch
/// pixel, is 1/(2R+2)² of this and not charged.)
pub const PATCHCORR_MAC: (f64, f64) = (2.0, 3.0);
/// One PatchCorr output: 4 tap reads + 1 store, 4 `fmul.s` + 3 `fadd.s` +
/// 1 `fcvt.h.s`.
pub const PATCHCORR_BLEND: (f64, f64) = (5.0, 8.0);

/// `gapc_remap_nd` (Slice, Pad) per output element and axis: the input
/// index (multiply-add), the border test (two compares) and the source
/// offset (multiply-add).
pub const REMAP_AXIS_INSTR: f64 = 4.0;
/// `gapc_remap_nd` per output element besides the axes: the element load
/// and store, the odometer step and its compare.
pub const REMAP_ELEM_INSTR: f64 = 4.0;

/// Per-core cycles of `gapc_remap_nd` writing `elems` elements of a
/// rank-`rank` tile on `cores` cores (integer pipeline only).
pub fn remap_cycles(elems: u64, rank: usize, cores: u32) -> u64 {
    let per = REMAP_ELEM_INSTR + REMAP_AXIS_INSTR * rank as f64;
    (elems as f64 / f64::from(cores.max(1))).ceil() as u64 * per.ceil() as u64
}

/// Per-core cycles of `count` items of `(int, fp)` instructions on `cores`
/// single-issue cores sharing the target's FPUs (each FPU takes one
/// instruction per cycle from the ⌈cores/fpus⌉ cores sharing it).
pub fn mix_cycles(t: &Target, count: u64, (int, fp): (f64, f64), cores: u32) -> u64 {
    let cores = cores.max(1);
    let per_core = (count as f64 / f64::from(cores)).ceil();
    let fpus = t.fpu_count();
    let per = if fp == 0.0 {
        int
    } else if fpus == 0 {
        // Software float: ~40 instructions per operation (libgcc, order of magnitude).
        int + fp * 40.0
    } else {
        (int + fp).max(fp * f64::from(cores.div_ceil(fpus)))
    };
    (per_core * per).ceil() as u64
}

/// Modeled busy cycles of a PatchCorr kernel: `macs` dot-product MACs,
/// `outs` blended outputs, and `l2_loads` loads the cores make directly
/// from L2 (each pays the target's cluster L2 access latency).
pub fn patch_corr_cycles(t: &Target, macs: u64, outs: u64, l2_loads: u64, cores: u32) -> u64 {
    let stall = (l2_loads as f64 * f64::from(t.memory.l2.cluster_access_cycles)
        / f64::from(cores.max(1)))
    .ceil() as u64;
    mix_cycles(t, macs, PATCHCORR_MAC, cores) + mix_cycles(t, outs, PATCHCORR_BLEND, cores) + stall
}

/// f32 operations of one BundleAdjust edge with both poses optimised,
/// counted from gapc-numerics' `bundle.rs` edge loop: two quaternion
/// rotations (≈ 110 incl. rsqrt), R_ij/t_ij/P (≈ 90), residual and J_π (≈ 20),
/// J_i/J_j/J_d (≈ 170), v/E/C/w (≈ 180) and the four 6×6 blocks of B (1,152).
pub const BUNDLE_EDGE_FLOPS: u64 = 1_750;
/// One f32 operation of the BundleAdjust kernel: one load/store or index
/// instruction beside each FPU instruction.
pub const BUNDLE_FLOP: (f64, f64) = (1.0, 1.0);

/// f32 words of BundleAdjust's scratch with `dim = 6·(poses − t0)` unknowns
/// and `patches` depths: S/B (dim²), E (dim·patches), C, w, Q, Δd (patches
/// each), v and y (dim each), then room for the results (7·poses +
/// 3·patches; gapc-rt leaves them there, runtime-c does not use it).
pub fn bundle_adjust_scratch_floats(dim: u64, poses: u64, patches: u64) -> u64 {
    dim * dim + dim * patches + 4 * patches + 2 * dim + 7 * poses + 3 * patches
}

/// f32 operations of a BundleAdjust call: per iteration the edges, the
/// Schur complement (3·dim²·patches), y (3·dim·patches), LDLᵀ (≈ dim³/2·3),
/// the two triangular solves (2·dim²), Δd (2·dim·patches) and the pose
/// updates (≈ 150 per pose).
pub fn bundle_adjust_flops(edges: u64, dim: u64, patches: u64, iterations: u64) -> u64 {
    let per = edges * BUNDLE_EDGE_FLOPS
        + 3 * dim * dim * patches
        + 5 * dim * patches
        + 3 * dim * dim * dim / 2
        + 2 * dim * dim
        + 150 * dim / 6;
    per * iterations
}

/// Modeled cycles: the kernel runs on one core (its phases depend on each
/// other), so FPU sharing does not apply.
pub fn bundle_adjust_cycles(t: &Target, flops: u64) -> u64 {
    mix_cycles(t, flops, BUNDLE_FLOP, 1)
}
