//! The event-driven replay of a Program over the engines.
//!
//! The cluster controller issues jobs in Program order. Each engine (worker
//! team, NE16, cluster DMA, L3 interface) serves its jobs first-come
//! first-served; a job starts when its engine is free and the controller has
//! issued it; the controller blocks on `DmaWait`, `Ne16Wait`, cluster kernels
//! (fork/compute/join) and barriers, and on a free NE16 context when it
//! programs a job. See docs/cycle-model.md.

use crate::cost::{self, Ne16Cost};
use crate::regions::{dma_runs, operand_runs, Runs, Written};
use crate::report::*;
use crate::{SimError, SimOptions};
use gapc_program::{
    level_name, validate_program, Access, BufferId, BufferKind, Direction, DmaEngine, Engine,
    EntityRef, Job, JobId, LayerId, Program, ProgramError,
};
use gapc_target::{Level, Target};

pub const TRACKS: [&str; 5] = ["controller", "workers", "ne16", "cluster_dma", "l3"];
const CTL: usize = 0;
const WORKERS: usize = 1;
const NE16: usize = 2;
const CLDMA: usize = 3;
const L3: usize = 4;

/// A write whose data is not there before `ready`.
struct InFlight {
    buffer: BufferId,
    start: u64,
    end: u64,
    ready: u64,
    job: JobId,
}

#[derive(Default, Clone)]
struct LayerAcc {
    compute: u64,
    cldma: u64,
    l3: u64,
    l3_bytes: u64,
    l2l1_bytes: u64,
    /// Energy of the engine increments spent on the layer's jobs (mW·cycles).
    inc_mw_cycles: f64,
}

struct State<'a> {
    p: &'a Program,
    t: &'a Target,
    job_layer: Vec<Option<LayerId>>,
    ctl: u64,
    free: [u64; 5],
    busy: [Vec<(u64, u64)>; 5],
    /// Worker core-cycles (kernel duration x cores), for energy.
    worker_core_cycles: u64,
    cl_pending: Vec<Option<(JobId, u64)>>,
    l3_pending: Vec<Option<(JobId, u64)>>,
    ne16_ctx_free: Vec<u64>,
    ne16_slot_end: Vec<Option<(JobId, u64)>>,
    written: Vec<Written>,
    in_flight: Vec<InFlight>,
    acc: Vec<LayerAcc>,
    trace: Vec<TraceEvent>,
    issue: Vec<u64>,
    record_trace: bool,
    strict: bool,
    violations: Vec<SimError>,
}

fn tracked(kind: BufferKind) -> bool {
    matches!(kind, BufferKind::Tile | BufferKind::Activation)
}

impl<'a> State<'a> {
    fn layer_name(&self, j: JobId) -> String {
        self.job_layer
            .get(j.index())
            .copied()
            .flatten()
            .and_then(|l| self.p.layers.get(l))
            .map(|l| l.name.clone())
            .unwrap_or_default()
    }

    fn event(&mut self, track: usize, j: JobId, name: String, start: u64, dur: u64) {
        if dur == 0 {
            return;
        }
        self.busy[track].push((start, start + dur));
        if self.record_trace {
            let layer = self.layer_name(j);
            self.trace.push(TraceEvent {
                track,
                name,
                start,
                dur,
                layer,
            });
        }
    }

    fn acc(&mut self, j: JobId) -> Option<&mut LayerAcc> {
        let l = self.job_layer.get(j.index()).copied().flatten()?;
        self.acc.get_mut(l.index())
    }

