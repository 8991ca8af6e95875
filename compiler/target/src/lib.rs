//! gapc target descriptions.
//!
//! A [`Target`] is deserialized from a TOML file (`targets/gap9.toml`, `targets/gap8.toml`,
//! embedded in the binary for [`Target::builtin`]) and validated once; afterwards the cost
//! helpers (`dma_cycles`, `ne16_conv_cycles`, ...) can rely on its invariants. This crate is
//! data only: deterministic, no printing, no file access except [`Target::from_file`].

mod dma;
mod error;
mod ne16;
mod schema;
mod validate;

pub use dma::Level;
pub use error::TargetError;
pub use ne16::Ne16Job;
pub use schema::*;

const GAP9_TOML: &str = include_str!("../../../targets/gap9.toml");
const GAP8_TOML: &str = include_str!("../../../targets/gap8.toml");

/// Names accepted by [`Target::builtin`], in a fixed order.
pub const BUILTIN_TARGETS: [&str; 2] = ["gap9", "gap8"];

impl Target {
    /// Parses and validates a target description.
    pub fn from_toml_str(text: &str) -> Result<Target, TargetError> {
        let target: Target = toml::from_str(text)?;
        validate::validate(&target)?;
        Ok(target)
    }

    /// One of the descriptions compiled into the binary: `"gap9"` or `"gap8"`.
    pub fn builtin(name: &str) -> Result<Target, TargetError> {
        match name {
            "gap9" => Self::from_toml_str(GAP9_TOML),
            "gap8" => Self::from_toml_str(GAP8_TOML),
            other => Err(TargetError::UnknownBuiltin(other.to_string())),
        }
    }

    /// The TOML text of a builtin target (for `--dump-target` style tooling).
    pub fn builtin_source(name: &str) -> Option<&'static str> {
        match name {
            "gap9" => Some(GAP9_TOML),
            "gap8" => Some(GAP8_TOML),
            _ => None,
        }
    }

    /// Reads, parses and validates a description from a file.
    pub fn from_file(path: impl AsRef<std::path::Path>) -> Result<Target, TargetError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| TargetError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// The operating point named by `clocks.default_point` (validated to exist).
    pub fn operating_point(&self) -> &OperatingPoint {
        let points = &self.clocks.points;
        points
            .iter()
            .find(|p| p.name == self.clocks.default_point)
            // validate() guarantees a match and a non-empty list.
            .unwrap_or(&points[0])
    }

    /// Cluster clock (Hz) of the default operating point; NE16 and the cluster DMA share it.
    pub fn cluster_hz(&self) -> u64 {
        self.operating_point().cluster_hz
    }

    /// Converts cluster cycles to seconds at the default operating point.
    pub fn cycles_to_seconds(&self, cycles: u64) -> f64 {
        cycles as f64 / self.cluster_hz() as f64
    }

    /// L1 bytes available to the planner (after stacks and runtime data).
    pub fn l1_usable_bytes(&self) -> u64 {
        self.memory.l1.usable_bytes
    }

    /// L2 bytes available to the planner (after code, runtime and FC stack).
    pub fn l2_usable_bytes(&self) -> u64 {
        self.memory.l2.usable_bytes
    }

    /// External L3 size in bytes (all of it is usable for data).
    pub fn l3_bytes(&self) -> u64 {
        self.memory.l3.size_bytes
    }

    /// Whether the target has an NE16 accelerator.
    pub fn has_ne16(&self) -> bool {
        self.ne16.is_some()
    }

    /// Hardware FPUs in the cluster; 0 means fp16/bf16 kernels are unavailable.
    pub fn fpu_count(&self) -> u32 {
        self.cluster.fpu_count
    }

    /// Whether fp16/bf16 cluster kernels can be placed on this target.
    pub fn fp16_available(&self) -> bool {
        self.cluster.fp16.support == Fp16Support::Hardware
    }
}
