//! Home levels, tile choice, job emission and buffer placement.

use crate::convert::Conversion;
use crate::cost;
use crate::memory::{assign_offsets, lower_bound, Item};
use crate::model::{
    self, l1_footprint, l2_footprint, region, region_2d, LayerModel, Residence, Slicing, Source,
    Tile,
};
use crate::place::{self, is_alias};
use crate::{PlanError, PlanOptions};
use gapc_ir::{EntityRef, Graph, NodeId, Op, ValueId};
use gapc_program::*;
use gapc_target::Target;
use std::collections::BTreeMap;

const ALIGN: u64 = 4;

/// What a home buffer holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum HomeKey {
    Value(ValueId),
    /// Packed weights / params of layer `i`, operand `j`.
    Packed(usize, usize),
}

struct Budget {
    l1: u64,
    l2: u64,
    l3: u64,
}

fn up(b: u64) -> u64 {
    b.div_ceil(ALIGN) * ALIGN
}

pub fn plan(
    g: &Graph,
    precs: &Precisions,
    t: &Target,
    opts: &PlanOptions,
    conversions: &BTreeMap<NodeId, Conversion>,
) -> Result<Program, PlanError> {
    let budget = Budget {
        l1: check_opt("l1_usable", opts.l1_usable, t.l1_usable_bytes())?,
        l2: check_opt("l2_usable", opts.l2_usable, t.l2_usable_bytes())?,
        l3: opts.l3_bytes.unwrap_or(t.l3_bytes()),
    };
    // Alias roots: a view's output shares its input's storage.
    let mut root: BTreeMap<ValueId, ValueId> = BTreeMap::new();
    let mut models: Vec<LayerModel> = Vec::new();
    let mut alias_layers: Vec<(usize, NodeId)> = Vec::new(); // (position among models, node)
    for &n in g.order() {
        let node = g.node(n);
        let prec = precs.exec(n);
        if prec.is_float16() && !t.fp16_available() && !is_alias(&node.op) {
            return Err(PlanError::PrecisionUnavailable {
                layer: node.name.clone(),
                precision: prec.to_string(),
                target: t.name.clone(),
            });
        }
        let pl = match conversions.get(&n) {
            Some(c) => place::Placement {
                engine: Engine::Cluster {
                    cores: t.cluster.workers,
                },
                kernel: Some(KernelKind::Convert),
                reason: format!(
                    "storage conversion {:?} -> {:?} for '{}'",
                    c.from,
                    c.to,
                    g.node(c.consumer).name
                ),
            },
            None => place::place(g, n, prec, t, opts),
        };
        if is_alias(&node.op) {
            if let (Some(i), Some(&o)) = (node.input(0), node.outputs.first()) {
                let r = *root.get(&i).unwrap_or(&i);
                root.insert(o, r);
            }
            alias_layers.push((models.len(), n));
            continue;
        }
        models.push(model::build(g, n, pl, prec, precs));
    }
    let rootv = |v: ValueId| *root.get(&v).unwrap_or(&v);

    // Home items with layer-index lifetimes.
    let nl = models.len().max(1) as u32;
    let mut homes: BTreeMap<HomeKey, (u64, u32, u32, BufferKind, gapc_ir::DType)> = BTreeMap::new();
    for &v in g.inputs.iter() {
        let b = g.value(v).ty.size_bytes().unwrap_or(0) as u64
            / g.value(v).ty.dtype.size_bytes() as u64
            * precs.storage(g, v).size_bytes() as u64;
        homes.insert(
            HomeKey::Value(v),
            (up(b), 0, 0, BufferKind::Io, precs.storage(g, v)),
        );
    }
    for (li, m) in models.iter().enumerate() {
        for (oi, o) in m.operands.iter().enumerate() {
            let (key, kind) = match o.source {
                Source::Value(v) => {
                    let r = rootv(v);
                    let kind = if g.const_data(r).is_some() {
                        BufferKind::Weights
                    } else if g.is_graph_output(v) || g.inputs.contains(&r) {
                        BufferKind::Io
                    } else {
                        BufferKind::Activation
                    };
                    (HomeKey::Value(r), kind)
                }
                Source::Packed { .. } => (HomeKey::Packed(li, oi), BufferKind::Weights),
            };
            let whole = kind == BufferKind::Weights;
            let e =
                homes
                    .entry(key)
                    .or_insert((up(o.bytes()), li as u32, li as u32, kind, o.dtype));
            e.1 = e.1.min(li as u32);
            e.2 = e.2.max(li as u32);
            if whole {
                e.1 = 0;
                e.2 = nl - 1;
            }
        }
    }
    for &v in &g.outputs {
        let r = rootv(v);
        if let Some(e) = homes.get_mut(&HomeKey::Value(r)) {
            if e.3 != BufferKind::Weights {
                e.3 = BufferKind::Io;
            }
            e.2 = nl - 1;
            continue;
        }
        // An output no layer touches (an input, a constant, or a view of
        // one, e.g. a model that is only a Reshape): give its root storage
        // so that the Program binds the output and the back end fills it.
        let storage = precs.storage(g, r);
        let bytes = g.value(r).ty.size_bytes().unwrap_or(0) as u64
            / g.value(r).ty.dtype.size_bytes().max(1) as u64
            * storage.size_bytes() as u64;
        let kind = if g.const_data(r).is_some() {
            BufferKind::Weights
        } else {
            BufferKind::Io
        };
        homes.insert(HomeKey::Value(r), (up(bytes), 0, nl - 1, kind, storage));
    }

    // Try with growing L2 reserves for staging/fragmentation.
    let mut reserve = budget.l2 / 8;
    let mut last_err = None;
    for _ in 0..12 {
        match attempt(
            g,
            t,
            precs,
            &models,
            &alias_layers,
            &homes,
            &budget,
            reserve,
            &rootv,
            conversions,
        ) {
            Ok(p) => return Ok(p),
            Err((e, short)) => {
                let fatal = !matches!(&e, PlanError::DoesNotFit { level: "L2", .. });
                last_err = Some(e);
                if fatal || short == 0 || reserve >= budget.l2 {
                    break;
                }
                reserve = (reserve + short + budget.l2 / 16).min(budget.l2);
            }
        }
    }
    Err(last_err.unwrap_or(PlanError::Unsupported {
        layer: g.name.clone(),
        why: "planning failed".into(),
    }))
}

