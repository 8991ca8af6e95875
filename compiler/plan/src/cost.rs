//! Compute-cycle models of the kernels, per tile, from the target's constants.
//!
//! Where the target file has no constant (fp16 elementwise, normalisation,
//! data movement), the planner uses the per-element operation counts below,
//! converted with the target's fp16 MAC rate or int8 add rate. They are
//! planner assumptions, listed in docs/backend.md.

use crate::place::{in_dims, is_transcendental, out_dims};
use gapc_ir::{Graph, NodeId, Op};
use gapc_program::{ExecPrecision, KernelKind};
use gapc_target::{Ne16Mode, Target};

/// FPU operations per element of an fp16 LayerNorm/InstanceNorm (mean, var, scale, shift).
pub const NORM_OPS_PER_ELEM: f64 = 6.0;
/// FPU operations per element of an ordinary fp16 elementwise op.
pub const ELEMWISE_OPS_PER_ELEM: f64 = 1.0;
/// Core cycles per element moved by a data-movement kernel (load + store + index math).
pub const MOVE_CYCLES_PER_ELEM: f64 = 2.0;
/// Core cycles per element of a storage conversion between int8 and a float
/// type (scalar: load, int<->float convert, scale multiply, store; plus the
/// clip on the way to int8).
pub const CONVERT_CYCLES_PER_ELEM: f64 = 4.0;
/// Core cycles per element of a gather/scatter (index load, address, load, (reduce), store).
pub const INDEXED_CYCLES_PER_ELEM: f64 = 4.0;
/// Software-float cost multiplier when there is no FPU (libgcc soft-float, order of magnitude).
pub const SOFT_FLOAT_FACTOR: f64 = 20.0;

/// Work of one tile, as the cost model needs it.
#[derive(Clone, Copy, Debug, Default)]
pub struct Work {
    /// Output elements of the tile.
    pub out_elems: u64,
    pub macs: u64,
    /// Output pixels (spatial) or rows (FC) of the tile.
    pub pixels: u64,
    /// Output channels of the tile.
    pub cout: u64,
    /// Reduction length per output (kh*kw*cin/group for conv, K for FC, taps for pools).
    pub k: u64,
    /// Input channels (NE16 model).
    pub cin: u64,
    /// Output rows / cols for NE16.
    pub h: u64,
    pub w: u64,
    pub stride: u32,
    /// Extra core cycles per element for reading operands from L2 directly.
    pub l2_direct_elems: u64,
}

fn per_core(total: f64, cores: u32) -> u64 {
    (total / f64::from(cores.max(1))).ceil() as u64
}

