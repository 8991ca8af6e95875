//! Per-layer tiling model: how each operand is sliced for an output tile
//! `(tr, tw, tc)`, the L1 footprint of a tile choice, and its modelled cost.

use crate::cost::{self, Work};
use crate::place::{in_dims, out_dims, Placement};
use gapc_ir::{DType, Graph, NodeId, Op, ValueId};
use gapc_program::{Access, Engine, ExecPrecision, KernelKind, OperandRole, Precisions};
use gapc_target::Level;

/// Halo mapping from output rows to input rows along one axis.
#[derive(Clone, Copy, Debug)]
pub struct Halo {
    pub stride: u64,
    pub keff: u64,
    pub pad_before: u64,
    pub in_extent: u64,
}

impl Halo {
    /// Input range `[start, end)` (clipped) and the padding cut off before/after.
    pub fn map(&self, o0: u64, len: u64) -> (u64, u64, u64, u64) {
        let lo = (o0 * self.stride) as i64 - self.pad_before as i64;
        let hi = ((o0 + len - 1) * self.stride + self.keff) as i64 - self.pad_before as i64;
        let s = lo.max(0) as u64;
        let e = (hi.max(0) as u64).min(self.in_extent);
        let pb = (-lo).max(0) as u64;
        let pa = (hi - self.in_extent as i64).max(0) as u64;
        (s, e.max(s + 1).min(self.in_extent.max(1)), pb, pa)
    }
}

/// How an operand is sliced for a tile.
#[derive(Clone, Debug)]
pub enum Slicing {
    /// Follows the tile: `rows_axis` takes the tile's rows (through `halo`),
    /// `cols_axis` the tile's width (spatial ops), the last axis the tile's
    /// channels if `chan`.
    Stream {
        rows_axis: usize,
        rows_halo: Option<Halo>,
        cols_axis: Option<(usize, Option<Halo>)>,
        chan: bool,
    },
    /// The last axis sliced to the tile's channels, everything else whole;
    /// loaded once per channel tile (weights, gather tables, scatter accumulators).
    ChanResident,
    /// Loaded once for the layer.
    Whole,
}

/// Where an operand's data comes from.
#[derive(Clone, Debug)]
pub enum Source {
    Value(ValueId),
    /// Packed weights/params synthesized for the layer (bytes per output channel).
    Packed {
        // Read by nobody yet: the sizes are folded into the operand's dims; kept
        // because the emitter will need the per-channel record length.
        #[allow(dead_code)]
        per_channel: u64,
    },
}

#[derive(Clone, Debug)]
pub struct Opnd {
    pub role: OperandRole,
    pub access: Access,
    pub source: Source,
    pub dims: Vec<u64>,
    pub dtype: DType,
    pub slicing: Slicing,
}

impl Opnd {
    pub fn elem(&self) -> u64 {
        self.dtype.size_bytes() as u64
    }
    /// Axis a ChanResident operand is sliced along (packed weights are channel-major).
    pub fn chan_axis(&self) -> usize {
        match self.source {
            Source::Packed { .. } => 0,
            Source::Value(_) => self.dims.len().saturating_sub(1),
        }
    }
    pub fn bytes(&self) -> u64 {
        self.dims.iter().product::<u64>() * self.elem()
    }
}

/// A tile choice: output rows, width (spatial), channels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Tile {
    pub tr: u64,
    pub tw: u64,
    pub tc: u64,
}

/// Everything the tiler and the emitter need about one layer.
#[derive(Clone, Debug)]
pub struct LayerModel {
    pub node: NodeId,
    pub placement: Placement,
    pub kind: KernelKind,
    pub prec: ExecPrecision,
    /// Dims of the iteration tensor (the output; the updates for scatter).
    pub iter_dims: Vec<u64>,
    pub rows_axis: usize,
    pub cols_axis: Option<usize>,
    /// Channel-split granularity (0 = channels are never split).
    pub chan_align: u64,
    pub operands: Vec<Opnd>,
    pub work: Work,
}

