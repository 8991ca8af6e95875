//! Cluster int8 kernels (runtime-c `kernels_int8.c`): conv (dense, grouped,
//! depthwise; any kernel, stride, dilation, padding), fully connected,
//! max/avg pool, residual add and concat-requant. Reference loops; every
//! output element is computed by one loop in a fixed order.
//!
//! Layouts: activations HWC (channels last), conv weights OHWI
//! (`[out_c][k_h][k_w][in_c / groups]`), FC weights `[n][k]`, all as bytes
//! (weights read as int8). The layer bias goes into the wrapping int32
//! accumulator, then each output channel is requantized
//! ([`crate::numerics::requantize`]) and stored as its low 8 bits.

use crate::check;
use crate::error::Error;
use crate::le::Le;
use crate::numerics::{add_i8, requantize, rescale, AddParams, Requant};
use crate::split::Split;

/// Element type of an int8-family tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum I8Type {
    S8,
    U8,
}

impl I8Type {
    /// The value a stored byte stands for.
    pub fn value(self, byte: u8) -> i32 {
        match self {
            I8Type::S8 => i32::from(byte as i8),
            I8Type::U8 => i32::from(byte),
        }
    }
}

/// Bytes per output channel in the Program's packed parameter operand:
/// int32 bias, uint32 scale, uint32 shift, little endian.
pub const PACKED_PARAM_BYTES: usize = 12;

/// Per-output-channel bias and requantization of a weighted kernel.
#[derive(Debug, Clone, Copy)]
pub enum ChannelParams<'a> {
    /// Separate tables, as the C kernels take them; no bias means zero.
    Tables {
        bias: Option<&'a [i32]>,
        rq: &'a [Requant],
    },
    /// The Program's parameter operand ([`PACKED_PARAM_BYTES`] per channel;
    /// shift truncated to 8 bits like C's `(uint8_t)`), with the output zero
    /// point and clip range shared by all channels.
    Packed {
        bytes: &'a [u8],
        zero_point: i32,
        qmin: i32,
        qmax: i32,
    },
}

impl ChannelParams<'_> {
    /// Checks that `channels` channels are present.
    pub fn check(&self, kernel: &'static str, channels: usize) -> Result<(), Error> {
        match *self {
            ChannelParams::Tables { bias, rq } => {
                if let Some(b) = bias {
                    check::operand(kernel, "bias", channels, b.len())?;
                }
                check::operand(kernel, "rq", channels, rq.len())
            }
            ChannelParams::Packed { bytes, .. } => {
                let need = check::bytes(kernel, channels, PACKED_PARAM_BYTES)?;
                check::operand(kernel, "params", need, bytes.len())
            }
        }
    }

    fn packed_word(bytes: &[u8], c: usize, word: usize) -> u32 {
        u32::load(bytes, c.saturating_mul(3).saturating_add(word)).unwrap_or(0)
    }

    /// Bias of channel `c` (0 past the end; [`Self::check`] first).
    pub fn bias(&self, c: usize) -> i32 {
        match *self {
            ChannelParams::Tables { bias, .. } => bias.and_then(|b| b.get(c)).copied().unwrap_or(0),
            ChannelParams::Packed { bytes, .. } => Self::packed_word(bytes, c, 0) as i32,
        }
    }

    /// Requantization of channel `c` (identity past the end; [`Self::check`] first).
    pub fn requant(&self, c: usize) -> Requant {
        match *self {
            ChannelParams::Tables { rq, .. } => rq.get(c).copied().unwrap_or(Requant::IDENTITY_I8),
            ChannelParams::Packed {
                bytes,
                zero_point,
                qmin,
                qmax,
            } => Requant {
                scale: Self::packed_word(bytes, c, 1),
                shift: Self::packed_word(bytes, c, 2) as u8,
                zero_point,
                qmin,
                qmax,
            },
        }
    }
}

fn load(bytes: &[u8], t: I8Type, i: usize) -> i32 {
    t.value(bytes.get(i).copied().unwrap_or(0))
}

fn store(out: &mut [u8], i: usize, v: i32) {
    if let Some(o) = out.get_mut(i) {
        *o = v as u8; // low 8 bits: C's (int8_t) / (uint8_t) store
    }
}

