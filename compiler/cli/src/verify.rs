//! `gapc compile --verify`: build the emitted C on the host, run it on
//! inputs, and require its outputs to equal the quantized reference
//! interpreter's bit for bit, its job log to equal the Program, and the same
//! again under AddressSanitizer/UBSan.

use anyhow::{bail, Context, Result};
use gapc_codegen::host::{self, Build};
use gapc_ir::{Data, Tensor, ValueId};
use gapc_program::Program;
use gapc_quant::QuantizedGraph;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// What a passing verification checked.
#[derive(Debug)]
pub struct Verified {
    /// (output name, bytes compared) per output.
    pub outputs: Vec<(String, usize)>,
    pub jobs: usize,
    pub builds: Vec<&'static str>,
}

/// Little-endian bytes of a tensor in its own element type.
pub fn tensor_bytes(t: &Tensor) -> Vec<u8> {
    let mut o = Vec::new();
    match t.data() {
        Data::F32(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::F64(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::F16(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::BF16(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::I8(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::U8(x) => o.extend_from_slice(x),
        Data::I16(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::U16(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::I32(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::U32(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::I64(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::U64(x) => x.iter().for_each(|e| o.extend(e.to_le_bytes())),
        Data::Bool(x) => x.iter().for_each(|e| o.push(u8::from(*e))),
    }
    o
}

/// The reference's value of every Program output, in its storage type.
fn reference_outputs(
    p: &Program,
    qg: &QuantizedGraph,
    inputs: &[(String, Tensor)],
) -> Result<Vec<Tensor>> {
    let want: Vec<ValueId> = p.outputs.iter().map(|o| o.value).collect();
    let mut got: BTreeMap<ValueId, Tensor> = BTreeMap::new();
    let g = &qg.graph;
    gapc_quant::run_reference(qg, inputs, &mut |n, outs| {
        for (o, t) in g.node(n).outputs.iter().zip(outs) {
            if want.contains(o) {
                got.insert(*o, t.clone());
            }
        }
    })
    .context("the quantized reference interpreter failed")?;
    want.iter()
        .zip(&p.outputs)
        .map(|(v, io)| {
            got.remove(v).with_context(|| {
                format!(
                    "output '{}' is not computed by a node of the quantized graph",
                    io.name
                )
            })
        })
        .collect()
}

/// The first element where two byte images of `elem`-byte elements differ,
/// and how many differ.
fn mismatch(a: &[u8], b: &[u8], elem: usize) -> Option<(usize, usize)> {
    let elem = elem.max(1);
    let mut first = None;
    let mut count = 0;
    for (i, (x, y)) in a.chunks(elem).zip(b.chunks(elem)).enumerate() {
        if x != y {
            count += 1;
            first.get_or_insert(i);
        }
    }
    first.map(|f| (f, count))
}

/// Builds `files` (the emitted `OUT/c/`) on the host, runs them on `inputs`
/// (graph inputs by name, f32), and compares with the reference.
pub fn verify(
    p: &Program,
    qg: &QuantizedGraph,
    files: &[(PathBuf, Vec<u8>)],
    inputs: &[(String, Tensor)],
    sanitize: bool,
) -> Result<Verified> {
    let expected = reference_outputs(p, qg, inputs)?;
    let mut raw_inputs = Vec::new();
    for io in &p.inputs {
        let (_, t) = inputs
            .iter()
            .find(|(n, _)| *n == io.name)
            .with_context(|| format!("no verification input for '{}'", io.name))?;
        // Index inputs: the program stores 64-bit indices as int32.
        if let (Data::I64(x), gapc_ir::DType::I32) = (t.data(), io.dtype) {
            let mut b = Vec::with_capacity(x.len() * 4);
            for &v in x {
                let n = i32::try_from(v).with_context(|| {
                    format!("input '{}': index {v} does not fit int32", io.name)
                })?;
                b.extend(n.to_le_bytes());
            }
            raw_inputs.push(b);
            continue;
        }
        if t.dtype() != io.dtype {
            bail!(
                "input '{}' is {} but the program reads {}",
                io.name,
                t.dtype(),
                io.dtype
            );
        }
        raw_inputs.push(tensor_bytes(t));
    }
    let dir = tempdir()?;
    host::write_files(&dir, files)?;
    let weights = files
        .iter()
        .any(|(f, _)| f.as_os_str() == "weights.bin")
        .then(|| dir.join("weights.bin"));
    let mut builds = vec![Build::Plain];
    if sanitize {
        builds.push(Build::Sanitize);
    }
    let mut checked = Vec::new();
    for b in &builds {
        let exe = host::build(&dir, *b)?;
        let run = host::run(&dir, &exe, weights.as_deref(), &raw_inputs, p.outputs.len())?;
        gapc_codegen::joblog::check(p, &run.log, p.jobs.len()).map_err(|e| {
            anyhow::anyhow!("{}: the job log differs from the Program: {e}", b.target())
        })?;
        checked.clear();
        for ((io, want), got) in p.outputs.iter().zip(&expected).zip(&run.outputs) {
            if want.dtype() != io.dtype {
                bail!(
                    "output '{}': the reference stores it as {}, the program as {}",
                    io.name,
                    want.dtype(),
                    io.dtype
                );
            }
            let want = tensor_bytes(want);
            if want.len() != got.len() {
                bail!(
                    "{}: output '{}' has {} bytes, the reference {}",
                    b.target(),
                    io.name,
                    got.len(),
                    want.len()
                );
            }
            if let Some((first, count)) = mismatch(&want, got, io.dtype.size_bytes()) {
                let e = io.dtype.size_bytes();
                bail!(
                    "{}: output '{}' differs from the quantized reference in {count} of {} elements; \
                     first at element {first}: emitted {:02x?}, reference {:02x?}",
                    b.target(),
                    io.name,
                    want.len() / e.max(1),
                    &got[first * e..(first + 1) * e],
                    &want[first * e..(first + 1) * e]
                );
            }
            checked.push((io.name.clone(), want.len()));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(Verified {
        outputs: checked,
        jobs: p.jobs.len(),
        builds: builds.iter().map(|b| b.target()).collect(),
    })
}

/// A fresh directory under the system temp dir (removed on success; kept
/// for inspection when verification fails).
fn tempdir() -> Result<PathBuf> {
    let base = std::env::temp_dir();
    for i in 0..1000u32 {
        let d = base.join(format!("gapc-verify-{}-{i}", std::process::id()));
        if std::fs::create_dir(&d).is_ok() {
            return Ok(d);
        }
    }
    bail!("cannot create a directory under {}", base.display())
}