fn check_opt(what: &'static str, v: Option<u64>, limit: u64) -> Result<u64, PlanError> {
    match v {
        Some(v) if v > limit => Err(PlanError::BadOption {
            what,
            value: v,
            limit,
        }),
        Some(v) => Ok(v),
        None => Ok(limit),
    }
}

/// Chooses L2 or L3 per home item: everything in L2 unless the bytes live at
/// some layer exceed the budget; then the largest item live there goes to L3.
fn choose_homes(
    homes: &BTreeMap<HomeKey, (u64, u32, u32, BufferKind, gapc_ir::DType)>,
    nl: u32,
    l2: u64,
) -> BTreeMap<HomeKey, gapc_target::Level> {
    use gapc_target::Level;
    let mut level: BTreeMap<HomeKey, Level> = homes
        .iter()
        .map(|(k, h)| (*k, if h.0 > l2 { Level::L3 } else { Level::L2 }))
        .collect();
    loop {
        let mut live = vec![0u64; nl as usize];
        for (k, h) in homes {
            if level[k] == Level::L2 {
                for x in &mut live[h.1 as usize..=h.2 as usize] {
                    *x += h.0;
                }
            }
        }
        let Some((at, _)) = live
            .iter()
            .enumerate()
            .filter(|(_, &b)| b > l2)
            .max_by_key(|(i, &b)| (b, std::cmp::Reverse(*i)))
        else {
            return level;
        };
        let victim = homes
            .iter()
            .filter(|(k, h)| level[*k] == Level::L2 && h.1 as usize <= at && at <= h.2 as usize)
            .max_by_key(|(k, h)| (h.0, std::cmp::Reverse(**k)))
            .map(|(k, _)| *k);
        match victim {
            Some(k) => {
                level.insert(k, Level::L3);
            }
            None => return level,
        }
    }
}

type Failure = (PlanError, u64);

#[allow(clippy::too_many_arguments)]
fn attempt(
    g: &Graph,
    t: &Target,
    precs: &Precisions,
    models: &[LayerModel],
    alias_layers: &[(usize, NodeId)],
    homes: &BTreeMap<HomeKey, (u64, u32, u32, BufferKind, gapc_ir::DType)>,
    budget: &Budget,
    reserve: u64,
    rootv: &dyn Fn(ValueId) -> ValueId,
    conversions: &BTreeMap<NodeId, Conversion>,
) -> Result<Program, Failure> {
    use gapc_target::Level;
    let nl = models.len().max(1) as u32;
    let levels = choose_homes(homes, nl, budget.l2.saturating_sub(reserve));
    let mut e = Emitter {
        g,
        t,
        buffers: PrimaryMap::new(),
        jobs: PrimaryMap::new(),
        layers: PrimaryMap::new(),
        home_buf: BTreeMap::new(),
        modeled: 0,
        conversions,
    };
    // Home buffers.
    for (k, h) in homes {
        let (name, value, packed_for) = match k {
            HomeKey::Value(v) => (g.value(*v).name.clone(), Some(*v), None),
            HomeKey::Packed(li, oi) => {
                let m = &models[*li];
                let role = m.operands[*oi].role;
                let what = if role == OperandRole::Params {
                    "params"
                } else {
                    "weights"
                };
                (
                    format!("{}.{what}", g.node(m.node).name),
                    None,
                    Some((m.node, role)),
                )
            }
        };
        let b = e.buffers.push(Buffer {
            name,
            level: levels[k],
            offset: 0,
            bytes: h.0.max(ALIGN),
            kind: h.3,
            align: ALIGN,
            live: (JobId::new(0), JobId::new(0)),
            value,
            dtype: h.4,
            packed_for,
        });
        e.home_buf.insert(*k, b);
    }
    let mut alias_iter = alias_layers.iter().peekable();
    for (li, m) in models.iter().enumerate() {
        while let Some(&&(pos, n)) = alias_iter.peek() {
            if pos > li {
                break;
            }
            e.alias_layer(n);
            alias_iter.next();
        }
        let keys: Vec<HomeKey> = m
            .operands
            .iter()
            .enumerate()
            .map(|(oi, o)| match o.source {
                Source::Value(v) => HomeKey::Value(rootv(v)),
                Source::Packed { .. } => HomeKey::Packed(li, oi),
            })
            .collect();
        let home_levels: Vec<Level> = keys.iter().map(|k| levels[k]).collect();
        let bufs: Vec<BufferId> = keys.iter().map(|k| e.home_buf[k]).collect();
        match e.layer(m, &home_levels, &bufs, budget) {
            Err(PlanError::DoesNotFit {
                level: "L1",
                needed,
                ..
            }) if m.placement.engine == Engine::Ne16 => {
                // NE16 needs every operand in L1; the cluster can read L2 in place.
                let node = &g.node(m.node).op;
                let kind = place::cluster_kernel(node, m.prec);
                let pl = place::Placement {
                    engine: Engine::Cluster {
                        cores: t.cluster.workers,
                    },
                    kernel: Some(kind),
                    reason: format!("NE16 tiles need {needed} B of L1, more than usable: cluster"),
                };
                let m2 = model::build(g, m.node, pl, m.prec, precs);
                e.layer(&m2, &home_levels, &bufs, budget)
                    .map_err(|err| (err, 0))?;
            }
            r => r.map_err(|err| (err, 0))?,
        }
    }
    for &(_, n) in alias_iter {
        e.alias_layer(n);
    }
    e.finish(budget)
}

struct Emitter<'a> {
    g: &'a Graph,
    t: &'a Target,
    buffers: PrimaryMap<BufferId, Buffer>,
    jobs: PrimaryMap<JobId, Job>,
    layers: PrimaryMap<LayerId, Layer>,
    home_buf: BTreeMap<HomeKey, BufferId>,
    modeled: u64,
    /// Planner-inserted conversion nodes (not in the caller's graph).
    conversions: &'a BTreeMap<NodeId, Conversion>,
}

fn block_of(name: &str) -> String {
    // '/fnet/layer1/conv1/Conv' -> '/fnet'
    let parts: Vec<&str> = name.split('/').filter(|s| !s.is_empty()).collect();
    if name.starts_with('/') && parts.len() > 1 {
        format!("/{}", parts[0])
    } else {
        String::new()
    }
}

