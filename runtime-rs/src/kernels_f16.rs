//! Cluster fp16/bf16 kernels (runtime-c `kernels_f16.c`): LayerNorm,
//! softmax, FC, gather rows, scatter-add/max rows and elementwise ops. All
//! arithmetic is [`crate::numerics`]'; kernels only walk rows and split them.
//! Tensors are bytes holding 16-bit values little endian.

use crate::bcast::Bcast;
use crate::check;
use crate::error::Error;
use crate::le::Le;
use crate::numerics::{
    add_bf16, add_f16, bf16_from_f32, bf16_to_f32, div_bf16, div_f16, exp_bf16, exp_f16,
    f16_from_f32, f16_to_f32, layernorm_apply, layernorm_stats, linear_f16, mul_bf16, mul_f16,
    recip_bf16, recip_f16, recip_f32, rsqrt_bf16, rsqrt_f16, rsqrt_f32, sigmoid_bf16, sigmoid_f16,
    softmax_apply, softmax_stats, sub_bf16, sub_f16, tanh_bf16, tanh_f16, Bf16, F16,
};
use crate::split::Split;

/// Where a kernel that may run in place reads its main input.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    Bytes(&'a [u8]),
    /// The output buffer holds the input (runtime-c: `y` aliases `x`).
    InPlace,
}

impl Input<'_> {
    fn check(&self, kernel: &'static str, need: usize) -> Result<(), Error> {
        match self {
            Input::Bytes(x) => check::operand(kernel, "x", need, x.len()),
            Input::InPlace => Ok(()),
        }
    }

    /// Bytes `span` of the input, given the output buffer `y`.
    fn bytes<'s>(&'s self, y: &'s [u8], span: core::ops::Range<usize>) -> &'s [u8] {
        match self {
            Input::Bytes(x) => x.get(span).unwrap_or(&[]),
            Input::InPlace => y.get(span).unwrap_or(&[]),
        }
    }

    /// 16-bit element `i`, given the output buffer `y`.
    fn at16(&self, y: &[u8], i: usize) -> u16 {
        match self {
            Input::Bytes(x) => u16::load(x, i),
            Input::InPlace => u16::load(y, i),
        }
        .unwrap_or(0)
    }
}

fn f16_at(bytes: &[u8], i: usize) -> F16 {
    F16::load(bytes, i).unwrap_or_default()
}

fn put16(y: &mut [u8], i: usize, v: u16) {
    let _ = v.store(y, i); // in bounds: checked before the loops
}

fn rows_bytes(kernel: &'static str, rows: u32, n: u32) -> Result<usize, Error> {
    check::bytes(
        kernel,
        check::product(kernel, "size overflows", &[rows, n])?,
        2,
    )
}

// ------------------------------------------------------------ layernorm ----

/// LayerNorm over rows of `n` (runtime-c `gapc_layernorm_f16_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct LayerNormF16<'a> {
    /// `[rows][n]` f16.
    pub x: Input<'a>,
    /// `[n]` f16 each.
    pub gamma: &'a [u8],
    pub beta: &'a [u8],
    pub rows: u32,
    pub n: u32,
    pub eps: f32,
}

/// LayerNorm into `y` (`[rows][n]` f16); splits rows. `n == 0` writes nothing.
pub fn layernorm_f16_kernel(a: &LayerNormF16<'_>, y: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "layernorm_f16_kernel";
    let total = rows_bytes(K, a.rows, a.n)?;
    a.x.check(K, total)?;
    check::operand(K, "y", total, y.len())?;
    let row = rows_bytes(K, 1, a.n)?;
    check::operand(K, "gamma", row, a.gamma.len())?;
    check::operand(K, "beta", row, a.beta.len())?;
    if total == 0 {
        return Ok(());
    }
    let n = a.n as usize;
    for r in split.range(a.rows as usize) {
        let Some(s) = layernorm_stats(a.x.bytes(y, 2 * r * n..2 * (r + 1) * n), a.eps) else {
            continue;
        };
        for j in 0..n {
            let i = r * n + j;
            let x = F16(a.x.at16(y, i));
            let v = layernorm_apply(x, f16_at(a.gamma, j), f16_at(a.beta, j), &s);
            put16(y, i, v.0);
        }
    }
    Ok(())
}

