//! The serializable context the templates render: the Program's levels,
//! buffers, I/O bindings and jobs, with every number precomputed here so the
//! templates only format.

use crate::kernels::{self, KernelCall, Region, RequantTable};
use crate::names::{c_string_text, comment_text, unique_identifiers};
use crate::numbers::Numbers;
use crate::schedule::{Event, Schedule};
use crate::weights::Blob;
use crate::{CodegenError, EmitOptions, WeightsMode};
use gapc_ir::Graph;
use gapc_program::{
    level_name, Direction, DmaEngine, EntityRef, Job, Level, Program, L3_TRANSFER_IDS,
};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// Largest operand rank the generic copy kernel (`gapc_cg_copy_nd`) takes.
pub const MAX_OPERAND_RANK: usize = 6;
/// Cluster DMA command structures (one per transfer id).
const CLUSTER_DMA_IDS: u32 = 16;

#[derive(Serialize)]
pub struct Context {
    pub net: String,
    pub net_upper: String,
    pub program_name: String,
    pub target: String,
    pub weights_mode: &'static str,
    pub job_count: usize,
    pub levels: Vec<LevelCtx>,
    pub buffers: Vec<BufferCtx>,
    pub inputs: Vec<IoCtx>,
    pub outputs: Vec<IoCtx>,
    /// The schedule: loops and jobs (`schedule::Event`), set by the emitter
    /// after [`build`].
    pub steps: Vec<Event>,
    /// Job statements and loops in `steps`.
    pub statements: usize,
    pub loops: usize,
    /// Every distinct requantizer table of the schedule, file-scope
    /// `static const` arrays named in the kernel fields.
    pub requant_tables: Vec<RequantTable>,
    pub weights: WeightsCtx,
    pub missing: Vec<MissingCtx>,
    pub max_channels: u64,
    pub max_rank: usize,
    pub cluster_dma_ids: u32,
    pub l3_ids: u32,
    pub uses_l3: bool,
    /// L3 bytes the host PMSIS must provide (`GAPC_L3_SIZE`): the program's
    /// L3 extent plus the init margin, at least the runtime's 8 MB default.
    pub host_l3_size: u64,
    pub app: AppCtx,
}

/// What the GAP9 application (`main_gap9.c`) needs beyond the API.
#[derive(Serialize)]
pub struct AppCtx {
    /// Modeled cycles of one run, from `modeled_source` ("simulator": the
    /// `gapc_sim` latency; "planner": the Program's sum of layer estimates).
    pub modeled_cycles: u64,
    pub modeled_source: &'static str,
    /// The simulator's cluster clock in Hz (0 when not known).
    pub modeled_hz: u64,
    /// Distinct argument struct types of the kernel calls `<net>_run` makes
    /// on the cluster controller's stack (they size that stack).
    pub arg_types: Vec<&'static str>,
    /// Default worker stack: 1024 B, 2048 B when a kernel with a large frame
    /// runs (PatchCorr 560 B, BundleAdjust 656 B + callees under rv32 -O2
    /// `-fstack-usage`; the other runtime-c kernels stay under 100 B).
    pub slave_stack_bytes: u64,
}

/// Fork entries whose frames need the larger worker stack.
const LARGE_FRAME_ENTRIES: &[&str] = &["gapc_patchcorr_f16", "gapc_bundle_adjust_f32"];

#[derive(Serialize)]
pub struct LevelCtx {
    pub name: &'static str,
    /// Bytes the emitted code reserves: the highest buffer end of the level.
    pub bytes: u64,
    pub usable: u64,
}

#[derive(Serialize)]
pub struct BufferCtx {
    pub id: String,
    pub macro_name: String,
    pub name: String,
    pub level: &'static str,
    pub offset: u64,
    pub bytes: u64,
    pub kind: String,
    pub dtype: String,
    pub live: String,
}

#[derive(Serialize)]
pub struct IoCtx {
    pub name: String,
    pub ident: String,
    pub macro_name: String,
    pub buffer: String,
    pub level: &'static str,
    pub offset: u64,
    pub bytes: u64,
    pub dtype: String,
    pub shape: String,
    /// int8 I/O: the quantization (`real = scale·(q − zero_point)`).
    pub int8: bool,
    pub scale: String,
    pub zero_point: i32,
}