fn mac(acc: u32, x: i32, w: u8) -> u32 {
    acc.wrapping_add(x.wrapping_mul(i32::from(w as i8)) as u32)
}

// ---------------------------------------------------------------- conv ----

/// A 2-D convolution (runtime-c `gapc_conv_i8_args_t`; `bias`/`rq` are `params`).
#[derive(Debug, Clone, Copy)]
pub struct ConvI8<'a> {
    /// `[in_h][in_w][in_c]`, `in_type`.
    pub input: &'a [u8],
    /// `[out_c][k_h][k_w][in_c / groups]`, int8.
    pub weights: &'a [u8],
    pub params: ChannelParams<'a>,
    pub in_h: u32,
    pub in_w: u32,
    pub in_c: u32,
    pub out_h: u32,
    pub out_w: u32,
    pub out_c: u32,
    pub k_h: u32,
    pub k_w: u32,
    pub stride_h: u32,
    pub stride_w: u32,
    /// Dilation; 0 means 1.
    pub dil_h: u32,
    pub dil_w: u32,
    /// Bottom/right padding follows from `out_h`/`out_w`.
    pub pad_top: u32,
    pub pad_left: u32,
    /// 0 or 1 = dense; `in_c == out_c == groups` = depthwise.
    pub groups: u32,
    /// What padded taps read (the input zero point).
    pub pad_value: i32,
    pub in_type: I8Type,
    pub out_type: I8Type,
}

/// Convolution into `out` (`[out_h][out_w][out_c]`, `out_type`); this call
/// computes the output rows of `split`.
pub fn conv_i8(a: &ConvI8<'_>, out: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "conv_i8";
    let groups = a.groups.max(1);
    if a.in_c % groups != 0 || a.out_c % groups != 0 {
        return Err(Error::Shape {
            kernel: K,
            what: "in_c and out_c must be multiples of groups",
        });
    }
    let (dh, dw) = (a.dil_h.max(1), a.dil_w.max(1));
    check::window_reach(K, a.out_h, a.stride_h, a.k_h, dh)?;
    check::window_reach(K, a.out_w, a.stride_w, a.k_w, dw)?;
    let icg = (a.in_c / groups) as usize;
    let ocg = (a.out_c / groups) as usize;
    let taps = check::product(K, "weights size overflows", &[a.k_h, a.k_w])?;
    let filter = check::bytes(K, taps, icg)?;
    check::operand(
        K,
        "input",
        check::product(K, "input size overflows", &[a.in_h, a.in_w, a.in_c])?,
        a.input.len(),
    )?;
    check::operand(
        K,
        "weights",
        check::bytes(K, filter, a.out_c as usize)?,
        a.weights.len(),
    )?;
    check::operand(
        K,
        "out",
        check::product(K, "output size overflows", &[a.out_h, a.out_w, a.out_c])?,
        out.len(),
    )?;
    a.params.check(K, a.out_c as usize)?;
    if a.out_h == 0 || a.out_w == 0 || a.out_c == 0 {
        return Ok(()); // no output: nothing to compute (loops would run idle)
    }

    let (in_h, in_w, in_c) = (i64::from(a.in_h), i64::from(a.in_w), a.in_c as usize);
    let (out_w, out_c) = (a.out_w as usize, a.out_c as usize);
    let (k_w, pad_top, pad_left) = (a.k_w as usize, i64::from(a.pad_top), i64::from(a.pad_left));
    for oy in split.range(a.out_h as usize) {
        for ox in 0..out_w {
            for oc in 0..out_c {
                let g = oc / ocg; // ocg > 0 whenever out_c > 0
                let mut acc = a.params.bias(oc) as u32;
                let wo = oc * filter;
                // Without input channels there are no taps (however large the window).
                let k_h = if icg == 0 { 0 } else { a.k_h as usize };
                for ky in 0..k_h {
                    let iy =
                        (oy as i64) * i64::from(a.stride_h) + (ky as i64) * i64::from(dh) - pad_top;
                    for kx in 0..k_w {
                        let ix = (ox as i64) * i64::from(a.stride_w) + (kx as i64) * i64::from(dw)
                            - pad_left;
                        let wk0 = wo + (ky * k_w + kx) * icg;
                        let wk = a.weights.get(wk0..wk0 + icg).unwrap_or(&[]);
                        if iy >= 0 && iy < in_h && ix >= 0 && ix < in_w {
                            let base =
                                (iy as usize * a.in_w as usize + ix as usize) * in_c + g * icg;
                            let xs = a.input.get(base..base + icg).unwrap_or(&[]);
                            for (&x, &w) in xs.iter().zip(wk) {
                                acc = mac(acc, a.in_type.value(x), w);
                            }
                        } else {
                            for &w in wk {
                                acc = mac(acc, a.pad_value, w);
                            }
                        }
                    }
                }
                let y = requantize(acc as i32, &a.params.requant(oc));
                store(out, (oy * out_w + ox) * out_c + oc, y);
            }
        }
    }
    Ok(())
}

