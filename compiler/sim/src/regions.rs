//! Byte regions of buffers touched by jobs, and the per-buffer record of which
//! bytes hold data (for the dynamic "read before written" check).

use gapc_program::{Dma, Operand};
use std::collections::BTreeMap;

/// Above this many contiguous runs a region is summarised (see [`Runs`]).
const MAX_RUNS: u64 = 4096;

/// Contiguous byte runs `[start, end)` of one access, relative to the buffer start.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Runs {
    pub runs: Vec<(u64, u64)>,
    /// True when there were more than `MAX_RUNS` runs and `runs` holds only the
    /// first and the last one plus the whole span as a third entry.
    pub summarised: bool,
}

impl Runs {
    /// Lowest and highest byte touched.
    pub fn span(&self) -> (u64, u64) {
        let s = self.runs.iter().map(|r| r.0).min().unwrap_or(0);
        let e = self.runs.iter().map(|r| r.1).max().unwrap_or(0);
        (s, e)
    }
}

fn strided(base: u64, count: u64, stride: u64, len: u64) -> Runs {
    if count == 0 || len == 0 {
        return Runs {
            runs: vec![],
            summarised: false,
        };
    }
    if stride == len || count == 1 {
        return Runs {
            runs: vec![(base, base + (count - 1) * stride + len)],
            summarised: false,
        };
    }
    if count > MAX_RUNS {
        let last = base + (count - 1) * stride;
        return Runs {
            runs: vec![(base, base + len), (last, last + len)],
            summarised: true,
        };
    }
    Runs {
        runs: (0..count)
            .map(|r| (base + r * stride, base + r * stride + len))
            .collect(),
        summarised: false,
    }
}

/// Source and destination runs of a (2-D) DMA.
pub fn dma_runs(d: &Dma) -> (Runs, Runs) {
    let rows = d.rows.max(1);
    let rb = d.row_bytes();
    (
        strided(d.src.offset, rows, d.src_stride, rb),
        strided(d.dst.offset, rows, d.dst_stride, rb),
    )
}

/// Runs of a kernel operand: innermost dense dims are merged into one run,
/// the outer dims are enumerated.
pub fn operand_runs(o: &Operand) -> Runs {
    let elem = o.dtype.size_bytes() as u64;
    if o.shape.contains(&0) || o.shape.len() != o.strides.len() {
        return Runs {
            runs: vec![],
            summarised: false,
        };
    }
    let mut run = elem;
    let mut d = o.shape.len();
    while d > 0 && (o.strides[d - 1] == run || o.shape[d - 1] == 1) {
        run *= o.shape[d - 1];
        d -= 1;
    }
    let outer = &o.shape[..d];
    let count: u64 = outer.iter().product();
    if count > MAX_RUNS {
        let last: u64 = outer
            .iter()
            .zip(&o.strides[..d])
            .map(|(&n, &s)| (n - 1) * s)
            .sum();
        let a = o.addr.offset;
        return Runs {
            runs: vec![(a, a + run), (a + last, a + last + run)],
            summarised: true,
        };
    }
    let mut runs = Vec::with_capacity(count as usize);
    let mut idx = vec![0u64; d];
    for _ in 0..count {
        let off: u64 = idx.iter().zip(&o.strides[..d]).map(|(&i, &s)| i * s).sum();
        let s = o.addr.offset + off;
        runs.push((s, s + run));
        for k in (0..d).rev() {
            idx[k] += 1;
            if idx[k] < outer[k] {
                break;
            }
            idx[k] = 0;
        }
    }
    Runs {
        runs,
        summarised: false,
    }
}

/// Merged set of written byte ranges of one buffer.
#[derive(Clone, Debug, Default)]
pub struct Written {
    ranges: BTreeMap<u64, u64>,
}

impl Written {
    pub fn add(&mut self, mut s: u64, mut e: u64) {
        if s >= e {
            return;
        }
        // Merge with a range starting at or before s that reaches s.
        if let Some((&ps, &pe)) = self.ranges.range(..=s).next_back() {
            if pe >= s {
                s = ps;
                e = e.max(pe);
            }
        }
        let inside: Vec<(u64, u64)> = self.ranges.range(s..=e).map(|(&a, &b)| (a, b)).collect();
        for (a, b) in inside {
            e = e.max(b);
            self.ranges.remove(&a);
        }
        self.ranges.insert(s, e);
    }

    /// First byte of `[s, e)` that was never written, if any.
    pub fn first_hole(&self, s: u64, e: u64) -> Option<u64> {
        if s >= e {
            return None;
        }
        match self.ranges.range(..=s).next_back() {
            Some((_, &pe)) if pe >= e => None,
            Some((_, &pe)) if pe > s => Some(pe),
            _ => Some(s),
        }
    }

    pub fn add_runs(&mut self, r: &Runs) {
        if r.summarised {
            let (s, e) = r.span();
            self.add(s, e);
        } else {
            for &(s, e) in &r.runs {
                self.add(s, e);
            }
        }
    }

    /// First unwritten byte among the runs (a summarised region checks its two ends).
    pub fn first_hole_runs(&self, r: &Runs) -> Option<(u64, u64)> {
        r.runs
            .iter()
            .find_map(|&(s, e)| self.first_hole(s, e).map(|h| (h, e)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_merges_and_finds_holes() {
        let mut w = Written::default();
        w.add(0, 10);
        w.add(20, 30);
        assert_eq!(w.first_hole(0, 10), None);
        assert_eq!(w.first_hole(5, 25), Some(10));
        assert_eq!(w.first_hole(12, 15), Some(12));
        w.add(8, 22);
        assert_eq!(w.first_hole(0, 30), None);
        assert_eq!(w.first_hole(0, 31), Some(30));
    }

    #[test]
    fn operand_runs_merge_dense_inner_dims() {
        let o = Operand {
            role: gapc_program::OperandRole::Input(0),
            access: gapc_program::Access::Read,
            addr: gapc_program::Addr {
                buffer: gapc_program::BufferId::from_u32(0),
                offset: 4,
            },
            dtype: gapc_ir::DType::I8,
            // 3 rows of 8 bytes in a tensor with 32-byte rows.
            shape: vec![3, 2, 4],
            strides: vec![32, 4, 1],
        };
        let r = operand_runs(&o);
        assert_eq!(r.runs, vec![(4, 12), (36, 44), (68, 76)]);
    }
}
