//! NE16 functional model: what an NE16 job computes, bit for bit (runtime-c's
//! oracle `ne16_host.c` and its register path `ne16_hal.c` compute the
//! same), not its register interface. uint8 HWC input times int8 weights,
//! wrapping int32 accumulation, then [`ne16_normquant`] per output channel
//! with the folded bias ([`crate::numerics::ne16_fold`]); int8 or uint8
//! output. Weights and parameters come unpacked or in NE16's memory layouts
//! (docs/ne16.md), which [`ne16_pack_weights`] and [`ne16_pack_norm`] write.

use crate::check;
use crate::error::{Error, Ne16Error};
use crate::numerics::{ne16_normquant, Ne16Norm, Ne16Out, ScaleBits, MAX_SHIFT};

/// The job kinds NE16 runs (runtime-c `gapc_ne16_mode_t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Ne16Mode {
    Conv3x3,
    Dw3x3,
    Conv1x1,
    /// `in` is `[in_c]`, `out` `[out_c]`, weights `[out_c][in_c]`.
    Linear,
}

/// Per-output-channel normquant parameters of a job.
#[derive(Debug, Clone, Copy)]
pub enum Ne16Params<'a> {
    Table(&'a [Ne16Norm]),
    /// NE16's normquant arrays ([`ne16_pack_norm`]; runtime-c
    /// `gapc_ne16_pack_norm`): 12 bytes per channel in blocks of 32
    /// channels; a block of `n` channels holds `scale[n]` (`scale_bits`
    /// wide), int32 `bias[n]` at `4n`, uint8 `shift[n]` at `8n`. Bias on.
    Packed {
        bytes: &'a [u8],
        out: Ne16Out,
        scale_bits: ScaleBits,
    },
}

fn scale_bytes(b: ScaleBits) -> usize {
    match b {
        ScaleBits::B8 => 1,
        ScaleBits::B16 => 2,
        ScaleBits::B32 => 4,
    }
}

/// Bytes reserved per output channel for the packed normquant arrays.
pub const NE16_NORM_SLOT: usize = 12;

impl Ne16Params<'_> {
    fn check(&self, channels: usize) -> Result<(), Error> {
        const K: &str = "ne16";
        match *self {
            Ne16Params::Table(t) => check::operand(K, "norm", channels, t.len()),
            Ne16Params::Packed { bytes, .. } => check::operand(
                K,
                "norm",
                check::bytes(K, channels, NE16_NORM_SLOT)?,
                bytes.len(),
            ),
        }
    }

    /// Channel `c` of `channels` (checked present before use).
    pub fn norm(&self, c: usize, channels: usize) -> Ne16Norm {
        match *self {
            Ne16Params::Table(t) => t.get(c).copied().unwrap_or(Ne16Norm {
                scale: 0,
                scale_bits: ScaleBits::B8,
                shift: 0,
                bias: None,
                out: Ne16Out::S8,
            }),
            Ne16Params::Packed {
                bytes,
                out,
                scale_bits,
            } => {
                let b0 = c / 32 * 32;
                let n = channels.saturating_sub(b0).min(32);
                let blk = b0 * NE16_NORM_SLOT;
                let k = c - b0;
                let byte = |i: usize| u32::from(bytes.get(i).copied().unwrap_or(0));
                let sb = scale_bytes(scale_bits);
                let scale = (0..sb).fold(0u32, |a, i| a | byte(blk + k * sb + i) << (8 * i));
                let bias = (0..4).fold(0u32, |a, i| a | byte(blk + 4 * n + 4 * k + i) << (8 * i));
                Ne16Norm {
                    scale,
                    scale_bits,
                    shift: byte(blk + 8 * n + k) as u8,
                    bias: Some(bias as i32),
                    out,
                }
            }
        }
    }
}

/// A job's weights.
#[derive(Debug, Clone, Copy)]
pub enum Ne16Weights<'a> {
    /// int8 OHWI bytes: output channel `o`'s filter (`[k][k][in_c]`,
    /// depthwise `[k][k]`, linear `[in_c]`) starts at byte `o · w_stride`.
    Unpacked(&'a [u8]),
    /// NE16's bit-plane layout ([`ne16_pack_weights`]): output channel
    /// `o`'s slot of `w_stride` bytes starts at `o · w_stride`; depthwise
    /// channel groups of 16 live in the slot of their first channel.
    Packed(&'a [u8]),
}

impl<'a> Ne16Weights<'a> {
    fn bytes(&self) -> &'a [u8] {
        match *self {
            Ne16Weights::Unpacked(b) | Ne16Weights::Packed(b) => b,
        }
    }
}

