//! A tiny machine for host or bare-metal runs of an emitted schedule: the
//! three memory levels as caller-owned byte arenas, the Program's DMA
//! transfers between them (bounds-checked, synchronous), typed element
//! access, and disjoint borrows of a kernel's operands out of one arena.
//! Offsets are the Program's: bytes from the start of each level.

use crate::error::{Error, Level};
use crate::le::{self, Le};

/// L1, L2 and L3 as byte arenas (statics, stack arrays or heap buffers of
/// the caller; nothing is allocated here).
#[derive(Debug)]
pub struct Memory<'a> {
    pub l1: &'a mut [u8],
    pub l2: &'a mut [u8],
    pub l3: &'a mut [u8],
}

/// A (possibly 2-D) transfer as the Program states it: `rows` rows of
/// `bytes / rows` bytes, row `r` read at `src_offset + r·src_stride` and
/// written at `dst_offset + r·dst_stride`. 1-D: `rows == 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Dma {
    pub src: Level,
    pub src_offset: u64,
    pub dst: Level,
    pub dst_offset: u64,
    pub bytes: u64,
    pub rows: u64,
    pub src_stride: u64,
    pub dst_stride: u64,
}

impl Dma {
    /// A 1-D transfer of `bytes`.
    pub const fn linear(
        src: Level,
        src_offset: u64,
        dst: Level,
        dst_offset: u64,
        bytes: u64,
    ) -> Dma {
        Dma {
            src,
            src_offset,
            dst,
            dst_offset,
            bytes,
            rows: 1,
            src_stride: bytes,
            dst_stride: bytes,
        }
    }

    /// Bytes per row (0 when `rows == 0`).
    pub fn row_bytes(&self) -> u64 {
        self.bytes.checked_div(self.rows).unwrap_or(0)
    }
}

/// `[offset, offset + bytes)` of a slice of `size` bytes as a usize range.
fn range(
    level: Option<Level>,
    offset: u64,
    bytes: u64,
    size: usize,
) -> Result<core::ops::Range<usize>, Error> {
    let oob = Error::OutOfBounds {
        level,
        offset,
        bytes,
        size: size as u64,
    };
    let end = offset.checked_add(bytes).ok_or(oob)?;
    if end > size as u64 {
        return Err(oob);
    }
    // end ≤ size, so both fit usize.
    Ok(offset as usize..end as usize)
}

/// Checks that every row of one side of a transfer lies inside a level of
/// `size` bytes (`rows ≥ 1`).
fn rows_span(
    level: Level,
    offset: u64,
    rows: u64,
    row: u64,
    stride: u64,
    size: usize,
) -> Result<(), Error> {
    let last = (rows - 1)
        .checked_mul(stride)
        .and_then(|d| d.checked_add(offset))
        .ok_or(Error::OutOfBounds {
            level: Some(level),
            offset,
            bytes: u64::MAX,
            size: size as u64,
        })?;
    // Rows start at increasing offsets, so the first and last bound them all.
    range(Some(level), offset, row, size)?;
    range(Some(level), last, row, size)?;
    Ok(())
}

impl<'a> Memory<'a> {
    pub fn new(l1: &'a mut [u8], l2: &'a mut [u8], l3: &'a mut [u8]) -> Self {
        Memory { l1, l2, l3 }
    }

    /// The whole arena of `level`.
    pub fn level(&self, level: Level) -> &[u8] {
        match level {
            Level::L1 => self.l1,
            Level::L2 => self.l2,
            Level::L3 => self.l3,
        }
    }

    pub fn level_mut(&mut self, level: Level) -> &mut [u8] {
        match level {
            Level::L1 => self.l1,
            Level::L2 => self.l2,
            Level::L3 => self.l3,
        }
    }

    /// `bytes` bytes at `offset` of `level`.
    pub fn region(&self, level: Level, offset: u64, bytes: u64) -> Result<&[u8], Error> {
        let a = self.level(level);
        let r = range(Some(level), offset, bytes, a.len())?;
        Ok(a.get(r).unwrap_or(&[]))
    }

    pub fn region_mut(
        &mut self,
        level: Level,
        offset: u64,
        bytes: u64,
    ) -> Result<&mut [u8], Error> {
        let a = self.level_mut(level);
        let r = range(Some(level), offset, bytes, a.len())?;
        Ok(a.get_mut(r).unwrap_or(&mut []))
    }