// -------------------------------------------------------------- softmax ----

/// Softmax over rows of `n` (runtime-c `gapc_softmax_f16_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct SoftmaxF16<'a> {
    /// `[rows][n]` f16.
    pub x: Input<'a>,
    pub rows: u32,
    pub n: u32,
}

/// Softmax into `y` (`[rows][n]` f16); splits rows. `n == 0` writes nothing.
pub fn softmax_f16_kernel(a: &SoftmaxF16<'_>, y: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "softmax_f16_kernel";
    let total = rows_bytes(K, a.rows, a.n)?;
    a.x.check(K, total)?;
    check::operand(K, "y", total, y.len())?;
    if total == 0 {
        return Ok(());
    }
    let n = a.n as usize;
    for r in split.range(a.rows as usize) {
        let Some(s) = softmax_stats(a.x.bytes(y, 2 * r * n..2 * (r + 1) * n)) else {
            continue;
        };
        for i in r * n..(r + 1) * n {
            let v = softmax_apply(F16(a.x.at16(y, i)), &s);
            put16(y, i, v.0);
        }
    }
    Ok(())
}

/// Inference BatchNorm over channels-last f16 pixels (runtime-c
/// `gapc_batchnorm_f16_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct BatchNormF16<'a> {
    /// `[pixels][channels]` f16.
    pub x: Input<'a>,
    pub scale: &'a [u8],
    pub bias: &'a [u8],
    pub mean: &'a [u8],
    pub var: &'a [u8],
    pub pixels: u32,
    pub channels: u32,
    pub eps: f32,
}

/// `a = scale·rsqrt(var + eps)`, `b = bias − mean·a`, `y = f16(x·a + b)`
/// (multiply, then add); splits channels; may run in place.
pub fn batchnorm_f16_kernel(a: &BatchNormF16<'_>, y: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "batchnorm_f16_kernel";
    let total = rows_bytes(K, a.pixels, a.channels)?;
    let c = a.channels as usize;
    a.x.check(K, total)?;
    check::operand(K, "y", total, y.len())?;
    for (what, p) in [
        ("scale", a.scale),
        ("bias", a.bias),
        ("mean", a.mean),
        ("var", a.var),
    ] {
        check::operand(K, what, 2 * c, p.len())?;
    }
    for ch in split.range(c) {
        let k = f16_to_f32(f16_at(a.scale, ch)) * rsqrt_f32(f16_to_f32(f16_at(a.var, ch)) + a.eps);
        let b = f16_to_f32(f16_at(a.bias, ch)) - f16_to_f32(f16_at(a.mean, ch)) * k;
        for p in 0..a.pixels as usize {
            let i = p * c + ch;
            let t = f16_to_f32(F16(a.x.at16(y, i))) * k;
            put16(y, i, f16_from_f32(t + b).0);
        }
    }
    Ok(())
}

/// Softmax along a non-last axis (runtime-c `gapc_softmax_axis_f16_args_t`):
/// `x` is `[outer][n][inner]`; each column of `n` elements at stride `inner`
/// is one softmax row.
#[derive(Debug, Clone, Copy)]
pub struct SoftmaxAxisF16<'a> {
    pub x: Input<'a>,
    pub outer: u32,
    pub n: u32,
    pub inner: u32,
}

/// One column of a `[outer][n][inner]` tensor as a [`crate::le::Seq16`].
struct Column<'s> {
    bytes: &'s [u8],
    base: usize,
    n: usize,
    stride: usize,
}

impl crate::le::Seq16 for Column<'_> {
    fn len16(&self) -> usize {
        self.n
    }
    fn at16(&self, i: usize) -> u16 {
        u16::load(self.bytes, self.base + i * self.stride).unwrap_or(0)
    }
}

