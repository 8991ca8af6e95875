//! The serde schema of a target description file (`targets/*.toml`).
//!
//! Field meanings, units and sources are documented in `docs/targets.md`; every constant in
//! the TOML files carries a comment naming its source. Unknown fields are rejected so that a
//! typo cannot silently fall back to a default.

use serde::Deserialize;

/// A complete target description.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Short identifier, e.g. `"gap9"`.
    pub name: String,
    /// One-line human description.
    pub description: String,
    pub clocks: Clocks,
    pub memory: Memory,
    pub dma: Dma,
    pub cluster: Cluster,
    /// The NE16 accelerator; absent on targets without one (GAP8).
    #[serde(default)]
    pub ne16: Option<Ne16>,
    pub power: Power,
}

/// Operating points and which one the cost model uses.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Clocks {
    /// Name of the entry of `points` used by [`Target::cycles_to_seconds`].
    pub default_point: String,
    pub points: Vec<OperatingPoint>,
}

/// One frequency/voltage pair.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatingPoint {
    pub name: String,
    /// Cluster (and NE16, cluster DMA) clock in Hz.
    pub cluster_hz: u64,
    /// Fabric controller clock in Hz.
    pub fabric_hz: u64,
    /// Supply voltage in volts.
    pub voltage_v: f64,
}

/// The three memory levels.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Memory {
    pub l1: L1,
    pub l2: L2,
    pub l3: L3,
}

/// Cluster-shared tightly coupled data memory.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct L1 {
    /// Physical size in bytes.
    pub size_bytes: u64,
    /// Bytes left for the planner after stacks and runtime data.
    pub usable_bytes: u64,
    /// Number of word-interleaved banks.
    pub banks: u32,
    /// Width of one bank word in bytes.
    pub bank_width_bytes: u32,
    /// Load latency from a cluster core, in cycles.
    pub access_cycles: u32,
}

/// On-chip shared L2.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct L2 {
    pub size_bytes: u64,
    /// Bytes left for the planner after code, runtime and FC stack.
    pub usable_bytes: u64,
    /// Extra cycles of a cluster-core load that goes to L2 instead of L1.
    pub cluster_access_cycles: u32,
}

/// External RAM.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct L3 {
    /// Device kind, informational (e.g. `"HyperRAM"`).
    pub kind: String,
    pub size_bytes: u64,
}

/// The two DMA engines.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dma {
    /// Cluster DMA, L2 <-> L1.
    pub cluster: ClusterDma,
    /// Micro-DMA over the external-memory bus, L3 <-> L2.
    pub l3: L3Dma,
}

/// Cluster DMA (L2 <-> L1) cost parameters; all cycles are cluster cycles.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClusterDma {
    /// Sustained bytes per cluster cycle.
    pub bytes_per_cycle: f64,
    /// Fixed cost per command.
    pub setup_cycles: u32,
    /// Extra cost per row of a 2D transfer.
    pub row_cycles: u32,
    /// Number of transfers that can be outstanding at once.
    pub transfer_ids: u32,
    /// Largest byte count one command can move.
    pub max_bytes_per_transfer: u64,
}

/// L3 <-> L2 micro-DMA cost parameters.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct L3Dma {
    /// Sustained bandwidth in bytes per second.
    pub bandwidth_bytes_per_s: u64,
    /// Fixed cost per request, in cluster cycles.
    pub setup_cycles: u32,
    /// Extra cost per row of a 2D transfer, in cluster cycles.
    pub row_cycles: u32,
}

/// The compute cluster.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cluster {
    /// Cores that run kernel work.
    pub workers: u32,
    /// Extra cluster core that only dispatches (0 if the FC does it).
    pub controller_cores: u32,
    /// Hardware FPUs shared by the workers; 0 means no hardware floating point.
    pub fpu_count: u32,
    /// int8 lanes of the sdotp SIMD instructions.
    pub simd_int8_lanes: u32,
    /// fp16 lanes of the FPU SIMD instructions (0 without FPU).
    pub simd_fp16_lanes: u32,
    /// Cost of a team fork over all workers, cycles.
    pub fork_cycles: u32,
    /// Cost of a team barrier, cycles.
    pub barrier_cycles: u32,
    pub int8: Int8Kernels,
    pub fp16: Fp16Kernels,
}