/// Range `(start, len)` of one axis of extent `d` for a tile that starts at
/// `o0` and spans `len`: through the halo of a windowed op's input, or clipped
/// to the axis; with the padding `(before, after)` the halo cut off.
fn axis_range(d: u64, o0: u64, len: u64, halo: Option<&Halo>) -> ((u64, u64), (u64, u64)) {
    match halo {
        Some(h) => {
            let (s, e, pb, pa) = h.map(o0, len);
            ((s, e - s), (pb, pa))
        }
        None => {
            let s = o0.min(d);
            ((s, len.min(d - s)), (0, 0))
        }
    }
}

/// Region of `o` (per dim: start, len) for tile origin `(r0, w0, c0)` and extent `t`,
/// plus the padding `[top, left, bottom, right]` the halo cut off.
pub fn region(o: &Opnd, r0: u64, w0: u64, c0: u64, t: Tile) -> (Vec<(u64, u64)>, [u64; 4]) {
    let mut reg: Vec<(u64, u64)> = o.dims.iter().map(|&d| (0, d)).collect();
    let mut pad = [0u64; 4];
    let last = o.dims.len().saturating_sub(1);
    match &o.slicing {
        Slicing::Whole => {}
        Slicing::ChanResident => {
            let a = o.chan_axis();
            if let Some(r) = reg.get_mut(a) {
                *r = axis_range(o.dims[a], c0, t.tc, None).0;
            }
        }
        Slicing::Stream {
            rows_axis,
            rows_halo,
            cols_axis,
            chan,
        } => {
            let (r, (pb, pa)) = axis_range(o.dims[*rows_axis], r0, t.tr, rows_halo.as_ref());
            reg[*rows_axis] = r;
            (pad[0], pad[2]) = (pb, pa);
            if let Some((ax, halo)) = cols_axis {
                let (r, (pb, pa)) = axis_range(o.dims[*ax], w0, t.tw, halo.as_ref());
                reg[*ax] = r;
                (pad[1], pad[3]) = (pb, pa);
            }
            if *chan && last != *rows_axis {
                reg[last] = axis_range(o.dims[last], c0, t.tc, None).0;
            }
        }
    }
    (reg, pad)
}

/// A region as a 2-D transfer: (offset elems, rows, row elems, row stride elems).
pub fn region_2d(dims: &[u64], reg: &[(u64, u64)]) -> Option<(u64, u64, u64, u64)> {
    // Row-major element strides.
    let mut strides = vec![1u64; dims.len()];
    for i in (0..dims.len().saturating_sub(1)).rev() {
        strides[i] = strides[i + 1] * dims[i + 1];
    }
    let offset: u64 = reg.iter().zip(&strides).map(|((s, _), st)| s * st).sum();
    // Merge dims from the inside while the inner region is the full dim.
    let mut groups: Vec<(u64, u64)> = Vec::new(); // (len, stride)
    let mut i = dims.len();
    while i > 0 {
        i -= 1;
        let (_, len) = reg[i];
        if let Some(last) = groups.last_mut() {
            // previous (inner) group is full if its len*stride == this stride
            if last.0 * last.1 == strides[i] {
                last.0 *= len;
                last.1 = last.1.min(strides[i]);
                // stride of the merged group stays the inner stride
                continue;
            }
        }
        groups.push((len, strides[i]));
    }
    groups.retain(|g| g.0 > 1);
    match groups.len() {
        0 => Some((offset, 1, 1, 1)),
        1 if groups[0].1 == 1 => Some((offset, 1, groups[0].0, groups[0].0)),
        1 => Some((offset, groups[0].0, 1, groups[0].1)),
        2 if groups[0].1 == 1 => Some((offset, groups[1].0, groups[0].0, groups[1].1)),
        _ => None,
    }
}

pub fn region_elems(reg: &[(u64, u64)]) -> u64 {
    reg.iter().map(|r| r.1).product()
}