    /// Dynamic read checks: the bytes were written during the buffer's life,
    /// and no write to them is still in flight at `at`.
    fn check_read(&self, j: JobId, b: BufferId, r: &Runs, at: u64) -> Result<(), SimError> {
        let Some(buf) = self.p.buffers.get(b) else {
            return Ok(());
        };
        if tracked(buf.kind) {
            if let Some((hole, end)) = self.written[b.index()].first_hole_runs(r) {
                return Err(SimError::ReadUninitialized {
                    job: j,
                    buffer: b,
                    name: buf.name.clone(),
                    start: hole,
                    end,
                    layer: self.layer_name(j),
                });
            }
        }
        let (s, e) = r.span();
        if let Some(w) = self
            .in_flight
            .iter()
            .find(|w| w.buffer == b && w.ready > at && w.start < e && s < w.end)
        {
            return Err(SimError::ReadBeforeComplete {
                job: j,
                buffer: b,
                name: buf.name.clone(),
                writer: w.job,
                ready: w.ready,
                at,
                layer: self.layer_name(j),
            });
        }
        Ok(())
    }

    /// Strict: the violation is the result. Lenient: it is recorded (first 64).
    fn violation(&mut self, r: Result<(), SimError>) -> Result<(), SimError> {
        match r {
            Err(e) if !self.strict => {
                if self.violations.len() < 64 {
                    self.violations.push(e);
                }
                Ok(())
            }
            other => other,
        }
    }

    fn mark_written(&mut self, j: JobId, b: BufferId, r: &Runs, ready: u64) {
        if let Some(w) = self.written.get_mut(b.index()) {
            w.add_runs(r);
        }
        let (start, end) = r.span();
        if ready > self.ctl {
            self.in_flight.push(InFlight {
                buffer: b,
                start,
                end,
                ready,
                job: j,
            });
        }
    }

    fn retire(&mut self) {
        let now = self.ctl;
        self.in_flight.retain(|w| w.ready > now);
    }

    fn run(&mut self) -> Result<(), SimError> {
        let p = self.p;
        for (j, job) in p.jobs.iter() {
            self.retire();
            self.issue.push(self.ctl);
            match job {
                Job::Dma(d) => self.dma(j, d)?,
                Job::DmaWait { engine, transfer } => {
                    let slot = match engine {
                        DmaEngine::ClusterDma => self.cl_pending.get_mut(transfer.0 as usize),
                        DmaEngine::L3Dma => self.l3_pending.get_mut(transfer.0 as usize),
                    };
                    if let Some(Some((_, end))) = slot.map(|s| s.take()) {
                        self.ctl = self.ctl.max(end);
                    }
                }
                Job::Kernel(k) => match k.engine {
                    Engine::Alias => {}
                    Engine::Cluster { cores } => self.cluster_kernel(j, k, cores)?,
                    Engine::Ne16 => self.ne16_kernel(j, k)?,
                },
                Job::Ne16Wait { slot } => {
                    if let Some(Some((_, end))) =
                        self.ne16_slot_end.get_mut(*slot as usize).map(|s| s.take())
                    {
                        self.ctl = self.ctl.max(end);
                    }
                }
                Job::Barrier => {
                    let dur = u64::from(self.t.cluster.barrier_cycles);
                    let start = self.ctl;
                    self.event(WORKERS, j, "barrier".into(), start, dur);
                    self.worker_core_cycles += dur * u64::from(self.t.cluster.workers);
                    if let Some(a) = self.acc(j) {
                        a.compute += dur;
                    }
                    self.ctl += dur;
                }
            }
        }
        Ok(())
    }