#[derive(Serialize)]
pub struct JobCtx {
    pub index: usize,
    /// The first word of the job's `program.txt` line: dma, wait, kernel, ne16-wait, barrier.
    pub kind: &'static str,
    /// The job's program.txt line, for a comment.
    pub text: String,
    pub dma: Option<DmaCtx>,
    pub wait: Option<WaitCtx>,
    pub ne16_slot: u32,
    pub kernel: Option<KernelCall>,
    /// NE16 waits: input regions to shift back (the last job reading them is done).
    pub unshift: Vec<Region>,
}

#[derive(Serialize)]
pub struct DmaCtx {
    /// "cluster" or "l3".
    pub engine: &'static str,
    pub transfer: u32,
    /// "in" or "out" relative to the cluster.
    pub dir: &'static str,
    /// Cluster DMA: the L2 (external) and L1 (local) side. L3: the L3 address
    /// and the L2 side.
    pub ext_level: &'static str,
    pub ext_offset: u64,
    pub loc_level: &'static str,
    pub loc_offset: u64,
    pub bytes: u64,
    pub two_d: bool,
    pub ext_stride: u64,
    pub row_bytes: u64,
}

#[derive(Serialize)]
pub struct WaitCtx {
    pub engine: &'static str,
    pub transfer: u32,
    /// L3 waits: whether the last request on the id was a write.
    pub write: bool,
}

#[derive(Serialize)]
pub struct WeightsCtx {
    pub bytes: u64,
    pub entries: Vec<WeightEntryCtx>,
    /// CArrays: the blob as lines of 16 hex bytes.
    pub lines: Vec<String>,
    pub inexact: usize,
}

#[derive(Serialize)]
pub struct WeightEntryCtx {
    pub buffer: String,
    pub name: String,
    pub level: &'static str,
    pub offset: u64,
    pub blob_offset: u64,
    pub bytes: u64,
    pub exact: bool,
}

#[derive(Serialize)]
pub struct MissingCtx {
    pub func: String,
    pub kernel: &'static str,
}

fn bad_job(j: usize, reason: impl Into<String>) -> CodegenError {
    CodegenError::UnsupportedJob {
        job: format!("j{j}"),
        reason: reason.into(),
    }
}

/// Overlap of two regions of the same level.
fn overlaps(a: &Region, b: &Region) -> bool {
    a.level == b.level && a.offset < b.offset + b.bytes && b.offset < a.offset + a.bytes
}

/// Regions a job reads or writes, for the check that nothing touches an
/// NE16 input while it is shifted.
fn job_regions(p: &Program, job: &Job) -> Vec<Region> {
    let at = |a: gapc_program::Addr, bytes: u64| {
        p.buffers.get(a.buffer).map(|b| Region {
            level: level_name(b.level),
            offset: b.offset + a.offset,
            bytes,
        })
    };
    match job {
        Job::Dma(d) => {
            let span = |stride: u64| (d.rows.max(1) - 1) * stride + d.row_bytes();
            [at(d.src, span(d.src_stride)), at(d.dst, span(d.dst_stride))]
                .into_iter()
                .flatten()
                .collect()
        }
        Job::Kernel(k) => k
            .operands
            .iter()
            .filter_map(|o| at(o.addr, o.span_bytes()))
            .collect(),
        _ => Vec::new(),
    }
}

/// Key names of the C job context whose integers may vary inside a loop
/// (each rendered through the `u`/`hexu` filters of network.c.tera).
pub const C_VARY: &[&str] = &[
    "index",
    "transfer",
    "ext_offset",
    "loc_offset",
    "offset",
    "ne16_slot",
    "slot",
];

/// Whether a job may be part of a loop: aborting stubs stay single
/// statements (their literal job index names them in the C and the Rust).
pub fn loopable(j: &JobCtx) -> bool {
    j.kernel.as_ref().is_none_or(|k| k.call != "missing")
}

/// The C job's render data for [`Schedule::push`]: (value without its
/// comment text, the text).
pub fn job_value(j: &JobCtx) -> Result<(tera::Value, String), CodegenError> {
    let mut v = tera::to_value(j).map_err(|e| CodegenError::Template {
        name: "network.c.tera".into(),
        message: format!("job j{}: {e}", j.index),
    })?;
    if let Some(m) = v.as_object_mut() {
        m.remove("text");
    }
    Ok((v, j.text.clone()))
}

/// Puts the loops of `sched` (jobs pushed, not yet compressed) into `ctx`.
pub fn set_steps(ctx: &mut Context, sched: &mut Schedule) {
    sched.compress();
    ctx.steps = sched.events();
    ctx.statements = ctx.steps.iter().filter(|e| e.what == "job").count();
    ctx.loops = ctx.steps.iter().filter(|e| e.what == "open").count();
}