/// Bytes of the largest tile of `o` for tile size `t` (origin 0 is the largest
/// for rows without halo; with halo the interior tile is the largest).
pub fn tile_bytes(o: &Opnd, t: Tile) -> u64 {
    let mid = |h: &Option<Halo>, len: u64| match h {
        Some(h) => ((len - 1) * h.stride + h.keff).min(h.in_extent),
        None => len,
    };
    let mut n = 1u64;
    let last = o.dims.len().saturating_sub(1);
    for (i, &d) in o.dims.iter().enumerate() {
        let e = match &o.slicing {
            Slicing::Whole => d,
            Slicing::ChanResident => {
                if i == o.chan_axis() {
                    t.tc.min(d)
                } else {
                    d
                }
            }
            Slicing::Stream {
                rows_axis,
                rows_halo,
                cols_axis,
                chan,
            } => {
                if i == *rows_axis {
                    mid(rows_halo, t.tr).min(d.max(1)).max(1).min(d)
                } else if cols_axis.map(|c| c.0) == Some(i) {
                    mid(&cols_axis.and_then(|c| c.1), t.tw).min(d)
                } else if i == last && *chan {
                    t.tc.min(d)
                } else {
                    d
                }
            }
        };
        n *= e;
    }
    n * o.elem()
}

/// Where each operand lives: its home level (for values) and whether a tile
/// of it is copied to L1 (`false` = the kernel reads it in place from L2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Residence {
    pub home: Level,
    pub in_l1: bool,
}

/// L1 bytes of a tile choice (double buffering for streamed operands).
pub fn l1_footprint(m: &LayerModel, t: Tile, res: &[Residence], align: u64) -> u64 {
    let up = |b: u64| b.div_ceil(align) * align;
    let mut total = 0;
    for (o, r) in m.operands.iter().zip(res) {
        if !r.in_l1 {
            continue;
        }
        let b = up(tile_bytes(o, t));
        total += match o.slicing {
            Slicing::Stream { .. } => 2 * b,
            _ => b,
        };
    }
    total + up(scratch_bytes(m, t))
}

/// L2 staging bytes of a tile choice (operands whose home is L3).
pub fn l2_footprint(m: &LayerModel, t: Tile, res: &[Residence], align: u64) -> u64 {
    let up = |b: u64| b.div_ceil(align) * align;
    let mut total = 0;
    for (o, r) in m.operands.iter().zip(res) {
        if r.home != Level::L3 {
            continue;
        }
        let b = up(tile_bytes(o, t));
        total += match o.slicing {
            Slicing::Stream { .. } => 2 * b,
            _ => b,
        };
    }
    total
}

/// Kernel work space: im2col for cluster convs (two pixels per core).
pub fn scratch_bytes(m: &LayerModel, _t: Tile) -> u64 {
    match m.kind {
        KernelKind::ClusterConvInt8
        | KernelKind::ClusterConvF16
        | KernelKind::ClusterDepthwiseInt8 => {
            let cores = match m.placement.engine {
                Engine::Cluster { cores } => u64::from(cores),
                _ => 1,
            };
            2 * m.work.k * cores * (m.prec.storage().size_bytes() as u64)
        }
        KernelKind::ClusterBundleAdjustF32 => {
            let rows = |i: usize| m.operands.get(i).and_then(|o| o.dims.first().copied());
            let (poses, patches) = (rows(0).unwrap_or(0), rows(1).unwrap_or(0));
            4 * gapc_program::kernel_cost::bundle_adjust_scratch_floats(m.work.cout, poses, patches)
        }
        _ => 0,
    }
}