/// Bytes of one output channel's packed weights (runtime-c
/// `gapc_ne16_weight_slot_bytes`).
pub fn ne16_weight_slot_bytes(mode: Ne16Mode, in_c: u32) -> usize {
    let groups = (in_c as usize).div_ceil(16);
    match mode {
        Ne16Mode::Conv3x3 => groups * 8 * 9 * 2,
        Ne16Mode::Dw3x3 => 8 * 9 * 2,
        Ne16Mode::Conv1x1 | Ne16Mode::Linear => groups * 8 * 2,
    }
}

/// Byte and bit of bit plane `b` of weight (`o`, `tap`, input channel `i`)
/// in the packed layout with slots of `step` bytes.
fn packed_bit(
    mode: Ne16Mode,
    step: usize,
    o: usize,
    tap: usize,
    i: usize,
    b: usize,
) -> (usize, u32) {
    let taps = if matches!(mode, Ne16Mode::Conv3x3 | Ne16Mode::Dw3x3) {
        9
    } else {
        1
    };
    let (base, lane) = if mode == Ne16Mode::Dw3x3 {
        ((o / 16) * 16 * step, o % 16)
    } else {
        (o * step + (i / 16) * 8 * taps * 2, i % 16)
    };
    (base + (b * taps + tap) * 2 + lane / 8, (lane % 8) as u32)
}

/// Packs int8 weights (unpacked layout, dense filters) into NE16's
/// bit-plane layout with slots of `w_stride` bytes (runtime-c
/// `gapc_ne16_pack_weights`): unsigned `w + 128`, read back with NE16's
/// layer-wise weight offset −128.
pub fn ne16_pack_weights(
    mode: Ne16Mode,
    weights: &[u8],
    in_c: u32,
    out_c: u32,
    w_stride: u32,
    out: &mut [u8],
) -> Result<(), Error> {
    const K: &str = "ne16_pack_weights";
    let step = w_stride as usize;
    if step < ne16_weight_slot_bytes(mode, in_c) {
        return Err(Ne16Error::BadShape.into());
    }
    let taps = if matches!(mode, Ne16Mode::Conv3x3 | Ne16Mode::Dw3x3) {
        9
    } else {
        1
    };
    let lanes = if mode == Ne16Mode::Dw3x3 {
        1
    } else {
        in_c as usize
    };
    check::operand(
        K,
        "weights",
        check::bytes(K, out_c as usize, taps * lanes)?,
        weights.len(),
    )?;
    check::operand(K, "out", check::bytes(K, out_c as usize, step)?, out.len())?;
    out.fill(0);
    for o in 0..out_c as usize {
        for tap in 0..taps {
            for i in 0..lanes {
                let w = weights
                    .get((o * taps + tap) * lanes + i)
                    .copied()
                    .unwrap_or(0);
                let u = (i32::from(w as i8) + 128) as u32;
                for b in 0..8 {
                    let (at, bit) = packed_bit(mode, step, o, tap, i, b);
                    if let Some(byte) = out.get_mut(at) {
                        *byte |= (((u >> b) & 1) << bit) as u8;
                    }
                }
            }
        }
    }
    Ok(())
}

