//! Chrome / Perfetto trace (trace.json): one track (tid) per engine, `ph: "X"`
//! complete events in µs.

use crate::SimReport;
use serde_json::{json, Value};

/// The trace of a simulation as deterministic JSON (`serde_json::Value` maps
/// are ordered by key; events are in simulation order).
pub fn chrome_trace(r: &SimReport) -> String {
    let us = |c: u64| c as f64 * 1e6 / r.frequency_hz.max(1) as f64;
    let mut events: Vec<Value> = Vec::with_capacity(r.trace.len() + r.tracks.len() + 1);
    events.push(json!({
        "name": "process_name", "ph": "M", "pid": 0, "tid": 0,
        "args": {"name": format!("{} on {}", r.program, r.target)}
    }));
    for (i, name) in r.tracks.iter().enumerate() {
        events.push(json!({
            "name": "thread_name", "ph": "M", "pid": 0, "tid": i,
            "args": {"name": name}
        }));
        events.push(json!({
            "name": "thread_sort_index", "ph": "M", "pid": 0, "tid": i,
            "args": {"sort_index": i}
        }));
    }
    for e in &r.trace {
        events.push(json!({
            "name": e.name,
            "cat": r.tracks.get(e.track).copied().unwrap_or("engine"),
            "ph": "X",
            "ts": us(e.start),
            "dur": us(e.dur),
            "pid": 0,
            "tid": e.track,
            "args": {"layer": e.layer, "start_cycle": e.start, "cycles": e.dur}
        }));
    }
    let doc = json!({
        "traceEvents": events,
        "displayTimeUnit": "ms",
        "otherData": {
            "target": r.target,
            "frequency_hz": r.frequency_hz,
            "total_cycles": r.total_cycles
        }
    });
    serde_json::to_string(&doc).unwrap_or_default()
}
