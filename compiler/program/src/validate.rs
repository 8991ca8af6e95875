//! `validate_program`: the invariants every Program must satisfy, checked by
//! replaying the jobs in order and tracking outstanding transfers and NE16 jobs.

use crate::types::*;
use cranelift_entity::EntityRef;
use gapc_ir::DType;
use gapc_target::Target;
use std::collections::BTreeMap;

/// A violated Program invariant. Any of these is a planner bug.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProgramError {
    #[error(
        "buffer {buffer} '{name}' in {level} ends at {end:#x}, beyond the usable {usable:#x} bytes"
    )]
    OutOfLevel {
        buffer: BufferId,
        name: String,
        level: &'static str,
        end: u64,
        usable: u64,
    },
    #[error(
        "{level}: the program plans {usable:#x} usable bytes but the target has only {target:#x}"
    )]
    UsableAboveTarget {
        level: &'static str,
        usable: u64,
        target: u64,
    },
    #[error("buffer {buffer} '{name}' offset {offset:#x} is not aligned to {align}")]
    Misaligned {
        buffer: BufferId,
        name: String,
        offset: u64,
        align: u64,
    },
    #[error(
        "buffer {buffer} '{name}' has live range {first}..{last} out of order or past the last job"
    )]
    BadLiveRange {
        buffer: BufferId,
        name: String,
        first: JobId,
        last: JobId,
    },
    #[error("{level}: buffers {a} '{a_name}' [{a_start:#x},{a_end:#x}) and {b} '{b_name}' [{b_start:#x},{b_end:#x}) overlap while both live")]
    Overlap {
        level: &'static str,
        a: BufferId,
        a_name: String,
        a_start: u64,
        a_end: u64,
        b: BufferId,
        b_name: String,
        b_start: u64,
        b_end: u64,
    },
    #[error("job {job}: access [{start:#x},{end:#x}) outside buffer {buffer} '{name}' of {bytes:#x} bytes")]
    OutOfBuffer {
        job: JobId,
        buffer: BufferId,
        name: String,
        start: u64,
        end: u64,
        bytes: u64,
    },
    #[error("job {job}: buffer {buffer} '{name}' is used outside its live range {first}..{last}")]
    NotLive {
        job: JobId,
        buffer: BufferId,
        name: String,
        first: JobId,
        last: JobId,
    },
    #[error("job {job}: DMA shape inconsistent: {why}")]
    BadDmaShape { job: JobId, why: String },
    #[error("job {job}: {engine:?} cannot move {from} -> {to} as {direction:?}")]
    BadDmaPath {
        job: JobId,
        engine: DmaEngine,
        from: &'static str,
        to: &'static str,
        direction: Direction,
    },
    #[error("job {job}: transfer id {id} >= {limit} on {engine:?}")]
    TransferIdOutOfRange {
        job: JobId,
        engine: DmaEngine,
        id: u32,
        limit: u32,
    },
    #[error("job {job}: transfer id {id} on {engine:?} reissued while job {pending} is still outstanding")]
    TransferIdBusy {
        job: JobId,
        engine: DmaEngine,
        id: u32,
        pending: JobId,
    },
    #[error("job {job}: wait on transfer id {id} of {engine:?} with nothing outstanding")]
    WaitIdle {
        job: JobId,
        engine: DmaEngine,
        id: u32,
    },
    #[error("job {job}: reads buffer {buffer} [{start:#x},{end:#x}) before job {writer} that writes it was waited")]
    ReadBeforeWait {
        job: JobId,
        buffer: BufferId,
        start: u64,
        end: u64,
        writer: JobId,
    },
    #[error("job {job}: writes buffer {buffer} [{start:#x},{end:#x}) while job {other} still accesses it")]
    WriteWhileBusy {
        job: JobId,
        buffer: BufferId,
        start: u64,
        end: u64,
        other: JobId,
    },
    #[error("job {job}: NE16 slot {slot}: {why}")]
    Ne16Slot { job: JobId, slot: u32, why: String },
    #[error("job {job}: kernel {kernel} on {engine} {why}")]
    BadKernel {
        job: JobId,
        kernel: &'static str,
        engine: String,
        why: String,
    },
    #[error("job {job}: kernel {kernel} operand {role} is {operand:?} but buffer {buffer} '{name}' holds {stored:?}")]
    OperandDType {
        job: JobId,
        kernel: &'static str,
        role: String,
        operand: DType,
        buffer: BufferId,
        name: String,
        stored: DType,
    },
    #[error("job {job}: kernel {kernel} at {precision} reads/writes operand {role} as {operand:?}; it needs {needed:?} (a Convert layer is missing)")]
    PrecisionDType {
        job: JobId,
        kernel: &'static str,
        precision: String,
        role: String,
        operand: DType,
        needed: DType,
    },
    #[error("job {job} is still outstanding at the end of the program")]
    PendingAtEnd { job: JobId },
    #[error("layer {layer} '{name}' job range {start}..{end} is out of order or past the end")]
    BadLayerRange {
        layer: LayerId,
        name: String,
        start: JobId,
        end: JobId,
    },
}

