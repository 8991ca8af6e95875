//! Typed little-endian elements in byte slices: the machine stores every
//! tensor as bytes (GAP9 is little endian), and kernels read and write
//! elements through these helpers, so no pointer casts are needed.

use crate::error::Error;
use crate::numerics::{Bf16, F16};

/// An element type stored little endian in `SIZE` bytes.
pub trait Le: Copy {
    const SIZE: usize;
    /// Element `index` of `bytes`, or `None` past the end.
    fn load(bytes: &[u8], index: usize) -> Option<Self>;
    /// Writes element `index`; `None` (nothing written) past the end.
    fn store(self, bytes: &mut [u8], index: usize) -> Option<()>;
}

fn span(index: usize, size: usize) -> Option<core::ops::Range<usize>> {
    let start = index.checked_mul(size)?;
    Some(start..start.checked_add(size)?)
}

macro_rules! le_int {
    ($($t:ty),*) => {$(
        impl Le for $t {
            const SIZE: usize = core::mem::size_of::<$t>();
            fn load(bytes: &[u8], index: usize) -> Option<Self> {
                let b = bytes.get(span(index, Self::SIZE)?)?;
                Some(<$t>::from_le_bytes(b.try_into().ok()?))
            }
            fn store(self, bytes: &mut [u8], index: usize) -> Option<()> {
                let b = bytes.get_mut(span(index, Self::SIZE)?)?;
                b.copy_from_slice(&self.to_le_bytes());
                Some(())
            }
        }
    )*};
}
le_int!(u8, i8, u16, i16, u32, i32, u64, i64, f32);

macro_rules! le_bits16 {
    ($($t:ident),*) => {$(
        impl Le for $t {
            const SIZE: usize = 2;
            fn load(bytes: &[u8], index: usize) -> Option<Self> {
                u16::load(bytes, index).map($t)
            }
            fn store(self, bytes: &mut [u8], index: usize) -> Option<()> {
                self.0.store(bytes, index)
            }
        }
    )*};
}
le_bits16!(F16, Bf16);

/// Number of whole `T` elements in `bytes`.
pub fn count<T: Le>(bytes: &[u8]) -> usize {
    bytes.len() / T::SIZE
}

fn oob<T: Le>(bytes: usize, index: usize, n: usize) -> Error {
    Error::OutOfBounds {
        level: None,
        offset: (index as u64).saturating_mul(T::SIZE as u64),
        bytes: (n as u64).saturating_mul(T::SIZE as u64),
        size: bytes as u64,
    }
}

/// Element `index` of `bytes`.
pub fn get<T: Le>(bytes: &[u8], index: usize) -> Result<T, Error> {
    T::load(bytes, index).ok_or_else(|| oob::<T>(bytes.len(), index, 1))
}

/// Writes element `index` of `bytes`.
pub fn set<T: Le>(bytes: &mut [u8], index: usize, v: T) -> Result<(), Error> {
    let n = bytes.len();
    v.store(bytes, index).ok_or_else(|| oob::<T>(n, index, 1))
}

/// Decodes the first `dst.len()` elements of `src` into `dst`.
pub fn read_slice<T: Le>(src: &[u8], dst: &mut [T]) -> Result<(), Error> {
    if count::<T>(src) < dst.len() {
        return Err(oob::<T>(src.len(), 0, dst.len()));
    }
    for (i, d) in dst.iter_mut().enumerate() {
        *d = get(src, i)?;
    }
    Ok(())
}

/// Encodes `src` into the first `src.len()·SIZE` bytes of `dst`.
pub fn write_slice<T: Le>(dst: &mut [u8], src: &[T]) -> Result<(), Error> {
    if count::<T>(dst) < src.len() {
        return Err(oob::<T>(dst.len(), 0, src.len()));
    }
    for (i, &v) in src.iter().enumerate() {
        set(dst, i, v)?;
    }
    Ok(())
}

/// A read-only sequence of 16-bit float storage values (f16 or bf16 bit
/// patterns): typed slices, or bytes holding them little endian. The row
/// functions of [`crate::numerics`] take any of them.
pub trait Seq16 {
    /// Number of values.
    fn len16(&self) -> usize;
    /// Bits of value `i` (0 past the end; callers stay below `len16`).
    fn at16(&self, i: usize) -> u16;
}

impl Seq16 for [u16] {
    fn len16(&self) -> usize {
        self.len()
    }
    fn at16(&self, i: usize) -> u16 {
        self.get(i).copied().unwrap_or(0)
    }
}

impl Seq16 for [F16] {
    fn len16(&self) -> usize {
        self.len()
    }
    fn at16(&self, i: usize) -> u16 {
        self.get(i).map_or(0, |v| v.0)
    }
}

impl Seq16 for [Bf16] {
    fn len16(&self) -> usize {
        self.len()
    }
    fn at16(&self, i: usize) -> u16 {
        self.get(i).map_or(0, |v| v.0)
    }
}

/// Little-endian pairs; a trailing odd byte is not a value.
impl Seq16 for [u8] {
    fn len16(&self) -> usize {
        self.len() / 2
    }
    fn at16(&self, i: usize) -> u16 {
        u16::load(self, i).unwrap_or(0)
    }
}