fn dense_strides(shape: &[u64], elem: u64) -> Vec<u64> {
    let mut s = vec![elem; shape.len()];
    for i in (0..shape.len().saturating_sub(1)).rev() {
        s[i] = s[i + 1] * shape[i + 1];
    }
    s
}

/// Candidate extents: halvings of `n` aligned to `align`, plus 1.
fn candidates(n: u64, align: u64) -> Vec<u64> {
    let mut v = Vec::new();
    let mut x = n.max(1);
    loop {
        let a = if align > 1 && x > align {
            x.div_ceil(align) * align
        } else {
            x
        };
        if !v.contains(&a.min(n)) {
            v.push(a.min(n));
        }
        if x <= 1 {
            break;
        }
        x = x.div_ceil(2);
    }
    v
}

impl<'a> Emitter<'a> {
    /// The value whose storage `v` shares: up through view nodes (the
    /// planner's alias roots).
    fn home_root(&self, mut v: ValueId) -> ValueId {
        while let Some(n) = self.g.value(v).producer() {
            let node = self.g.node(n);
            match node.input(0) {
                Some(i) if is_alias(&node.op) => v = i,
                _ => break,
            }
        }
        v
    }

    fn next_job(&self) -> JobId {
        JobId::new(self.jobs.len())
    }

    fn alias_layer(&mut self, n: NodeId) {
        let node = self.g.node(n);
        let at = self.next_job();
        self.layers.push(Layer {
            name: node.name.clone(),
            op: node.op.name().into(),
            engine: Engine::Alias,
            kernel: None,
            precision: ExecPrecision::Int8 { weight_bits: 8 },
            block: block_of(&node.name),
            nodes: vec![n],
            jobs: (at, at),
            macs: 0,
            l1_min: 0,
            l2_min: 0,
            l1_used: 0,
            tile: vec![],
            tiles: 0,
            modeled_cycles: 0,
            placement_reason: "view: output aliases the input buffer".into(),
        });
    }

    fn dma(&self, from: gapc_target::Level, to: gapc_target::Level, bytes: u64, rows: u64) -> u64 {
        self.t.dma_cycles(from, to, bytes, rows).unwrap_or(0)
    }

    /// Modelled cycles of a tile choice. Saturating: a kernel cost model says
    /// `u64::MAX` for a tile it cannot run, and that must rank last, not wrap.
    fn tile_cost(&self, m: &LayerModel, tile: Tile, res: &[Residence]) -> u64 {
        use gapc_target::Level;
        let (nr, nw, nc) = counts(m, tile);
        let n = nr.saturating_mul(nw).saturating_mul(nc);
        let mut stream = 0u64;
        let mut per_ct = 0u64;
        let mut once = 0u64;
        for (o, r) in m.operands.iter().zip(res) {
            let b = model::tile_bytes(o, tile);
            let rows = region_2d(&o.dims, &region(o, 0, 0, 0, tile).0)
                .map(|x| x.1)
                .unwrap_or(1);
            let mut c = 0u64;
            if r.in_l1 {
                c = c.saturating_add(self.dma(Level::L2, Level::L1, b, rows));
            }
            if r.home == Level::L3 {
                c = c.saturating_add(self.dma(Level::L3, Level::L2, b, rows));
            }
            let acc = match o.slicing {
                Slicing::Stream { .. } => &mut stream,
                Slicing::ChanResident => &mut per_ct,
                Slicing::Whole => &mut once,
            };
            *acc = acc.saturating_add(c);
        }
        let w = model::tile_work(m, tile, res);
        let comp = cost::kernel_cycles(m.kind, &self.g.node(m.node).op, m.prec, &w, self.t);
        // Double buffering hides the shorter of transfer and compute per tile.
        once.saturating_add(nc.saturating_mul(per_ct))
            .saturating_add(nc.saturating_mul(stream))
            .saturating_add(n.saturating_mul(comp.max(stream)))
            .saturating_sub(nc.saturating_mul(stream.min(comp)))
    }