/// Builds the context; each job's [`JobCtx`] goes to `on_job` in job order
/// (the emitters fold them into loops without keeping them all).
pub fn build(
    p: &Program,
    g: &Graph,
    numbers: Option<&Numbers>,
    opts: &EmitOptions,
    blob: &Blob,
    on_job: &mut dyn FnMut(&Job, JobCtx) -> Result<(), CodegenError>,
) -> Result<Context, CodegenError> {
    let mut levels = Vec::new();
    for lvl in [Level::L1, Level::L2, Level::L3] {
        let bytes = p
            .buffers
            .values()
            .filter(|b| b.level == lvl)
            .map(|b| b.end())
            .max()
            .unwrap_or(0);
        if bytes > u32::MAX as u64 {
            return Err(CodegenError::BadBuffer {
                buffer: level_name(lvl).into(),
                reason: format!("level extent {bytes:#x} exceeds 32-bit addresses"),
            });
        }
        levels.push(LevelCtx {
            name: level_name(lvl),
            bytes,
            usable: p.usage(lvl).map(|u| u.usable).unwrap_or(0),
        });
    }
    let buffers: Vec<BufferCtx> = p
        .buffers
        .iter()
        .map(|(id, b)| BufferCtx {
            id: id.to_string(),
            macro_name: format!("B{}", id.index()),
            name: comment_text(&b.name),
            level: level_name(b.level),
            offset: b.offset,
            bytes: b.bytes,
            kind: format!("{:?}", b.kind),
            dtype: b.dtype.to_string(),
            live: format!("{}..{}", b.live.0, b.live.1),
        })
        .collect();
    let io = |list: &[gapc_program::IoBinding], prefix: &str| -> Result<Vec<IoCtx>, CodegenError> {
        let idents = unique_identifiers(list.iter().map(|b| b.name.as_str()));
        list.iter()
            .zip(idents)
            .map(|(b, ident)| {
                let buf = p
                    .buffers
                    .get(b.buffer)
                    .ok_or_else(|| CodegenError::BadBuffer {
                        buffer: b.buffer.to_string(),
                        reason: format!("I/O '{}' names a missing buffer", b.name),
                    })?;
                let bytes = b.shape.iter().product::<u64>() * b.dtype.size_bytes() as u64;
                if bytes > buf.bytes {
                    return Err(CodegenError::BadBuffer {
                        buffer: b.buffer.to_string(),
                        reason: format!(
                            "I/O '{}' needs {bytes} bytes, the buffer has {}",
                            b.name, buf.bytes
                        ),
                    });
                }
                let q = numbers
                    .and_then(|n| n.storage(b.value))
                    .and_then(|s| match s {
                        gapc_quant::Storage::Int8 { scale, zero_point } => {
                            Some((*scale, *zero_point))
                        }
                        _ => None,
                    });
                Ok(IoCtx {
                    int8: q.is_some(),
                    // Shortest text that reads back as the same f32.
                    scale: q.map(|(s, _)| format!("{s:e}")).unwrap_or_default(),
                    zero_point: q.map(|(_, z)| z).unwrap_or(0),
                    name: comment_text(&b.name),
                    macro_name: format!("{}_{}", prefix, ident.to_ascii_uppercase()),
                    ident: format!("{}_{}", prefix.to_ascii_lowercase(), ident),
                    buffer: b.buffer.to_string(),
                    level: level_name(buf.level),
                    offset: buf.offset,
                    bytes,
                    dtype: b.dtype.to_string(),
                    shape: format!("{:?}", b.shape),
                })
            })
            .collect()
    };
    let inputs = io(&p.inputs, "IN")?;
    let outputs = io(&p.outputs, "OUT")?;

    let mut requant_tables: Vec<RequantTable> = Vec::new();
    let mut l3_last_write: BTreeMap<u32, bool> = BTreeMap::new();
    let mut missing: BTreeMap<String, &'static str> = BTreeMap::new();
    let mut arg_types: BTreeSet<&'static str> = BTreeSet::new();
    let mut large_frames = false;
    let mut max_channels = 1;
    let mut uses_l3 = false;
    let mut uses_cluster_dma = false;
    // Shifted NE16 input regions and the slots still reading each.
    let mut shifted: Vec<(Region, Vec<u32>)> = Vec::new();
    for (id, job) in p.jobs.iter() {
        let index = id.index();
        let own_shift = match job {
            Job::Kernel(k) if k.engine == gapc_program::Engine::Ne16 => true,
            _ => false,
        };
        if !own_shift {
            for r in job_regions(p, job) {
                if let Some((s, _)) = shifted.iter().find(|(s, _)| overlaps(s, &r)) {
                    return Err(bad_job(
                        index,
                        format!(
                            "touches {}@{:#x} while an NE16 job reads it as uint8 \
                             (the int8 -> uint8 shift cannot be emitted)",
                            s.level, s.offset
                        ),
                    ));
                }
            }
        }
        let text = comment_text(&gapc_program::job_line(p, job));
        let mut j = JobCtx {
            index,
            kind: "",
            text,
            dma: None,
            wait: None,
            ne16_slot: 0,
            kernel: None,
            unshift: Vec::new(),
        };
        match job {
            Job::Dma(d) => {
                j.kind = "dma";
                let lvl = |a: gapc_program::Addr| {
                    p.buffers
                        .get(a.buffer)
                        .map(|b| (b.level, b.offset + a.offset))
                        .ok_or_else(|| bad_job(index, format!("missing buffer {}", a.buffer)))
                };
                let (src, dst) = (lvl(d.src)?, lvl(d.dst)?);
                let (ext, loc, ext_stride, loc_stride) = match d.direction {
                    Direction::In => (src, dst, d.src_stride, d.dst_stride),
                    Direction::Out => (dst, src, d.dst_stride, d.src_stride),
                };
                let row = d.row_bytes();
                let (engine, want_ext, want_loc, ids) = match d.engine {
                    DmaEngine::ClusterDma => ("cluster", Level::L2, Level::L1, CLUSTER_DMA_IDS),
                    DmaEngine::L3Dma => ("l3", Level::L3, Level::L2, L3_TRANSFER_IDS),
                };
                if ext.0 != want_ext || loc.0 != want_loc {
                    return Err(bad_job(
                        index,
                        format!(
                            "{engine} DMA between {} and {}",
                            level_name(ext.0),
                            level_name(loc.0)
                        ),
                    ));
                }
                if d.transfer.0 >= ids {
                    return Err(bad_job(
                        index,
                        format!("transfer id {} >= {ids}", d.transfer.0),
                    ));
                }
                let two_d = d.rows > 1;
                if two_d && loc_stride != row {
                    return Err(bad_job(index, format!(
                        "2-D transfer strided on the {} side (stride {loc_stride:#x}, rows of {row:#x} bytes): PMSIS strides only the {} side",
                        level_name(loc.0),
                        level_name(ext.0)
                    )));
                }
                uses_cluster_dma |= d.engine != DmaEngine::L3Dma;
                if d.engine == DmaEngine::L3Dma {
                    uses_l3 = true;
                    l3_last_write.insert(d.transfer.0, d.direction == Direction::Out);
                }
                j.dma = Some(DmaCtx {
                    engine,
                    transfer: d.transfer.0,
                    dir: if d.direction == Direction::In {
                        "in"
                    } else {
                        "out"
                    },
                    ext_level: level_name(ext.0),
                    ext_offset: ext.1,
                    loc_level: level_name(loc.0),
                    loc_offset: loc.1,
                    bytes: d.bytes,
                    two_d,
                    ext_stride,
                    row_bytes: row,
                });
            }
            Job::DmaWait { engine, transfer } => {
                j.kind = "wait";
                let (e, write) = match engine {
                    DmaEngine::ClusterDma => ("cluster", false),
                    DmaEngine::L3Dma => (
                        "l3",
                        *l3_last_write.get(&transfer.0).ok_or_else(|| {
                            bad_job(index, format!("wait on l3 t{} never issued", transfer.0))
                        })?,
                    ),
                };
                j.wait = Some(WaitCtx {
                    engine: e,
                    transfer: transfer.0,
                    write,
                });
            }
            Job::Ne16Wait { slot } => {
                j.kind = "ne16-wait";
                j.ne16_slot = *slot;
                for (r, slots) in shifted.iter_mut() {
                    slots.retain(|s| s != slot);
                    if slots.is_empty() {
                        j.unshift.push(r.clone());
                    }
                }
                shifted.retain(|(_, slots)| !slots.is_empty());
            }
            Job::Barrier => j.kind = "barrier",
            Job::Kernel(k) => {
                j.kind = "kernel";
                let mut call = kernels::plan_call(p, g, numbers, k);
                call.reason = c_string_text(&call.reason);
                if let Some(r) = call.ne16_shift.clone() {
                    let slot = k.ne16_slot.unwrap_or(0);
                    match shifted.iter_mut().find(|(s, _)| overlaps(s, &r)) {
                        // Already shifted for a job still running: share it.
                        Some((s, slots)) if *s == r => {
                            slots.push(slot);
                            call.ne16_shift = None;
                        }
                        Some((s, _)) => {
                            return Err(bad_job(
                                index,
                                format!(
                                    "NE16 input {}@{:#x}+{:#x} partly overlaps another shifted input {}@{:#x}+{:#x}",
                                    r.level, r.offset, r.bytes, s.level, s.offset, s.bytes
                                ),
                            ))
                        }
                        None => shifted.push((r, vec![slot])),
                    }
                }
                if call.call == "missing" {
                    missing.insert(call.missing_fn.clone(), k.kernel.name());
                }
                if !call.args_type.is_empty() && call.call != "missing" {
                    arg_types.insert(call.args_type);
                }
                large_frames |= LARGE_FRAME_ENTRIES.contains(&call.entry);
                hoist_tables(&mut call, &mut requant_tables);
                max_channels = max_channels.max(call.channels);
                j.kernel = Some(call);
            }
        }
        on_job(job, j)?;
    }
    let uses_l3 = uses_l3 || p.buffers.values().any(|b| b.level == Level::L3);

    let entries: Vec<WeightEntryCtx> = blob
        .entries
        .iter()
        .map(|e| {
            let b = &p.buffers[e.buffer];
            WeightEntryCtx {
                buffer: e.buffer.to_string(),
                name: comment_text(&b.name),
                level: level_name(b.level),
                offset: b.offset,
                blob_offset: e.blob_offset,
                bytes: e.bytes,
                exact: e.exact,
            }
        })
        .collect();
    let lines = if opts.weights == WeightsMode::CArrays {
        blob.bytes
            .chunks(16)
            .map(|c| {
                c.iter()
                    .map(|b| format!("0x{b:02x},"))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .collect()
    } else {
        Vec::new()
    };

    let host_l3_size = levels
        .iter()
        .find(|l| l.name == "L3")
        .map_or(0, |l| l.bytes + 64)
        .max(8 * 1024 * 1024);
    Ok(Context {
        net: opts.net_name.clone(),
        net_upper: opts.net_name.to_ascii_uppercase(),
        program_name: comment_text(&p.name),
        target: comment_text(&p.target),
        weights_mode: match opts.weights {
            WeightsMode::CArrays => "c_arrays",
            WeightsMode::Binary => "binary",
        },
        job_count: p.jobs.len(),
        levels,
        buffers,
        inputs,
        outputs,
        steps: Vec::new(),
        statements: 0,
        loops: 0,
        requant_tables,
        weights: WeightsCtx {
            bytes: blob.bytes.len() as u64,
            inexact: entries.iter().filter(|e| !e.exact).count(),
            entries,
            lines,
        },
        missing: missing
            .into_iter()
            .map(|(func, kernel)| MissingCtx { func, kernel })
            .collect(),
        max_channels,
        max_rank: MAX_OPERAND_RANK,
        // No command array when nothing uses it (-Werror=unused-variable).
        cluster_dma_ids: if uses_cluster_dma { CLUSTER_DMA_IDS } else { 0 },
        l3_ids: L3_TRANSFER_IDS,
        uses_l3,
        host_l3_size,
        app: AppCtx {
            modeled_cycles: opts.modeled.map_or(p.modeled_cycles, |m| m.cycles),
            modeled_source: if opts.modeled.is_some() {
                "simulator"
            } else {
                "planner"
            },
            modeled_hz: opts.modeled.map_or(0, |m| m.frequency_hz),
            arg_types: arg_types.into_iter().collect(),
            slave_stack_bytes: if large_frames { 2048 } else { 1024 },
        },
    })
}

/// Names the call's requantizer tables after their file-scope copy (one per
/// distinct table, `gapc_rq_<n>`), renaming the fields that use them.
fn hoist_tables(call: &mut KernelCall, all: &mut Vec<RequantTable>) {
    for t in call.tables.iter_mut() {
        let n = match all.iter().position(|a| a.rows == t.rows) {
            Some(n) => n,
            None => {
                all.push(RequantTable {
                    name: format!("gapc_rq_{}", all.len()),
                    rows: t.rows.clone(),
                });
                all.len() - 1
            }
        };
        let name = all[n].name.clone();
        for f in call
            .fields
            .iter_mut()
            .chain(call.copies.iter_mut().flatten())
        {
            if f.kind == "sym" && f.value == t.name {
                f.value = name.clone();
            }
        }
        t.name = name;
    }
}