/// Most errors reported before giving up (one planner bug tends to repeat).
const MAX_ERRORS: usize = 64;

/// An access region for hazard tracking: `rows` rows of `row` bytes, `stride`
/// apart, starting at `start` inside `buffer` (a 1-D range has `rows == 1`).
#[derive(Clone, Copy)]
struct Region {
    buffer: BufferId,
    start: u64,
    end: u64,
    rows: u64,
    row: u64,
    stride: u64,
}

impl Region {
    fn span(buffer: BufferId, start: u64, end: u64) -> Region {
        Region {
            buffer,
            start,
            end,
            rows: 1,
            row: end - start,
            stride: end - start,
        }
    }
    fn strided(buffer: BufferId, start: u64, rows: u64, row: u64, stride: u64) -> Region {
        let end = if rows == 0 {
            start
        } else {
            start + (rows - 1) * stride + row
        };
        if rows <= 1 || stride <= row {
            return Region::span(buffer, start, end);
        }
        Region {
            buffer,
            start,
            end,
            rows,
            row,
            stride,
        }
    }
}

fn overlaps(p: &Program, a: Region, b: Region) -> bool {
    let (Some(ba), Some(bb)) = (p.buffers.get(a.buffer), p.buffers.get(b.buffer)) else {
        return false;
    };
    if ba.level != bb.level {
        return false;
    }
    let (sa, ea) = (ba.offset + a.start, ba.offset + a.end);
    let (sb, eb) = (bb.offset + b.start, bb.offset + b.end);
    if !(sa < eb && sb < ea) {
        return false;
    }
    // Same row pitch: interleaved column slices need not touch. Rows of A
    // start at sa + i*S, rows of B at sb + j*S; they meet iff some k = j - i
    // puts d + k*S in (-lb, la), d = sb - sa.
    let (ra, rb) = (a.rows.max(1), b.rows.max(1));
    let strided = ra > 1 || rb > 1;
    let same = (ra == 1 || rb == 1 || a.stride == b.stride) && strided;
    if !same {
        return true;
    }
    let s = if ra > 1 { a.stride } else { b.stride } as i128;
    let (la, lb) = (a.row as i128, b.row as i128);
    let d = sb as i128 - sa as i128;
    let (kmin, kmax) = (-(ra as i128 - 1), rb as i128 - 1);
    let first = (-lb - d).div_euclid(s) + 1;
    let k = first.max(kmin);
    k <= kmax && d + k * s < la
}

/// Regions of a DMA's source and destination.
fn dma_regions(d: &Dma) -> (Region, Region) {
    let r = d.row_bytes();
    (
        Region::strided(d.src.buffer, d.src.offset, d.rows, r, d.src_stride),
        Region::strided(d.dst.buffer, d.dst.offset, d.rows, r, d.dst_stride),
    )
}