    fn dma(&mut self, j: JobId, d: &gapc_program::Dma) -> Result<(), SimError> {
        let dur = cost::dma_cost(self.t, self.p, d).map_err(|e| SimError::Cost {
            job: j,
            layer: self.layer_name(j),
            why: e.to_string(),
        })?;
        let track = match d.engine {
            DmaEngine::ClusterDma => CLDMA,
            DmaEngine::L3Dma => L3,
        };
        let start = self.ctl.max(self.free[track]);
        let end = start + dur;
        self.free[track] = end;
        let (src, dst) = dma_runs(d);
        let r = self.check_read(j, d.src.buffer, &src, start);
        self.violation(r)?;
        self.mark_written(j, d.dst.buffer, &dst, end);
        let pending = match d.engine {
            DmaEngine::ClusterDma => &mut self.cl_pending,
            DmaEngine::L3Dma => &mut self.l3_pending,
        };
        let id = d.transfer.0 as usize;
        if pending.len() <= id {
            pending.resize(id + 1, None);
        }
        pending[id] = Some((j, end));
        let dir = match d.direction {
            Direction::In => "in",
            Direction::Out => "out",
        };
        let name = format!(
            "{} {dir} {}B t{}",
            self.layer_name(j),
            d.bytes,
            d.transfer.0
        );
        self.event(track, j, name, start, dur);
        if let Some(a) = self.acc(j) {
            if track == L3 {
                a.l3 += dur;
                a.l3_bytes += d.bytes;
            } else {
                a.cldma += dur;
                a.l2l1_bytes += d.bytes;
            }
        }
        Ok(())
    }

    fn kernel_reads(
        &mut self,
        j: JobId,
        k: &gapc_program::Kernel,
        at: u64,
    ) -> Result<(), SimError> {
        for o in &k.operands {
            if matches!(o.access, Access::Read | Access::ReadWrite) {
                let r = self.check_read(j, o.addr.buffer, &operand_runs(o), at);
                self.violation(r)?;
            }
        }
        Ok(())
    }

    fn kernel_writes(&mut self, j: JobId, k: &gapc_program::Kernel, ready: u64) {
        for o in &k.operands {
            if matches!(o.access, Access::Write | Access::ReadWrite) {
                let r = operand_runs(o);
                self.mark_written(j, o.addr.buffer, &r, ready);
            }
        }
    }

    fn kernel_label(&self, k: &gapc_program::Kernel) -> String {
        let lname = self
            .p
            .layers
            .get(k.layer)
            .map(|l| l.name.as_str())
            .unwrap_or("");
        format!(
            "{lname} {} {}/{}",
            k.kernel.name(),
            k.geometry.index,
            k.geometry.count
        )
    }

    fn cluster_kernel(
        &mut self,
        j: JobId,
        k: &gapc_program::Kernel,
        cores: u32,
    ) -> Result<(), SimError> {
        let op = self
            .p
            .layers
            .get(k.layer)
            .map(|l| l.op.clone())
            .unwrap_or_default();
        let c = cost::cluster_cost(self.t, self.p, k, &op, cores);
        let fork = u64::from(self.t.cluster.fork_cycles);
        let join = u64::from(self.t.cluster.barrier_cycles);
        let dur = fork + c.body + c.l2_stall + join;
        let start = self.ctl;
        self.kernel_reads(j, k, start)?;
        let name = self.kernel_label(k);
        self.event(WORKERS, j, name, start, dur);
        self.worker_core_cycles += dur * u64::from(cores);
        let inc = self.t.power.cluster_active_mw * dur as f64 * f64::from(cores)
            / f64::from(self.t.cluster.workers.max(1));
        if let Some(a) = self.acc(j) {
            a.compute += dur;
            a.inc_mw_cycles += inc;
        }
        self.ctl = start + dur;
        self.kernel_writes(j, k, start + dur);
        Ok(())
    }

