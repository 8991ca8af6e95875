//! Cost of one job on its engine.
//!
//! Hardware numbers (clocks, DMA bandwidth/setup/row cost, NE16 cycle model,
//! FPU count, fork/barrier, int8 PULP-NN loop costs, softmax) come from
//! gapc-target. What is defined here are instruction counts of the runtime's
//! own kernels (software properties, not target properties); their derivation
//! is in docs/cycle-model.md §"Cluster kernels".

use gapc_program::{Dma, ExecPrecision, Kernel, KernelKind, Operand, OperandRole, Program};
use gapc_target::{Level, Ne16Mode, Target, TargetError};

/// Instruction counts per element (integer-pipeline instructions, FPU
/// instructions) of the runtime's cluster kernels, per core.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InstrMix {
    pub int: f64,
    pub fp: f64,
}

/// int8 requantization of one output: mul by scale, add rounding, shift, clip, store.
pub const REQUANT_INSTR: f64 = 5.0;
/// Depthwise int8: per 4 taps of one channel (CHW im2col), 2 loads + 1 sdotp.
pub const DW_STEP_INSTR: f64 = 3.0;
/// Per-row cost of a normalisation/softmax (reciprocal or rsqrt by 3 Newton steps
/// plus loop set-up), core instructions (mostly FPU: counted as FPU work).
pub const ROW_RECIP_FP: f64 = 10.0;
/// int8 LayerNorm per element: mean pass (load, add), variance pass (load, sub, mac),
/// normalize pass (load, sub, mul, shift, clip, store).
pub const LAYERNORM_INT8_INSTR: f64 = 11.0;
/// int8 softmax per element: max pass (load, max), exp by table (load, sub, lut load,
/// add), normalize (load, mul, shift, store).
pub const SOFTMAX_INT8_INSTR: f64 = 10.0;
/// fp16 LayerNorm/InstanceNorm per element (fp32 accumulation, numerics contract):
/// sum pass load + fadd; variance pass load + fsub + fmadd; normalize pass
/// 3 loads (x, gamma, beta) + store, fsub + fmul + fmadd.
pub const NORM_F16: InstrMix = InstrMix { int: 6.0, fp: 6.0 };
/// fp16 elementwise binary/unary op (add, mul, relu, ...), 2-lane SIMD:
/// per pair 2 loads + 1 store and 1 vector FPU op.
pub const ELEMWISE_F16: InstrMix = InstrMix { int: 1.5, fp: 0.5 };
/// One step of the broadcast odometer (`gapc_bcast_step`): 2 offset adds,
/// index increment, compare + branch.
pub const BCAST_STEP_INSTR: f64 = 5.0;
/// fp16 binary op with general broadcasting (`gapc_elementwise_bcast_f16`),
/// scalar: 2 loads + 1 store and 1 FPU op, plus the odometer step.
pub const ELEMWISE_BCAST_F16: InstrMix = InstrMix {
    int: 3.0 + BCAST_STEP_INSTR,
    fp: 1.0,
};
/// fp16 Reduce per input element (`gapc_reduce_f16`): 1 load, 1 f32 add
/// (max: compare + move), the odometer step over the reduced dims.
pub const REDUCE_F16: InstrMix = InstrMix {
    int: 1.0 + BCAST_STEP_INSTR,
    fp: 1.0,
};
/// Inference BatchNorm per element (`gapc_batchnorm_f16_kernel`), scalar:
/// load + store + address, f32 multiply then add.
pub const BATCHNORM_F16: InstrMix = InstrMix { int: 3.0, fp: 2.0 };
/// Division / reciprocal (bit-trick seed + 3 Newton steps, then a multiply).
pub const DIV_F16: InstrMix = InstrMix { int: 5.0, fp: 7.0 };
/// Square root via rsqrt seed + 3 Newton steps.
pub const SQRT_F16: InstrMix = InstrMix { int: 5.0, fp: 10.0 };
/// Gather per output element: index load, shift + add for the address, load, store.
pub const GATHER: InstrMix = InstrMix { int: 5.0, fp: 0.0 };
/// Scatter with reduction per update element: index load, address, load update,
/// load accumulator, fmax/fadd, store.
pub const SCATTER_F16: InstrMix = InstrMix { int: 6.0, fp: 1.0 };
/// Data movement per 4-byte word (load + store; hardware loops cost nothing).
pub const MOVE_WORD_INSTR: f64 = 2.0;
/// Type conversion per element: load, fcvt, scale multiply, store.
pub const CONVERT_FPU: InstrMix = InstrMix { int: 2.0, fp: 2.0 };
/// Conversion between integer widths (load, sign-extend/shift, store).
pub const CONVERT_INT_INSTR: f64 = 3.0;
/// One software-emulated f32 operation (libgcc soft-float add/mul, order of magnitude).
pub const SOFT_FLOAT_OP_INSTR: f64 = 40.0;