/// Work of a tile of extent `t` (scaled from the whole layer).
pub fn tile_work(m: &LayerModel, t: Tile, res: &[Residence]) -> Work {
    let w = m.work;
    let mut out_elems = 1;
    let last = m.iter_dims.len() - 1;
    for (i, &d) in m.iter_dims.iter().enumerate() {
        out_elems *= if i == m.rows_axis {
            t.tr.min(d)
        } else if Some(i) == m.cols_axis {
            t.tw.min(d)
        } else if i == last && m.chan_align > 0 {
            t.tc.min(d)
        } else {
            d
        };
    }
    let total: u64 = m.iter_dims.iter().product::<u64>().max(1);
    let frac = out_elems as f64 / total as f64;
    let cout = if m.chan_align > 0 {
        t.tc.min(w.cout.max(1))
    } else {
        w.cout
    };
    let direct: u64 = m
        .operands
        .iter()
        .zip(res)
        .filter(|(_, r)| !r.in_l1)
        .map(|(o, _)| {
            (region_elems(&region(o, 0, 0, 0, t).0) as f64).min(out_elems as f64 * 2.0) as u64
        })
        .sum();
    Work {
        out_elems,
        macs: (w.macs as f64 * frac).ceil() as u64,
        pixels: (w.pixels as f64 * frac * w.cout.max(1) as f64 / cout.max(1) as f64).ceil() as u64,
        cout,
        k: w.k,
        cin: w.cin,
        h: t.tr.min(w.h.max(1)),
        w: if m.cols_axis.is_some() {
            t.tw.min(w.w.max(1))
        } else {
            1
        },
        stride: w.stride,
        l2_direct_elems: direct,
    }
}