/// Modelled busy cycles of `kind` on one tile.
pub fn kernel_cycles(kind: KernelKind, op: &Op, prec: ExecPrecision, w: &Work, t: &Target) -> u64 {
    let cores = t.cluster.workers;
    let c = &t.cluster;
    let sync = u64::from(c.fork_cycles + c.barrier_cycles);
    let fp_rate = (c.fp16.macs_per_cycle_per_core * f64::from(cores)).max(1e-9);
    let fp = |ops: f64| -> u64 {
        if t.fp16_available() {
            (ops / fp_rate).ceil() as u64
        } else {
            per_core(ops * SOFT_FLOAT_FACTOR, cores)
        }
    };
    let direct =
        w.l2_direct_elems * u64::from(t.memory.l2.cluster_access_cycles) / u64::from(cores.max(1));
    let wbits = match prec {
        ExecPrecision::Int8 { weight_bits } => u32::from(weight_bits),
        _ => 8,
    };
    let ne16 = |mode: Ne16Mode| -> u64 {
        let busy = t
            .ne16_conv_cycles(
                mode,
                w.h.max(1),
                w.w.max(1),
                w.cin.max(1),
                w.cout.max(1),
                wbits,
                w.stride.max(1),
                true,
                true,
            )
            .unwrap_or(u64::MAX / 4);
        let jobs = t
            .ne16_job_count(mode, w.h.max(1), w.w.max(1), w.stride.max(1))
            .unwrap_or(1);
        let program = jobs
            * t.ne16
                .as_ref()
                .map(|n| u64::from(n.job_program_cycles))
                .unwrap_or(0);
        busy.max(program)
    };
    let i8c = &c.int8;
    let body = match kind {
        KernelKind::Ne16Conv3x3 => ne16(Ne16Mode::Conv3x3),
        KernelKind::Ne16Depthwise3x3 => ne16(Ne16Mode::Conv3x3Dw),
        KernelKind::Ne16Conv1x1 => ne16(Ne16Mode::Conv1x1),
        KernelKind::Ne16Linear => ne16(Ne16Mode::Linear),
        KernelKind::ClusterConvInt8 => {
            // 4x2 output blocks over the im2col buffer, split over the cores.
            let blocks = w.cout.div_ceil(4) * w.pixels.div_ceil(2);
            let per_block = u64::from(i8c.conv_block_overhead_cycles)
                + w.k.div_ceil(4) * u64::from(i8c.conv_step_cycles);
            let im2col = (w.pixels * w.k) as f64 * i8c.im2col_cycles_per_byte;
            blocks.div_ceil(u64::from(cores)) * per_block + per_core(im2col, cores) + sync
        }
        KernelKind::ClusterDepthwiseInt8 => {
            // No SIMD reuse across channels: one MAC per cycle per core plus im2col.
            per_core((w.macs + w.pixels * w.k) as f64, cores) + sync
        }
        KernelKind::ClusterFcInt8 => {
            let steps = (w.macs as f64 / f64::from(i8c.fc_step_macs)).ceil();
            per_core(steps * f64::from(i8c.fc_step_cycles), cores) + sync
        }
        KernelKind::ClusterPoolInt8 => {
            per_core(
                (w.out_elems * w.k.max(1)) as f64 / 4.0 * i8c.pool_cycles_per_4_elems,
                cores,
            ) + sync
        }
        KernelKind::ClusterAddInt8 | KernelKind::ClusterElementwiseInt8 => {
            per_core(w.out_elems as f64 * i8c.add_cycles_per_elem, cores) + sync
        }
        KernelKind::ClusterLayerNormInt8 | KernelKind::ClusterSoftmaxInt8 => {
            // Integer normalisation/softmax: a few requantizing passes per element.
            per_core(w.out_elems as f64 * 3.0 * i8c.add_cycles_per_elem, cores) + sync
        }
        KernelKind::ClusterConvF16 | KernelKind::ClusterFcF16 => fp(w.macs as f64) + sync,
        KernelKind::ClusterLayerNormF16 | KernelKind::ClusterNormF16 => {
            fp(w.out_elems as f64 * NORM_OPS_PER_ELEM) + sync
        }
        KernelKind::ClusterSoftmaxF16 => {
            per_core(
                w.out_elems as f64 * f64::from(c.fp16.softmax_cycles_per_elem.max(1)),
                cores,
            ) + sync
        }
        KernelKind::ClusterElementwiseF16 | KernelKind::ClusterElementwiseF32 => {
            if is_transcendental(op) && t.fp16_available() {
                // exp/sigmoid/div cost about as much as a softmax element (PAPER §SA).
                per_core(
                    w.out_elems as f64 * f64::from(c.fp16.softmax_cycles_per_elem),
                    cores,
                ) + sync
            } else if kind == KernelKind::ClusterElementwiseF32 {
                per_core(w.out_elems as f64 * SOFT_FLOAT_FACTOR, cores) + sync
            } else {
                fp(w.out_elems as f64 * ELEMWISE_OPS_PER_ELEM) + sync
            }
        }
        KernelKind::ClusterGatherF16 | KernelKind::ClusterScatterF16 => {
            per_core(w.out_elems as f64 * INDEXED_CYCLES_PER_ELEM, cores) + sync
        }
        KernelKind::Convert if matches!(op, Op::Cast { to } if to.is_float()) => {
            per_core(w.out_elems as f64 * CONVERT_CYCLES_PER_ELEM, cores) + sync
        }
        // Tile choice charges NHWC's rank; the simulator the job's own.
        KernelKind::ClusterDataMove if matches!(op, Op::Slice | Op::Pad { .. }) => {
            gapc_program::kernel_cost::remap_cycles(w.out_elems, 4, cores) + sync
        }
        KernelKind::ClusterDataMove | KernelKind::Convert => {
            per_core(w.out_elems as f64 * MOVE_CYCLES_PER_ELEM, cores) + sync
        }
        // fmap is read in place from L2 (a frame map does not fit L1): one
        // L2 load per MAC; the simulator charges the actual residences.
        KernelKind::ClusterBundleAdjustF32 => {
            gapc_program::kernel_cost::bundle_adjust_cycles(t, w.macs) + sync
        }
        KernelKind::ClusterPatchCorrF16 => {
            gapc_program::kernel_cost::patch_corr_cycles(t, w.macs, w.out_elems, w.macs, cores)
                + sync
        }
    };
    body + direct
}

