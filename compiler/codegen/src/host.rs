//! Building and running an emitted `OUT/c/` on the host: `make -f
//! Makefile.host` (gcc, -Wall -Wextra -Werror), optionally the
//! AddressSanitizer/UBSan variant, then `main_host` on raw input files with
//! the job log on. Used by `gapc compile --verify` and the tests.

use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(Debug, thiserror::Error)]
pub enum HostError {
    #[error("`{tool}` is needed to build the emitted C on the host but cannot be run: {message}")]
    Tool { tool: String, message: String },
    #[error("building the emitted C failed (make -f Makefile.host {target}):\n{output}")]
    Build { target: String, output: String },
    #[error("{exe} failed ({status}):\n{output}")]
    Run {
        exe: String,
        status: String,
        output: String,
    },
    #[error("{path}: {message}")]
    Io { path: String, message: String },
}

fn io(path: &Path, e: std::io::Error) -> HostError {
    HostError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Which executable to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Build {
    Plain,
    Sanitize,
}

impl Build {
    pub fn target(self) -> &'static str {
        match self {
            Build::Plain => "main_host",
            Build::Sanitize => "main_host_sanitize",
        }
    }
}

/// Writes `files` under `dir` (creating subdirectories).
pub fn write_files(dir: &Path, files: &[(PathBuf, Vec<u8>)]) -> Result<(), HostError> {
    for (rel, bytes) in files {
        let path = dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| io(parent, e))?;
        }
        std::fs::write(&path, bytes).map_err(|e| io(&path, e))?;
    }
    Ok(())
}

/// `make -f Makefile.host <target>` in `dir`; the executable's path.
pub fn build(dir: &Path, which: Build) -> Result<PathBuf, HostError> {
    let out = Command::new("make")
        .arg("-s")
        .arg("-f")
        .arg("Makefile.host")
        .arg(which.target())
        .current_dir(dir)
        .output()
        .map_err(|e| HostError::Tool {
            tool: "make".into(),
            message: e.to_string(),
        })?;
    if !out.status.success() {
        return Err(HostError::Build {
            target: which.target().into(),
            output: format!(
                "{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            ),
        });
    }
    Ok(dir.join(which.target()))
}

/// What one host run produced.
pub struct HostRun {
    pub outputs: Vec<Vec<u8>>,
    pub log: String,
}

/// Runs `exe` on raw `inputs` (in Program input order), with the weights
/// blob when the build uses one; reads `outputs` raw outputs back.
pub fn run(
    dir: &Path,
    exe: &Path,
    weights: Option<&Path>,
    inputs: &[Vec<u8>],
    outputs: usize,
) -> Result<HostRun, HostError> {
    let mut args: Vec<PathBuf> = weights.iter().map(|w| w.to_path_buf()).collect();
    for (i, bytes) in inputs.iter().enumerate() {
        let path = dir.join(format!("in{i}.raw"));
        std::fs::write(&path, bytes).map_err(|e| io(&path, e))?;
        args.push(path);
    }
    let outs: Vec<PathBuf> = (0..outputs)
        .map(|i| dir.join(format!("out{i}.raw")))
        .collect();
    for o in &outs {
        let _ = std::fs::remove_file(o);
    }
    args.extend(outs.iter().cloned());
    let log = dir.join("jobs.log");
    // A program without jobs logs nothing and never opens the file: start
    // from an empty log rather than a missing (or stale) one.
    std::fs::write(&log, b"").map_err(|e| io(&log, e))?;
    let r = Command::new(exe)
        .args(&args)
        .env("GAPC_JOB_LOG", &log)
        .output()
        .map_err(|e| HostError::Tool {
            tool: exe.display().to_string(),
            message: e.to_string(),
        })?;
    if !r.status.success() {
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&r.stdout),
            String::from_utf8_lossy(&r.stderr)
        );
        // Sanitizer reports are long; the head names the fault.
        let head: String = text.lines().take(40).collect::<Vec<_>>().join("\n");
        return Err(HostError::Run {
            exe: exe.display().to_string(),
            status: r.status.to_string(),
            output: head,
        });
    }
    let mut got = Vec::new();
    for o in &outs {
        got.push(std::fs::read(o).map_err(|e| io(o, e))?);
    }
    Ok(HostRun {
        outputs: got,
        log: std::fs::read_to_string(&log).map_err(|e| io(&log, e))?,
    })
}