/// Builds the tiling model of a (non-alias) node.
pub fn build(
    g: &Graph,
    n: NodeId,
    placement: Placement,
    prec: ExecPrecision,
    precs: &Precisions,
) -> LayerModel {
    let node = g.node(n);
    let kind = placement.kernel.unwrap_or(KernelKind::ClusterDataMove);
    let out = out_dims(g, n);
    let rank = out.len().max(1);
    let out_v = node.outputs[0];
    let out_dt = precs.storage(g, out_v);
    let mut work = cost::whole_work(g, n);
    let mut operands = Vec::new();
    let value_opnd = |i: usize, v: ValueId, slicing: Slicing| Opnd {
        role: OperandRole::Input(i as u32),
        access: Access::Read,
        source: Source::Value(v),
        dims: crate::place::value_dims(g, v),
        dtype: precs.storage(g, v),
        slicing,
    };
    let out_opnd = |slicing: Slicing| Opnd {
        role: OperandRole::Output(0),
        access: Access::Write,
        source: Source::Value(out_v),
        dims: out.clone(),
        dtype: out_dt,
        slicing,
    };
    let mut iter_dims = out.clone();
    let rows_axis;
    let mut cols_axis = None;
    let mut chan_align = 0;
    match &node.op {
        Op::Conv(_) | Op::MaxPool(_) | Op::AveragePool(_) => {
            let (kernel, strides, pads, dil) = match &node.op {
                Op::Conv(c) => (c.kernel, c.strides, c.pads, c.dilations),
                Op::MaxPool(p) | Op::AveragePool(p) => (p.kernel, p.strides, p.pads, p.dilations),
                _ => unreachable_dims(),
            };
            let ind = in_dims(g, n, 0);
            let halo = |ax: usize, k: usize| Halo {
                stride: strides[k] as u64,
                keff: ((kernel[k] - 1) * dil[k] + 1) as u64,
                pad_before: pads[k] as u64,
                in_extent: ind.get(ax).copied().unwrap_or(1),
            };
            rows_axis = 1;
            cols_axis = Some(2);
            let depthwise = !matches!(&node.op, Op::Conv(c) if c.group == 1);
            let is_conv = matches!(node.op, Op::Conv(_));
            chan_align = if kind.is_ne16() { 32 } else { 4 };
            if let Some(x) = node.input(0) {
                operands.push(value_opnd(
                    0,
                    x,
                    Slicing::Stream {
                        rows_axis: 1,
                        rows_halo: Some(halo(1, 0)),
                        cols_axis: Some((2, Some(halo(2, 1)))),
                        chan: depthwise,
                    },
                ));
            }
            if is_conv {
                let cout = out.last().copied().unwrap_or(1);
                let per = weight_bytes_per_cout(kind, &work, prec);
                operands.push(Opnd {
                    role: OperandRole::Weights,
                    access: Access::Read,
                    source: Source::Packed { per_channel: per },
                    dims: vec![cout, per],
                    dtype: DType::U8,
                    slicing: Slicing::ChanResident,
                });
                operands.push(params(cout));
            }
            operands.push(out_opnd(Slicing::Stream {
                rows_axis: 1,
                rows_halo: None,
                cols_axis: Some((2, None)),
                chan: true,
            }));
        }
        Op::FullyConnected { .. } | Op::Gemm(_) | Op::MatMul
            if node.input(1).and_then(|w| g.const_data(w)).is_some() =>
        {
            rows_axis = rank.saturating_sub(2);
            chan_align = if kind.is_ne16() { 32 } else { 4 };
            let cout = out.last().copied().unwrap_or(1);
            let k = work.k;
            if let Some(x) = node.input(0) {
                operands.push(value_opnd(
                    0,
                    x,
                    Slicing::Stream {
                        rows_axis,
                        rows_halo: None,
                        cols_axis: None,
                        chan: false,
                    },
                ));
            }
            let per = weight_bytes_per_cout(kind, &work, prec);
            operands.push(Opnd {
                role: OperandRole::Weights,
                access: Access::Read,
                source: Source::Packed { per_channel: per },
                dims: vec![cout, per],
                dtype: DType::U8,
                slicing: Slicing::ChanResident,
            });
            let _ = k;
            operands.push(params(cout));
            operands.push(out_opnd(Slicing::Stream {
                rows_axis,
                rows_halo: None,
                cols_axis: None,
                chan: true,
            }));
        }
        Op::Gather { axis } => {
            // out[.., i, ..] = data[.., idx[i], ..]: rows of the output follow the
            // indices; the table is resident per channel slice.
            let ax = norm_axis(*axis, in_dims(g, n, 0).len());
            rows_axis = ax.min(rank - 1);
            chan_align = 1;
            if let Some(d) = node.input(0) {
                operands.push(value_opnd(0, d, Slicing::ChanResident));
            }
            if let Some(i) = node.input(1) {
                let idims = in_dims(g, n, 1);
                let ra = idims.len().saturating_sub(1);
                operands.push(value_opnd(
                    1,
                    i,
                    Slicing::Stream {
                        rows_axis: ra,
                        rows_halo: None,
                        cols_axis: None,
                        chan: false,
                    },
                ));
            }
            operands.push(out_opnd(Slicing::Stream {
                rows_axis,
                rows_halo: None,
                cols_axis: None,
                chan: true,
            }));
        }
        Op::ScatterElements { axis, .. } => {
            // Iterate over the updates; the accumulator (initialised from data)
            // is resident per channel slice and written back as the output.
            let ud = in_dims(g, n, 2);
            let ax = norm_axis(*axis, ud.len());
            iter_dims = ud.clone();
            rows_axis = ax;
            chan_align = 1;
            if let Some(d) = node.input(0) {
                operands.push(value_opnd(0, d, Slicing::ChanResident));
            }
            for i in [1usize, 2] {
                if let Some(v) = node.input(i) {
                    operands.push(value_opnd(
                        i,
                        v,
                        Slicing::Stream {
                            rows_axis: ax,
                            rows_halo: None,
                            cols_axis: None,
                            chan: true,
                        },
                    ));
                }
            }
            operands.push(out_opnd(Slicing::ChanResident));
            work.out_elems = ud.iter().product();
        }
        Op::PatchCorr { .. } => {
            // Edges are tiled: coords and corr follow the output's rows; gmap
            // and fmap stay whole (data-dependent windows), and so do the small
            // kk/jj (the L3 engine's 8 transfer ids allow 3 streamed operands).
            rows_axis = 0;
            let edge_rows = Slicing::Stream {
                rows_axis: 0,
                rows_halo: None,
                cols_axis: None,
                chan: false,
            };
            for (i, inp) in node.inputs.iter().enumerate() {
                if let Some(v) = *inp {
                    let s = if i == 2 {
                        edge_rows.clone()
                    } else {
                        Slicing::Whole
                    };
                    operands.push(value_opnd(i, v, s));
                }
            }
            operands.push(out_opnd(edge_rows));
        }
        Op::BundleAdjust { .. } => {
            // One job: every input and both outputs whole (small: poses,
            // patches, edges), work arrays in the scratch buffer.
            iter_dims = vec![1];
            rows_axis = 0;
            for (i, inp) in node.inputs.iter().enumerate() {
                if let Some(v) = *inp {
                    operands.push(value_opnd(i, v, Slicing::Whole));
                }
            }
            for (i, &o) in node.outputs.iter().enumerate() {
                operands.push(Opnd {
                    role: OperandRole::Output(i as u32),
                    access: Access::Write,
                    source: Source::Value(o),
                    dims: crate::place::value_dims(g, o),
                    dtype: precs.storage(g, o),
                    slicing: Slicing::Whole,
                });
            }
        }
        op => {
            // Row-wise family: tile along the first axis of extent > 1 that the
            // op does not reduce or concatenate over.
            let special = special_axes(g, n, op, rank);
            rows_axis = (0..rank)
                .find(|&a| out.get(a).copied().unwrap_or(1) > 1 && !special.contains(&a))
                .unwrap_or(0);
            let perm: Option<Vec<usize>> = match op {
                Op::Transpose { perm } => {
                    Some(perm.clone().unwrap_or_else(|| (0..rank).rev().collect()))
                }
                _ => None,
            };
            for (i, inp) in node.inputs.iter().enumerate() {
                let Some(v) = *inp else { continue };
                if compile_time_input(g, op, i, v) {
                    continue;
                }
                let idims = in_dims(g, n, i);
                let in_axis = match &perm {
                    Some(p) => p.get(rows_axis).copied().unwrap_or(0),
                    None => rows_axis,
                };
                let follows = g.const_data(v).is_none()
                    && !special.contains(&rows_axis)
                    && idims.len() == rank
                    && idims.get(in_axis) == out.get(rows_axis)
                    && out.get(rows_axis).copied().unwrap_or(1) > 1;
                let slicing = if follows {
                    Slicing::Stream {
                        rows_axis: in_axis,
                        rows_halo: None,
                        cols_axis: None,
                        chan: false,
                    }
                } else {
                    Slicing::Whole
                };
                operands.push(value_opnd(i, v, slicing));
            }
            operands.push(out_opnd(Slicing::Stream {
                rows_axis,
                rows_halo: None,
                cols_axis: None,
                chan: false,
            }));
        }
    }
    LayerModel {
        node: n,
        placement,
        kind,
        prec,
        iter_dims,
        rows_axis,
        cols_axis,
        chan_align,
        operands,
        work,
    }
}