/// A kernel operand as a region: collapsed to 2-D when its dims allow it.
fn operand_region(op: &Operand) -> Region {
    let e = op.dtype.size_bytes() as u64;
    let mut groups: Vec<(u64, u64)> = Vec::new(); // (len, stride) from the innermost dim
    for (&n, &st) in op.shape.iter().zip(&op.strides).rev() {
        if n == 1 {
            continue;
        }
        match groups.last_mut() {
            Some(g) if g.0 * g.1 == st => g.0 *= n,
            _ => groups.push((n, st)),
        }
    }
    let start = op.addr.offset;
    match groups.as_slice() {
        [] => Region::span(op.addr.buffer, start, start + e),
        [(n, st)] if *st == e => Region::span(op.addr.buffer, start, start + n * e),
        [(n1, st1), (n2, st2)] if *st1 == e => {
            Region::strided(op.addr.buffer, start, *n2, n1 * e, *st2)
        }
        _ => Region::span(op.addr.buffer, start, start + op.span_bytes()),
    }
}

struct Outstanding {
    job: JobId,
    reads: Vec<Region>,
    writes: Vec<Region>,
}

/// Checks every Program invariant against `target` (see the crate docs).
/// Returns all violations found (at most 64), in job order.
pub fn validate_program(p: &Program, target: &Target) -> Result<(), Vec<ProgramError>> {
    let mut errs = Vec::new();
    check_buffers(p, target, &mut errs);
    if errs.len() < MAX_ERRORS {
        check_jobs(p, target, &mut errs);
    }
    for (id, l) in p.layers.iter() {
        if l.jobs.0 > l.jobs.1 || l.jobs.1.index() > p.jobs.len() {
            errs.push(ProgramError::BadLayerRange {
                layer: id,
                name: l.name.clone(),
                start: l.jobs.0,
                end: l.jobs.1,
            });
        }
    }
    errs.truncate(MAX_ERRORS);
    if errs.is_empty() {
        Ok(())
    } else {
        Err(errs)
    }
}

fn usable_of(p: &Program, target: &Target, level: Level) -> u64 {
    match p.usage(level) {
        Some(u) => u.usable,
        None => match level {
            Level::L1 => target.l1_usable_bytes(),
            Level::L2 => target.l2_usable_bytes(),
            Level::L3 => target.l3_bytes(),
        },
    }
}

fn check_buffers(p: &Program, target: &Target, errs: &mut Vec<ProgramError>) {
    for (level, t) in [
        (Level::L1, target.l1_usable_bytes()),
        (Level::L2, target.l2_usable_bytes()),
    ] {
        let u = usable_of(p, target, level);
        if u > t {
            errs.push(ProgramError::UsableAboveTarget {
                level: level_name(level),
                usable: u,
                target: t,
            });
        }
    }
    let last = p.last_job();
    for (id, b) in p.buffers.iter() {
        let usable = usable_of(p, target, b.level);
        if b.end() > usable {
            errs.push(ProgramError::OutOfLevel {
                buffer: id,
                name: b.name.clone(),
                level: level_name(b.level),
                end: b.end(),
                usable,
            });
        }
        if b.align == 0 || !b.align.is_power_of_two() || b.offset % b.align != 0 {
            errs.push(ProgramError::Misaligned {
                buffer: id,
                name: b.name.clone(),
                offset: b.offset,
                align: b.align,
            });
        }
        if b.live.0 > b.live.1 || (!p.jobs.is_empty() && b.live.1 > last) {
            errs.push(ProgramError::BadLiveRange {
                buffer: id,
                name: b.name.clone(),
                first: b.live.0,
                last: b.live.1,
            });
        }
    }
    // Pairwise overlap in address and time, per level: sweep by offset.
    for level in [Level::L1, Level::L2, Level::L3] {
        let mut ids: Vec<BufferId> = p
            .buffers
            .iter()
            .filter(|(_, b)| b.level == level && b.bytes > 0)
            .map(|(id, _)| id)
            .collect();
        ids.sort_by_key(|&id| (p.buffers[id].offset, id));
        for (i, &a) in ids.iter().enumerate() {
            let ba = &p.buffers[a];
            for &b in &ids[i + 1..] {
                let bb = &p.buffers[b];
                if bb.offset >= ba.end() {
                    break;
                }
                let time = ba.live.0 <= bb.live.1 && bb.live.0 <= ba.live.1;
                if time {
                    errs.push(ProgramError::Overlap {
                        level: level_name(level),
                        a,
                        a_name: ba.name.clone(),
                        a_start: ba.offset,
                        a_end: ba.end(),
                        b,
                        b_name: bb.name.clone(),
                        b_start: bb.offset,
                        b_end: bb.end(),
                    });
                    if errs.len() >= MAX_ERRORS {
                        return;
                    }
                }
            }
        }
    }
}

