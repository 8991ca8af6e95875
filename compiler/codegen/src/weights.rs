//! The bytes of every Weights buffer, packed into one blob in buffer order.
//!
//! A buffer's bytes are produced only from what the Program and the Graph
//! state exactly: a graph constant (`Buffer.value`) stored in its own type or
//! converted to a float type (f32 -> f16/bf16 round to nearest even, as
//! everywhere in gapc). Anything else — NE16-packed weights, int8 weights of a
//! float constant, requantization parameters — is the quantizer's output and
//! is an error (or zeros, when asked for a schedule-only build).

use crate::numbers::Numbers;
use crate::{CodegenError, UnknownWeights};
use gapc_ir::{DType, Data, Graph, NodeId, Tensor};
use gapc_program::{BufferId, BufferKind, KernelKind, Program};
use std::collections::BTreeMap;

/// Alignment of each buffer's bytes inside the blob.
pub const BLOB_ALIGN: u64 = 8;

pub struct BlobEntry {
    pub buffer: BufferId,
    pub blob_offset: u64,
    pub bytes: u64,
    /// False when the bytes are zeros standing in for unknown data.
    pub exact: bool,
}

pub struct Blob {
    pub bytes: Vec<u8>,
    pub entries: Vec<BlobEntry>,
}

pub fn build_blob(
    p: &Program,
    g: &Graph,
    numbers: Option<&Numbers>,
    unknown: UnknownWeights,
) -> Result<Blob, CodegenError> {
    let mut blob = Blob {
        bytes: Vec::new(),
        entries: Vec::new(),
    };
    let kernel_of: BTreeMap<NodeId, KernelKind> = p
        .layers
        .values()
        .filter_map(|l| Some((*l.nodes.first()?, l.kernel?)))
        .collect();
    // Output-channel ranges the node's kernel jobs compute: NE16's layouts
    // group channels per job, so they are packed per range.
    let mut chan_tiles: BTreeMap<NodeId, Vec<(u64, u64)>> = BTreeMap::new();
    for j in p.jobs.values() {
        if let gapc_program::Job::Kernel(k) = j {
            let t = chan_tiles.entry(k.node).or_default();
            if !t.contains(&k.geometry.out_channels) {
                t.push(k.geometry.out_channels);
            }
        }
    }
    for (id, b) in p.buffers.iter() {
        if b.kind != BufferKind::Weights {
            continue;
        }
        let bytes = match (b.packed_for, numbers) {
            (Some((n, role)), Some(num)) => match kernel_of.get(&n) {
                Some(&k) => num
                    .packed_bytes(
                        n,
                        role,
                        k,
                        b.bytes,
                        chan_tiles.get(&n).map(|v| v.as_slice()).unwrap_or(&[]),
                    )
                    .map_err(|e| format!("node '{}': {e}", g.node(n).name)),
                None => Err(format!("node {n} has no layer")),
            },
            (Some(_), None) => {
                Err("planner-packed data (weights/parameters) needs the quantizer's tables".into())
            }
            // A constant in the type the buffer stores: the quantizer's form
            // when it converted it (int8 operands of int8 nodes), else the graph's.
            (None, Some(num)) => match b.value.and_then(|v| num.constant_as(v, b.dtype)) {
                Some(t) => tensor_bytes(t, b.dtype),
                // Folded into a scale: no kernel reads these bytes.
                _ if b.value.is_some_and(|v| num.folded_constant(v)) => {
                    Ok(vec![0u8; b.bytes as usize])
                }
                _ => constant_bytes(g, b.value, b.dtype),
            },
            (None, None) => constant_bytes(g, b.value, b.dtype),
        };
        let data = match bytes {
            // Buffers are rounded up to the planner's alignment: zero tail.
            Ok(mut d) if d.len() as u64 <= b.bytes && b.bytes - d.len() as u64 <= 16 => {
                d.resize(b.bytes as usize, 0);
                Ok(d)
            }
            Ok(d) => Err(format!(
                "the constant has {} bytes as {}, the buffer {}",
                d.len(),
                b.dtype,
                b.bytes
            )),
            Err(reason) => Err(reason),
        };
        let (data, exact) = match (data, unknown) {
            (Ok(d), _) => (d, true),
            (Err(_), UnknownWeights::Zero) => (vec![0u8; b.bytes as usize], false),
            (Err(reason), UnknownWeights::Error) => {
                return Err(CodegenError::UnknownWeights {
                    buffer: id.to_string(),
                    name: b.name.clone(),
                    kind: format!("{:?} {}", b.kind, b.dtype),
                    reason,
                })
            }
        };
        let off = (blob.bytes.len() as u64).div_ceil(BLOB_ALIGN) * BLOB_ALIGN;
        blob.bytes.resize(off as usize, 0);
        blob.bytes.extend_from_slice(&data);
        blob.entries.push(BlobEntry {
            buffer: id,
            blob_offset: off,
            bytes: b.bytes,
            exact,
        });
    }
    Ok(blob)
}

/// Little-endian bytes of constant `v` stored as `dtype`.
fn constant_bytes(g: &Graph, v: Option<gapc_ir::ValueId>, dtype: DType) -> Result<Vec<u8>, String> {
    let v = v.ok_or_else(|| {
        "it names no graph value (planner-packed data: weights/parameters from quantization)"
            .to_string()
    })?;
    let t: &Tensor = g
        .const_data(v)
        .ok_or_else(|| format!("value {v} is not a constant"))?;
    tensor_bytes(t, dtype).map_err(|e| format!("value {v}: {e}"))
}

/// Little-endian bytes of `t` stored as `dtype`: its own type as it is,
/// f32 rounded to f16/bf16 (RNE), 64-bit indices narrowed to int32.
fn tensor_bytes(t: &Tensor, dtype: DType) -> Result<Vec<u8>, String> {
    match (t.data(), dtype) {
        (d, dt) if d.dtype() == dt => Ok(d.to_le_bytes()),
        (Data::F32(x), DType::F16) => Ok(x
            .iter()
            .flat_map(|e| half::f16::from_f32(*e).to_le_bytes())
            .collect()),
        (Data::F32(x), DType::BF16) => Ok(x
            .iter()
            .flat_map(|e| half::bf16::from_f32(*e).to_le_bytes())
            .collect()),
        (Data::I64(x), DType::I32) => {
            let mut o = Vec::with_capacity(4 * x.len());
            for e in x {
                let n =
                    i32::try_from(*e).map_err(|_| format!("{e} does not fit the int32 storage"))?;
                o.extend(n.to_le_bytes());
            }
            Ok(o)
        }
        (d, dt) => Err(format!(
            "it holds {} data and the buffer stores {dt}: a quantized form the quantizer supplies",
            data_name(d)
        )),
    }
}

fn data_name(d: &Data) -> &'static str {
    match d {
        Data::F32(_) => "f32",
        Data::F64(_) => "f64",
        Data::F16(_) => "f16",
        Data::BF16(_) => "bf16",
        Data::I8(_) => "i8",
        Data::U8(_) => "u8",
        Data::I16(_) => "i16",
        Data::U16(_) => "u16",
        Data::I32(_) => "i32",
        Data::U32(_) => "u32",
        Data::I64(_) => "i64",
        Data::U64(_) => "u64",
        Data::Bool(_) => "bool",
    }
}