    fn ne16_kernel(&mut self, j: JobId, k: &gapc_program::Kernel) -> Result<(), SimError> {
        let Ne16Cost {
            busy,
            jobs,
            program_cycles,
        } = cost::ne16_cost(self.t, k).map_err(|e| SimError::Cost {
            job: j,
            layer: self.layer_name(j),
            why: e.to_string(),
        })?;
        if self.ne16_ctx_free.is_empty() {
            return Err(SimError::Cost {
                job: j,
                layer: self.layer_name(j),
                why: format!("NE16 kernel on {}, which has no NE16", self.t.name),
            });
        }
        let per = busy / jobs;
        let extra = busy % jobs;
        let mut first_start = None;
        let mut prog_start0 = None;
        let mut end = self.free[NE16];
        for i in 0..jobs {
            // The context that frees first (the two contexts alternate).
            let (ctx, &cfree) = self
                .ne16_ctx_free
                .iter()
                .enumerate()
                .min_by_key(|(i, &f)| (f, *i))
                .unwrap_or((0, &0));
            let ps = self.ctl.max(cfree);
            prog_start0.get_or_insert(ps);
            let pe = ps + program_cycles;
            self.ctl = pe;
            let start = pe.max(self.free[NE16]);
            if first_start.is_none() {
                self.kernel_reads(j, k, start)?;
                first_start = Some(start);
            }
            let d = per + if i == 0 { extra } else { 0 };
            end = start + d;
            self.free[NE16] = end;
            self.ne16_ctx_free[ctx] = end;
            self.busy[NE16].push((start, end));
            self.busy[CTL].push((ps, pe));
        }
        let s0 = first_start.unwrap_or(self.ctl);
        let p0 = prog_start0.unwrap_or(self.ctl);
        if self.record_trace {
            let name = self.kernel_label(k);
            let layer = self.layer_name(j);
            let jobs_note = if jobs > 1 {
                format!(" ({jobs} jobs)")
            } else {
                String::new()
            };
            self.trace.push(TraceEvent {
                track: NE16,
                name: format!("{name}{jobs_note}"),
                start: s0,
                dur: end - s0,
                layer: layer.clone(),
            });
            self.trace.push(TraceEvent {
                track: CTL,
                name: format!("program {name}{jobs_note}"),
                start: p0,
                dur: self.ctl - p0,
                layer,
            });
        }
        let slot = k.ne16_slot.unwrap_or(0) as usize;
        if self.ne16_slot_end.len() <= slot {
            self.ne16_slot_end.resize(slot + 1, None);
        }
        self.ne16_slot_end[slot] = Some((j, end));
        let inc = self.t.power.ne16_active_mw * busy as f64;
        if let Some(a) = self.acc(j) {
            a.compute += busy;
            a.inc_mw_cycles += inc;
        }
        self.kernel_writes(j, k, end);
        Ok(())
    }
}

/// Job that a validation error names, if any.
fn error_job(e: &ProgramError) -> Option<JobId> {
    use ProgramError::*;
    match e {
        OutOfBuffer { job, .. }
        | NotLive { job, .. }
        | BadDmaShape { job, .. }
        | BadDmaPath { job, .. }
        | TransferIdOutOfRange { job, .. }
        | TransferIdBusy { job, .. }
        | WaitIdle { job, .. }
        | ReadBeforeWait { job, .. }
        | WriteWhileBusy { job, .. }
        | Ne16Slot { job, .. }
        | BadKernel { job, .. }
        | PendingAtEnd { job } => Some(*job),
        _ => None,
    }
}

fn job_layers(p: &Program) -> Vec<Option<LayerId>> {
    let mut v = vec![None; p.jobs.len()];
    for (id, l) in p.layers.iter() {
        let (s, e) = (l.jobs.0.index(), l.jobs.1.index().min(p.jobs.len()));
        for slot in v.iter_mut().take(e).skip(s) {
            *slot = Some(id);
        }
    }
    // A kernel names its layer explicitly.
    for (j, job) in p.jobs.iter() {
        if let Job::Kernel(k) = job {
            if p.layers.get(k.layer).is_some() {
                v[j.index()] = Some(k.layer);
            }
        }
    }
    v
}

/// Measure of a sorted-by-start interval list after merging overlaps.
fn union(mut v: Vec<(u64, u64)>) -> Vec<(u64, u64)> {
    v.sort_unstable();
    let mut out: Vec<(u64, u64)> = Vec::with_capacity(v.len());
    for (s, e) in v {
        match out.last_mut() {
            Some(last) if s <= last.1 => last.1 = last.1.max(e),
            _ => out.push((s, e)),
        }
    }
    out
}

fn measure(v: &[(u64, u64)]) -> u64 {
    v.iter().map(|(s, e)| e - s).sum()
}

