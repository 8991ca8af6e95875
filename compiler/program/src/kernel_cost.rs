//! Instruction counts of the runtime's custom-op kernels, shared by the
//! planner (tile choice) and the simulator (modeled time), so both charge
//! the same: software properties of runtime-c/gapc-rt's loops, converted to
//! cycles with the target's FPU count, worker count and L2 latency
//! (docs/cycle-model.md "Custom ops").

use gapc_target::Target;

/// One PatchCorr dot-product MAC (`acc += f32(g)·f32(f)` of the contract):
/// 2 halfword loads (gmap, fmap; channels are strided, no SIMD) on the
/// integer pipeline, 2 `fcvt.s.h` + 1 `fmadd.s` on the shared FPU.
pub const PATCHCORR_MAC: (f64, f64) = (2.0, 3.0);
/// One PatchCorr output: 4 tap reads + 1 store, 4 `fmul.s` + 3 `fadd.s` +
/// 1 `fcvt.h.s`.
pub const PATCHCORR_BLEND: (f64, f64) = (5.0, 8.0);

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