/// Per-core inner-loop costs of the int8 cluster kernels.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Int8Kernels {
    /// Cycles of one 4x2 matmul step (4 input bytes for 4 outputs x 2 pixels).
    pub conv_step_cycles: u32,
    /// MACs done by one such step.
    pub conv_step_macs: u32,
    /// Loop entry/exit cycles per 4x2 output block.
    pub conv_block_overhead_cycles: u32,
    /// Cycles per byte written into the im2col buffer.
    pub im2col_cycles_per_byte: f64,
    /// Cycles of one matrix-vector step of the FC kernel.
    pub fc_step_cycles: u32,
    /// MACs done by one FC step.
    pub fc_step_macs: u32,
    /// Cycles per 4 elements per window tap of max/avg pooling.
    pub pool_cycles_per_4_elems: f64,
    /// Cycles per element of a requantizing elementwise add.
    pub add_cycles_per_elem: f64,
}

/// Whether fp16/bf16 kernels run in hardware.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fp16Support {
    /// FPUs execute fp16/bf16.
    Hardware,
    /// No hardware support; fp16 kernels are unavailable on this target.
    Unavailable,
}

/// fp16/bf16 kernel costs.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fp16Kernels {
    pub support: Fp16Support,
    /// fp16 MACs per cycle per worker with all workers busy (FPU sharing included).
    pub macs_per_cycle_per_core: f64,
    /// Cycles per softmax element (exp, sum, divide) on one core.
    pub softmax_cycles_per_elem: u32,
}

/// NE16 operating modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize)]
pub enum Ne16Mode {
    #[serde(rename = "conv3x3")]
    Conv3x3,
    #[serde(rename = "conv3x3_dw")]
    Conv3x3Dw,
    #[serde(rename = "conv1x1")]
    Conv1x1,
    #[serde(rename = "linear")]
    Linear,
}

/// The NE16 accelerator: capabilities and cycle-model constants.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ne16 {
    pub modes: Vec<Ne16Mode>,
    pub strides: Vec<u32>,
    pub input_channel_block: u32,
    pub output_channel_block: u32,
    pub depthwise_channel_block: u32,
    /// Output subtile edge (3 -> 3x3 pixels).
    pub subtile_out: u32,
    /// Input buffer edge (5 -> 5x5 pixels).
    pub subtile_in: u32,
    pub memory_port_bits: u32,
    pub weight_bits_min: u32,
    pub weight_bits_max: u32,
    pub input_bits: Vec<u32>,
    pub output_bits: Vec<u32>,
    pub scale_bits: Vec<u32>,
    /// Scale width assumed by [`Target::ne16_conv_cycles`].
    pub default_scale_bits: u32,
    pub job_slots: u32,
    /// Cluster cycles to program one job into a free slot.
    pub job_program_cycles: u32,
    pub cycles: Ne16Cycles,
}

/// Constants of the per-subtile NE16 cycle model (REFERENCE.md §2).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ne16Cycles {
    pub fifo_latency: u32,
    pub load_1x1_base: u32,
    pub weight_offset: u32,
    pub update_idx: u32,
    pub normquant_base: u32,
    pub normquant_multipliers: u32,
    pub bias_base: u32,
    pub bias_adders: u32,
    pub shift_units: u32,
    pub streamout_base: u32,
    pub streamout_end: u32,
}

/// Additive per-engine power model, mW at the default operating point.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Power {
    /// Always drawn while the program runs.
    pub idle_mw: f64,
    /// Added while cluster workers compute.
    pub cluster_active_mw: f64,
    /// Added while NE16 runs a job.
    pub ne16_active_mw: f64,
    /// Added while the L3 interface transfers.
    pub l3_active_mw: f64,
}
