//! NE16 cycle model: the GVSoC `ne16_fsm` timing as transcribed in the DORY/MATCH
//! `Ne16PerfModel` and REFERENCE.md §2.
//!
//! Work is split into spatial subtiles (3x3 output pixels from a 5x5 input buffer; with stride
//! 2 one subtile per 2x2 output block, each dispatched as its own job), output-channel blocks
//! (32, or 16 for depthwise) and input-channel groups (16). Per subtile and channel block:
//!
//! ```text
//! n_in * (load + weight_offset + matvec(k) + update_idx) + normquant(k) + streamout(k)
//! ```
//!
//! where `k` is the number of output channels in the block (the last block may be partial).
//! Partial spatial subtiles cost as much as full ones, as in the reference model.

use crate::{Ne16, Ne16Mode, Target, TargetError};

/// One NE16 job (or a layer that a planner will split into jobs), with all bit widths explicit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ne16Job {
    pub mode: Ne16Mode,
    /// Output rows (for `Linear`: `h_out * w_out` is the number of input vectors).
    pub h_out: u64,
    pub w_out: u64,
    pub k_in: u64,
    pub k_out: u64,
    pub weight_bits: u32,
    pub stride: u32,
    pub with_bias: bool,
    pub with_shift: bool,
    pub input_bits: u32,
    pub output_bits: u32,
    /// Width of the per-channel scale (8, 16 or 32).
    pub scale_bits: u32,
}

impl Target {
    fn ne16_or_err(&self) -> Result<&Ne16, TargetError> {
        self.ne16
            .as_ref()
            .ok_or_else(|| TargetError::NoNe16(self.name.clone()))
    }

    /// NE16 busy cycles for a convolution / linear layer with 8-bit inputs and outputs and the
    /// target's `ne16.default_scale_bits` scale width. Excludes job programming (see
    /// [`Target::ne16_job_count`] and `ne16.job_program_cycles`), which overlaps with execution
    /// thanks to the two job slots.
    ///
    /// `mode` Conv3x3Dw needs `k_in == k_out`; stride 2 is accepted for the 3x3 modes only.
    #[allow(clippy::too_many_arguments)]
    pub fn ne16_conv_cycles(
        &self,
        mode: Ne16Mode,
        h_out: u64,
        w_out: u64,
        k_in: u64,
        k_out: u64,
        weight_bits: u32,
        stride: u32,
        with_bias: bool,
        with_shift: bool,
    ) -> Result<u64, TargetError> {
        let n = self.ne16_or_err()?;
        self.ne16_job_cycles(&Ne16Job {
            mode,
            h_out,
            w_out,
            k_in,
            k_out,
            weight_bits,
            stride,
            with_bias,
            with_shift,
            input_bits: 8,
            output_bits: 8,
            scale_bits: n.default_scale_bits,
        })
    }

    /// Number of NE16 jobs the layer is dispatched as: 1 with stride 1, one per 2x2 output
    /// block with stride 2 (pulp-nnx `nnx_dispatch_task_stride2x2`).
    pub fn ne16_job_count(
        &self,
        mode: Ne16Mode,
        h_out: u64,
        w_out: u64,
        stride: u32,
    ) -> Result<u64, TargetError> {
        let n = self.ne16_or_err()?;
        check_mode_stride(&self.name, n, mode, stride)?;
        Ok(if stride == 2 {
            h_out.div_ceil(2) * w_out.div_ceil(2)
        } else {
            1
        })
    }

