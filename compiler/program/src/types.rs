//! The Program's data types. See the crate documentation for the execution semantics.

use crate::ExecPrecision;
pub use cranelift_entity::EntityRef;
use cranelift_entity::{entity_impl, PrimaryMap};
use gapc_ir::{DType, NodeId, ValueId};
pub use gapc_target::Level;
use std::fmt;

/// Id of a [`Buffer`] in [`Program::buffers`].
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct BufferId(u32);
entity_impl!(BufferId, "b");

/// Id of a [`Job`] in [`Program::jobs`]; the order of ids is the issue order.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct JobId(u32);
entity_impl!(JobId, "j");

/// Id of a [`Layer`] in [`Program::layers`].
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct LayerId(u32);
entity_impl!(LayerId, "L");

/// A DMA transfer id: `0..dma.cluster.transfer_ids` on the cluster DMA,
/// `0..L3_TRANSFER_IDS` on the L3 engine (the two id spaces are separate).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TransferId(pub u32);

/// Outstanding `pi_cl_ram_read/write` requests the L3 engine tracks at once.
/// The target file has no such number; PMSIS keeps one request struct per
/// outstanding transfer, so this is a planner convention, not a hardware limit.
pub const L3_TRANSFER_IDS: u32 = 8;

/// What a buffer holds; decides how the emitter declares and initialises it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum BufferKind {
    /// Constant data (weights, bias/scale/shift parameters, other constants).
    Weights,
    /// A whole intermediate tensor in its home level (L2 or L3).
    Activation,
    /// A (double-buffered) tile or staging slot of one layer.
    Tile,
    /// Kernel work space (im2col buffers, partial sums, statistics).
    Scratch,
    /// State that persists across invocations of the program.
    State,
    /// A graph input or output.
    Io,
}

/// A statically placed region of one memory level.
#[derive(Clone, Debug, PartialEq)]
pub struct Buffer {
    pub name: String,
    pub level: Level,
    /// Byte offset from the start of the level's planner region.
    pub offset: u64,
    pub bytes: u64,
    pub kind: BufferKind,
    /// Required alignment of `offset` in bytes (a power of two).
    pub align: u64,
    /// First and last job (inclusive) during which the buffer holds data.
    /// Weights, Io and State buffers are live for the whole program.
    pub live: (JobId, JobId),
    /// The graph value it stores (whole tensors: Activation, Io, Weights).
    pub value: Option<ValueId>,
    /// Element type of the data it stores.
    pub dtype: DType,
    /// Planner-packed constant data (weights, per-channel parameters): the
    /// node and the operand it is packed for. The emitter fills these bytes
    /// from the quantizer's tables.
    pub packed_for: Option<(NodeId, OperandRole)>,
}

impl Buffer {
    pub fn end(&self) -> u64 {
        self.offset + self.bytes
    }
}

/// The two DMA engines.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum DmaEngine {
    /// Cluster DMA (MCHAN): L2 <-> L1 (`pi_cl_dma_cmd(_2d)`).
    ClusterDma,
    /// L3 engine (micro-DMA through the FC): L3 <-> L2 (`pi_cl_ram_read/write(_2d)`).
    L3Dma,
}

/// Direction of a transfer relative to the cluster.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Direction {
    /// Towards L1 (L3 -> L2 or L2 -> L1).
    In,
    /// Away from L1 (L1 -> L2 or L2 -> L3).
    Out,
}

/// A byte address: buffer plus offset inside it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Addr {
    pub buffer: BufferId,
    pub offset: u64,
}

/// A (possibly 2-D) DMA transfer: `rows` rows of `bytes / rows` bytes, row `r`
/// read at `src + r * src_stride` and written at `dst + r * dst_stride`.
/// A 1-D transfer has `rows == 1` and strides equal to `bytes`.
#[derive(Clone, Debug, PartialEq)]
pub struct Dma {
    pub transfer: TransferId,
    pub engine: DmaEngine,
    pub src: Addr,
    pub dst: Addr,
    pub bytes: u64,
    pub rows: u64,
    pub src_stride: u64,
    pub dst_stride: u64,
    pub direction: Direction,
}

impl Dma {
    pub fn row_bytes(&self) -> u64 {
        if self.rows == 0 {
            0
        } else {
            self.bytes / self.rows
        }
    }
}

/// Which engine runs a kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Engine {
    Ne16,
    Cluster {
        cores: u32,
    },
    /// No computation: the op is a view (Reshape, Flatten, Squeeze, ...) whose
    /// output aliases its input buffer.
    Alias,
}

impl fmt::Display for Engine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Engine::Ne16 => f.write_str("ne16"),
            Engine::Cluster { cores } => write!(f, "cluster({cores})"),
            Engine::Alias => f.write_str("alias"),
        }
    }
}