/// Busy time of a cluster kernel on its workers, excluding fork and join.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClusterCost {
    /// Compute cycles of the slowest core.
    pub body: u64,
    /// Extra stall cycles for operands read directly from L2.
    pub l2_stall: u64,
}

/// What an NE16 kernel costs: total NE16 busy cycles split into `jobs` equal jobs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ne16Cost {
    pub busy: u64,
    pub jobs: u64,
    pub program_cycles: u64,
}

fn elems_of(k: &Kernel, pred: impl Fn(OperandRole) -> bool) -> u64 {
    k.operands
        .iter()
        .filter(|o| pred(o.role))
        .map(Operand::elements)
        .sum()
}

fn first(k: &Kernel, role: OperandRole) -> Option<&Operand> {
    k.operands.iter().find(|o| o.role == role)
}

/// Output elements of a kernel (all outputs).
pub fn out_elems(k: &Kernel) -> u64 {
    elems_of(k, |r| matches!(r, OperandRole::Output(_)))
}

/// Time per core of `elems` elements with instruction mix `m` on `cores` cores
/// sharing the target's FPUs: single-issue cores, and each FPU accepts one
/// instruction per cycle from the ⌈cores/fpus⌉ cores that share it.
fn mix_cycles(t: &Target, elems: u64, m: InstrMix, cores: u32) -> u64 {
    let cores = cores.max(1);
    let per_core = (elems as f64 / f64::from(cores)).ceil();
    let fpus = t.fpu_count();
    let per_elem = if m.fp == 0.0 {
        m.int
    } else if fpus == 0 {
        m.int + m.fp * SOFT_FLOAT_OP_INSTR
    } else {
        let sharing = f64::from(cores.div_ceil(fpus));
        (m.int + m.fp).max(m.fp * sharing)
    };
    (per_core * per_elem).ceil() as u64
}

fn per_core(total: f64, cores: u32) -> u64 {
    (total / f64::from(cores.max(1))).ceil() as u64
}

/// Whether a binary elementwise job needs the broadcasting kernel: an input
/// that is neither the output's size nor a trailing-dims repeat of it (the
/// flat kernel's `b[i % b_len]`, which takes the repeat as its second
/// operand, or either one of a commutative op; codegen `flat_binary`).
fn general_broadcast(k: &Kernel, commutes: bool) -> bool {
    let Some(y) = first(k, OperandRole::Output(0)) else {
        return false;
    };
    let n = y.elements();
    let ins: Vec<&Operand> = k
        .operands
        .iter()
        .filter(|o| matches!(o.role, OperandRole::Input(_)))
        .collect();
    let repeats = |o: &Operand| {
        let s: Vec<u64> = o.shape.iter().copied().skip_while(|&d| d == 1).collect();
        o.elements() == n || (o.elements() > 0 && y.shape.ends_with(&s))
    };
    let [a, b] = ins[..] else {
        return false;
    };
    let flat = (a.elements() == n && repeats(b)) || (commutes && b.elements() == n && repeats(a));
    !flat
}

/// Whether an int8 add reads an operand of another shape than its output
/// (the broadcasting `gapc_add_i8_bcast_kernel`).
fn int8_broadcast(k: &Kernel) -> bool {
    let Some(y) = first(k, OperandRole::Output(0)) else {
        return false;
    };
    k.operands
        .iter()
        .any(|o| matches!(o.role, OperandRole::Input(_)) && o.elements() != y.elements())
}

/// Ops whose elementwise kernel is exp-based (charged like a softmax element).
fn is_exp_like(op: &str) -> bool {
    matches!(op, "Exp" | "Sigmoid" | "Tanh" | "Softmax")
}

