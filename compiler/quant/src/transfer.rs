//! Calibrating at one set of dim bindings and quantizing at another.
//!
//! A model with symbolic dims (DEVO's update graph: `edges`) is canonicalized
//! with fixed dims, so a graph bound at `edges = 4848` cannot run calibration
//! samples with 424 edges. The per-value statistics do not depend on the
//! bound dims, though: the same model canonicalized twice has the same value
//! names (checked in `tests/transfer.rs` for TinyDEVO at 424, 1616 and 4848
//! edges), so calibration runs on a graph bound at the data's dims and its
//! statistics move to the graph bound at the compile dims by value name.
//!
//! [`dims_of_samples`] finds the data's dims, [`transfer_calibration`] moves
//! the statistics, [`quantize_transferred`] does both steps of quantization
//! and names every value an int8 node needs that has no statistics.

use crate::calibrate::{Calibration, ValueStats};
use crate::policy::{assign, Prec};
use crate::ptq::{quantize, QuantizedGraph};
use crate::{QuantError, QuantOptions};
use gapc_ir::{Dim, Graph, Tensor, ValueId};
use std::collections::BTreeMap;

/// The symbolic dims of `imported`'s inputs (before canonicalization) as the
/// samples bind them. A sample tensor may lack a leading batch axis of 1 (as
/// `--calib` files store them). Inputs a sample does not give are skipped;
/// two different extents for one name (across inputs or samples) are an error.
pub fn dims_of_samples(
    imported: &Graph,
    samples: &[Vec<(String, Tensor)>],
) -> Result<BTreeMap<String, usize>, QuantError> {
    // name → (extent, where it was first seen)
    let mut bound: BTreeMap<String, (usize, String)> = BTreeMap::new();
    for (i, sample) in samples.iter().enumerate() {
        for &v in &imported.inputs {
            let val = imported.value(v);
            let Some(dims) = val.ty.shape.dims() else {
                continue;
            };
            let Some((_, t)) = sample.iter().find(|(n, _)| *n == val.name) else {
                continue;
            };
            let mut got = t.dims().to_vec();
            if got.len() + 1 == dims.len() {
                got.insert(0, 1);
            }
            if got.len() != dims.len() {
                return Err(QuantError::Input(format!(
                    "sample {i}: input '{}' has shape {:?}, the model expects rank {} ({})",
                    val.name,
                    t.dims(),
                    dims.len(),
                    val.ty
                )));
            }
            for (axis, (d, &n)) in dims.iter().zip(&got).enumerate() {
                let Dim::Named(name) = d else { continue };
                let here = format!("sample {i}, input '{}' axis {axis}", val.name);
                match bound.get(name) {
                    Some((m, first)) if *m != n => {
                        return Err(QuantError::Input(format!(
                            "dim '{name}' is {m} at {first} but {n} at {here}: \
                             calibration samples must share their dims"
                        )));
                    }
                    Some(_) => {}
                    None => {
                        bound.insert(name.clone(), (n, here));
                    }
                }
            }
        }
    }
    Ok(bound.into_iter().map(|(k, (n, _))| (k, n)).collect())
}

/// What produces a value, for checking that two graphs are the same model;
/// `None` for a value nothing produces (left dangling by a rewrite).
fn origin(g: &Graph, v: ValueId) -> Option<String> {
    match g.value(v).producer() {
        Some(n) => Some(format!("{} ({})", g.node(n).name, g.node(n).op.name())),
        None if g.const_data(v).is_some() => Some("a constant".into()),
        None if g.inputs.contains(&v) => Some("a graph input".into()),
        None => None,
    }
}