// ------------------------------------------------------------------ fc ----

/// A fully connected layer (runtime-c `gapc_fc_i8_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct FcI8<'a> {
    /// `[m][k]`, `in_type`.
    pub input: &'a [u8],
    /// `[n][k]`, int8.
    pub weights: &'a [u8],
    pub params: ChannelParams<'a>,
    pub m: u32,
    pub k: u32,
    pub n: u32,
    pub in_type: I8Type,
    pub out_type: I8Type,
}

/// FC into `out` (`[m][n]`); splits output features `n` (all rows per feature).
pub fn fc_i8(a: &FcI8<'_>, out: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "fc_i8";
    let (m, k, n) = (a.m as usize, a.k as usize, a.n as usize);
    check::operand(
        K,
        "input",
        check::product(K, "input size overflows", &[a.m, a.k])?,
        a.input.len(),
    )?;
    check::operand(
        K,
        "weights",
        check::product(K, "weights size overflows", &[a.n, a.k])?,
        a.weights.len(),
    )?;
    check::operand(
        K,
        "out",
        check::product(K, "output size overflows", &[a.m, a.n])?,
        out.len(),
    )?;
    a.params.check(K, n)?;
    if m == 0 || n == 0 {
        return Ok(());
    }
    let features = split.range(n);
    for row in 0..m {
        let xs = a.input.get(row * k..(row + 1) * k).unwrap_or(&[]);
        for o in features.clone() {
            let ws = a.weights.get(o * k..(o + 1) * k).unwrap_or(&[]);
            let mut acc = a.params.bias(o) as u32;
            for (&x, &w) in xs.iter().zip(ws) {
                acc = mac(acc, a.in_type.value(x), w);
            }
            store(
                out,
                row * n + o,
                requantize(acc as i32, &a.params.requant(o)),
            );
        }
    }
    Ok(())
}

// ---------------------------------------------------------------- pool ----

/// What a pool computes over the in-bounds part of each window.
#[derive(Debug, Clone, Copy)]
pub enum PoolKind<'a> {
    /// Maximum (padding ignored; an all-padding window gives -128).
    Max,
    /// `requantize(Σ (x − zp_in), rq)` (padding counted as `zp_in`).
    Avg { zp_in: i32, rq: Requant },
    /// count_include_pad = 0: `requantize(Σ (x − zp_in), rq_by_count[count])`,
    /// count = in-bounds elements; `rq_by_count` has `k_h·k_w + 1` entries.
    AvgByCount {
        zp_in: i32,
        rq_by_count: &'a [Requant],
    },
}

/// An int8 pool (runtime-c `gapc_pool_i8_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct PoolI8<'a> {
    /// `[in_h][in_w][c]`, int8.
    pub input: &'a [u8],
    pub in_h: u32,
    pub in_w: u32,
    pub c: u32,
    pub out_h: u32,
    pub out_w: u32,
    pub k_h: u32,
    pub k_w: u32,
    pub stride_h: u32,
    pub stride_w: u32,
    pub pad_top: u32,
    pub pad_left: u32,
    pub kind: PoolKind<'a>,
}