/// A data move (a Concat) with more streamed operands than the DMA has transfer ids for
/// (Inception/SPP/DenseNet blocks of 4+ branches): its smallest inputs are
/// loaded whole instead (the emitter reads a whole input at the tile's
/// origin). `None` when the model fits as it is.
pub fn limit_streams(m: &LayerModel, max: usize) -> Option<LayerModel> {
    let streamed = |m: &LayerModel| {
        m.operands
            .iter()
            .filter(|o| matches!(o.slicing, Slicing::Stream { .. }))
            .count()
    };
    if streamed(m) <= max || m.kind != KernelKind::ClusterDataMove {
        return None;
    }
    let mut out = m.clone();
    let mut inputs: Vec<usize> = (0..out.operands.len())
        .filter(|&i| {
            let o = &out.operands[i];
            o.access == Access::Read && matches!(o.slicing, Slicing::Stream { .. })
        })
        .collect();
    inputs.sort_by_key(|&i| (out.operands[i].bytes(), i));
    for i in inputs {
        if streamed(&out) <= max {
            break;
        }
        out.operands[i].slicing = Slicing::Whole;
    }
    Some(out)
}

fn unreachable_dims() -> ([usize; 2], [usize; 2], [usize; 4], [usize; 2]) {
    ([1, 1], [1, 1], [0; 4], [1, 1])
}

fn params(cout: u64) -> Opnd {
    // int32 bias + int32 scale + int8 shift per output channel (padded to 12 B).
    Opnd {
        role: OperandRole::Params,
        access: Access::Read,
        source: Source::Packed { per_channel: 12 },
        dims: vec![cout, 12],
        dtype: DType::U8,
        slicing: Slicing::ChanResident,
    }
}