/// The statistics of `cal` (calibrated on `from`) keyed by the values of
/// `to` with the same name. A value that is a constant in `from` (folded
/// there, computed in `to`: TinyDEVO's `ConstantOfShape` at 4848 edges)
/// gets the statistics of its data. Values of `to` with no match are left
/// out; [`quantize_transferred`] reports the ones it needs.
///
/// Errors when a name is produced by a different node (or op) in the two
/// graphs, or changes dtype: then they are not the same model.
pub fn transfer_calibration(
    cal: &Calibration,
    from: &Graph,
    to: &Graph,
) -> Result<Calibration, QuantError> {
    // Live values by name; a name held by two live values matches nothing.
    let mut by_name: BTreeMap<&str, Option<ValueId>> = BTreeMap::new();
    for (v, val) in from.values.iter() {
        if origin(from, v).is_some() {
            by_name
                .entry(val.name.as_str())
                .and_modify(|e| *e = None)
                .or_insert(Some(v));
        }
    }
    let mut out = Calibration {
        stats: BTreeMap::new(),
        samples: cal.samples,
    };
    for (v, val) in to.values.iter() {
        if !val.ty.dtype.is_float() || to.const_data(v).is_some() {
            continue;
        }
        let (Some(&Some(u)), Some(here)) = (by_name.get(val.name.as_str()), origin(to, v)) else {
            continue;
        };
        let there = origin(from, u).unwrap_or_default();
        // Folded to a constant in the calibration graph only: same value.
        let folded_there = from.const_data(u).is_some() && val.producer().is_some();
        let same_producer = here == there || folded_there;
        if !same_producer || from.value(u).ty.dtype != val.ty.dtype {
            return Err(QuantError::Input(format!(
                "value '{}' is {} ({}) in the calibration graph but {} ({}) in the graph to \
                 quantize: they are not the same model",
                val.name,
                there,
                from.value(u).ty.dtype,
                here,
                val.ty.dtype
            )));
        }
        if let Some(st) = cal.get(u) {
            out.stats.insert(v, st.clone());
        } else if let Some(t) = from.const_data(u) {
            let Some(x) = t.as_f32() else { continue };
            let mut st = ValueStats::default();
            st.observe(x, t.dims());
            if st.seen {
                out.stats.insert(v, st);
            }
        }
    }
    Ok(out)
}

/// Quantizes `graph` (canonicalized at the compile dims) with calibration
/// `cal` taken on `calib_graph` (the same model canonicalized at the
/// calibration data's dims, see [`dims_of_samples`]): statistics move by
/// value name ([`transfer_calibration`]), the precisions come from
/// `opts.overrides` on `graph`. Every float activation an int8 node of
/// `graph` reads or writes must have statistics; the error names all that do
/// not, with the node that needs them.
pub fn quantize_transferred(
    graph: &Graph,
    calib_graph: &Graph,
    cal: &Calibration,
    opts: &QuantOptions,
) -> Result<QuantizedGraph, QuantError> {
    let moved = transfer_calibration(cal, calib_graph, graph)?;
    let assignment = assign(graph, &opts.overrides)?;
    let mut missing: BTreeMap<ValueId, String> = BTreeMap::new();
    for &n in graph.order() {
        if assignment.node.get(&n) != Some(&Prec::Int8) {
            continue;
        }
        let node = graph.node(n);
        for &v in node.inputs.iter().flatten().chain(&node.outputs) {
            let val = graph.value(v);
            if val.ty.dtype.is_float() && graph.const_data(v).is_none() && moved.get(v).is_none() {
                missing.entry(v).or_insert_with(|| graph.describe_node(n));
            }
        }
    }
    if !missing.is_empty() {
        let list: Vec<String> = missing
            .iter()
            .take(20)
            .map(|(&v, n)| format!("'{}' (int8 {n})", graph.value(v).name))
            .collect();
        let more = missing.len().saturating_sub(list.len());
        return Err(QuantError::Input(format!(
            "no calibration statistics for {} value(s) that int8 nodes need: {}{}; the \
             calibration graph has no value of that name or never computed it; help: \
             calibrate the same model, or run these nodes in fp16 (--precision GLOB=fp16)",
            missing.len(),
            list.join(", "),
            if more > 0 {
                format!(" and {more} more")
            } else {
                String::new()
            }
        )));
    }
    quantize(graph, &moved, &assignment, opts)
}