fn check_region(p: &Program, job: JobId, r: Region, errs: &mut Vec<ProgramError>) -> bool {
    let Some(b) = p.buffers.get(r.buffer) else {
        errs.push(ProgramError::OutOfBuffer {
            job,
            buffer: r.buffer,
            name: "<no such buffer>".into(),
            start: r.start,
            end: r.end,
            bytes: 0,
        });
        return false;
    };
    let mut ok = true;
    if r.end > b.bytes || r.start > r.end {
        errs.push(ProgramError::OutOfBuffer {
            job,
            buffer: r.buffer,
            name: b.name.clone(),
            start: r.start,
            end: r.end,
            bytes: b.bytes,
        });
        ok = false;
    }
    if job < b.live.0 || job > b.live.1 {
        errs.push(ProgramError::NotLive {
            job,
            buffer: r.buffer,
            name: b.name.clone(),
            first: b.live.0,
            last: b.live.1,
        });
        ok = false;
    }
    ok
}

fn check_jobs(p: &Program, target: &Target, errs: &mut Vec<ProgramError>) {
    let cluster_ids = target.dma.cluster.transfer_ids;
    let slots = target.ne16.as_ref().map(|n| n.job_slots).unwrap_or(0);
    let mut pending: BTreeMap<(DmaEngine, u32), Outstanding> = BTreeMap::new();
    let mut ne16: BTreeMap<u32, Outstanding> = BTreeMap::new();

    // Conflicts of a new access with everything outstanding.
    let hazards = |p: &Program,
                   job: JobId,
                   reads: &[Region],
                   writes: &[Region],
                   pending: &BTreeMap<(DmaEngine, u32), Outstanding>,
                   ne16: &BTreeMap<u32, Outstanding>,
                   errs: &mut Vec<ProgramError>| {
        for o in pending.values().chain(ne16.values()) {
            for &r in reads {
                if let Some(w) = o.writes.iter().find(|w| overlaps(p, r, **w)) {
                    let _ = w;
                    errs.push(ProgramError::ReadBeforeWait {
                        job,
                        buffer: r.buffer,
                        start: r.start,
                        end: r.end,
                        writer: o.job,
                    });
                }
            }
            for &w in writes {
                if o.reads.iter().chain(&o.writes).any(|x| overlaps(p, w, *x)) {
                    errs.push(ProgramError::WriteWhileBusy {
                        job,
                        buffer: w.buffer,
                        start: w.start,
                        end: w.end,
                        other: o.job,
                    });
                }
            }
        }
    };

    for (j, job) in p.jobs.iter() {
        if errs.len() >= MAX_ERRORS {
            return;
        }
        match job {
            Job::Dma(d) => {
                let limit = match d.engine {
                    DmaEngine::ClusterDma => cluster_ids,
                    DmaEngine::L3Dma => L3_TRANSFER_IDS,
                };
                if d.transfer.0 >= limit {
                    errs.push(ProgramError::TransferIdOutOfRange {
                        job: j,
                        engine: d.engine,
                        id: d.transfer.0,
                        limit,
                    });
                }
                if let Some(o) = pending.get(&(d.engine, d.transfer.0)) {
                    errs.push(ProgramError::TransferIdBusy {
                        job: j,
                        engine: d.engine,
                        id: d.transfer.0,
                        pending: o.job,
                    });
                }
                check_dma_shape(p, j, d, errs);
                let (src, dst) = dma_regions(d);
                let ok = check_region(p, j, src, errs) & check_region(p, j, dst, errs);
                if ok {
                    hazards(p, j, &[src], &[dst], &pending, &ne16, errs);
                }
                pending.insert(
                    (d.engine, d.transfer.0),
                    Outstanding {
                        job: j,
                        reads: vec![src],
                        writes: vec![dst],
                    },
                );
            }
            Job::DmaWait { engine, transfer } => {
                if pending.remove(&(*engine, transfer.0)).is_none() {
                    errs.push(ProgramError::WaitIdle {
                        job: j,
                        engine: *engine,
                        id: transfer.0,
                    });
                }
            }
            Job::Kernel(k) => {
                let mut reads = Vec::new();
                let mut writes = Vec::new();
                let mut ok = true;
                for op in &k.operands {
                    let r = operand_region(op);
                    if op.shape.len() != op.strides.len() {
                        errs.push(ProgramError::BadKernel {
                            job: j,
                            kernel: k.kernel.name(),
                            engine: k.engine.to_string(),
                            why: format!(
                                "operand {:?} has {} dims but {} strides",
                                op.role,
                                op.shape.len(),
                                op.strides.len()
                            ),
                        });
                    }
                    ok &= check_region(p, j, r, errs);
                    if p.buffers.get(op.addr.buffer).map(|b| b.level) != Some(Level::L1)
                        && k.engine == Engine::Ne16
                    {
                        errs.push(ProgramError::BadKernel {
                            job: j,
                            kernel: k.kernel.name(),
                            engine: k.engine.to_string(),
                            why: format!("operand {:?} is not in L1 (NE16 reads L1 only)", op.role),
                        });
                    }
                    match op.access {
                        Access::Read => reads.push(r),
                        Access::Write => writes.push(r),
                        Access::ReadWrite => {
                            reads.push(r);
                            writes.push(r);
                        }
                    }
                }
                check_dtypes(p, j, k, errs);
                if k.engine == Engine::Ne16 && !k.kernel.is_ne16()
                    || k.engine != Engine::Ne16 && k.kernel.is_ne16()
                {
                    errs.push(ProgramError::BadKernel {
                        job: j,
                        kernel: k.kernel.name(),
                        engine: k.engine.to_string(),
                        why: "runs on the wrong engine".into(),
                    });
                }
                if let Engine::Cluster { cores } = k.engine {
                    if cores == 0 || cores > target.cluster.workers {
                        errs.push(ProgramError::BadKernel {
                            job: j,
                            kernel: k.kernel.name(),
                            engine: k.engine.to_string(),
                            why: format!("uses {cores} cores of {}", target.cluster.workers),
                        });
                    }
                }
                if ok {
                    hazards(p, j, &reads, &writes, &pending, &ne16, errs);
                }
                if k.engine == Engine::Ne16 {
                    match k.ne16_slot {
                        Some(s) if s < slots => {
                            if ne16.contains_key(&s) {
                                errs.push(ProgramError::Ne16Slot {
                                    job: j,
                                    slot: s,
                                    why: "programmed while busy".into(),
                                });
                            }
                            ne16.insert(
                                s,
                                Outstanding {
                                    job: j,
                                    reads,
                                    writes,
                                },
                            );
                        }
                        other => errs.push(ProgramError::Ne16Slot {
                            job: j,
                            slot: other.unwrap_or(u32::MAX),
                            why: format!("missing or >= {slots} slots"),
                        }),
                    }
                }
            }
            Job::Ne16Wait { slot } => {
                if ne16.remove(slot).is_none() {
                    errs.push(ProgramError::Ne16Slot {
                        job: j,
                        slot: *slot,
                        why: "waited while idle".into(),
                    });
                }
            }
            Job::Barrier => {}
        }
    }
    for o in pending.values().chain(ne16.values()) {
        errs.push(ProgramError::PendingAtEnd { job: o.job });
    }
}