/// Softmax of every column; splits columns; may run in place.
pub fn softmax_axis_f16_kernel(
    a: &SoftmaxAxisF16<'_>,
    y: &mut [u8],
    split: Split,
) -> Result<(), Error> {
    const K: &str = "softmax_axis_f16_kernel";
    let (outer, n, inner) = (a.outer as usize, a.n as usize, a.inner as usize);
    let total = outer
        .checked_mul(n)
        .and_then(|v| v.checked_mul(inner))
        .and_then(|v| v.checked_mul(2))
        .ok_or(Error::Shape {
            kernel: K,
            what: "addresses overflow",
        })?;
    a.x.check(K, total)?;
    check::operand(K, "y", total, y.len())?;
    if total == 0 {
        return Ok(());
    }
    for c in split.range(outer * inner) {
        let base = (c / inner) * n * inner + c % inner;
        let stats = {
            let bytes = a.x.bytes(y, 0..total);
            softmax_stats(&Column {
                bytes,
                base,
                n,
                stride: inner,
            })
        };
        let Some(s) = stats else { continue };
        for t in 0..n {
            let i = base + t * inner;
            let v = softmax_apply(F16(a.x.at16(y, i)), &s);
            put16(y, i, v.0);
        }
    }
    Ok(())
}

// ------------------------------------------------------------------- fc ----

/// f16 fully connected layer (runtime-c `gapc_fc_f16_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct FcF16<'a> {
    /// `[m][k]` f16.
    pub x: &'a [u8],
    /// `[n][k]` f16.
    pub w: &'a [u8],
    /// `[n]` f16, or zero.
    pub bias: Option<&'a [u8]>,
    pub m: u32,
    pub k: u32,
    pub n: u32,
}

/// `y[row][o] = linear_f16(x[row], w[o], bias[o])` into `[m][n]` f16;
/// splits output features.
pub fn fc_f16_kernel(a: &FcF16<'_>, y: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "fc_f16_kernel";
    check::operand(K, "x", rows_bytes(K, a.m, a.k)?, a.x.len())?;
    check::operand(K, "w", rows_bytes(K, a.n, a.k)?, a.w.len())?;
    check::operand(K, "y", rows_bytes(K, a.m, a.n)?, y.len())?;
    if let Some(b) = a.bias {
        check::operand(K, "bias", rows_bytes(K, 1, a.n)?, b.len())?;
    }
    if a.m == 0 || a.n == 0 {
        return Ok(());
    }
    let (k, n) = (a.k as usize, a.n as usize);
    let features = split.range(n);
    for row in 0..a.m as usize {
        let x = a.x.get(2 * row * k..2 * (row + 1) * k).unwrap_or(&[]);
        for o in features.clone() {
            let w = a.w.get(2 * o * k..2 * (o + 1) * k).unwrap_or(&[]);
            let bias = a.bias.map_or(F16(0), |b| f16_at(b, o));
            put16(y, row * n + o, linear_f16(x, w, bias).0);
        }
    }
    Ok(())
}

// --------------------------------------------------------------- gather ----

/// Gather rows of any element size (runtime-c `gapc_gather_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct Gather<'a> {
    /// `[n_rows][row_len]` elements of `elem_bytes`.
    pub table: &'a [u8],
    /// `[n_idx]` int32; negative indices count from the end.
    pub idx: &'a [u8],
    pub n_idx: u32,
    pub n_rows: u32,
    pub row_len: u32,
    pub elem_bytes: u32,
}