/// Packs per-channel parameters (bias on, one output type) into NE16's
/// normquant arrays ([`Ne16Params::Packed`]; runtime-c `gapc_ne16_pack_norm`).
pub fn ne16_pack_norm(
    norm: &[Ne16Norm],
    scale_bits: ScaleBits,
    out: &mut [u8],
) -> Result<(), Error> {
    check::operand(
        "ne16_pack_norm",
        "out",
        check::bytes("ne16_pack_norm", norm.len(), NE16_NORM_SLOT)?,
        out.len(),
    )?;
    out.fill(0);
    let sb = scale_bytes(scale_bits);
    let first = norm.first().map(|n| n.out);
    for (c, n) in norm.iter().enumerate() {
        let Some(bias) = n.bias else {
            return Err(Ne16Error::BadNorm.into());
        };
        if n.scale > scale_bits.max_scale() || n.shift > MAX_SHIFT || Some(n.out) != first {
            return Err(Ne16Error::BadNorm.into());
        }
        let b0 = c / 32 * 32;
        let cnt = (norm.len() - b0).min(32);
        let blk = b0 * NE16_NORM_SLOT;
        let k = c - b0;
        let mut put = |at: usize, v: u8| {
            if let Some(b) = out.get_mut(at) {
                *b = v;
            }
        };
        for i in 0..sb {
            put(blk + k * sb + i, (n.scale >> (8 * i)) as u8);
        }
        for i in 0..4 {
            put(blk + 4 * cnt + 4 * k + i, ((bias as u32) >> (8 * i)) as u8);
        }
        put(blk + 8 * cnt + k, n.shift);
    }
    Ok(())
}

/// A functional NE16 job (runtime-c `gapc_ne16_job_t`). Depthwise needs
/// `in_c == out_c`.
#[derive(Debug, Clone, Copy)]
pub struct Ne16Job<'a> {
    pub mode: Ne16Mode,
    /// `[in_h][in_w][in_c]` uint8 (int8 activations fed as x + 128).
    pub input: &'a [u8],
    pub weights: Ne16Weights<'a>,
    pub norm: Ne16Params<'a>,
    pub in_h: u32,
    pub in_w: u32,
    pub in_c: u32,
    pub out_h: u32,
    pub out_w: u32,
    pub out_c: u32,
    /// 1 or 2 (3x3 modes); 1 for 1x1 and linear.
    pub stride: u32,
    /// 0 or 1 each for 3x3 modes, 0 for 1x1.
    pub pad_top: u32,
    pub pad_left: u32,
    pub pad_bottom: u32,
    pub pad_right: u32,
    pub pad_value: u8,
    /// Bytes between consecutive output channels' filters (slots); 0 =
    /// dense (the filter, resp. packed slot, size). Smaller is refused.
    pub w_stride: u32,
}

impl Ne16Job<'_> {
    fn kernel_size(&self) -> u32 {
        match self.mode {
            Ne16Mode::Conv3x3 | Ne16Mode::Dw3x3 => 3,
            Ne16Mode::Conv1x1 | Ne16Mode::Linear => 1,
        }
    }

    /// Input channels one filter covers per tap.
    fn filter_channels(&self) -> usize {
        if self.mode == Ne16Mode::Dw3x3 {
            1
        } else {
            self.in_c as usize
        }
    }

    /// Bytes of one filter.
    fn filter_bytes(&self) -> usize {
        let k = self.kernel_size() as usize;
        k * k * self.filter_channels()
    }

    /// Bytes of one output channel's weights in the job's layout.
    fn slot_bytes(&self) -> usize {
        match self.weights {
            Ne16Weights::Unpacked(_) => self.filter_bytes(),
            Ne16Weights::Packed(_) => ne16_weight_slot_bytes(self.mode, self.in_c),
        }
    }

    fn w_step(&self) -> usize {
        if self.w_stride == 0 {
            self.slot_bytes()
        } else {
            self.w_stride as usize
        }
    }

    /// Writes output channel `o`'s int8 filter (`[k][k][channels]`) into
    /// `dst` (at least `filter_bytes` long).
    fn filter(&self, o: usize, dst: &mut [i8]) {
        let step = self.w_step();
        let n = self.filter_bytes();
        match self.weights {
            Ne16Weights::Unpacked(b) => {
                for (i, d) in dst.iter_mut().take(n).enumerate() {
                    *d = b.get(o * step + i).copied().unwrap_or(0) as i8;
                }
            }
            Ne16Weights::Packed(b) => {
                let lanes = self.filter_channels();
                for (idx, d) in dst.iter_mut().take(n).enumerate() {
                    let (tap, i) = (idx / lanes, idx % lanes);
                    let u = (0..8).fold(0u32, |a, bit| {
                        let (at, sh) = packed_bit(self.mode, step, o, tap, i, bit);
                        a | (u32::from(b.get(at).copied().unwrap_or(0) >> sh) & 1) << bit
                    });
                    *d = (u as i32 - 128) as i8;
                }
            }
        }
    }

    fn out_elems(&self) -> Result<usize, Error> {
        match self.mode {
            Ne16Mode::Linear => Ok(self.out_c as usize),
            _ => check::product(
                "ne16",
                "output size overflows",
                &[self.out_h, self.out_w, self.out_c],
            ),
        }
    }
}