pub fn norm_axis(a: i64, rank: usize) -> usize {
    if a < 0 {
        (a + rank as i64).max(0) as usize
    } else {
        (a as usize).min(rank.saturating_sub(1))
    }
}

/// Axes the op needs whole (reduction, normalisation, concatenation).
fn special_axes(g: &Graph, n: NodeId, op: &Op, rank: usize) -> Vec<usize> {
    match op {
        Op::LayerNorm { axis, .. } => (norm_axis(*axis, rank)..rank).collect(),
        Op::Softmax { axis, legacy_2d } => {
            if *legacy_2d {
                (norm_axis(*axis, rank)..rank).collect()
            } else {
                vec![norm_axis(*axis, rank)]
            }
        }
        Op::Concat { axis } => vec![norm_axis(*axis, rank)],
        Op::InstanceNorm { .. } | Op::GlobalAveragePool { .. } => {
            (1..rank.saturating_sub(1)).collect()
        }
        Op::Reduce(_) => (0..rank).collect(),
        Op::Gather { axis } => vec![norm_axis(*axis, in_dims(g, n, 0).len())],
        Op::Slice | Op::Pad { .. } => moved_axes(g, n, op, rank),
        _ => Vec::new(),
    }
}

/// Inputs of a data move that are parameters resolved at compile time (a
/// Slice's starts/ends/axes/steps, a Pad's pads/value/axes): the kernel call
/// carries them, no buffer holds them.
pub fn compile_time_input(g: &Graph, op: &Op, slot: usize, v: ValueId) -> bool {
    matches!(op, Op::Slice | Op::Pad { .. }) && slot > 0 && g.const_data(v).is_some()
}

/// Axes a Slice or Pad changes (all of them when its parameters are not
/// constants): tiles must not cut them, the input is read whole along them.
fn moved_axes(g: &Graph, n: NodeId, op: &Op, rank: usize) -> Vec<usize> {
    let node = g.node(n);
    let ints = |i: usize| -> Option<Option<Vec<i64>>> {
        match node.input(i) {
            None => Some(None),
            Some(v) => g.const_data(v)?.data().to_i64_vec().map(Some),
        }
    };
    let dims: Vec<usize> = in_dims(g, n, 0).iter().map(|&d| d as usize).collect();
    let moved: Option<Vec<usize>> = match op {
        Op::Slice => (|| {
            let (st, en) = (ints(1)??, ints(2)??);
            let (ax, sp) = (ints(3)?, ints(4)?);
            let p = gapc_ir::movement::slice_axes(&dims, &st, &en, ax.as_deref(), sp.as_deref())
                .ok()?;
            Some(
                (0..dims.len())
                    .filter(|&a| !p[a].is_identity(dims[a]))
                    .collect(),
            )
        })(),
        _ => (|| {
            let pads = ints(1)??;
            let ax = ints(3)?;
            let (b, e) = gapc_ir::movement::pad_amounts(dims.len(), &pads, ax.as_deref()).ok()?;
            Some(
                (0..dims.len())
                    .filter(|&a| b[a] != 0 || e[a] != 0)
                    .collect(),
            )
        })(),
    };
    moved.unwrap_or_else(|| (0..rank).collect())
}

/// Bytes of packed weights per output channel.
fn weight_bytes_per_cout(kind: KernelKind, w: &Work, prec: ExecPrecision) -> u64 {
    let bits = match prec {
        ExecPrecision::Int8 { weight_bits } => u64::from(weight_bits),
        ExecPrecision::Fp16 | ExecPrecision::Bf16 => 16,
        ExecPrecision::F32 => 32,
    };
    let cin_groups = w.cin.div_ceil(16);
    match kind {
        // Bit-plane packing, input channels padded to 16: 16 bits per plane per tap.
        KernelKind::Ne16Conv3x3 => cin_groups * bits * 9 * 2,
        KernelKind::Ne16Depthwise3x3 => bits * 9 * 2,
        KernelKind::Ne16Conv1x1 | KernelKind::Ne16Linear => cin_groups * bits * 2,
        _ => (w.k * bits).div_ceil(8),
    }
}