    /// NE16 busy cycles for `job` with explicit bit widths (see the module documentation).
    pub fn ne16_job_cycles(&self, job: &Ne16Job) -> Result<u64, TargetError> {
        let n = self.ne16_or_err()?;
        let t = self.name.as_str();
        check_mode_stride(t, n, job.mode, job.stride)?;
        if !(n.weight_bits_min..=n.weight_bits_max).contains(&job.weight_bits) {
            return Err(TargetError::ne16_unsupported(
                t,
                format!(
                    "{}-bit weights (supported {}..={})",
                    job.weight_bits, n.weight_bits_min, n.weight_bits_max
                ),
            ));
        }
        for (what, bits, list) in [
            ("input", job.input_bits, &n.input_bits),
            ("output", job.output_bits, &n.output_bits),
            ("scale", job.scale_bits, &n.scale_bits),
        ] {
            if !list.contains(&bits) {
                return Err(TargetError::ne16_unsupported(
                    t,
                    format!("{bits}-bit {what} (supported {list:?})"),
                ));
            }
        }
        if job.h_out == 0 || job.w_out == 0 || job.k_in == 0 || job.k_out == 0 {
            return Err(TargetError::ne16_unsupported(
                t,
                format!(
                    "an empty layer ({}x{}x{} -> {})",
                    job.h_out, job.w_out, job.k_in, job.k_out
                ),
            ));
        }
        if job.mode == Ne16Mode::Conv3x3Dw && job.k_in != job.k_out {
            return Err(TargetError::ne16_unsupported(
                t,
                format!("depthwise with k_in {} != k_out {}", job.k_in, job.k_out),
            ));
        }

        let c = &n.cycles;
        let port = u64::from(n.memory_port_bits);
        let so = u64::from(n.subtile_out);
        let si = u64::from(n.subtile_in);
        let wbits = u64::from(job.weight_bits);
        let in_words =
            (u64::from(n.input_channel_block) * u64::from(job.input_bits)).div_ceil(port);

        let spatial = match (job.mode, job.stride) {
            (Ne16Mode::Linear, _) => job.h_out * job.w_out,
            (_, 2) => job.h_out.div_ceil(2) * job.w_out.div_ceil(2),
            _ => job.h_out.div_ceil(so) * job.w_out.div_ceil(so),
        };
        // Pixels loaded and streamed out per subtile.
        let (load_pixels, out_pixels) = match job.mode {
            Ne16Mode::Conv3x3 | Ne16Mode::Conv3x3Dw => (si * si, so * so),
            Ne16Mode::Conv1x1 => (so * so, so * so),
            Ne16Mode::Linear => (1, 1),
        };
        let load = match job.mode {
            Ne16Mode::Conv1x1 => u64::from(c.load_1x1_base) + load_pixels * in_words,
            _ => u64::from(c.fifo_latency) + load_pixels * in_words,
        };
        let fifo = u64::from(c.fifo_latency);
        let normquant = |k: u64| {
            let scale = u64::from(c.normquant_base)
                + (k * u64::from(job.scale_bits) / 8).div_ceil(u64::from(c.normquant_multipliers));
            let bias = if job.with_bias {
                u64::from(c.bias_base) + k.div_ceil(u64::from(c.bias_adders))
            } else {
                0
            };
            let shift = if job.with_shift {
                k.div_ceil(u64::from(c.shift_units))
            } else {
                0
            };
            scale + bias + shift
        };
        let streamout = |k: u64| {
            u64::from(c.streamout_base)
                + out_pixels * (k * u64::from(job.output_bits)).div_ceil(port)
                + u64::from(c.streamout_end)
        };

        let (block, iteration): (u64, Box<dyn Fn(u64) -> u64>) = match job.mode {
            Ne16Mode::Conv3x3Dw => {
                // One pass over 16 channels; weight offset and matvec scale with the channels.
                let it = move |k: u64| {
                    load + (u64::from(c.weight_offset) + k)
                        + (fifo + k * wbits)
                        + u64::from(c.update_idx)
                        + normquant(k)
                        + streamout(k)
                };
                (u64::from(n.depthwise_channel_block), Box::new(it))
            }
            _ => {
                let n_in = job.k_in.div_ceil(u64::from(n.input_channel_block));
                let bit_serial = job.mode != Ne16Mode::Conv1x1;
                let it = move |k: u64| {
                    // 1x1 spreads the weight bits over the array rows: no bit-serial loop.
                    let matvec = fifo + if bit_serial { k * wbits } else { k };
                    n_in * (load + u64::from(c.weight_offset) + matvec + u64::from(c.update_idx))
                        + normquant(k)
                        + streamout(k)
                };
                (u64::from(n.output_channel_block), Box::new(it))
            }
        };
        let full = job.k_out / block;
        let rem = job.k_out % block;
        let per_subtile = full * iteration(block) + if rem > 0 { iteration(rem) } else { 0 };
        Ok(spatial * per_subtile)
    }
}

fn check_mode_stride(t: &str, n: &Ne16, mode: Ne16Mode, stride: u32) -> Result<(), TargetError> {
    if !n.modes.contains(&mode) {
        return Err(TargetError::mode_unsupported(t, mode));
    }
    if !n.strides.contains(&stride) {
        return Err(TargetError::ne16_unsupported(t, format!("stride {stride}")));
    }
    if stride == 2 && !matches!(mode, Ne16Mode::Conv3x3 | Ne16Mode::Conv3x3Dw) {
        return Err(TargetError::ne16_unsupported(
            t,
            format!("stride 2 in mode {mode:?} (only the 3x3 modes dispatch 2x2 blocks)"),
        ));
    }
    Ok(())
}