/// Cluster kernel cost from the kernel's operands and the target.
pub fn cluster_cost(t: &Target, p: &Program, k: &Kernel, op: &str, cores: u32) -> ClusterCost {
    let c = &t.cluster;
    let i8c = &c.int8;
    let out = out_elems(k);
    let cout = first(k, OperandRole::Output(0))
        .and_then(|o| o.shape.last().copied())
        .unwrap_or(1)
        .max(1);
    let pixels = out.div_ceil(cout);
    let red = if out > 0 { k.macs.div_ceil(out) } else { 0 };
    let body = match k.kernel {
        KernelKind::ClusterConvInt8 => {
            // PULP-NN 4x2 im2col matmul (target constants).
            let blocks = cout.div_ceil(4) * pixels.div_ceil(2);
            // One step consumes conv_step_macs / 8 reduction bytes (4 outputs x 2 pixels).
            let step_red = u64::from((i8c.conv_step_macs / 8).max(1));
            let per_block = u64::from(i8c.conv_block_overhead_cycles)
                + red.div_ceil(step_red) * u64::from(i8c.conv_step_cycles);
            let im2col = (pixels * red) as f64 * i8c.im2col_cycles_per_byte;
            blocks.div_ceil(u64::from(cores.max(1))) * per_block + per_core(im2col, cores)
        }
        KernelKind::ClusterDepthwiseInt8 => {
            let im2col = (pixels * red) as f64 * i8c.im2col_cycles_per_byte;
            let per_out = (red as f64 / f64::from(c.simd_int8_lanes.max(1))).ceil() * DW_STEP_INSTR
                + REQUANT_INSTR;
            per_core(out as f64 * per_out + im2col, cores)
        }
        KernelKind::ClusterFcInt8 => {
            let steps = (k.macs as f64 / f64::from(i8c.fc_step_macs.max(1))).ceil();
            per_core(
                steps * f64::from(i8c.fc_step_cycles) + out as f64 * REQUANT_INSTR,
                cores,
            )
        }
        KernelKind::ClusterPoolInt8 => {
            let taps = red.max(1);
            per_core(
                (out * taps) as f64 / 4.0 * i8c.pool_cycles_per_4_elems,
                cores,
            )
        }
        KernelKind::ClusterAddInt8 if int8_broadcast(k) => per_core(
            out as f64 * (i8c.add_cycles_per_elem + BCAST_STEP_INSTR),
            cores,
        ),
        KernelKind::ClusterAddInt8 | KernelKind::ClusterElementwiseInt8 => {
            per_core(out as f64 * i8c.add_cycles_per_elem, cores)
        }
        KernelKind::ClusterLayerNormInt8 => per_core(out as f64 * LAYERNORM_INT8_INSTR, cores),
        KernelKind::ClusterSoftmaxInt8 => per_core(out as f64 * SOFTMAX_INT8_INSTR, cores),
        KernelKind::ClusterConvF16 | KernelKind::ClusterFcF16 => {
            let rate = c.fp16.macs_per_cycle_per_core * f64::from(cores.max(1));
            if rate > 0.0 {
                (k.macs as f64 / rate).ceil() as u64
            } else {
                mix_cycles(t, k.macs, InstrMix { int: 1.0, fp: 1.0 }, cores)
            }
        }
        KernelKind::ClusterNormF16 if op == "BatchNormalization" => {
            // Per channel one rsqrt (a, b), then per element a multiply-add.
            mix_cycles(t, out, BATCHNORM_F16, cores) + mix_cycles(t, cout, SQRT_F16, cores)
        }
        KernelKind::ClusterNormF16 | KernelKind::ClusterLayerNormF16 => {
            let rows = pixels;
            mix_cycles(t, out, NORM_F16, cores) + per_core(rows as f64 * ROW_RECIP_FP, cores)
        }
        KernelKind::ClusterSoftmaxF16 => softmax_cycles(t, out, cores),
        KernelKind::ClusterElementwiseF16 if op.starts_with("Reduce") => {
            let ins = elems_of(k, |r| r == OperandRole::Input(0));
            mix_cycles(t, ins, REDUCE_F16, cores)
        }
        KernelKind::ClusterElementwiseF16 => {
            if is_exp_like(op) {
                softmax_cycles(t, out, cores)
            } else if op == "Div" || op == "Pow" {
                mix_cycles(t, out, DIV_F16, cores)
            } else if op == "Sqrt" {
                mix_cycles(t, out, SQRT_F16, cores)
            } else if general_broadcast(k, matches!(op, "Add" | "Mul")) {
                mix_cycles(t, out, ELEMWISE_BCAST_F16, cores)
            } else {
                mix_cycles(t, out, ELEMWISE_F16, cores)
            }
        }
        KernelKind::ClusterElementwiseF32 => {
            let fp = if is_exp_like(op) { 13.0 } else { 1.0 };
            mix_cycles(t, out, InstrMix { int: 3.0, fp }, cores)
        }
        KernelKind::ClusterGatherF16 => mix_cycles(t, out, GATHER, cores),
        KernelKind::ClusterScatterF16 => {
            let upd = first(k, OperandRole::Input(2))
                .map(Operand::elements)
                .unwrap_or(out);
            mix_cycles(t, upd, SCATTER_F16, cores)
        }
        KernelKind::ClusterDataMove if matches!(op, "Slice" | "Pad") => {
            let rank = first(k, OperandRole::Output(0)).map_or(1, |o| o.shape.len());
            gapc_program::kernel_cost::remap_cycles(out, rank, cores)
        }
        KernelKind::ClusterDataMove => {
            let bytes: u64 = k
                .operands
                .iter()
                .filter(|o| matches!(o.role, OperandRole::Output(_)))
                .map(|o| o.elements() * o.dtype.size_bytes() as u64)
                .sum();
            per_core(bytes.div_ceil(4) as f64 * MOVE_WORD_INSTR, cores)
        }
        KernelKind::Convert => {
            let float = k
                .operands
                .iter()
                .any(|o| o.dtype.is_float() || matches!(k.precision, ExecPrecision::Fp16));
            if float {
                mix_cycles(t, out, CONVERT_FPU, cores)
            } else {
                per_core(out as f64 * CONVERT_INT_INSTR, cores)
            }
        }
        KernelKind::ClusterPatchCorrF16 => {
            gapc_program::kernel_cost::patch_corr_cycles(t, k.macs, out, 0, cores)
        }
        KernelKind::ClusterBundleAdjustF32 => {
            gapc_program::kernel_cost::bundle_adjust_cycles(t, k.macs)
        }
        // NE16 kinds never reach here (engine checked by validate_program).
        KernelKind::Ne16Conv3x3
        | KernelKind::Ne16Depthwise3x3
        | KernelKind::Ne16Conv1x1
        | KernelKind::Ne16Linear => 0,
    };
    // Operands that stay in L2 are read by the cores directly: every 32-bit load
    // pays the L2 latency. Each byte of such an operand is loaded at least once.
    let in_l2 = |o: &&Operand| p.buffers.get(o.addr.buffer).map(|b| b.level) == Some(Level::L2);
    let patch_corr = k.kernel == KernelKind::ClusterPatchCorrF16;
    let l2_bytes: u64 = k
        .operands
        .iter()
        .filter(in_l2)
        .filter(|o| !(patch_corr && matches!(o.role, OperandRole::Input(0 | 1))))
        .map(|o| o.elements() * o.dtype.size_bytes() as u64)
        .sum();
    // PatchCorr reads fmap with one halfword load per MAC, gmap once per
    // (edge, patch pixel, channel): the kernel copies each column first.
    let window_loads: u64 = if patch_corr {
        let taps = first(k, OperandRole::Output(0))
            .and_then(|o| o.shape.get(1))
            .map(|&n| (n + 1) * (n + 1))
            .unwrap_or(1)
            .max(1);
        k.operands
            .iter()
            .filter(in_l2)
            .map(|o| match o.role {
                OperandRole::Input(1) => k.macs,
                OperandRole::Input(0) => k.macs / taps,
                _ => 0,
            })
            .sum()
    } else {
        0
    };
    let l2_stall = per_core(
        (l2_bytes.div_ceil(4) + window_loads) as f64 * f64::from(t.memory.l2.cluster_access_cycles),
        cores,
    );
    ClusterCost { body, l2_stall }
}