fn intersection(a: &[(u64, u64)], b: &[(u64, u64)]) -> u64 {
    let (mut i, mut k, mut m) = (0, 0, 0);
    while i < a.len() && k < b.len() {
        let s = a[i].0.max(b[k].0);
        let e = a[i].1.min(b[k].1);
        if e > s {
            m += e - s;
        }
        if a[i].1 < b[k].1 {
            i += 1;
        } else {
            k += 1;
        }
    }
    m
}

/// First path component of an ONNX name (`/fnet/conv1/Conv` → `/fnet`).
pub fn default_block(name: &str) -> String {
    match name.strip_prefix('/') {
        Some(rest) => match rest.split_once('/') {
            Some((first, _)) => format!("/{first}"),
            None => "(top)".into(),
        },
        None => "(top)".into(),
    }
}

pub use gapc_program::glob_match;

fn block_of(opts: &SimOptions, name: &str) -> String {
    for (block, pat) in &opts.blocks {
        let hit = if pat.contains('*') || pat.contains('?') {
            glob_match(pat, name)
        } else {
            name.starts_with(pat.as_str())
        };
        if hit {
            return block.clone();
        }
    }
    default_block(name)
}

/// Simulates `p` on `t`. Validates the Program first; violations found
/// statically or during the replay are errors naming job, buffer and layer.
pub fn simulate(p: &Program, t: &Target, opts: &SimOptions) -> Result<SimReport, SimError> {
    if p.target != t.name {
        return Err(SimError::TargetMismatch {
            program: p.target.clone(),
            target: t.name.clone(),
        });
    }
    let job_layer = job_layers(p);
    if let Err(errs) = validate_program(p, t) {
        let first = Box::new(errs[0].clone());
        let layer = error_job(&first)
            .and_then(|j| job_layer.get(j.index()).copied().flatten())
            .and_then(|l| p.layers.get(l))
            .map(|l| l.name.clone())
            .unwrap_or_default();
        return Err(SimError::Invalid {
            count: errs.len(),
            first,
            layer,
        });
    }
    let slots = t.ne16.as_ref().map(|n| n.job_slots as usize).unwrap_or(0);
    let mut st = State {
        p,
        t,
        job_layer,
        ctl: 0,
        free: [0; 5],
        busy: Default::default(),
        worker_core_cycles: 0,
        cl_pending: vec![None; t.dma.cluster.transfer_ids as usize],
        l3_pending: vec![None; gapc_program::L3_TRANSFER_IDS as usize],
        ne16_ctx_free: vec![0; slots],
        ne16_slot_end: vec![None; slots],
        written: vec![Written::default(); p.buffers.len()],
        in_flight: Vec::new(),
        acc: vec![LayerAcc::default(); p.layers.len()],
        trace: Vec::new(),
        issue: Vec::with_capacity(p.jobs.len()),
        record_trace: opts.trace,
        strict: opts.strict,
        violations: Vec::new(),
    };
    st.run()?;
    let total = st.free.iter().copied().fold(st.ctl, u64::max);
    Ok(build_report(p, t, opts, st, total))
}

