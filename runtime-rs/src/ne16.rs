//! NE16 functional model (runtime-c `ne16_host.c`): what an NE16 job
//! computes, bit for bit, not its register interface. uint8 HWC input
//! times int8 unpacked weights, wrapping int32 accumulation, then
//! [`ne16_normquant`] per output channel with the folded bias
//! ([`crate::numerics::ne16_fold`]); int8 or uint8 output.

use crate::check;
use crate::error::{Error, Ne16Error};
use crate::le::Le;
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
    /// The Program's parameter operand (12 bytes per channel: int32 folded
    /// bias, uint32 scale, uint32 shift truncated to 8 bits), as
    /// runtime-c's `gapc_cg_ne16_norm` reads it: bias on, 32-bit scale.
    Packed {
        bytes: &'a [u8],
        out: Ne16Out,
    },
}

impl Ne16Params<'_> {
    fn check(&self, channels: usize) -> Result<(), Error> {
        const K: &str = "ne16";
        match *self {
            Ne16Params::Table(t) => check::operand(K, "norm", channels, t.len()),
            Ne16Params::Packed { bytes, .. } => {
                check::operand(K, "norm", check::bytes(K, channels, 12)?, bytes.len())
            }
        }
    }

    /// Channel `c`'s parameters (checked present before use).
    pub fn norm(&self, c: usize) -> Ne16Norm {
        match *self {
            Ne16Params::Table(t) => t.get(c).copied().unwrap_or(Ne16Norm {
                scale: 0,
                scale_bits: ScaleBits::B8,
                shift: 0,
                bias: None,
                out: Ne16Out::S8,
            }),
            Ne16Params::Packed { bytes, out } => {
                let word =
                    |w: usize| u32::load(bytes, c.saturating_mul(3).saturating_add(w)).unwrap_or(0);
                Ne16Norm {
                    scale: word(1),
                    scale_bits: ScaleBits::B32,
                    shift: word(2) as u8,
                    bias: Some(word(0) as i32),
                    out,
                }
            }
        }
    }
}

/// A functional NE16 job (runtime-c `gapc_ne16_job_t`). Depthwise needs
/// `in_c == out_c`.
#[derive(Debug, Clone, Copy)]
pub struct Ne16Job<'a> {
    pub mode: Ne16Mode,
    /// `[in_h][in_w][in_c]` uint8 (int8 activations fed as x + 128).
    pub input: &'a [u8],
    /// Output channel `o`'s filter (`[k][k][in_c]`, depthwise `[k][k]`, linear
    /// `[in_c]`, int8) starts at byte `o · w_stride`.
    pub weights: &'a [u8],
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
    /// Bytes between consecutive output channels' filters; 0 = dense (the
    /// filter size). Smaller than a filter is refused.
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

    fn w_step(&self) -> usize {
        if self.w_stride == 0 {
            self.filter_bytes()
        } else {
            self.w_stride as usize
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
    let first = j.norm.norm(0).out;
    for c in 0..j.out_c as usize {
        let n = j.norm.norm(c);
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
    let filter = j.filter_bytes();
    if j.w_stride != 0 && (j.w_stride as usize) < filter {
        return Err(Ne16Error::BadShape.into());
    }
    let in_elems = match j.mode {
        Ne16Mode::Linear => j.in_c as usize,
        _ => check::product(K, "input size overflows", &[j.in_h, j.in_w, j.in_c])?,
    };
    check::operand(K, "input", in_elems, j.input.len())?;
    let w_need = check::bytes(K, j.out_c as usize - 1, j.w_step())?
        .checked_add(filter)
        .ok_or(Error::Shape {
            kernel: K,
            what: "weights size overflows",
        })?;
    check::operand(K, "weights", w_need, j.weights.len())?;
    j.out_elems()?;
    Ok(())
}

/// Runs the job to completion into `out` (`[out_h][out_w][out_c]`, or
/// `[out_c]` for linear; int8 or uint8 bytes per the norm's output type).
pub fn ne16_run(j: &Ne16Job<'_>, out: &mut [u8]) -> Result<(), Error> {
    ne16_check(j)?;
    check::operand("ne16", "out", j.out_elems()?, out.len())?;
    let step = j.w_step();
    let filter = j.filter_bytes();
    let mut put = |i: usize, acc: u32, c: usize| {
        let v = ne16_normquant(acc as i32, &j.norm.norm(c));
        if let Some(o) = out.get_mut(i) {
            *o = v as u8;
        }
    };
    let mac = |acc: u32, x: u8, w: u8| acc.wrapping_add((i32::from(x) * i32::from(w as i8)) as u32);
    if j.mode == Ne16Mode::Linear {
        let x = j.input.get(..j.in_c as usize).unwrap_or(&[]);
        for o in 0..j.out_c as usize {
            let w = j.weights.get(o * step..o * step + filter).unwrap_or(&[]);
            let acc = x.iter().zip(w).fold(0u32, |a, (&x, &w)| mac(a, x, w));
            put(o, acc, o);
        }
        return Ok(());
    }
    let k = j.kernel_size() as usize;
    let dw = j.mode == Ne16Mode::Dw3x3;
    let icw = j.filter_channels();
    let (in_h, in_w, in_c) = (i64::from(j.in_h), i64::from(j.in_w), j.in_c as usize);
    let (out_w, out_c) = (j.out_w as usize, j.out_c as usize);
    for oy in 0..j.out_h as usize {
        for ox in 0..out_w {
            for oc in 0..out_c {
                let mut acc = 0u32;
                let wo = oc * step;
                for ky in 0..k {
                    let iy = (oy * j.stride as usize + ky) as i64 - i64::from(j.pad_top);
                    for kx in 0..k {
                        let ix = (ox * j.stride as usize + kx) as i64 - i64::from(j.pad_left);
                        let wk0 = wo + (ky * k + kx) * icw;
                        let wk = j.weights.get(wk0..wk0 + icw).unwrap_or(&[]);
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
                put((oy * out_w + ox) * out_c + oc, acc, oc);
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