/// Whole-layer compute estimate for the cluster kernel (placement's comparison).
pub fn layer_estimate(
    g: &Graph,
    n: NodeId,
    kind: KernelKind,
    prec: ExecPrecision,
    t: &Target,
) -> u64 {
    let w = whole_work(g, n);
    kernel_cycles(kind, &g.node(n).op, prec, &w, t)
}

/// [`Work`] of the whole node.
pub fn whole_work(g: &Graph, n: NodeId) -> Work {
    let node = g.node(n);
    let out = out_dims(g, n);
    let out_elems: u64 = out.iter().product();
    let cout = out.last().copied().unwrap_or(1);
    match &node.op {
        Op::Conv(c) => {
            let cin = in_dims(g, n, 0).last().copied().unwrap_or(1);
            let k = (c.kernel[0] * c.kernel[1]) as u64 * cin / c.group.max(1) as u64;
            let pixels = out_elems / cout.max(1);
            Work {
                out_elems,
                macs: out_elems * k,
                pixels,
                cout,
                k,
                cin,
                h: out.get(1).copied().unwrap_or(1),
                w: out.get(2).copied().unwrap_or(1),
                stride: c.strides[0] as u32,
                l2_direct_elems: 0,
            }
        }
        Op::FullyConnected { .. } | Op::MatMul | Op::Gemm(_) => {
            let k = in_dims(g, n, 0).last().copied().unwrap_or(1);
            let rows = out_elems / cout.max(1);
            Work {
                out_elems,
                macs: out_elems * k,
                pixels: rows,
                cout,
                k,
                cin: k,
                h: rows,
                w: 1,
                stride: 1,
                l2_direct_elems: 0,
            }
        }
        Op::PatchCorr { radius } => {
            // edges·9·(2R+2)²·C dot-product MACs (the accounting's count).
            let ch = in_dims(g, n, 0).get(1).copied().unwrap_or(1);
            let taps = 2 * *radius as u64 + 2;
            Work {
                out_elems,
                macs: out.first().copied().unwrap_or(0) * 9 * taps * taps * ch,
                k: ch,
                ..Work::default()
            }
        }
        Op::BundleAdjust { t0, iterations, .. } => {
            // cout = unknowns 6·(N − t0), cin = patches, k = edges; `macs`
            // counts f32 operations (gapc_program::kernel_cost).
            let poses = in_dims(g, n, 0).first().copied().unwrap_or(0);
            let patches = in_dims(g, n, 1).first().copied().unwrap_or(0);
            let edges = in_dims(g, n, 3).first().copied().unwrap_or(0);
            let dim = 6 * poses.saturating_sub(*t0 as u64);
            Work {
                out_elems,
                macs: gapc_program::kernel_cost::bundle_adjust_flops(
                    edges,
                    dim,
                    patches,
                    *iterations as u64,
                ),
                cout: dim,
                cin: patches,
                k: edges,
                ..Work::default()
            }
        }
        Op::MaxPool(p) | Op::AveragePool(p) => Work {
            out_elems,
            k: (p.kernel[0] * p.kernel[1]) as u64,
            ..Work::default()
        },
        _ => Work {
            out_elems,
            ..Work::default()
        },
    }
}