/// Checks the job against what NE16 can do, in runtime-c's order (its
/// status codes are [`Ne16Error::code`]), then the operand slices.
pub fn ne16_check(j: &Ne16Job<'_>) -> Result<(), Error> {
    const K: &str = "ne16";
    if j.in_c == 0 || j.out_c == 0 {
        return Err(Ne16Error::BadShape.into());
    }
    j.norm.check(j.out_c as usize)?;
    let first = j.norm.norm(0, j.out_c as usize).out;
    for c in 0..j.out_c as usize {
        let n = j.norm.norm(c, j.out_c as usize);
        if n.scale > n.scale_bits.max_scale() || n.shift > MAX_SHIFT || n.out != first {
            return Err(Ne16Error::BadNorm.into());
        }
    }
    let k = j.kernel_size();
    if j.mode == Ne16Mode::Linear {
        if j.stride != 1 {
            return Err(Ne16Error::BadStride.into());
        }
    } else {
        if j.stride != 1 && !(j.stride == 2 && k == 3) {
            return Err(Ne16Error::BadStride.into());
        }
        let p = k / 2;
        if j.pad_top > p || j.pad_left > p || j.pad_bottom > p || j.pad_right > p {
            return Err(Ne16Error::BadPadding.into());
        }
        if j.mode == Ne16Mode::Dw3x3 && j.in_c != j.out_c {
            return Err(Ne16Error::BadShape.into());
        }
        // The output must be exactly what the padded input gives.
        let ph = u64::from(j.in_h) + u64::from(j.pad_top) + u64::from(j.pad_bottom);
        let pw = u64::from(j.in_w) + u64::from(j.pad_left) + u64::from(j.pad_right);
        let (k, s) = (u64::from(k), u64::from(j.stride));
        if ph < k
            || pw < k
            || u64::from(j.out_h) != (ph - k) / s + 1
            || u64::from(j.out_w) != (pw - k) / s + 1
        {
            return Err(Ne16Error::BadShape.into());
        }
    }
    let slot = j.slot_bytes();
    if j.w_stride != 0 && (j.w_stride as usize) < slot {
        return Err(Ne16Error::BadShape.into());
    }
    if j.filter_bytes() > FILTER_MAX {
        return Err(Error::Shape {
            kernel: K,
            what: "NE16 filter longer than the model's buffer",
        });
    }
    let in_elems = match j.mode {
        Ne16Mode::Linear => j.in_c as usize,
        _ => check::product(K, "input size overflows", &[j.in_h, j.in_w, j.in_c])?,
    };
    check::operand(K, "input", in_elems, j.input.len())?;
    // The last slot read: depthwise packed groups sit in their first
    // channel's slot.
    let last = match j.weights {
        Ne16Weights::Packed(_) if j.mode == Ne16Mode::Dw3x3 => (j.out_c as usize - 1) / 16 * 16,
        _ => j.out_c as usize - 1,
    };
    let w_need = check::bytes(K, last, j.w_step())?
        .checked_add(slot)
        .ok_or(Error::Shape {
            kernel: K,
            what: "weights size overflows",
        })?;
    check::operand(K, "weights", w_need, j.weights.bytes().len())?;
    j.out_elems()?;
    Ok(())
}

/// Longest filter the model decodes (`[k][k][channels]` int8 bytes).
pub const FILTER_MAX: usize = 9 * 4096;

