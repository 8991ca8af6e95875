//! The deterministic text form (`program.txt`): a header, the memory summary,
//! one line per buffer, one line per layer, one line per job. Addresses and
//! sizes in hex; nothing depends on hashing or thread count.

use crate::types::*;
use std::fmt::Write;

fn dims(v: &[u64]) -> String {
    let mut s = String::from("[");
    for (i, d) in v.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        let _ = write!(s, "{d}");
    }
    s.push(']');
    s
}

fn addr(p: &Program, a: Addr) -> String {
    match p.buffers.get(a.buffer) {
        Some(b) => format!(
            "{}:{}@{:#x}",
            a.buffer,
            level_name(b.level),
            b.offset + a.offset
        ),
        None => format!("{}:?+{:#x}", a.buffer, a.offset),
    }
}

fn engine_name(e: DmaEngine) -> &'static str {
    match e {
        DmaEngine::ClusterDma => "cldma",
        DmaEngine::L3Dma => "l3dma",
    }
}

/// Quotes a name for the text form (escaping `"` and `\`).
fn q(s: &str) -> String {
    let mut o = String::with_capacity(s.len() + 2);
    o.push('"');
    for c in s.chars() {
        if c == '"' || c == '\\' {
            o.push('\\');
        }
        o.push(c);
    }
    o.push('"');
    o
}

fn role(r: OperandRole) -> String {
    match r {
        OperandRole::Input(i) => format!("in{i}"),
        OperandRole::Weights => "w".into(),
        OperandRole::Params => "par".into(),
        OperandRole::Output(i) => format!("out{i}"),
        OperandRole::Scratch => "scr".into(),
    }
}

/// One job as a line (without the leading job id).
pub fn job_line(p: &Program, job: &Job) -> String {
    match job {
        Job::Dma(d) => format!(
            "dma {} t{} {} {} -> {} bytes={:#x} rows={} sstride={:#x} dstride={:#x}",
            engine_name(d.engine),
            d.transfer.0,
            match d.direction {
                Direction::In => "in",
                Direction::Out => "out",
            },
            addr(p, d.src),
            addr(p, d.dst),
            d.bytes,
            d.rows,
            d.src_stride,
            d.dst_stride
        ),
        Job::DmaWait { engine, transfer } => {
            format!("wait {} t{}", engine_name(*engine), transfer.0)
        }
        Job::Ne16Wait { slot } => format!("ne16-wait s{slot}"),
        Job::Barrier => "barrier".into(),
        Job::Kernel(k) => {
            let g = &k.geometry;
            let mut s = format!(
                "kernel {} {}{} {} {} {} tile {}/{} out={}+{} in={}+{} pad={},{},{},{} oc={}+{}",
                k.kernel.name(),
                k.engine,
                k.ne16_slot.map(|s| format!(" s{s}")).unwrap_or_default(),
                k.layer,
                k.node,
                k.precision,
                g.index,
                g.count,
                dims(&g.out_origin),
                dims(&g.out_shape),
                dims(&g.in_origin),
                dims(&g.in_shape),
                g.pad[0],
                g.pad[1],
                g.pad[2],
                g.pad[3],
                g.out_channels.0,
                g.out_channels.1
            );
            for o in &k.operands {
                let _ = write!(
                    s,
                    " {}={}:{}{}/{}",
                    role(o.role),
                    addr(p, o.addr),
                    o.dtype,
                    dims(&o.shape),
                    dims(&o.strides)
                );
            }
            let _ = write!(
                s,
                " macs={} bytes={} cycles={}",
                k.macs, k.bytes_touched, k.cycles
            );
            s
        }
    }
}

/// The whole Program as text.
pub fn print_program(p: &Program) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "program {} target={} jobs={} buffers={} layers={} cycles={}",
        q(&p.name),
        p.target,
        p.jobs.len(),
        p.buffers.len(),
        p.layers.len(),
        p.modeled_cycles
    );
    for u in &p.memory {
        let _ = writeln!(
            s,
            "memory {} usable={:#x} lower_bound={:#x} peak={:#x}",
            level_name(u.level),
            u.usable,
            u.lower_bound,
            u.peak
        );
    }
    for io in &p.inputs {
        let _ = writeln!(
            s,
            "input {} {} {}{} {}",
            q(&io.name),
            io.value,
            io.dtype,
            dims(&io.shape),
            io.buffer
        );
    }
    for io in &p.outputs {
        let _ = writeln!(
            s,
            "output {} {} {}{} {}",
            q(&io.name),
            io.value,
            io.dtype,
            dims(&io.shape),
            io.buffer
        );
    }
    for (id, b) in p.buffers.iter() {
        let _ = writeln!(
            s,
            "buffer {id} {} @{:#x} +{:#x} align={} {:?} {} live={}..{} {}{}",
            level_name(b.level),
            b.offset,
            b.bytes,
            b.align,
            b.kind,
            b.dtype,
            b.live.0,
            b.live.1,
            q(&b.name),
            b.value.map(|v| format!(" {v}")).unwrap_or_default()
        );
    }
    for (id, l) in p.layers.iter() {
        let _ = writeln!(
            s,
            "layer {id} {} op={} engine={} kernel={} {} block={} jobs={}..{} macs={} tiles={} tile={} l1_min={:#x} l2_min={:#x} l1_used={:#x} cycles={} reason={}",
            q(&l.name),
            l.op,
            l.engine,
            l.kernel.map(|k| k.name()).unwrap_or("-"),
            l.precision,
            q(&l.block),
            l.jobs.0,
            l.jobs.1,
            l.macs,
            l.tiles,
            dims(&l.tile),
            l.l1_min,
            l.l2_min,
            l.l1_used,
            l.modeled_cycles,
            q(&l.placement_reason)
        );
    }
    for (id, j) in p.jobs.iter() {
        let _ = writeln!(s, "{id} {}", job_line(p, j));
    }
    s
}