/// `y[i] = table[idx[i]]`; an index outside `[-n_rows, n_rows)` writes a
/// zero row. Returns whether this call met such an index. Splits indices.
pub fn gather_rows(a: &Gather<'_>, y: &mut [u8], split: Split) -> Result<bool, Error> {
    const K: &str = "gather_rows";
    let row_bytes = check::product(K, "row size overflows", &[a.row_len, a.elem_bytes])?;
    check::operand(
        K,
        "table",
        check::bytes(K, a.n_rows as usize, row_bytes)?,
        a.table.len(),
    )?;
    check::operand(K, "idx", check::bytes(K, a.n_idx as usize, 4)?, a.idx.len())?;
    check::operand(
        K,
        "y",
        check::bytes(K, a.n_idx as usize, row_bytes)?,
        y.len(),
    )?;
    let n_rows = i64::from(a.n_rows);
    let mut bad = false;
    for i in split.range(a.n_idx as usize) {
        let mut k = i64::from(i32::load(a.idx, i).unwrap_or(0));
        if k < 0 {
            k += n_rows;
        }
        let dst = y
            .get_mut(i * row_bytes..(i + 1) * row_bytes)
            .unwrap_or(&mut []);
        if k < 0 || k >= n_rows {
            dst.fill(0);
            bad = true;
        } else {
            let k = k as usize;
            if let Some(src) = a.table.get(k * row_bytes..(k + 1) * row_bytes) {
                dst.copy_from_slice(src);
            }
        }
    }
    Ok(bad)
}

// -------------------------------------------------------------- scatter ----

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ScatterKind {
    /// `y = add_f16(y, src)`.
    Add,
    /// `y = src` when `f32(src) > f32(y)`.
    Max,
}

/// Scatter f16 rows into a destination (runtime-c `gapc_scatter_f16_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct ScatterF16<'a> {
    /// `[n_src][row_len]` f16.
    pub src: &'a [u8],
    /// `[n_src]` int32 destination rows (no negative wrap-around).
    pub idx: &'a [u8],
    pub n_src: u32,
    pub n_rows: u32,
    pub row_len: u32,
    pub kind: ScatterKind,
}

/// `y[idx[i]] (op)= src[i]` for i in index order into `y` (`[n_rows][row_len]`,
/// read-modify-write). This call owns the destination rows of `split` and
/// scans every source in order, so duplicates combine in the same order
/// whatever the split. Out-of-range indices are skipped; returns whether
/// any was met (every call sees all of them).
pub fn scatter_f16(a: &ScatterF16<'_>, y: &mut [u8], split: Split) -> Result<bool, Error> {
    const K: &str = "scatter_f16";
    check::operand(K, "src", rows_bytes(K, a.n_src, a.row_len)?, a.src.len())?;
    check::operand(K, "idx", check::bytes(K, a.n_src as usize, 4)?, a.idx.len())?;
    check::operand(K, "y", rows_bytes(K, a.n_rows, a.row_len)?, y.len())?;
    let own = split.range(a.n_rows as usize);
    let len = a.row_len as usize;
    let mut bad = false;
    for i in 0..a.n_src as usize {
        let d = i32::load(a.idx, i).unwrap_or(-1);
        if d < 0 || d as u32 >= a.n_rows {
            bad = true;
            continue;
        }
        let d = d as usize;
        if !own.contains(&d) {
            continue;
        }
        for j in 0..len {
            let (s, old) = (f16_at(a.src, i * len + j), f16_at(y, d * len + j));
            let v = match a.kind {
                ScatterKind::Add => add_f16(old, s),
                ScatterKind::Max if f16_to_f32(s) > f16_to_f32(old) => s,
                ScatterKind::Max => old,
            };
            put16(y, d * len + j, v.0);
        }
    }
    Ok(bad)
}

// ---------------------------------------------------------- elementwise ----

/// Elementwise operations (runtime-c `gapc_ew_op_t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EwOp {
    Add,
    Sub,
    Mul,
    Div,
    Exp,
    Sigmoid,
    Tanh,
    Rsqrt,
    Recip,
    /// `x == 0 ? x : x·rsqrt_f32(x)` in f32, rounded once (Sqrt, `Pow(x, 0.5)`).
    Sqrt,
    /// `x·x` in f32, rounded once (`Pow(x, 2)`).
    Square,
}