    /// Runs a transfer. Every row of both sides is checked before the first
    /// byte moves; rows are copied in order (within one level as by
    /// `copy_within`, so a row that overlaps itself is moved intact).
    pub fn dma(&mut self, d: &Dma) -> Result<(), Error> {
        if d.rows == 0 {
            return if d.bytes == 0 {
                Ok(())
            } else {
                Err(Error::BadTransfer {
                    what: "bytes in zero rows",
                })
            };
        }
        if d.bytes % d.rows != 0 {
            return Err(Error::BadTransfer {
                what: "bytes not a multiple of rows",
            });
        }
        let row = d.row_bytes();
        if d.rows > 1 && (d.src_stride < row || d.dst_stride < row) {
            return Err(Error::BadTransfer {
                what: "row longer than its stride",
            });
        }
        let src_len = self.level(d.src).len();
        let dst_len = self.level(d.dst).len();
        rows_span(d.src, d.src_offset, d.rows, row, d.src_stride, src_len)?;
        rows_span(d.dst, d.dst_offset, d.rows, row, d.dst_stride, dst_len)?;
        // All rows are in bounds now: offsets fit usize.
        let row = row as usize;
        for r in 0..d.rows {
            let s = (d.src_offset + r * d.src_stride) as usize;
            let t = (d.dst_offset + r * d.dst_stride) as usize;
            if d.src == d.dst {
                self.level_mut(d.dst).copy_within(s..s + row, t);
            } else {
                let (src, dst) = self.pair(d.src, d.dst);
                if let (Some(a), Some(b)) = (src.get(s..s + row), dst.get_mut(t..t + row)) {
                    b.copy_from_slice(a);
                }
            }
        }
        Ok(())
    }

    /// Two different levels, one to read and one to write.
    fn pair(&mut self, src: Level, dst: Level) -> (&[u8], &mut [u8]) {
        let Memory { l1, l2, l3 } = self;
        match (src, dst) {
            (Level::L1, Level::L2) => (l1, l2),
            (Level::L1, Level::L3) => (l1, l3),
            (Level::L2, Level::L1) => (l2, l1),
            (Level::L2, Level::L3) => (l2, l3),
            (Level::L3, Level::L1) => (l3, l1),
            (Level::L3, Level::L2) => (l3, l2),
            // Same level: handled by copy_within in `dma`.
            (_, _) => (&[], &mut []),
        }
    }

    /// Element `index` of the `T` array starting at byte `offset` of `level`.
    pub fn get<T: Le>(&self, level: Level, offset: u64, index: usize) -> Result<T, Error> {
        let bytes = (index as u64)
            .saturating_add(1)
            .saturating_mul(T::SIZE as u64);
        let r = self.region(level, offset, bytes)?;
        le::get(r, index)
    }

    /// Writes element `index` of the `T` array starting at byte `offset`.
    pub fn set<T: Le>(
        &mut self,
        level: Level,
        offset: u64,
        index: usize,
        v: T,
    ) -> Result<(), Error> {
        let bytes = (index as u64)
            .saturating_add(1)
            .saturating_mul(T::SIZE as u64);
        let r = self.region_mut(level, offset, bytes)?;
        le::set(r, index, v)
    }

    /// Reads `dst.len()` elements starting at byte `offset` of `level`.
    pub fn read<T: Le>(&self, level: Level, offset: u64, dst: &mut [T]) -> Result<(), Error> {
        let bytes = (dst.len() as u64).saturating_mul(T::SIZE as u64);
        le::read_slice(self.region(level, offset, bytes)?, dst)
    }

    /// Writes `src` starting at byte `offset` of `level`.
    pub fn write<T: Le>(&mut self, level: Level, offset: u64, src: &[T]) -> Result<(), Error> {
        let bytes = (src.len() as u64).saturating_mul(T::SIZE as u64);
        le::write_slice(self.region_mut(level, offset, bytes)?, src)
    }
}

/// A region of an arena: `(offset, bytes)`.
pub type Span = (u64, u64);

/// Borrows a kernel's operands out of one arena: `N` input regions to read
/// and one output region to write, which must not overlap any input (inputs
/// may overlap each other; empty regions overlap nothing).
pub fn split_io<const N: usize>(
    arena: &mut [u8],
    inputs: [Span; N],
    out: Span,
) -> Result<([&[u8]; N], &mut [u8]), Error> {
    let size = arena.len();
    let mut o = range(None, out.0, out.1, size)?;
    if o.is_empty() {
        o = 0..0; // then every input lies after it
    }
    let mut spans = [(0usize, 0usize); N];
    for (k, (sp, &(off, bytes))) in spans.iter_mut().zip(&inputs).enumerate() {
        let r = range(None, off, bytes, size)?;
        if !r.is_empty() && !o.is_empty() && r.start < o.end && o.start < r.end {
            return Err(Error::Overlap { input: k });
        }
        *sp = (r.start, r.end);
    }
    let (before, rest) = arena.split_at_mut(o.start);
    let (outs, after) = rest.split_at_mut(o.end - o.start);
    let (before, after): (&[u8], &[u8]) = (before, after);
    let ins = spans.map(|(start, end)| {
        if start == end {
            &[]
        } else if end <= o.start {
            before.get(start..end).unwrap_or(&[])
        } else {
            // Non-empty, not overlapping, not before: at or after the output's end.
            after
                .get(start.saturating_sub(o.end)..end.saturating_sub(o.end))
                .unwrap_or(&[])
        }
    });
    Ok((ins, outs))
}