/// Pool into `out` (`[out_h][out_w][c]`, int8); splits output rows.
pub fn pool_i8(a: &PoolI8<'_>, out: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "pool_i8";
    check::window_reach(K, a.out_h, a.stride_h, a.k_h, 1)?;
    check::window_reach(K, a.out_w, a.stride_w, a.k_w, 1)?;
    check::operand(
        K,
        "input",
        check::product(K, "input size overflows", &[a.in_h, a.in_w, a.c])?,
        a.input.len(),
    )?;
    check::operand(
        K,
        "out",
        check::product(K, "output size overflows", &[a.out_h, a.out_w, a.c])?,
        out.len(),
    )?;
    if let PoolKind::AvgByCount { rq_by_count, .. } = a.kind {
        let taps = check::product(K, "window size overflows", &[a.k_h, a.k_w])?;
        check::operand(K, "rq_by_count", taps.saturating_add(1), rq_by_count.len())?;
    }
    if a.out_h == 0 || a.out_w == 0 || a.c == 0 {
        return Ok(());
    }
    let (in_h, in_w, c) = (i64::from(a.in_h), i64::from(a.in_w), a.c as usize);
    let out_w = a.out_w as usize;
    for oy in split.range(a.out_h as usize) {
        for ox in 0..out_w {
            let y0 = oy as i64 * i64::from(a.stride_h) - i64::from(a.pad_top);
            let x0 = ox as i64 * i64::from(a.stride_w) - i64::from(a.pad_left);
            for ch in 0..c {
                let zp_in = match a.kind {
                    PoolKind::Max => 0,
                    PoolKind::Avg { zp_in, .. } | PoolKind::AvgByCount { zp_in, .. } => zp_in,
                };
                let (mut best, mut sum, mut count) = (-128i32, 0u32, 0usize);
                // The window clipped to the input (same elements, same order).
                for iy in y0.max(0)..(y0 + i64::from(a.k_h)).min(in_h) {
                    for ix in x0.max(0)..(x0 + i64::from(a.k_w)).min(in_w) {
                        let i = (iy as usize * a.in_w as usize + ix as usize) * c + ch;
                        let v = load(a.input, I8Type::S8, i);
                        best = best.max(v);
                        sum = sum.wrapping_add((v as u32).wrapping_sub(zp_in as u32));
                        count += 1;
                    }
                }
                let y = match a.kind {
                    PoolKind::Max => best,
                    PoolKind::Avg { rq, .. } => requantize(sum as i32, &rq),
                    PoolKind::AvgByCount { rq_by_count, .. } => {
                        let rq = rq_by_count
                            .get(count)
                            .copied()
                            .unwrap_or(Requant::IDENTITY_I8);
                        requantize(sum as i32, &rq)
                    }
                };
                store(out, (oy * out_w + ox) * c + ch, y);
            }
        }
    }
    Ok(())
}

// ----------------------------------------------------------------- add ----

/// Residual add of two int8 tensors with two scales (runtime-c `gapc_add_i8_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct AddI8<'a> {
    pub a: &'a [u8],
    pub b: &'a [u8],
    pub n: u32,
    pub p: AddParams,
}

/// `out[i] = add_i8(a[i], b[i])`; splits elements.
pub fn add_i8_kernel(a: &AddI8<'_>, out: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "add_i8_kernel";
    let n = a.n as usize;
    check::operand(K, "a", n, a.a.len())?;
    check::operand(K, "b", n, a.b.len())?;
    check::operand(K, "out", n, out.len())?;
    let r = split.range(n);
    let (xs, ys) = (
        a.a.get(r.clone()).unwrap_or(&[]),
        a.b.get(r.clone()).unwrap_or(&[]),
    );
    for ((o, &x), &y) in out.get_mut(r).unwrap_or(&mut []).iter_mut().zip(xs).zip(ys) {
        *o = add_i8(x as i8, y as i8, &a.p) as u8;
    }
    Ok(())
}

/// The add with numpy broadcasting (runtime-c `gapc_add_i8_bcast_args_t`):
/// `out` is contiguous `[shape]`, `a` and `b` read through the walk of
/// [`crate::bcast::Bcast`].
#[derive(Debug, Clone, Copy)]
pub struct AddI8Bcast<'a> {
    pub a: &'a [u8],
    pub b: &'a [u8],
    pub shape: &'a [u32],
    pub a_strides: &'a [u32],
    pub b_strides: &'a [u32],
    pub p: AddParams,
}