/// runtime-c `ew_sqrt`: sqrt as `x·rsqrt(x)` (±0 stays, negative x is NaN).
fn sqrt_f32(x: f32) -> f32 {
    if x == 0.0 {
        x
    } else {
        x * rsqrt_f32(x)
    }
}

impl EwOp {
    pub fn is_binary(self) -> bool {
        matches!(self, EwOp::Add | EwOp::Sub | EwOp::Mul | EwOp::Div)
    }

    /// The op on f16 operands (`b` ignored by unary ops).
    pub fn apply_f16(self, a: F16, b: F16) -> F16 {
        match self {
            EwOp::Add => add_f16(a, b),
            EwOp::Sub => sub_f16(a, b),
            EwOp::Mul => mul_f16(a, b),
            EwOp::Div => div_f16(a, b),
            EwOp::Exp => exp_f16(a),
            EwOp::Sigmoid => sigmoid_f16(a),
            EwOp::Tanh => tanh_f16(a),
            EwOp::Rsqrt => rsqrt_f16(a),
            EwOp::Recip => recip_f16(a),
            EwOp::Sqrt => f16_from_f32(sqrt_f32(f16_to_f32(a))),
            EwOp::Square => {
                let f = f16_to_f32(a);
                f16_from_f32(f * f)
            }
        }
    }

    /// The op on bf16 operands (`b` ignored by unary ops).
    pub fn apply_bf16(self, a: Bf16, b: Bf16) -> Bf16 {
        match self {
            EwOp::Add => add_bf16(a, b),
            EwOp::Sub => sub_bf16(a, b),
            EwOp::Mul => mul_bf16(a, b),
            EwOp::Div => div_bf16(a, b),
            EwOp::Exp => exp_bf16(a),
            EwOp::Sigmoid => sigmoid_bf16(a),
            EwOp::Tanh => tanh_bf16(a),
            EwOp::Rsqrt => rsqrt_bf16(a),
            EwOp::Recip => recip_bf16(a),
            EwOp::Sqrt => bf16_from_f32(sqrt_f32(bf16_to_f32(a))),
            EwOp::Square => {
                let f = bf16_to_f32(a);
                bf16_from_f32(f * f)
            }
        }
    }
}

/// 16-bit float storage type (runtime-c `gapc_ftype_t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FloatType {
    F16,
    Bf16,
}

/// `y[i] = op(a[i], b[i % b_len])` or `op(a[i])` (runtime-c `gapc_elementwise_args_t`).
#[derive(Debug, Clone, Copy)]
pub struct Elementwise<'a> {
    pub a: Input<'a>,
    /// Second operand of binary ops: `b_len` elements (0: `n` elements).
    pub b: Option<&'a [u8]>,
    pub n: u32,
    pub b_len: u32,
    pub op: EwOp,
    pub ty: FloatType,
}

/// Elementwise op into `y` (`[n]`), storage-rounded per element; splits elements.
pub fn elementwise_f16(a: &Elementwise<'_>, y: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "elementwise_f16";
    let total = rows_bytes(K, 1, a.n)?;
    a.a.check(K, total)?;
    check::operand(K, "y", total, y.len())?;
    let binary = a.op.is_binary();
    let b = match (binary, a.b) {
        (true, Some(b)) => {
            let b_elems = if a.b_len == 0 { a.n } else { a.b_len };
            check::operand(K, "b", rows_bytes(K, 1, b_elems)?, b.len())?;
            b
        }
        (true, None) => {
            return Err(Error::Shape {
                kernel: K,
                what: "binary op without a second operand",
            })
        }
        (false, _) => &[],
    };
    let b_len = a.b_len as usize;
    for i in split.range(a.n as usize) {
        let x = a.a.at16(y, i);
        let bi = if b_len == 0 { i } else { i % b_len };
        let bv = if binary {
            u16::load(b, bi).unwrap_or(0)
        } else {
            0
        };
        let v = match a.ty {
            FloatType::F16 => a.op.apply_f16(F16(x), F16(bv)).0,
            FloatType::Bf16 => a.op.apply_bf16(Bf16(x), Bf16(bv)).0,
        };
        put16(y, i, v);
    }
    Ok(())
}