    /// Picks the cheapest tile that fits; errors with the minimum's shortfall.
    fn choose(
        &self,
        m: &LayerModel,
        homes: &[gapc_target::Level],
        b: &Budget,
    ) -> Result<(Tile, Vec<Residence>, u64, u64, u64), PlanError> {
        let last = m.iter_dims.len() - 1;
        let rows = m.iter_dims[m.rows_axis];
        let cols = m.cols_axis.map(|c| m.iter_dims[c]).unwrap_or(1);
        let chans = if m.chan_align > 0 {
            m.iter_dims[last]
        } else {
            1
        };
        let trs = candidates(rows, 1);
        let tws = candidates(cols, 1);
        let tcs = if m.chan_align > 0 {
            candidates(chans, m.chan_align)
        } else {
            vec![1]
        };
        let tc_min = *tcs.last().unwrap_or(&1);
        // Residence: resident operands go to L1 if they fit beside a minimal tile.
        let mut res: Vec<Residence> = homes
            .iter()
            .map(|&h| Residence {
                home: h,
                in_l1: true,
            })
            .collect();
        // The smallest legal tile (a 2-D DMA cannot cut both width and channels).
        let legal_min = |t: Tile| {
            if t.tw < cols && t.tc < chans {
                Tile { tw: cols, ..t }
            } else {
                t
            }
        };
        let (ma, mb) = (
            legal_min(Tile {
                tr: 1,
                tw: 1,
                tc: tc_min,
            }),
            Tile {
                tr: 1,
                tw: 1,
                tc: chans,
            },
        );
        let min_tile = if l1_footprint(m, ma, &res, ALIGN) <= l1_footprint(m, mb, &res, ALIGN) {
            ma
        } else {
            mb
        };
        let scatter = matches!(self.g.node(m.node).op, Op::ScatterElements { .. });
        if m.placement.engine != Engine::Ne16 {
            for i in 0..m.operands.len() {
                if !matches!(m.operands[i].slicing, Slicing::Stream { .. })
                    && l1_footprint(m, min_tile, &res, ALIGN) > b.l1
                {
                    res[i].in_l1 = false;
                }
            }
            // A scatter's `data` is loaded into the accumulator's buffer: both
            // are in L1 or neither is.
            let oi = m.operands.len() - 1;
            if scatter && !(res[0].in_l1 && res[oi].in_l1) {
                res[0].in_l1 = false;
                res[oi].in_l1 = false;
            }
            // Still too big: the cores read/write the largest streamed tiles in
            // place in L2 (home or staging), paying the L2 access latency.
            let mut by_size: Vec<usize> = (0..m.operands.len())
                .filter(|&i| matches!(m.operands[i].slicing, Slicing::Stream { .. }))
                .collect();
            by_size.sort_by_key(|&i| {
                (
                    std::cmp::Reverse(model::tile_bytes(&m.operands[i], min_tile)),
                    i,
                )
            });
            for i in by_size {
                if l1_footprint(m, min_tile, &res, ALIGN) > b.l1 {
                    res[i].in_l1 = false;
                }
            }
        }
        let l1_min = l1_footprint(m, min_tile, &res, ALIGN);
        let l2_min = l2_footprint(m, min_tile, &res, ALIGN)
            + m.operands
                .iter()
                .zip(&res)
                .filter(|(_, r)| !r.in_l1 && r.home == gapc_target::Level::L2)
                .map(|(o, _)| up(o.bytes()))
                .sum::<u64>();
        if l1_min > b.l1 {
            return Err(PlanError::DoesNotFit {
                layer: self.g.node(m.node).name.clone(),
                level: "L1",
                needed: l1_min,
                available: b.l1,
                shortfall: l1_min - b.l1,
            });
        }
        let mut best: Option<(u64, Tile)> = None;
        for &tc in &tcs {
            for &tr in &trs {
                for &tw in &tws {
                    // A 2-D DMA cannot cut both width and channels.
                    if tw < cols && tc < chans {
                        continue;
                    }
                    let tile = Tile { tr, tw, tc };
                    // Staging may use a quarter of L2; the rest is for tensors' homes.
                    if l1_footprint(m, tile, &res, ALIGN) > b.l1
                        || l2_footprint(m, tile, &res, ALIGN) > (b.l2 / 4).max(l2_min)
                    {
                        continue;
                    }
                    if m.operands
                        .iter()
                        .any(|o| region_2d(&o.dims, &region(o, 0, 0, 0, tile).0).is_none())
                    {
                        continue;
                    }
                    let c = self.tile_cost(m, tile, &res);
                    if best.is_none_or(|(bc, _)| c < bc) {
                        best = Some((c, tile));
                    }
                }
            }
        }
        let Some((c, tile)) = best else {
            return Err(PlanError::DoesNotFit {
                layer: self.g.node(m.node).name.clone(),
                level: "L1",
                needed: l1_min,
                available: b.l1,
                shortfall: 0,
            });
        };
        Ok((tile, res, l1_min, l2_min, c))
    }