/// `out[i] = add_i8(a[walk.ao], b[walk.bo])`; splits output elements.
pub fn add_i8_bcast_kernel(a: &AddI8Bcast<'_>, out: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "add_i8_bcast_kernel";
    let bc = crate::bcast::Bcast::new(K, a.shape, a.a_strides, a.b_strides)?;
    check::operand(K, "a", bc.a_reach, a.a.len())?;
    check::operand(K, "b", bc.b_reach, a.b.len())?;
    check::operand(K, "out", bc.n, out.len())?;
    let range = split.range(bc.n);
    let mut w = bc.start(range.start);
    for i in range {
        let x = a.a.get(w.ao).copied().unwrap_or(0) as i8;
        let y = a.b.get(w.bo).copied().unwrap_or(0) as i8;
        if let Some(o) = out.get_mut(i) {
            *o = add_i8(x, y, &a.p) as u8;
        }
        bc.step(&mut w);
    }
    Ok(())
}

// -------------------------------------------------------- table lookup ----

/// int8 elementwise unary by a 256-entry table (runtime-c `gapc_lut_i8_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct LutI8<'a> {
    pub x: crate::kernels_f16::Input<'a>,
    pub n: u32,
    /// `y = table[x + 128]`, computed by the compiler.
    pub table: &'a [i8; 256],
}

/// `out[i] = table[x[i] + 128]`; may run in place; splits elements.
pub fn lut_i8(a: &LutI8<'_>, out: &mut [u8], split: Split) -> Result<(), Error> {
    use crate::kernels_f16::Input;
    const K: &str = "lut_i8";
    let n = a.n as usize;
    check::operand(K, "out", n, out.len())?;
    if let Input::Bytes(x) = a.x {
        check::operand(K, "x", n, x.len())?;
    }
    for i in split.range(n) {
        let b = match a.x {
            Input::Bytes(x) => x.get(i).copied().unwrap_or(0),
            Input::InPlace => out.get(i).copied().unwrap_or(0),
        };
        if let Some(o) = out.get_mut(i) {
            *o = a.table[usize::from(b ^ 0x80)] as u8;
        }
    }
    Ok(())
}

// -------------------------------------------------------------- concat ----

/// One input of a concat along channels, requantized to the output's scale
/// (runtime-c `gapc_concat_i8_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct ConcatI8<'a> {
    /// `[pixels][in_c]`, int8.
    pub input: &'a [u8],
    pub pixels: u32,
    pub in_c: u32,
    pub out_c: u32,
    /// First output channel this input fills.
    pub c_offset: u32,
    pub zp_in: i32,
    /// `rescale(x, zp_in, rq)`.
    pub rq: Requant,
}

/// Writes channels `[c_offset, c_offset + in_c)` of `out` (`[pixels][out_c]`);
/// splits pixels.
pub fn concat_i8(a: &ConcatI8<'_>, out: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "concat_i8";
    if u64::from(a.c_offset) + u64::from(a.in_c) > u64::from(a.out_c) {
        return Err(Error::Shape {
            kernel: K,
            what: "c_offset + in_c exceeds out_c",
        });
    }
    check::operand(
        K,
        "input",
        check::product(K, "input size overflows", &[a.pixels, a.in_c])?,
        a.input.len(),
    )?;
    check::operand(
        K,
        "out",
        check::product(K, "output size overflows", &[a.pixels, a.out_c])?,
        out.len(),
    )?;
    if a.in_c == 0 {
        return Ok(());
    }
    let (in_c, out_c, off) = (a.in_c as usize, a.out_c as usize, a.c_offset as usize);
    for p in split.range(a.pixels as usize) {
        let xs = a.input.get(p * in_c..(p + 1) * in_c).unwrap_or(&[]);
        let start = p * out_c + off;
        let ys = out.get_mut(start..start + in_c).unwrap_or(&mut []);
        for (y, &x) in ys.iter_mut().zip(xs) {
            *y = rescale(i32::from(x as i8), a.zp_in, &a.rq) as u8;
        }
    }
    Ok(())
}