/// Runs the job to completion into `out` (`[out_h][out_w][out_c]`, or
/// `[out_c]` for linear; int8 or uint8 bytes per the norm's output type).
pub fn ne16_run(j: &Ne16Job<'_>, out: &mut [u8]) -> Result<(), Error> {
    ne16_check(j)?;
    check::operand("ne16", "out", j.out_elems()?, out.len())?;
    let channels = j.out_c as usize;
    let mac = |acc: u32, x: u8, w: i8| acc.wrapping_add((i32::from(x) * i32::from(w)) as u32);
    let mut filt = [0i8; FILTER_MAX];
    let nf = j.filter_bytes();
    if j.mode == Ne16Mode::Linear {
        let x = j.input.get(..j.in_c as usize).unwrap_or(&[]);
        for o in 0..channels {
            j.filter(o, &mut filt);
            let acc = x
                .iter()
                .zip(&filt[..nf])
                .fold(0u32, |a, (&x, &w)| mac(a, x, w));
            if let Some(v) = out.get_mut(o) {
                *v = ne16_normquant(acc as i32, &j.norm.norm(o, channels)) as u8;
            }
        }
        return Ok(());
    }
    let k = j.kernel_size() as usize;
    let dw = j.mode == Ne16Mode::Dw3x3;
    let icw = j.filter_channels();
    let (in_h, in_w, in_c) = (i64::from(j.in_h), i64::from(j.in_w), j.in_c as usize);
    let out_w = j.out_w as usize;
    for oc in 0..channels {
        j.filter(oc, &mut filt);
        let norm = j.norm.norm(oc, channels);
        for oy in 0..j.out_h as usize {
            for ox in 0..out_w {
                let mut acc = 0u32;
                for ky in 0..k {
                    let iy = (oy * j.stride as usize + ky) as i64 - i64::from(j.pad_top);
                    for kx in 0..k {
                        let ix = (ox * j.stride as usize + kx) as i64 - i64::from(j.pad_left);
                        let wk = &filt[(ky * k + kx) * icw..][..icw];
                        if iy >= 0 && iy < in_h && ix >= 0 && ix < in_w {
                            let base = (iy as usize * j.in_w as usize + ix as usize) * in_c;
                            let first = if dw { base + oc } else { base };
                            let xs = j.input.get(first..first + icw).unwrap_or(&[]);
                            for (&x, &w) in xs.iter().zip(wk) {
                                acc = mac(acc, x, w);
                            }
                        } else {
                            for &w in wk {
                                acc = mac(acc, j.pad_value, w);
                            }
                        }
                    }
                }
                if let Some(v) = out.get_mut((oy * out_w + ox) * channels + oc) {
                    *v = ne16_normquant(acc as i32, &norm) as u8;
                }
            }
        }
    }
    Ok(())
}

/// The hardware's two job slots: [`Ne16Slots::enqueue`] runs the job (the
/// model is synchronous) and marks the slot busy until [`Ne16Slots::wait`].
#[derive(Debug, Clone, Default)]
pub struct Ne16Slots {
    busy: [bool; 2],
}

impl Ne16Slots {
    pub const fn new() -> Self {
        Ne16Slots { busy: [false; 2] }
    }

    pub fn enqueue(&mut self, slot: u32, job: &Ne16Job<'_>, out: &mut [u8]) -> Result<(), Error> {
        let busy = self
            .busy
            .get_mut(slot as usize)
            .ok_or(Error::Ne16(Ne16Error::BadSlot))?;
        if *busy {
            return Err(Ne16Error::SlotBusy.into());
        }
        ne16_run(job, out)?;
        *busy = true;
        Ok(())
    }

    pub fn wait(&mut self, slot: u32) -> Result<(), Error> {
        let busy = self
            .busy
            .get_mut(slot as usize)
            .ok_or(Error::Ne16(Ne16Error::BadSlot))?;
        *busy = false;
        Ok(())
    }

    pub fn is_busy(&self, slot: u32) -> bool {
        self.busy.get(slot as usize).copied().unwrap_or(false)
    }
}

/// Signed int8 activations (bytes) as NE16 reads them: `x + 128` into `out`.
pub fn ne16_shift_input(input: &[u8], out: &mut [u8]) -> Result<(), Error> {
    check::operand("ne16_shift_input", "out", input.len(), out.len())?;
    for (o, &x) in out.iter_mut().zip(input) {
        *o = x ^ 0x80; // (int8)x + 128 as uint8
    }
    Ok(())
}

/// [`ne16_shift_input`] in place.
pub fn ne16_shift_input_in_place(buf: &mut [u8]) {
    for b in buf {
        *b ^= 0x80;
    }
}