/// Storage types a kernel's precision prescribes (indices and masks are free).
fn is_activation_storage(d: DType) -> bool {
    matches!(d, DType::I8 | DType::F16 | DType::BF16 | DType::F32)
}

/// Every operand's dtype is its buffer's; the data operands of a kernel that
/// is not a conversion are stored as its precision computes.
fn check_dtypes(p: &Program, j: JobId, k: &Kernel, errs: &mut Vec<ProgramError>) {
    let op = p.layers.get(k.layer).map(|l| l.op.as_str()).unwrap_or("");
    let converts = k.kernel == KernelKind::Convert
        || matches!(op, "Convert" | "Cast" | "Quantize" | "Dequantize" | "Shape");
    let needed = k.precision.storage();
    for o in &k.operands {
        if o.role == OperandRole::Scratch {
            continue;
        }
        if let Some(b) = p.buffers.get(o.addr.buffer) {
            if b.dtype != o.dtype {
                errs.push(ProgramError::OperandDType {
                    job: j,
                    kernel: k.kernel.name(),
                    role: format!("{:?}", o.role),
                    operand: o.dtype,
                    buffer: o.addr.buffer,
                    name: b.name.clone(),
                    stored: b.dtype,
                });
            }
        }
        let data = matches!(o.role, OperandRole::Input(_) | OperandRole::Output(_));
        // PatchCorr reads its coords (input 2) as f32 (Op::keeps_f32_input).
        let f32_coords = k.kernel == KernelKind::ClusterPatchCorrF16
            && o.role == OperandRole::Input(2)
            && o.dtype == DType::F32;
        if data && !converts && !f32_coords && is_activation_storage(o.dtype) && o.dtype != needed {
            errs.push(ProgramError::PrecisionDType {
                job: j,
                kernel: k.kernel.name(),
                precision: k.precision.to_string(),
                role: format!("{:?}", o.role),
                operand: o.dtype,
                needed,
            });
        }
    }
}

