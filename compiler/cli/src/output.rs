//! Writing a set of output files so that a failure leaves nothing half-written.
//!
//! Files are first written into a fresh temporary directory beside the
//! destination; only when all are complete are they renamed into place.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// Writes `files` (relative path, contents) under `dir`, creating it.
pub fn write_files_atomically(dir: &Path, files: &[(PathBuf, Vec<u8>)]) -> Result<()> {
    let parent = dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)
        .with_context(|| format!("cannot create directory '{}'", parent.display()))?;
    let stem = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = parent.join(format!(".{stem}.gapc-tmp-{}", std::process::id()));
    let result = (|| -> Result<()> {
        for (rel, bytes) in files {
            let path = tmp.join(rel);
            if let Some(p) = path.parent() {
                std::fs::create_dir_all(p)
                    .with_context(|| format!("cannot create directory '{}'", p.display()))?;
            }
            std::fs::write(&path, bytes)
                .with_context(|| format!("cannot write '{}'", path.display()))?;
        }
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output directory '{}'", dir.display()))?;
        for (rel, _) in files {
            let to = dir.join(rel);
            if let Some(p) = to.parent() {
                std::fs::create_dir_all(p)
                    .with_context(|| format!("cannot create directory '{}'", p.display()))?;
            }
            std::fs::rename(tmp.join(rel), &to)
                .with_context(|| format!("cannot move output into '{}'", to.display()))?;
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&tmp);
    result
}
