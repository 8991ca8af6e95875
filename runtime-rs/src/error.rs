//! Errors of the kernels and of the memory machine. The arithmetic itself is
//! total; what can fail is a call whose slices or shapes do not fit.

use core::fmt;

/// A memory level of the machine (GAP9: cluster L1, L2, external L3 RAM).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    L1,
    L2,
    L3,
}

impl fmt::Display for Level {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Level::L1 => "L1",
            Level::L2 => "L2",
            Level::L3 => "L3",
        })
    }
}

/// Why an NE16 job is refused (the C status codes are [`Ne16Error::code`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Ne16Error {
    BadStride,
    BadPadding,
    BadShape,
    BadNorm,
    BadSlot,
    SlotBusy,
}

impl Ne16Error {
    /// The `GAPC_NE16_*` status runtime-c returns for the same refusal.
    pub fn code(self) -> i32 {
        match self {
            Ne16Error::BadStride => -2,
            Ne16Error::BadPadding => -3,
            Ne16Error::BadShape => -4,
            Ne16Error::BadNorm => -5,
            Ne16Error::BadSlot => -6,
            Ne16Error::SlotBusy => -7,
        }
    }
}

impl fmt::Display for Ne16Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Ne16Error::BadStride => "NE16 supports stride 1 (and 2 for 3x3 modes)",
            Ne16Error::BadPadding => "NE16 padding is at most 1 per side for 3x3 and 0 for 1x1",
            Ne16Error::BadShape => "NE16 job shape is inconsistent",
            Ne16Error::BadNorm => {
                "NE16 normquant parameters do not fit (scale bits, shift, mixed outputs)"
            }
            Ne16Error::BadSlot => "NE16 has job slots 0 and 1",
            Ne16Error::SlotBusy => "NE16 job slot is busy (not waited for)",
        })
    }
}

/// Why a requantization cannot be folded into NE16 parameters
/// (runtime-c: `GAPC_NE16_FOLD_*`, see [`FoldError::code`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FoldError {
    /// NE16 clips to [-128, 127] or [0, 255] only.
    UnsupportedClip,
    /// The scale does not fit the chosen scale width.
    ScaleTooWide,
    /// `bias·scale + 2^(shift-1) + zp·2^shift` leaves int32.
    BiasOverflow,
}

impl FoldError {
    pub fn code(self) -> i32 {
        match self {
            FoldError::UnsupportedClip => -1,
            FoldError::ScaleTooWide => -2,
            FoldError::BiasOverflow => -3,
        }
    }
}

impl fmt::Display for FoldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FoldError::UnsupportedClip => "NE16 clips only to int8 or uint8",
            FoldError::ScaleTooWide => "scale does not fit the NE16 scale width",
            FoldError::BiasOverflow => "folded NE16 bias does not fit int32",
        })
    }
}

/// Errors of kernels and memory operations. Nothing is written when a
/// kernel returns an error (all checks come before the first store).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Error {
    /// An operand slice is shorter than the kernel's shape needs.
    Operand {
        kernel: &'static str,
        operand: &'static str,
        need: usize,
        got: usize,
    },
    /// Shape parameters the kernel cannot run.
    Shape {
        kernel: &'static str,
        what: &'static str,
    },
    /// An NE16 job the hardware cannot run.
    Ne16(Ne16Error),
    /// An access outside a memory level (or outside a byte slice: `level` None).
    OutOfBounds {
        level: Option<Level>,
        offset: u64,
        bytes: u64,
        size: u64,
    },
    /// A DMA transfer whose rows and strides do not describe a valid copy.
    BadTransfer { what: &'static str },
    /// A kernel's output region overlaps one of its input regions.
    Overlap { input: usize },
}

impl From<Ne16Error> for Error {
    fn from(e: Ne16Error) -> Self {
        Error::Ne16(e)
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::Operand {
                kernel,
                operand,
                need,
                got,
            } => write!(
                f,
                "{kernel}: operand `{operand}` has {got} elements, the shape needs {need}"
            ),
            Error::Shape { kernel, what } => write!(f, "{kernel}: {what}"),
            Error::Ne16(e) => write!(f, "{e}"),
            Error::OutOfBounds {
                level,
                offset,
                bytes,
                size,
            } => {
                match level {
                    Some(l) => write!(f, "{l}")?,
                    None => f.write_str("slice")?,
                }
                write!(
                    f,
                    ": {bytes} bytes at {offset:#x} leave the {size} bytes available"
                )
            }
            Error::BadTransfer { what } => write!(f, "DMA transfer: {what}"),
            Error::Overlap { input } => {
                write!(f, "output region overlaps input region #{input}")
            }
        }
    }
}

impl core::error::Error for Error {}
impl core::error::Error for Ne16Error {}
impl core::error::Error for FoldError {}