/// Softmax-element cost: the target's per-element per-core figure, spread over the cores.
fn softmax_cycles(t: &Target, elems: u64, cores: u32) -> u64 {
    let per = t.cluster.fp16.softmax_cycles_per_elem;
    if per > 0 {
        per_core(elems as f64 * f64::from(per), cores)
    } else {
        // No FPU: exp by soft-float (13 FPU ops of the exp kernel, emulated).
        mix_cycles(
            t,
            elems,
            InstrMix {
                int: 15.0,
                fp: 13.0,
            },
            cores,
        )
    }
}

/// NE16 mode of an NE16 kernel kind.
pub fn ne16_mode(kind: KernelKind) -> Option<Ne16Mode> {
    match kind {
        KernelKind::Ne16Conv3x3 => Some(Ne16Mode::Conv3x3),
        KernelKind::Ne16Depthwise3x3 => Some(Ne16Mode::Conv3x3Dw),
        KernelKind::Ne16Conv1x1 => Some(Ne16Mode::Conv1x1),
        KernelKind::Ne16Linear => Some(Ne16Mode::Linear),
        _ => None,
    }
}

/// Output rows/cols/channels and input channels of a spatial NHWC tile, from the
/// tile geometry, else from the Output(0)/Input(0) operand shapes.
fn nhwc(shape: &[u64]) -> (u64, u64, u64) {
    match shape.len() {
        0 => (1, 1, 1),
        1 => (1, 1, shape[0]),
        2 => (shape[0], 1, shape[1]),
        n => (shape[n - 3], shape[n - 2], shape[n - 1]),
    }
}