/// The closed set of kernels the runtime provides.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum KernelKind {
    Ne16Conv3x3,
    Ne16Depthwise3x3,
    Ne16Conv1x1,
    Ne16Linear,
    ClusterConvInt8,
    ClusterDepthwiseInt8,
    ClusterFcInt8,
    ClusterPoolInt8,
    ClusterAddInt8,
    ClusterElementwiseInt8,
    ClusterLayerNormInt8,
    ClusterSoftmaxInt8,
    ClusterConvF16,
    ClusterFcF16,
    ClusterNormF16,
    ClusterLayerNormF16,
    ClusterSoftmaxF16,
    ClusterGatherF16,
    ClusterScatterF16,
    ClusterElementwiseF16,
    /// Gather/scatter/transpose/concat/slice/pad of any element type.
    ClusterDataMove,
    /// Element type conversion (int8 <-> fp16/bf16/f32, index widths).
    Convert,
    /// Software-emulated f32 (targets without FPU, or ops with no other kernel).
    ClusterElementwiseF32,
    /// ai.gapc PatchCorr in fp16 (f32 coords), edges split over the cores.
    ClusterPatchCorrF16,
    /// ai.gapc BundleAdjust in f32 on the cluster FPU, one job on core 0.
    ClusterBundleAdjustF32,
}

impl KernelKind {
    pub fn name(self) -> &'static str {
        match self {
            KernelKind::Ne16Conv3x3 => "Ne16Conv3x3",
            KernelKind::Ne16Depthwise3x3 => "Ne16Depthwise3x3",
            KernelKind::Ne16Conv1x1 => "Ne16Conv1x1",
            KernelKind::Ne16Linear => "Ne16Linear",
            KernelKind::ClusterConvInt8 => "ClusterConvInt8",
            KernelKind::ClusterDepthwiseInt8 => "ClusterDepthwiseInt8",
            KernelKind::ClusterFcInt8 => "ClusterFcInt8",
            KernelKind::ClusterPoolInt8 => "ClusterPoolInt8",
            KernelKind::ClusterAddInt8 => "ClusterAddInt8",
            KernelKind::ClusterElementwiseInt8 => "ClusterElementwiseInt8",
            KernelKind::ClusterLayerNormInt8 => "ClusterLayerNormInt8",
            KernelKind::ClusterSoftmaxInt8 => "ClusterSoftmaxInt8",
            KernelKind::ClusterConvF16 => "ClusterConvF16",
            KernelKind::ClusterFcF16 => "ClusterFcF16",
            KernelKind::ClusterNormF16 => "ClusterNormF16",
            KernelKind::ClusterLayerNormF16 => "ClusterLayerNormF16",
            KernelKind::ClusterSoftmaxF16 => "ClusterSoftmaxF16",
            KernelKind::ClusterGatherF16 => "ClusterGatherF16",
            KernelKind::ClusterScatterF16 => "ClusterScatterF16",
            KernelKind::ClusterElementwiseF16 => "ClusterElementwiseF16",
            KernelKind::ClusterDataMove => "ClusterDataMove",
            KernelKind::Convert => "Convert",
            KernelKind::ClusterElementwiseF32 => "ClusterElementwiseF32",
            KernelKind::ClusterPatchCorrF16 => "ClusterPatchCorrF16",
            KernelKind::ClusterBundleAdjustF32 => "ClusterBundleAdjustF32",
        }
    }

    pub fn is_ne16(self) -> bool {
        matches!(
            self,
            KernelKind::Ne16Conv3x3
                | KernelKind::Ne16Depthwise3x3
                | KernelKind::Ne16Conv1x1
                | KernelKind::Ne16Linear
        )
    }
}

/// What a kernel does with an operand.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Access {
    Read,
    Write,
    /// Read-modify-write (scatter accumulators).
    ReadWrite,
}

/// The role of an operand in its kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum OperandRole {
    /// The node's input number `i` (gapc-ir input slot).
    Input(u32),
    /// Kernel weights (packed for NE16, OHWI / [N, K] for the cluster).
    Weights,
    /// Per-output-channel int32 bias, scale and shift, in that order.
    Params,
    /// The node's output number `i`.
    Output(u32),
    Scratch,
}

/// A strided region of a buffer that a kernel reads or writes.
#[derive(Clone, Debug, PartialEq)]
pub struct Operand {
    pub role: OperandRole,
    pub access: Access,
    pub addr: Addr,
    pub dtype: DType,
    /// Extent of the region per dim (NHWC for spatial tensors).
    pub shape: Vec<u64>,
    /// Byte stride per dim (same length as `shape`).
    pub strides: Vec<u64>,
}

impl Operand {
    /// Bytes from `addr` to one past the last byte the region touches.
    pub fn span_bytes(&self) -> u64 {
        if self.shape.contains(&0) {
            return 0;
        }
        let last: u64 = self
            .shape
            .iter()
            .zip(&self.strides)
            .map(|(&n, &s)| (n - 1) * s)
            .sum();
        last + self.dtype.size_bytes() as u64
    }

    /// Number of elements in the region.
    pub fn elements(&self) -> u64 {
        self.shape.iter().product()
    }
}