fn check_dma_shape(p: &Program, j: JobId, d: &Dma, errs: &mut Vec<ProgramError>) {
    let mut bad = |why: String| errs.push(ProgramError::BadDmaShape { job: j, why });
    if d.bytes == 0 || d.rows == 0 {
        bad(format!("{} bytes in {} rows", d.bytes, d.rows));
        return;
    }
    if !d.bytes.is_multiple_of(d.rows) {
        bad(format!(
            "{} bytes not a multiple of {} rows",
            d.bytes, d.rows
        ));
    }
    let rb = d.row_bytes();
    if d.rows > 1 && (d.src_stride < rb || d.dst_stride < rb) {
        bad(format!(
            "row of {rb} bytes longer than stride (src {}, dst {})",
            d.src_stride, d.dst_stride
        ));
    }
    let lv = |b: BufferId| p.buffers.get(b).map(|b| b.level);
    let (Some(from), Some(to)) = (lv(d.src.buffer), lv(d.dst.buffer)) else {
        return;
    };
    let ok = match (d.engine, from, to, d.direction) {
        (DmaEngine::ClusterDma, Level::L2, Level::L1, Direction::In) => true,
        (DmaEngine::ClusterDma, Level::L1, Level::L2, Direction::Out) => true,
        (DmaEngine::L3Dma, Level::L3, Level::L2, Direction::In) => true,
        (DmaEngine::L3Dma, Level::L2, Level::L3, Direction::Out) => true,
        _ => false,
    };
    if !ok {
        errs.push(ProgramError::BadDmaPath {
            job: j,
            engine: d.engine,
            from: level_name(from),
            to: level_name(to),
            direction: d.direction,
        });
    }
}