/// NE16 cost of a kernel through gapc-target's cycle model.
pub fn ne16_cost(t: &Target, k: &Kernel) -> Result<Ne16Cost, TargetError> {
    let mode = ne16_mode(k.kernel).unwrap_or(Ne16Mode::Conv3x3);
    let g = &k.geometry;
    let out_shape: &[u64] = if g.out_shape.is_empty() {
        first(k, OperandRole::Output(0))
            .map(|o| o.shape.as_slice())
            .unwrap_or(&[])
    } else {
        &g.out_shape
    };
    let in_shape: &[u64] = if g.in_shape.is_empty() {
        first(k, OperandRole::Input(0))
            .map(|o| o.shape.as_slice())
            .unwrap_or(&[])
    } else {
        &g.in_shape
    };
    let (mut h, mut w, k_out) = nhwc(out_shape);
    let (in_h, _, k_in) = nhwc(in_shape);
    let mut stride = 1;
    if mode == Ne16Mode::Linear {
        // Every input vector is one NE16 "pixel".
        let vectors: u64 = out_shape.iter().rev().skip(1).product::<u64>().max(1);
        h = vectors;
        w = 1;
    } else if matches!(mode, Ne16Mode::Conv3x3 | Ne16Mode::Conv3x3Dw) && h > 1 {
        // Input rows with the halo and padding: (h-1)*stride + 3.
        let rows = in_h + g.pad[0] + g.pad[2];
        if rows >= 3 && (rows - 3) / (h - 1) >= 2 {
            stride = 2;
        }
    }
    let weight_bits = match k.precision {
        ExecPrecision::Int8 { weight_bits } => u32::from(weight_bits),
        _ => 8,
    };
    let with_params = k.operands.iter().any(|o| o.role == OperandRole::Params);
    let busy = t.ne16_conv_cycles(
        mode,
        h.max(1),
        w.max(1),
        k_in.max(1),
        k_out.max(1),
        weight_bits,
        stride,
        with_params,
        with_params,
    )?;
    let jobs = t.ne16_job_count(mode, h.max(1), w.max(1), stride)?;
    let program_cycles = t
        .ne16
        .as_ref()
        .map(|n| u64::from(n.job_program_cycles))
        .unwrap_or(0);
    Ok(Ne16Cost {
        busy,
        jobs: jobs.max(1),
        program_cycles,
    })
}

/// DMA duration on its engine (setup, bandwidth and rows from gapc-target).
pub fn dma_cost(t: &Target, p: &Program, d: &Dma) -> Result<u64, TargetError> {
    let lv = |b| p.buffers.get(b).map(|b: &gapc_program::Buffer| b.level);
    let (Some(from), Some(to)) = (lv(d.src.buffer), lv(d.dst.buffer)) else {
        return Ok(0);
    };
    t.dma_cycles(from, to, d.bytes, d.rows)
}