/// A binary op with numpy broadcasting (runtime-c
/// `gapc_elementwise_bcast_args_t`): `y` is contiguous `[shape]`, `a` and
/// `b` are read through the walk of [`Bcast`].
#[derive(Debug, Clone, Copy)]
pub struct ElementwiseBcast<'a> {
    pub a: Input<'a>,
    pub b: &'a [u8],
    pub shape: &'a [u32],
    pub a_strides: &'a [u32],
    pub b_strides: &'a [u32],
    pub op: EwOp,
    pub ty: FloatType,
}

/// Broadcast binary op into `y`; splits output elements.
pub fn elementwise_bcast_f16(
    a: &ElementwiseBcast<'_>,
    y: &mut [u8],
    split: Split,
) -> Result<(), Error> {
    const K: &str = "elementwise_bcast_f16";
    if !a.op.is_binary() {
        return Err(Error::Shape {
            kernel: K,
            what: "a unary op on the broadcast kernel",
        });
    }
    let bc = Bcast::new(K, a.shape, a.a_strides, a.b_strides)?;
    a.a.check(K, bc.a_reach * 2)?;
    check::operand(K, "b", bc.b_reach * 2, a.b.len())?;
    check::operand(K, "y", bc.n * 2, y.len())?;
    let range = split.range(bc.n);
    let mut w = bc.start(range.start);
    for i in range {
        let x = a.a.at16(y, w.ao);
        let bv = u16::load(a.b, w.bo).unwrap_or(0);
        let v = match a.ty {
            FloatType::F16 => a.op.apply_f16(F16(x), F16(bv)).0,
            FloatType::Bf16 => a.op.apply_bf16(Bf16(x), Bf16(bv)).0,
        };
        put16(y, i, v);
        bc.step(&mut w);
    }
    Ok(())
}

/// The reduction of [`reduce_f16`] (runtime-c `gapc_reduce_kind_t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ReduceKind {
    Sum,
    Mean,
    Max,
}

/// ReduceSum/Mean/Max over a contiguous f16 tile (runtime-c
/// `gapc_reduce_f16_args_t`): dims whose bit is set in `reduced` are
/// reduced, `y` is row-major over the kept dims.
#[derive(Debug, Clone, Copy)]
pub struct ReduceF16<'a> {
    pub x: &'a [u8],
    pub shape: &'a [u32],
    pub reduced: u32,
    pub kind: ReduceKind,
}

/// Each output's window in row-major order, accumulated in f32 (sum
/// `s + f32(v)`, mean `s · recip_f32(n)`, max keeps the first element unless
/// a later one is greater); splits outputs.
pub fn reduce_f16(a: &ReduceF16<'_>, y: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "reduce_f16";
    let rank = a.shape.len();
    if rank == 0 || rank > crate::bcast::MAX_RANK {
        return Err(Error::Shape {
            kernel: K,
            what: "rank must be 1..=6",
        });
    }
    let red = |d: usize| a.reduced & (1u32 << d) != 0;
    let mut stride = [0usize; crate::bcast::MAX_RANK];
    let (mut outs, mut n, mut s) = (1usize, 1usize, 1usize);
    for d in (0..rank).rev() {
        let ext = a.shape[d] as usize;
        stride[d] = s;
        s = s.checked_mul(ext).ok_or(Error::Shape {
            kernel: K,
            what: "addresses overflow",
        })?;
        if red(d) {
            n *= ext;
        } else {
            outs *= ext;
        }
    }
    if n == 0 {
        return Err(Error::Shape {
            kernel: K,
            what: "empty reduction window",
        });
    }
    check::operand(K, "x", s * 2, a.x.len())?;
    check::operand(K, "y", outs * 2, y.len())?;
    let n_inv = recip_f32(n as f32);
    for o in split.range(outs) {
        let mut base = 0usize;
        let mut rest = o;
        for d in (0..rank).rev() {
            if !red(d) {
                let ext = a.shape[d] as usize;
                base += (rest % ext) * stride[d];
                rest /= ext;
            }
        }
        let at = |i: usize| f16_to_f32(F16(u16::load(a.x, i).unwrap_or(0)));
        let mut idx = [0usize; crate::bcast::MAX_RANK];
        let mut off = base;
        let mut acc = if a.kind == ReduceKind::Max {
            at(off)
        } else {
            0.0
        };
        for _ in 0..n {
            let v = at(off);
            if a.kind == ReduceKind::Max {
                if v > acc {
                    acc = v;
                }
            } else {
                acc += v;
            }
            for d in (0..rank).rev() {
                if !red(d) {
                    continue;
                }
                off += stride[d];
                idx[d] += 1;
                if idx[d] < a.shape[d] as usize {
                    break;
                }
                off -= a.shape[d] as usize * stride[d];
                idx[d] = 0;
            }
        }
        let v = if a.kind == ReduceKind::Mean {
            acc * n_inv
        } else {
            acc
        };
        put16(y, o, f16_from_f32(v).0);
    }
    Ok(())
}

