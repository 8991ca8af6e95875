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
    t.data().to_le_bytes()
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
    let graph_outputs = gapc_quant::run_reference(qg, inputs, &mut |n, outs| {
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
            // Outputs no node computes (inputs, constants) are among the
            // graph outputs the reference returns.
            let direct = || {
                graph_outputs
                    .iter()
                    .find(|(name, _)| *name == io.name)
                    .map(|(_, t)| t.clone())
            };
            got.remove(v).or_else(direct).with_context(|| {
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
    verify_all(p, qg, Some(files), None, inputs, sanitize)
}

/// [`verify`] for the C files (`OUT/c/`) and/or the Rust crate
/// (`OUT/rust/`, built with `cargo --offline`).
pub fn verify_all(
    p: &Program,
    qg: &QuantizedGraph,
    c_files: Option<&[(PathBuf, Vec<u8>)]>,
    rust_files: Option<&[(PathBuf, Vec<u8>)]>,
    inputs: &[(String, Tensor)],
    sanitize: bool,
) -> Result<Verified> {
    // Every graph output must be a Program output, or nothing checks it.
    for &o in &qg.graph.outputs {
        if !p.outputs.iter().any(|io| io.value == o) {
            bail!(
                "graph output '{}' has no buffer in the program (it is an input, a constant or \
                 a view of one), so the emitted code does not produce it",
                qg.graph.value(o).name
            );
        }
    }
    let expected = reference_outputs(p, qg, inputs)?;
    let raw_inputs = raw_inputs(p, inputs)?;
    let dir = tempdir()?;
    let mut checked = Vec::new();
    let mut done: Vec<&'static str> = Vec::new();
    if let Some(files) = c_files {
        let cdir = dir.join("c");
        host::write_files(&cdir, files)?;
        let weights = files
            .iter()
            .any(|(f, _)| f.as_os_str() == "weights.bin")
            .then(|| cdir.join("weights.bin"));
        let mut builds = vec![Build::Plain];
        if sanitize {
            builds.push(Build::Sanitize);
        }
        for b in builds {
            let exe = host::build(&cdir, b)?;
            let run = host::run(
                &cdir,
                &exe,
                weights.as_deref(),
                &raw_inputs,
                p.outputs.len(),
            )?;
            gapc_codegen::joblog::check(p, &run.log, p.jobs.len()).map_err(|e| {
                anyhow::anyhow!("{}: the job log differs from the Program: {e}", b.target())
            })?;
            checked = compare(b.target(), p, &expected, &run.outputs)?;
            done.push(b.target());
        }
    }
    if let Some(files) = rust_files {
        let (outs, log) = run_rust(&dir.join("rust"), files, &raw_inputs, p.outputs.len())?;
        let (want, _) = gapc_codegen::joblog::expected(p, p.jobs.len());
        let got: Vec<&str> = log.lines().collect();
        if let Some(i) = (0..want.len().max(got.len()))
            .find(|&i| got.get(i) != want.get(i).map(String::as_str).as_ref())
        {
            bail!(
                "rust crate: the job log differs from the Program at line {i}: expected {:?}, logged {:?}",
                want.get(i),
                got.get(i)
            );
        }
        checked = compare("rust crate", p, &expected, &outs)?;
        done.push("rust crate");
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(Verified {
        outputs: checked,
        jobs: p.jobs.len(),
        builds: done,
    })
}

/// The raw bytes of every Program input (64-bit indices narrowed to the
/// program's int32).
fn raw_inputs(p: &Program, inputs: &[(String, Tensor)]) -> Result<Vec<Vec<u8>>> {
    let mut raw = Vec::new();
    for io in &p.inputs {
        let (_, t) = inputs
            .iter()
            .find(|(n, _)| *n == io.name)
            .with_context(|| format!("no verification input for '{}'", io.name))?;
        raw.push(storage_bytes(t, io.dtype).with_context(|| format!("input '{}'", io.name))?);
    }
    Ok(raw)
}

/// `t`'s bytes in the program's storage type: the same type, 64-bit
/// integers narrowed to the int32 the planner stores them in, or booleans
/// as bytes.
fn storage_bytes(t: &Tensor, storage: gapc_ir::DType) -> Result<Vec<u8>> {
    if let (Data::I64(x), gapc_ir::DType::I32) = (t.data(), storage) {
        let mut b = Vec::with_capacity(x.len() * 4);
        for &v in x {
            let n = i32::try_from(v).with_context(|| format!("{v} does not fit int32"))?;
            b.extend(n.to_le_bytes());
        }
        return Ok(b);
    }
    // Booleans are stored one byte each, 0 or 1.
    let bool_as_u8 = t.dtype() == gapc_ir::DType::Bool && storage == gapc_ir::DType::U8;
    if t.dtype() != storage && !bool_as_u8 {
        bail!("it is {} but the program stores {storage}", t.dtype());
    }
    Ok(tensor_bytes(t))
}

/// One run's outputs against the reference's, byte for byte.
fn compare(
    what: &str,
    p: &Program,
    expected: &[Tensor],
    got: &[Vec<u8>],
) -> Result<Vec<(String, usize)>> {
    let mut checked = Vec::new();
    for ((io, want), got) in p.outputs.iter().zip(expected).zip(got) {
        let want = storage_bytes(want, io.dtype)
            .with_context(|| format!("output '{}' of the quantized reference", io.name))?;
        if want.len() != got.len() {
            bail!(
                "{what}: output '{}' has {} bytes, the reference {}",
                io.name,
                got.len(),
                want.len()
            );
        }
        if let Some((first, count)) = mismatch(&want, got, io.dtype.size_bytes()) {
            let e = io.dtype.size_bytes();
            bail!(
                "{what}: output '{}' differs from the quantized reference in {count} of {} elements; \
                 first at element {first}: emitted {:02x?}, reference {:02x?}",
                io.name,
                want.len() / e.max(1),
                &got[first * e..(first + 1) * e],
                &want[first * e..(first + 1) * e]
            );
        }
        checked.push((io.name.clone(), want.len()));
    }
    Ok(checked)
}

/// Builds the emitted Rust crate in `dir` with `cargo run --offline
/// --release --example host` and runs it: (outputs, job log).
fn run_rust(
    dir: &std::path::Path,
    files: &[(PathBuf, Vec<u8>)],
    inputs: &[Vec<u8>],
    outputs: usize,
) -> Result<(Vec<Vec<u8>>, String)> {
    host::write_files(dir, files)?;
    let mut args: Vec<PathBuf> = vec![dir.join("weights.bin"), dir.join("jobs.log")];
    for (i, b) in inputs.iter().enumerate() {
        let f = dir.join(format!("in{i}.raw"));
        std::fs::write(&f, b).with_context(|| format!("cannot write {}", f.display()))?;
        args.push(f);
    }
    let outs: Vec<PathBuf> = (0..outputs)
        .map(|i| dir.join(format!("out{i}.raw")))
        .collect();
    args.extend(outs.iter().cloned());
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let r = std::process::Command::new(&cargo)
        .current_dir(dir)
        .env("CARGO_TARGET_DIR", dir.join("target"))
        .args([
            "run",
            "--offline",
            "--release",
            "--quiet",
            "--example",
            "host",
            "--",
        ])
        .args(&args)
        .output()
        .with_context(|| format!("cannot run `{cargo}` to build the emitted Rust crate"))?;
    if !r.status.success() {
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&r.stdout),
            String::from_utf8_lossy(&r.stderr)
        );
        let head: Vec<&str> = text.lines().take(40).collect();
        bail!(
            "the emitted Rust crate failed to build or run:\n{}",
            head.join("\n")
        );
    }
    let mut got = Vec::new();
    for o in &outs {
        got.push(std::fs::read(o).with_context(|| format!("cannot read {}", o.display()))?);
    }
    let log = std::fs::read_to_string(dir.join("jobs.log")).context("no Rust job log")?;
    Ok((got, log))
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