fn build_report(p: &Program, t: &Target, opts: &SimOptions, st: State, total: u64) -> SimReport {
    let hz = t.cluster_hz();
    let to_ms = |c: u64| c as f64 * 1e3 / hz as f64;
    let mwc_to_mj = |mw_cycles: f64| mw_cycles / hz as f64; // mW * s = mJ
    let pw = &t.power;
    let issue_at = |j: usize| st.issue.get(j).copied().unwrap_or(total);

    // Busy per track and energy.
    let busy: Vec<u64> = st.busy.iter().map(|v| measure(&union(v.clone()))).collect();
    let workers = f64::from(t.cluster.workers.max(1));
    let e_idle = mwc_to_mj(pw.idle_mw * total as f64);
    let e_workers = mwc_to_mj(pw.cluster_active_mw * st.worker_core_cycles as f64 / workers);
    let e_ne16 = mwc_to_mj(pw.ne16_active_mw * busy[NE16] as f64);
    let e_l3 = mwc_to_mj(pw.l3_active_mw * busy[L3] as f64);
    let energy = e_idle + e_workers + e_ne16 + e_l3;
    let util = |b: u64| b as f64 / total.max(1) as f64;
    let mut engines = vec![EngineUsage {
        engine: "always-on",
        busy_cycles: total,
        utilisation: 1.0,
        energy_mj: e_idle,
    }];
    for (i, name) in TRACKS.iter().enumerate() {
        if i == NE16 && !t.has_ne16() {
            continue;
        }
        let e = match i {
            WORKERS => e_workers,
            NE16 => e_ne16,
            L3 => e_l3,
            _ => 0.0,
        };
        engines.push(EngineUsage {
            engine: name,
            busy_cycles: busy[i],
            utilisation: util(busy[i]),
            energy_mj: e,
        });
    }

    // Compute/DMA overlap.
    let compute = union(
        st.busy[WORKERS]
            .iter()
            .chain(&st.busy[NE16])
            .copied()
            .collect(),
    );
    let dma = union(st.busy[CLDMA].iter().chain(&st.busy[L3]).copied().collect());
    let both = intersection(&compute, &dma);
    let (cm, dm) = (measure(&compute), measure(&dma));
    let overlap = Overlap {
        compute_cycles: cm,
        dma_cycles: dm,
        overlapped_cycles: both,
        idle_cycles: total.saturating_sub(cm + dm - both),
    };

    // Live bytes per level at job granularity.
    let n = p.jobs.len();
    let mut diff = vec![vec![0i64; n + 1]; 3];
    let li = |l: Level| match l {
        Level::L1 => 0,
        Level::L2 => 1,
        Level::L3 => 2,
    };
    for b in p.buffers.values() {
        if b.bytes == 0 || n == 0 {
            continue;
        }
        let (s, e) = (b.live.0.index().min(n - 1), b.live.1.index().min(n - 1));
        diff[li(b.level)][s] += b.bytes as i64;
        diff[li(b.level)][e + 1] -= b.bytes as i64;
    }
    let live: Vec<Vec<u64>> = diff
        .iter()
        .map(|d| {
            let mut acc = 0i64;
            d.iter()
                .take(n)
                .map(|x| {
                    acc += x;
                    acc.max(0) as u64
                })
                .collect()
        })
        .collect();
    let mut peak_bytes = PerLevel::default();
    let mut peaks = Vec::new();
    for (lv, level) in [Level::L1, Level::L2, Level::L3].into_iter().enumerate() {
        let (mut best, mut at) = (0u64, 0usize);
        for (j, &v) in live[lv].iter().enumerate() {
            if v > best {
                best = v;
                at = j;
            }
        }
        peak_bytes.set(lv, best);
        let mut lb: Vec<LiveBuffer> = p
            .buffers
            .values()
            .filter(|b| {
                b.level == level
                    && b.bytes > 0
                    && b.live.0.index() <= at
                    && at <= b.live.1.index()
                    && best > 0
            })
            .map(|b| LiveBuffer {
                name: b.name.clone(),
                bytes: b.bytes,
            })
            .collect();
        lb.sort_by(|a, b| b.bytes.cmp(&a.bytes).then_with(|| a.name.cmp(&b.name)));
        lb.truncate(10);
        let layer = st
            .job_layer
            .get(at)
            .copied()
            .flatten()
            .and_then(|l| p.layers.get(l))
            .map(|l| l.name.clone())
            .unwrap_or_default();
        peaks.push(LevelPeak {
            level: level_name(level),
            bytes: best,
            cycle: if best > 0 { issue_at(at) } else { 0 },
            job: at as u32,
            layer,
            live: lb,
        });
    }

    // Layers in program order, windows partitioning [0, total].
    let mut order: Vec<LayerId> = p.layers.keys().collect();
    order.sort_by_key(|&l| (p.layers[l].jobs.0, l));
    let mut layers = Vec::with_capacity(order.len());
    for (pos, &lid) in order.iter().enumerate() {
        let l = &p.layers[lid];
        let start = if pos == 0 {
            0
        } else {
            issue_at(l.jobs.0.index())
        };
        let end = order
            .get(pos + 1)
            .map(|&nx| issue_at(p.layers[nx].jobs.0.index()))
            .unwrap_or(total)
            .max(start);
        let a = st.acc.get(lid.index()).cloned().unwrap_or_default();
        let mem = a.cldma.max(a.l3);
        let (js, je) = (l.jobs.0.index().min(n), l.jobs.1.index().min(n));
        let mut live_peak = PerLevel::default();
        for (lv, lvl) in live.iter().enumerate() {
            let m = if je > js {
                lvl[js..je].iter().copied().max().unwrap_or(0)
            } else {
                lvl.get(js).copied().unwrap_or(0)
            };
            live_peak.set(lv, m);
        }
        let cycles = end - start;
        let energy =
            mwc_to_mj(pw.idle_mw * cycles as f64 + a.inc_mw_cycles + pw.l3_active_mw * a.l3 as f64);
        layers.push(LayerReport {
            name: l.name.clone(),
            op: l.op.clone(),
            engine: l.engine.to_string(),
            kernel: l.kernel.map(|k| k.name()).unwrap_or("-").to_string(),
            block: block_of(opts, &l.name),
            start_cycle: start,
            cycles,
            macs: l.macs,
            l3_bytes: a.l3_bytes,
            l2l1_bytes: a.l2l1_bytes,
            compute_cycles: a.compute,
            cldma_cycles: a.cldma,
            l3_cycles: a.l3,
            roofline_cycles: a.compute.max(mem),
            bound: if a.compute >= mem {
                "compute"
            } else {
                "memory"
            },
            tiles: l.tiles,
            jobs: (je.saturating_sub(js)) as u32,
            planner_cycles: l.modeled_cycles,
            live_peak,
            energy_mj: energy,
            l1_min: l.l1_min,
            l2_min: l.l2_min,
            placement_reason: l.placement_reason.clone(),
        });
    }

    // Blocks in order of first appearance.
    let mut blocks: Vec<BlockReport> = Vec::new();
    for l in &layers {
        let i = match blocks.iter().position(|b| b.name == l.block) {
            Some(i) => i,
            None => {
                blocks.push(BlockReport {
                    name: l.block.clone(),
                    layers: 0,
                    cycles: 0,
                    latency_ms: 0.0,
                    macs: 0,
                    l3_bytes: 0,
                    energy_mj: 0.0,
                    avg_power_mw: 0.0,
                });
                blocks.len() - 1
            }
        };
        let b = &mut blocks[i];
        b.layers += 1;
        b.cycles += l.cycles;
        b.macs += l.macs;
        b.l3_bytes += l.l3_bytes;
        b.energy_mj += l.energy_mj;
    }
    for b in &mut blocks {
        b.latency_ms = to_ms(b.cycles);
        b.avg_power_mw = if b.cycles > 0 {
            b.energy_mj / (b.latency_ms / 1e3)
        } else {
            0.0
        };
    }

    let latency_ms = to_ms(total);
    SimReport {
        program: p.name.clone(),
        target: t.name.clone(),
        frequency_hz: hz,
        total_cycles: total,
        latency_ms,
        energy_mj: energy,
        avg_power_mw: if total > 0 {
            energy / (latency_ms / 1e3)
        } else {
            0.0
        },
        peak_bytes,
        peaks,
        engines,
        overlap,
        blocks,
        layers,
        jobs: n as u32,
        violations: st.violations.iter().map(|e| e.to_string()).collect(),
        tracks: TRACKS.to_vec(),
        trace: st.trace,
    }
}