/// Largest PatchCorr radius (runtime-c `GAPC_PATCHCORR_MAX_RADIUS`).
pub const PATCHCORR_MAX_RADIUS: u32 = 7;
/// Largest PatchCorr channel count (runtime-c `GAPC_PATCHCORR_MAX_CHANNELS`):
/// each patch pixel's gmap column is copied to the stack once.
pub const PATCHCORR_MAX_CHANNELS: u32 = 128;

/// ai.gapc PatchCorr in fp16 (runtime-c `gapc_patchcorr_f16_args_t`;
/// docs/numerics.md "PatchCorr").
#[derive(Debug, Clone, Copy)]
pub struct PatchCorrF16<'a> {
    /// `[patches][channels][3][3]` f16.
    pub gmap: &'a [u8],
    /// `[frames][channels][height][width]` f16.
    pub fmap: &'a [u8],
    /// `[edges][2][3][3]` f32 (x, then y).
    pub coords: &'a [u8],
    /// `[edges]` int32 each.
    pub kk: &'a [u8],
    pub jj: &'a [u8],
    pub edges: u32,
    pub patches: u32,
    pub frames: u32,
    pub channels: u32,
    pub height: u32,
    pub width: u32,
    pub radius: u32,
}

/// floor of a coordinate clamped to ±2^20 (NaN → −2^20) and its exact
/// fractional part.
fn patchcorr_floor(c: f32) -> (i64, f32) {
    const LIM: f32 = 1_048_576.0;
    let c = if c.is_nan() || c < -LIM {
        -LIM
    } else if c > LIM {
        LIM
    } else {
        c
    };
    let mut t = c as i32;
    if t as f32 > c {
        t -= 1;
    }
    (i64::from(t), c - t as f32)
}