/// Where a tile sits in the node's full tensors. Origins and extents are per
/// dim of the tensor (NHWC for spatial ops; `[rows, cols]`-style for others).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct TileGeometry {
    /// Index of this tile within the layer (0-based) and number of tiles.
    pub index: u32,
    pub count: u32,
    pub out_origin: Vec<u64>,
    pub out_shape: Vec<u64>,
    /// Region of input 0 that the tile reads (with halo, clipped to the tensor).
    pub in_origin: Vec<u64>,
    pub in_shape: Vec<u64>,
    /// Implicit zero padding at this tile's borders: top, left, bottom, right.
    pub pad: [u64; 4],
    /// Output channels `[start, start + len)` this tile computes (weights tile).
    pub out_channels: (u64, u64),
}

/// One kernel invocation on one tile.
#[derive(Clone, Debug, PartialEq)]
pub struct Kernel {
    pub engine: Engine,
    pub kernel: KernelKind,
    /// NE16 job slot (0..job_slots) the job occupies until `Ne16Wait`.
    pub ne16_slot: Option<u32>,
    pub node: NodeId,
    pub layer: LayerId,
    pub precision: ExecPrecision,
    pub geometry: TileGeometry,
    pub operands: Vec<Operand>,
    pub macs: u64,
    /// Bytes the kernel reads plus writes.
    pub bytes_touched: u64,
    /// Planner's modelled busy cycles of the engine for this job.
    pub cycles: u64,
}

/// One step of the program, executed by the cluster controller in order.
#[derive(Clone, Debug, PartialEq)]
pub enum Job {
    /// Starts a transfer; it runs asynchronously until a `DmaWait` on its id.
    Dma(Dma),
    /// Blocks until the last transfer issued on `transfer` of `engine` is done.
    DmaWait {
        engine: DmaEngine,
        transfer: TransferId,
    },
    /// Cluster kernels run to completion (fork, compute, join) before the next
    /// job; NE16 kernels are programmed into `ne16_slot` and run until `Ne16Wait`.
    Kernel(Box<Kernel>),
    /// Blocks until the NE16 job in `slot` is done.
    Ne16Wait { slot: u32 },
    /// A cluster team barrier (all workers synchronise).
    Barrier,
}

/// One graph node (or a planner-inserted conversion) as planned.
#[derive(Clone, Debug, PartialEq)]
pub struct Layer {
    /// The ONNX node name.
    pub name: String,
    /// ONNX-style op name (`Conv`, `LayerNormalization`, `Convert` for inserted conversions).
    pub op: String,
    pub engine: Engine,
    pub kernel: Option<KernelKind>,
    pub precision: ExecPrecision,
    /// ONNX name prefix (`/fnet`), empty for top-level nodes.
    pub block: String,
    pub nodes: Vec<NodeId>,
    /// Jobs `[start, end)` that implement it.
    pub jobs: (JobId, JobId),
    pub macs: u64,
    /// Smallest L1 / L2 footprint with which the layer can run at all (bytes).
    pub l1_min: u64,
    pub l2_min: u64,
    /// L1 bytes the chosen tiling uses.
    pub l1_used: u64,
    /// Output tile the planner chose (per dim of the output) and tile count.
    pub tile: Vec<u64>,
    pub tiles: u32,
    /// Modelled cycles of the layer with the chosen tiling (compute/DMA overlap included).
    pub modeled_cycles: u64,
    pub placement_reason: String,
}

/// Memory use of one level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LevelUsage {
    pub level: Level,
    /// Bytes the planner may use.
    pub usable: u64,
    /// Max over time of the bytes simultaneously live (no placement can beat it).
    pub lower_bound: u64,
    /// Highest end address the placement reached.
    pub peak: u64,
}

/// A graph input or output and where it lives.
#[derive(Clone, Debug, PartialEq)]
pub struct IoBinding {
    pub name: String,
    pub value: ValueId,
    pub buffer: BufferId,
    pub shape: Vec<u64>,
    pub dtype: DType,
}

/// A fully planned network: every address, shape and job a back end needs.
#[derive(Clone, Debug, PartialEq)]
pub struct Program {
    pub name: String,
    pub target: String,
    pub buffers: PrimaryMap<BufferId, Buffer>,
    pub jobs: PrimaryMap<JobId, Job>,
    pub layers: PrimaryMap<LayerId, Layer>,
    pub inputs: Vec<IoBinding>,
    pub outputs: Vec<IoBinding>,
    /// L1, L2, L3 in that order.
    pub memory: Vec<LevelUsage>,
    /// Sum of the layers' modelled cycles.
    pub modeled_cycles: u64,
}

impl Program {
    pub fn usage(&self, level: Level) -> Option<&LevelUsage> {
        self.memory.iter().find(|u| u.level == level)
    }

    /// The last job id (for whole-program lifetimes); `j0` for an empty program.
    pub fn last_job(&self) -> JobId {
        JobId::from_u32(self.jobs.len().saturating_sub(1) as u32)
    }
}

pub fn level_name(l: Level) -> &'static str {
    match l {
        Level::L1 => "L1",
        Level::L2 => "L2",
        Level::L3 => "L3",
    }
}