    fn new_buf(
        &mut self,
        name: String,
        level: gapc_target::Level,
        bytes: u64,
        kind: BufferKind,
        dtype: gapc_ir::DType,
    ) -> BufferId {
        self.buffers.push(Buffer {
            name,
            level,
            offset: 0,
            bytes: up(bytes.max(1)),
            kind,
            align: ALIGN,
            live: (JobId::new(0), JobId::new(0)),
            value: None,
            dtype,
            packed_for: None,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn push_dma(
        &mut self,
        engine: DmaEngine,
        id: u32,
        src: (BufferId, u64),
        dst: (BufferId, u64),
        rows: u64,
        row_bytes: u64,
        sstride: u64,
        dstride: u64,
        dir: Direction,
    ) {
        self.jobs.push(Job::Dma(Dma {
            transfer: TransferId(id),
            engine,
            src: Addr {
                buffer: src.0,
                offset: src.1,
            },
            dst: Addr {
                buffer: dst.0,
                offset: dst.1,
            },
            bytes: rows * row_bytes,
            rows,
            src_stride: if rows > 1 { sstride } else { rows * row_bytes },
            dst_stride: if rows > 1 { dstride } else { rows * row_bytes },
            direction: dir,
        }));
    }

    fn wait(&mut self, engine: DmaEngine, id: u32) {
        self.jobs.push(Job::DmaWait {
            engine,
            transfer: TransferId(id),
        });
    }

    fn layer(
        &mut self,
        m: &LayerModel,
        homes: &[gapc_target::Level],
        home_bufs: &[BufferId],
        b: &Budget,
    ) -> Result<(), PlanError> {
        use gapc_target::Level;
        let node = self.g.node(m.node);
        // Two transfer ids per streamed operand and one for residents.
        let max_streams =
            (self.t.dma.cluster.transfer_ids.min(L3_TRANSFER_IDS) as usize).saturating_sub(1) / 2;
        let limited = model::limit_streams(m, max_streams);
        let m = limited.as_ref().unwrap_or(m);
        let (tile, res, l1_min, l2_min, modeled) = self.choose(m, homes, b)?;
        let (nr, nw, nc) = counts(m, tile);
        let start = self.next_job();
        let lid = LayerId::new(self.layers.len());
        let cl_ids = self.t.dma.cluster.transfer_ids;
        let streamed: Vec<usize> = (0..m.operands.len())
            .filter(|&i| matches!(m.operands[i].slicing, Slicing::Stream { .. }))
            .collect();
        if 2 * streamed.len() as u32 + 1 > cl_ids || 2 * streamed.len() as u32 + 1 > L3_TRANSFER_IDS
        {
            return Err(PlanError::Unsupported {
                layer: node.name.clone(),
                why: format!(
                    "{} streamed operands exceed the DMA transfer ids",
                    streamed.len()
                ),
            });
        }
        let res_cl = cl_ids - 1;
        let res_l3 = L3_TRANSFER_IDS - 1;
        let scatter = matches!(node.op, Op::ScatterElements { .. });
        // Tile buffers: L1 slots and L2 staging slots per operand.
        let mut l1: Vec<[Option<BufferId>; 2]> = Vec::new();
        let mut stage: Vec<[Option<BufferId>; 2]> = Vec::new();
        let lname = node.name.clone();
        for (i, o) in m.operands.iter().enumerate() {
            let bytes = model::tile_bytes(o, tile);
            // A second slot only when there is a next spatial tile to prefetch
            // (an untouched buffer would sit in the memory plan at job 0).
            let slots = if matches!(o.slicing, Slicing::Stream { .. }) && nr * nw > 1 {
                2
            } else {
                1
            };
            let mut a = [None, None];
            let mut s = [None, None];
            for k in 0..slots {
                if res[i].in_l1 && !(scatter && i == 0) {
                    a[k] = Some(self.new_buf(
                        format!("{lname}.op{i}.l1.{k}"),
                        Level::L1,
                        bytes,
                        BufferKind::Tile,
                        o.dtype,
                    ));
                }
                // Scatter data has its own staging when it is loaded into an
                // L1 accumulator (its home level may differ from the output's).
                if res[i].home == Level::L3 && !(scatter && i == 0 && !res[i].in_l1) {
                    s[k] = Some(self.new_buf(
                        format!("{lname}.op{i}.l2stage.{k}"),
                        Level::L2,
                        bytes,
                        BufferKind::Tile,
                        o.dtype,
                    ));
                }
            }
            l1.push(a);
            stage.push(s);
        }
        if scatter {
            // data (input 0) is loaded into the accumulator (the output's buffers).
            let oi = m.operands.len() - 1;
            l1[0] = l1[oi];
            if !res[oi].in_l1 {
                // The accumulator lives in L2: only an L3 -> L2 transfer of
                // data into the output's staging can initialise it.
                if res[0].home != Level::L3 || res[oi].home != Level::L3 {
                    return Err(PlanError::Unsupported {
                        layer: node.name.clone(),
                        why: format!(
                            "scatter accumulator does not fit L1 and data/output homes are {:?}/{:?} \
                             (only an L3-homed pair can be initialised in L2)",
                            res[0].home, res[oi].home
                        ),
                    });
                }
                stage[0] = stage[oi];
            }
        }
        let scratch = match model::scratch_bytes(m, tile) {
            0 => None,
            s => Some(self.new_buf(
                format!("{lname}.scratch"),
                Level::L1,
                s,
                BufferKind::Scratch,
                gapc_ir::DType::I8,
            )),
        };
        let mut ne16_slot = 0u32;
        let mut tiles_done = 0u32;
        let total_tiles = (nr * nw * nc) as u32;
        let rows_ext = m.iter_dims[m.rows_axis];
        let cols_ext = m.cols_axis.map(|c| m.iter_dims[c]).unwrap_or(1);
        let last = m.iter_dims.len() - 1;
        let chans = if m.chan_align > 0 {
            m.iter_dims[last]
        } else {
            1
        };
        for ci in 0..nc {
            let c0 = ci * tile.tc;
            // Resident operands (per channel tile; Whole ones only once).
            for (i, o) in m.operands.iter().enumerate() {
                let load = match o.slicing {
                    Slicing::ChanResident => o.access != Access::Write,
                    Slicing::Whole => ci == 0 && o.access != Access::Write,
                    Slicing::Stream { .. } => false,
                };
                if !load {
                    continue;
                }
                self.load(
                    o,
                    i,
                    home_bufs[i],
                    &res[i],
                    l1[i][0],
                    stage[i][0],
                    (0, 0, c0),
                    tile,
                    res_cl,
                    res_l3,
                    true,
                );
            }
            let spatial: Vec<(u64, u64)> = (0..nr)
                .flat_map(|r| (0..nw).map(move |w| (r * tile.tr, w * tile.tw)))
                .collect();
            // Prologue: first tile's streamed inputs.
            if let Some(&(r0, w0)) = spatial.first() {
                for &i in &streamed {
                    let o = &m.operands[i];
                    if o.access == Access::Write {
                        continue;
                    }
                    self.load(
                        o,
                        i,
                        home_bufs[i],
                        &res[i],
                        l1[i][0],
                        stage[i][0],
                        (r0, w0, c0),
                        tile,
                        2 * stream_idx(&streamed, i),
                        2 * stream_idx(&streamed, i),
                        true,
                    );
                    // The sync prologue waited already.
                }
            }
            let mut out_pending: [bool; 2] = [false, false];
            let mut l3_out_pending: [bool; 2] = [false, false];
            for (k, &(r0, w0)) in spatial.iter().enumerate() {
                let s = k % 2;
                // Loads of tile k were waited (prologue) or are waited here.
                if k > 0 {
                    for &i in &streamed {
                        if m.operands[i].access != Access::Write && res[i].in_l1 {
                            self.wait(
                                DmaEngine::ClusterDma,
                                2 * stream_idx(&streamed, i) + s as u32,
                            );
                        }
                    }
                }
                let next = spatial.get(k + 1).copied();
                // Prefetch tile k+1: L3 legs first, L2->L1 for L2-homed operands.
                if let Some((nr0, nw0)) = next {
                    for &i in &streamed {
                        let o = &m.operands[i];
                        if o.access == Access::Write {
                            continue;
                        }
                        let id = 2 * stream_idx(&streamed, i) + (1 - s) as u32;
                        if res[i].home == Level::L3 {
                            self.l3_leg(o, home_bufs[i], stage[i][1 - s], (nr0, nw0, c0), tile, id);
                        } else if let Some(dst) = l1[i][1 - s] {
                            self.l1_leg(
                                o,
                                (home_bufs[i], true),
                                dst,
                                (nr0, nw0, c0),
                                tile,
                                id,
                                Direction::In,
                            );
                        }
                    }
                }
                // The output slot must be free again (store of tile k-2 done).
                for &i in &streamed {
                    if m.operands[i].access == Access::Write {
                        let id = 2 * stream_idx(&streamed, i) + s as u32;
                        if out_pending[s] {
                            self.wait(DmaEngine::ClusterDma, id);
                        }
                        if l3_out_pending[s] {
                            self.wait(DmaEngine::L3Dma, id);
                        }
                    }
                }
                out_pending[s] = false;
                l3_out_pending[s] = false;
                // Kernel.
                let kern = self.kernel(
                    m,
                    lid,
                    tile,
                    (r0, w0, c0),
                    s,
                    &res,
                    home_bufs,
                    &l1,
                    &stage,
                    scratch,
                    tiles_done,
                    total_tiles,
                    &mut ne16_slot,
                );
                let slot = kern.ne16_slot;
                self.jobs.push(Job::Kernel(Box::new(kern)));
                if let Some(sl) = slot {
                    self.jobs.push(Job::Ne16Wait { slot: sl });
                }
                tiles_done += 1;
                // Second leg of the L3-homed prefetch.
                if let Some((nr0, nw0)) = next {
                    for &i in &streamed {
                        let o = &m.operands[i];
                        if o.access == Access::Write || res[i].home != Level::L3 {
                            continue;
                        }
                        let id = 2 * stream_idx(&streamed, i) + (1 - s) as u32;
                        self.wait(DmaEngine::L3Dma, id);
                        if let (Some(src), Some(dst)) = (stage[i][1 - s], l1[i][1 - s]) {
                            self.l1_leg(
                                o,
                                (src, false),
                                dst,
                                (nr0, nw0, c0),
                                tile,
                                id,
                                Direction::In,
                            );
                        }
                    }
                }
                // Store tile k.
                for &i in &streamed {
                    let o = &m.operands[i];
                    if o.access != Access::Write {
                        continue;
                    }
                    let id = 2 * stream_idx(&streamed, i) + s as u32;
                    let Some(src) = l1[i][s] else {
                        // Written in place: in the L2 home, or in staging bound for L3.
                        if let (Level::L3, Some(st)) = (res[i].home, stage[i][s]) {
                            self.l3_store(o, home_bufs[i], st, (r0, w0, c0), tile, id);
                            l3_out_pending[s] = true;
                        }
                        continue;
                    };
                    if res[i].home == Level::L3 {
                        if let Some(st) = stage[i][s] {
                            self.l1_leg(
                                o,
                                (st, false),
                                src,
                                (r0, w0, c0),
                                tile,
                                id,
                                Direction::Out,
                            );
                            self.wait(DmaEngine::ClusterDma, id);
                            self.l3_store(o, home_bufs[i], st, (r0, w0, c0), tile, id);
                            l3_out_pending[s] = true;
                        }
                    } else {
                        self.l1_leg(
                            o,
                            (home_bufs[i], true),
                            src,
                            (r0, w0, c0),
                            tile,
                            id,
                            Direction::Out,
                        );
                        out_pending[s] = true;
                    }
                }
            }
            // Drain the stores.
            for s in 0..2 {
                for &i in &streamed {
                    if m.operands[i].access == Access::Write {
                        let id = 2 * stream_idx(&streamed, i) + s as u32;
                        if out_pending[s] {
                            self.wait(DmaEngine::ClusterDma, id);
                        }
                        if l3_out_pending[s] {
                            self.wait(DmaEngine::L3Dma, id);
                        }
                    }
                }
            }
            // Resident outputs (scatter accumulators, BundleAdjust's whole
            // outputs) go back per channel tile.
            for (i, o) in m.operands.iter().enumerate() {
                let resident = matches!(o.slicing, Slicing::ChanResident)
                    || (matches!(o.slicing, Slicing::Whole) && ci + 1 == nc);
                if o.access == Access::Write && resident {
                    self.store_resident(
                        o,
                        home_bufs[i],
                        &res[i],
                        l1[i][0],
                        stage[i][0],
                        c0,
                        tile,
                        res_cl,
                        res_l3,
                    );
                }
            }
        }
        let _ = (rows_ext, cols_ext, chans);
        let end = self.next_job();
        self.modeled += modeled;
        let l1_used = l1_footprint(m, tile, &res, ALIGN);
        let tile_dims = vec![tile.tr, tile.tw, tile.tc];
        let conversion = self.conversions.contains_key(&m.node);
        self.layers.push(Layer {
            name: node.name.clone(),
            op: if conversion {
                "Convert".into()
            } else {
                node.op.name().into()
            },
            engine: m.placement.engine,
            kernel: Some(m.kind),
            precision: m.prec,
            block: block_of(&node.name),
            // An inserted conversion names its Cast node of the planned graph.
            nodes: vec![m.node],
            jobs: (start, end),
            macs: m.work.macs,
            l1_min,
            l2_min,
            l1_used,
            tile: tile_dims,
            tiles: total_tiles,
            modeled_cycles: modeled,
            placement_reason: m.placement.reason.clone(),
        });
        Ok(())
    }

    /// DMA between a home/stage buffer and an L1 tile buffer for the region at `origin`.
    #[allow(clippy::too_many_arguments)]
    fn l1_leg(
        &mut self,
        o: &model::Opnd,
        outer: (BufferId, bool),
        l1b: BufferId,
        origin: (u64, u64, u64),
        tile: Tile,
        id: u32,
        dir: Direction,
    ) {
        let (reg, _) = region(o, origin.0, origin.1, origin.2, tile);
        let e = o.elem();
        let (outer_off, rows, row, stride) = if outer.1 {
            match region_2d(&o.dims, &reg) {
                Some((off, rows, row, stride)) => (off * e, rows, row * e, stride * e),
                None => return,
            }
        } else {
            let n = model::region_elems(&reg) * e;
            (0, 1, n, n)
        };
        let dense = rows * row;
        let (src, dst, ss, ds) = match dir {
            Direction::In => ((outer.0, outer_off), (l1b, 0), stride, row),
            Direction::Out => ((l1b, 0), (outer.0, outer_off), row, stride),
        };
        let _ = dense;
        self.push_dma(DmaEngine::ClusterDma, id, src, dst, rows, row, ss, ds, dir);
    }

    /// L3 -> L2 staging of the region at `origin` (dense in the stage buffer).
    fn l3_leg(
        &mut self,
        o: &model::Opnd,
        home: BufferId,
        st: Option<BufferId>,
        origin: (u64, u64, u64),
        tile: Tile,
        id: u32,
    ) {
        let Some(st) = st else { return };
        let (reg, _) = region(o, origin.0, origin.1, origin.2, tile);
        let e = o.elem();
        if let Some((off, rows, row, stride)) = region_2d(&o.dims, &reg) {
            self.push_dma(
                DmaEngine::L3Dma,
                id,
                (home, off * e),
                (st, 0),
                rows,
                row * e,
                stride * e,
                row * e,
                Direction::In,
            );
        }
    }

    fn l3_store(
        &mut self,
        o: &model::Opnd,
        home: BufferId,
        st: BufferId,
        origin: (u64, u64, u64),
        tile: Tile,
        id: u32,
    ) {
        let (reg, _) = region(o, origin.0, origin.1, origin.2, tile);
        let e = o.elem();
        if let Some((off, rows, row, stride)) = region_2d(&o.dims, &reg) {
            self.push_dma(
                DmaEngine::L3Dma,
                id,
                (st, 0),
                (home, off * e),
                rows,
                row * e,
                row * e,
                stride * e,
                Direction::Out,
            );
        }
    }

    /// Synchronous load of an operand's region into L1 (via L2 staging if its home is L3).
    #[allow(clippy::too_many_arguments)]
    fn load(
        &mut self,
        o: &model::Opnd,
        _i: usize,
        home: BufferId,
        r: &Residence,
        l1b: Option<BufferId>,
        st: Option<BufferId>,
        origin: (u64, u64, u64),
        tile: Tile,
        cl_id: u32,
        l3_id: u32,
        sync: bool,
    ) {
        use gapc_target::Level;
        if r.home == Level::L3 {
            self.l3_leg(o, home, st, origin, tile, l3_id);
            self.wait(DmaEngine::L3Dma, l3_id);
            if let (Some(st), Some(l1b)) = (st, l1b) {
                self.l1_leg(o, (st, false), l1b, origin, tile, cl_id, Direction::In);
                if sync {
                    self.wait(DmaEngine::ClusterDma, cl_id);
                }
            }
        } else if let Some(l1b) = l1b {
            self.l1_leg(o, (home, true), l1b, origin, tile, cl_id, Direction::In);
            if sync {
                self.wait(DmaEngine::ClusterDma, cl_id);
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn store_resident(
        &mut self,
        o: &model::Opnd,
        home: BufferId,
        r: &Residence,
        l1b: Option<BufferId>,
        st: Option<BufferId>,
        c0: u64,
        tile: Tile,
        cl_id: u32,
        l3_id: u32,
    ) {
        use gapc_target::Level;
        let origin = (0, 0, c0);
        if r.home == Level::L3 {
            if let Some(st) = st {
                if let Some(l1b) = l1b {
                    self.l1_leg(o, (st, false), l1b, origin, tile, cl_id, Direction::Out);
                    self.wait(DmaEngine::ClusterDma, cl_id);
                }
                self.l3_store(o, home, st, origin, tile, l3_id);
                self.wait(DmaEngine::L3Dma, l3_id);
            }
        } else if let Some(l1b) = l1b {
            self.l1_leg(o, (home, true), l1b, origin, tile, cl_id, Direction::Out);
            self.wait(DmaEngine::ClusterDma, cl_id);
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn kernel(
        &mut self,
        m: &LayerModel,
        lid: LayerId,
        tile: Tile,
        origin: (u64, u64, u64),
        s: usize,
        res: &[Residence],
        homes: &[BufferId],
        l1: &[[Option<BufferId>; 2]],
        stage: &[[Option<BufferId>; 2]],
        scratch: Option<BufferId>,
        index: u32,
        count: u32,
        ne16_slot: &mut u32,
    ) -> Kernel {
        let mut operands = Vec::new();
        let mut geometry = TileGeometry {
            index,
            count,
            out_channels: (origin.2, 0),
            ..TileGeometry::default()
        };
        let mut touched = 0;
        for (i, o) in m.operands.iter().enumerate() {
            let (reg, pad) = region(o, origin.0, origin.1, origin.2, tile);
            let shape: Vec<u64> = reg.iter().map(|r| r.1).collect();
            let e = o.elem();
            let slot = if matches!(o.slicing, Slicing::Stream { .. }) {
                s
            } else {
                0
            };
            let (addr, strides) = if let Some(b) = l1[i][slot] {
                (
                    Addr {
                        buffer: b,
                        offset: 0,
                    },
                    dense_strides(&shape, e),
                )
            } else if let Some(st) = stage[i][slot] {
                (
                    Addr {
                        buffer: st,
                        offset: 0,
                    },
                    dense_strides(&shape, e),
                )
            } else {
                // In place in the L2 home.
                let full = dense_strides(&o.dims, e);
                let off: u64 = reg.iter().zip(&full).map(|(r, st)| r.0 * st).sum();
                (
                    Addr {
                        buffer: homes[i],
                        offset: off,
                    },
                    full,
                )
            };
            let _ = res;
            touched += shape.iter().product::<u64>() * e;
            match o.role {
                OperandRole::Input(0) => {
                    geometry.in_origin = reg.iter().map(|r| r.0).collect();
                    geometry.in_shape = shape.clone();
                    geometry.pad = pad;
                }
                OperandRole::Output(0) => {
                    geometry.out_origin = reg.iter().map(|r| r.0).collect();
                    geometry.out_shape = shape.clone();
                    geometry.out_channels.1 = *shape.last().unwrap_or(&0);
                }
                _ => {}
            }
            let scatter_acc = matches!(self.g.node(m.node).op, Op::ScatterElements { .. })
                && o.role == OperandRole::Output(0);
            operands.push(Operand {
                role: o.role,
                access: if scatter_acc {
                    Access::ReadWrite
                } else {
                    o.access
                },
                addr,
                dtype: o.dtype,
                shape,
                strides,
            });
        }
        if let Some(sb) = scratch {
            let bytes = self.buffers[sb].bytes;
            operands.push(Operand {
                role: OperandRole::Scratch,
                access: Access::ReadWrite,
                addr: Addr {
                    buffer: sb,
                    offset: 0,
                },
                dtype: gapc_ir::DType::I8,
                shape: vec![bytes],
                strides: vec![1],
            });
        }
        let w = model::tile_work(m, tile, res);
        let cycles = cost::kernel_cycles(m.kind, &self.g.node(m.node).op, m.prec, &w, self.t);
        let slot = if m.placement.engine == Engine::Ne16 {
            let sl = *ne16_slot;
            *ne16_slot = (sl + 1)
                % self
                    .t
                    .ne16
                    .as_ref()
                    .map(|n| n.job_slots.max(1))
                    .unwrap_or(1);
            Some(sl)
        } else {
            None
        };
        Kernel {
            engine: m.placement.engine,
            kernel: m.kind,
            ne16_slot: slot,
            // Node ids refer to the planned graph (`gapc_plan::Planned::graph`):
            // a conversion names its own Cast node.
            node: m.node,
            layer: lid,
            precision: m.prec,
            geometry,
            operands,
            macs: w.macs,
            bytes_touched: touched,
            cycles,
        }
    }

    /// Lifetimes from the jobs, offsets per level, and the memory summary.
    fn finish(mut self, b: &Budget) -> Result<Program, Failure> {
        use gapc_target::Level;
        let last = JobId::new(self.jobs.len().saturating_sub(1));
        let mut first_use: BTreeMap<BufferId, (JobId, JobId)> = BTreeMap::new();
        let mut touch = |b: BufferId, j: JobId| {
            let e = first_use.entry(b).or_insert((j, j));
            e.0 = e.0.min(j);
            e.1 = e.1.max(j);
        };
        // A transfer keeps both ends busy until its wait.
        let mut inflight: BTreeMap<(DmaEngine, u32), (BufferId, BufferId)> = BTreeMap::new();
        let mut ne16: BTreeMap<u32, Vec<BufferId>> = BTreeMap::new();
        for (j, job) in self.jobs.iter() {
            match job {
                Job::Dma(d) => {
                    touch(d.src.buffer, j);
                    touch(d.dst.buffer, j);
                    inflight.insert((d.engine, d.transfer.0), (d.src.buffer, d.dst.buffer));
                }
                Job::DmaWait { engine, transfer } => {
                    if let Some((a, z)) = inflight.remove(&(*engine, transfer.0)) {
                        touch(a, j);
                        touch(z, j);
                    }
                }
                Job::Kernel(k) => {
                    for o in &k.operands {
                        touch(o.addr.buffer, j);
                    }
                    if let Some(sl) = k.ne16_slot {
                        ne16.insert(sl, k.operands.iter().map(|o| o.addr.buffer).collect());
                    }
                }
                Job::Ne16Wait { slot } => {
                    for b in ne16.remove(slot).unwrap_or_default() {
                        touch(b, j);
                    }
                }
                _ => {}
            }
        }
        // NE16 outputs stay live until the matching wait (the next job).
        for (id, buf) in self.buffers.iter_mut() {
            buf.live = match buf.kind {
                BufferKind::Weights | BufferKind::State => (JobId::new(0), last),
                // Inputs are live from the start, outputs until the end.
                BufferKind::Io => {
                    let (a, z) = first_use.get(&id).copied().unwrap_or((JobId::new(0), last));
                    let is_in = buf.value.is_some_and(|v| self.g.inputs.contains(&v));
                    let is_out = buf.value.is_some_and(|v| self.g.outputs.contains(&v));
                    (
                        if is_in { JobId::new(0) } else { a },
                        if is_out || !is_in { last } else { z },
                    )
                }
                _ => first_use
                    .get(&id)
                    .copied()
                    .unwrap_or((JobId::new(0), JobId::new(0))),
            };
        }
        let mut memory = Vec::new();
        for (level, avail) in [(Level::L1, b.l1), (Level::L2, b.l2), (Level::L3, b.l3)] {
            let ids: Vec<BufferId> = self
                .buffers
                .iter()
                .filter(|(_, x)| x.level == level)
                .map(|(i, _)| i)
                .collect();
            let items: Vec<Item> = ids
                .iter()
                .map(|&i| {
                    let x = &self.buffers[i];
                    Item {
                        bytes: x.bytes,
                        align: x.align,
                        first: x.live.0.as_u32(),
                        last: x.live.1.as_u32(),
                    }
                })
                .collect();
            let (offs, peak) = assign_offsets(&items);
            let lb = lower_bound(&items);
            for (k, &i) in ids.iter().enumerate() {
                self.buffers[i].offset = offs[k];
            }
            if peak > avail {
                // Name the layer running when the placement first exceeds the level.
                let over = ids
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| offs[*k] + items[*k].bytes > avail)
                    .map(|(k, _)| items[k].first)
                    .min()
                    .unwrap_or(0);
                let layer = self
                    .layers
                    .values()
                    .find(|l| {
                        l.jobs.0.as_u32() <= over
                            && over < l.jobs.1.as_u32().max(l.jobs.0.as_u32() + 1)
                    })
                    .map(|l| l.name.clone())
                    .unwrap_or_else(|| "<whole program>".into());
                return Err((
                    PlanError::DoesNotFit {
                        layer,
                        level: level_name(level),
                        needed: peak,
                        available: avail,
                        shortfall: peak - avail,
                    },
                    peak - avail,
                ));
            }
            memory.push(LevelUsage {
                level,
                usable: avail,
                lower_bound: lb,
                peak,
            });
        }
        let bind =
            |v: ValueId, homes: &BTreeMap<HomeKey, BufferId>, g: &Graph| -> Option<IoBinding> {
                let b = homes.get(&HomeKey::Value(v)).copied()?;
                Some(IoBinding {
                    name: g.value(v).name.clone(),
                    value: v,
                    buffer: b,
                    shape: g
                        .value(v)
                        .ty
                        .shape
                        .static_dims()
                        .unwrap_or_default()
                        .into_iter()
                        .map(|x| x as u64)
                        .collect(),
                    dtype: self.buffers[b].dtype,
                })
            };
        let inputs = self
            .g
            .inputs
            .iter()
            .filter_map(|&v| bind(v, &self.home_buf, self.g))
            .collect();
        let outputs = self
            .g
            .outputs
            .iter()
            .filter_map(|&v| {
                // A view's output is its root's bytes under the view's shape.
                let root = self.home_root(v);
                let mut io = bind(root, &self.home_buf, self.g)?;
                io.name = self.g.value(v).name.clone();
                io.value = v;
                io.shape = place::value_dims(self.g, v);
                Some(io)
            })
            .collect();
        Ok(Program {
            name: self.g.name.clone(),
            target: self.t.name.clone(),
            buffers: self.buffers,
            jobs: self.jobs,
            layers: self.layers,
            inputs,
            outputs,
            memory,
            modeled_cycles: self.modeled,
        })
    }
}

fn stream_idx(streamed: &[usize], i: usize) -> u32 {
    streamed.iter().position(|&x| x == i).unwrap_or(0) as u32
}

/// Tile counts along rows, width, channels.
fn counts(m: &LayerModel, t: Tile) -> (u64, u64, u64) {
    let last = m.iter_dims.len() - 1;
    let nr = m.iter_dims[m.rows_axis].div_ceil(t.tr.max(1));
    let nw = m
        .cols_axis
        .map(|c| m.iter_dims[c].div_ceil(t.tw.max(1)))
        .unwrap_or(1);
    let nc = if m.chan_align > 0 {
        m.iter_dims[last].div_ceil(t.tc.max(1))
    } else {
        1
    };
    (nr, nw, nc)
}

use gapc_ir::PrimaryMap;
