//! Where tensors stored outside the model file come from.
//!
//! The importer itself never touches the file system: it asks an
//! [`ExternalData`] for the bytes. [`DirExternalData`] is the one
//! implementation that reads files, relative to the model's directory, and
//! it is the only file access in this crate.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Component, Path, PathBuf};

/// Source of external tensor data (`data_location = EXTERNAL`).
pub trait ExternalData {
    /// Returns `length` bytes (or everything to the end with `None`) of
    /// `location` starting at byte `offset`. The importer always checks the
    /// result's length against the tensor's declared size.
    fn read(&self, location: &str, offset: u64, length: Option<u64>) -> Result<Vec<u8>, String>;
}

/// For models that must be self-contained (and for fuzzing): every request fails.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoExternalData;

impl ExternalData for NoExternalData {
    fn read(&self, location: &str, _offset: u64, _length: Option<u64>) -> Result<Vec<u8>, String> {
        Err(format!(
            "external data file '{location}' is not available (no model directory given)"
        ))
    }
}

/// Reads external data files relative to `dir` (the model's directory).
/// Absolute paths and paths that leave `dir` (`..`, symlinks pointing out)
/// are rejected.
#[derive(Debug, Clone)]
pub struct DirExternalData {
    pub dir: PathBuf,
}

impl DirExternalData {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        DirExternalData { dir: dir.into() }
    }

    fn resolve(&self, location: &str) -> Result<PathBuf, String> {
        let rel = Path::new(location);
        if location.is_empty() {
            return Err("empty external data location".into());
        }
        for c in rel.components() {
            match c {
                Component::Normal(_) | Component::CurDir => {}
                Component::ParentDir => {
                    return Err(format!(
                        "external data location '{location}' leaves the model directory ('..')"
                    ))
                }
                Component::RootDir | Component::Prefix(_) => {
                    return Err(format!(
                        "external data location '{location}' is an absolute path; it must be relative to the model directory"
                    ))
                }
            }
        }
        let path = self.dir.join(rel);
        let dir = self
            .dir
            .canonicalize()
            .map_err(|e| format!("model directory '{}': {e}", self.dir.display()))?;
        let real = path
            .canonicalize()
            .map_err(|e| format!("external data file '{}': {e}", path.display()))?;
        if !real.starts_with(&dir) {
            return Err(format!(
                "external data location '{location}' resolves outside the model directory"
            ));
        }
        Ok(real)
    }
}

impl ExternalData for DirExternalData {
    fn read(&self, location: &str, offset: u64, length: Option<u64>) -> Result<Vec<u8>, String> {
        let path = self.resolve(location)?;
        let shown = path.display();
        let mut file = File::open(&path).map_err(|e| format!("cannot open '{shown}': {e}"))?;
        let size = file
            .metadata()
            .map_err(|e| format!("cannot stat '{shown}': {e}"))?
            .len();
        let available = size.checked_sub(offset).ok_or_else(|| {
            format!("offset {offset} is past the end of '{shown}' ({size} bytes)")
        })?;
        let length = length.unwrap_or(available);
        if length > available {
            return Err(format!(
                "'{shown}' has {size} bytes, but {length} bytes at offset {offset} were asked for"
            ));
        }
        // Bounded by the file size checked above.
        let len =
            usize::try_from(length).map_err(|_| format!("{length} bytes do not fit in memory"))?;
        file.seek(SeekFrom::Start(offset))
            .map_err(|e| format!("cannot seek in '{shown}': {e}"))?;
        let mut buf = vec![0u8; len];
        file.read_exact(&mut buf)
            .map_err(|e| format!("cannot read '{shown}': {e}"))?;
        Ok(buf)
    }
}