/// `y[e][dy][dx][p]` (f16, `[edges][2r+1][2r+1][3][3]`): bilinear samples of
/// the dot-product map of gmap's patch pixel with fmap; an out-of-range
/// index writes zeros for its edge (returns `true`). Splits edges.
pub fn patchcorr_f16(a: &PatchCorrF16<'_>, y: &mut [u8], split: Split) -> Result<bool, Error> {
    const K: &str = "patchcorr_f16";
    if a.radius > PATCHCORR_MAX_RADIUS || a.channels > PATCHCORR_MAX_CHANNELS {
        return Err(Error::Shape {
            kernel: K,
            what: "radius or channels exceed PATCHCORR_MAX_RADIUS / _CHANNELS",
        });
    }
    let n = 2 * a.radius as usize + 1;
    let taps = n + 1;
    let per_edge = n * n * 9;
    let plane = check::product(K, "fmap plane overflows", &[a.height, a.width])?;
    let per_frame = check::bytes(K, plane, a.channels as usize)?;
    let per_patch = check::bytes(K, 9, a.channels as usize)?;
    let e = a.edges as usize;
    check::operand(
        K,
        "gmap",
        check::bytes(K, check::bytes(K, per_patch, a.patches as usize)?, 2)?,
        a.gmap.len(),
    )?;
    check::operand(
        K,
        "fmap",
        check::bytes(K, check::bytes(K, per_frame, a.frames as usize)?, 2)?,
        a.fmap.len(),
    )?;
    check::operand(K, "coords", check::bytes(K, e, 72)?, a.coords.len())?;
    check::operand(K, "kk", check::bytes(K, e, 4)?, a.kk.len())?;
    check::operand(K, "jj", check::bytes(K, e, 4)?, a.jj.len())?;
    check::operand(
        K,
        "y",
        check::bytes(K, check::bytes(K, e, per_edge)?, 2)?,
        y.len(),
    )?;
    if i64::from(a.height) >= 1 << 31 || i64::from(a.width) >= 1 << 31 {
        return Err(Error::Shape {
            kernel: K,
            what: "map exceeds 2^31 pixels per axis",
        });
    }
    let g16 = |i: usize| f16_to_f32(F16::load(a.gmap, i).unwrap_or(F16(0)));
    let f16v = |i: usize| f16_to_f32(F16::load(a.fmap, i).unwrap_or(F16(0)));
    let (h, w, r) = (i64::from(a.height), i64::from(a.width), i64::from(a.radius));
    // row[t] = dot(g, fmap[fbase + (yy, x0 + t − r)]) with the copied gmap column g.
    let row = |g: &[f32], fbase: usize, yy: i64, x0: i64, out: &mut [f32]| {
        for (t, o) in out.iter_mut().enumerate() {
            let xx = x0 + t as i64 - r;
            let mut acc = 0.0f32;
            if (0..h).contains(&yy) && (0..w).contains(&xx) {
                let off = fbase + yy as usize * a.width as usize + xx as usize;
                for (ch, &gv) in g.iter().enumerate() {
                    acc += gv * f16v(off + ch * plane);
                }
            }
            *o = acc;
        }
    };
    let mut bad = false;
    for e in split.range(e) {
        let ye = y
            .get_mut(2 * e * per_edge..2 * (e + 1) * per_edge)
            .unwrap_or(&mut []);
        let k = i32::load(a.kk, e).unwrap_or(-1);
        let j = i32::load(a.jj, e).unwrap_or(-1);
        if k < 0 || k as u32 >= a.patches || j < 0 || j as u32 >= a.frames {
            ye.fill(0);
            bad = true;
            continue;
        }
        let fbase = j as usize * per_frame;
        for p in 0..9 {
            let gbase = k as usize * per_patch + p;
            let mut gcol = [0f32; PATCHCORR_MAX_CHANNELS as usize];
            let g = &mut gcol[..a.channels as usize];
            for (ch, v) in g.iter_mut().enumerate() {
                *v = g16(gbase + ch * 9);
            }
            let g = &*g;
            let (x0, ax) = patchcorr_floor(f32::load(a.coords, e * 18 + p).unwrap_or(0.0));
            let (y0, ay) = patchcorr_floor(f32::load(a.coords, e * 18 + 9 + p).unwrap_or(0.0));
            let w00 = (1.0 - ay) * (1.0 - ax);
            let w01 = (1.0 - ay) * ax;
            let w10 = ay * (1.0 - ax);
            let w11 = ay * ax;
            let mut top = [0f32; 2 * PATCHCORR_MAX_RADIUS as usize + 2];
            let mut bot = top;
            row(g, fbase, y0 - r, x0, &mut top[..taps]);
            for dy in 0..n {
                row(g, fbase, y0 + dy as i64 + 1 - r, x0, &mut bot[..taps]);
                for dx in 0..n {
                    let v = w00 * top[dx] + w01 * top[dx + 1] + w10 * bot[dx] + w11 * bot[dx + 1];
                    let _ = f16_from_f32(v).store(ye, (dy * n + dx) * 9 + p);
                }
                top = bot;
            }
        }
    }
    Ok(bad)
}
