//! The broadcast index walk of the broadcasting binary kernels (runtime-c
//! `gapc_bcast_t`, `gapc_bcast_start`/`gapc_bcast_step`): an output index
//! space of `shape`, two operands read at `Σ index[d]·strides[d]` (element
//! strides, 0 along a broadcast dim), walked as an odometer.

use crate::error::Error;

/// Largest rank of a broadcast (runtime-c `GAPC_EW_MAX_RANK`).
pub const MAX_RANK: usize = 6;

/// A checked broadcast description.
#[derive(Debug, Clone, Copy)]
pub struct Bcast<'a> {
    shape: &'a [u32],
    a_strides: &'a [u32],
    b_strides: &'a [u32],
    /// Output elements.
    pub n: usize,
    /// Elements of `a` / `b` the walk reaches (highest index + 1).
    pub a_reach: usize,
    pub b_reach: usize,
}

/// A position of the walk: the multi-index and both operand offsets.
#[derive(Debug, Clone, Copy)]
pub struct Walk {
    idx: [usize; MAX_RANK],
    pub ao: usize,
    pub bo: usize,
}

/// Highest element index + 1 that `strides` reach over `shape` (0 if empty).
fn reach(shape: &[u32], strides: &[u32]) -> Option<usize> {
    if shape.contains(&0) {
        return Some(0);
    }
    shape.iter().zip(strides).try_fold(1usize, |acc, (&n, &s)| {
        acc.checked_add((n as usize - 1).checked_mul(s as usize)?)
    })
}

impl<'a> Bcast<'a> {
    /// Checks rank 1..=[`MAX_RANK`], one stride per dim on each side, and
    /// that no address overflows.
    pub fn new(
        kernel: &'static str,
        shape: &'a [u32],
        a_strides: &'a [u32],
        b_strides: &'a [u32],
    ) -> Result<Self, Error> {
        let rank = shape.len();
        if rank == 0 || rank > MAX_RANK || a_strides.len() != rank || b_strides.len() != rank {
            return Err(Error::Shape {
                kernel,
                what: "rank must be 1..=6 with one stride per dim on each side",
            });
        }
        let overflow = Error::Shape {
            kernel,
            what: "addresses overflow",
        };
        let n = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d as usize))
            .ok_or(overflow)?;
        let a_reach = reach(shape, a_strides).ok_or(overflow)?;
        let b_reach = reach(shape, b_strides).ok_or(overflow)?;
        Ok(Bcast {
            shape,
            a_strides,
            b_strides,
            n,
            a_reach,
            b_reach,
        })
    }

    /// The walk at flat output index `i0` (`gapc_bcast_start`).
    pub fn start(&self, i0: usize) -> Walk {
        let mut w = Walk {
            idx: [0; MAX_RANK],
            ao: 0,
            bo: 0,
        };
        let mut rest = i0;
        for d in (0..self.shape.len()).rev() {
            let ext = (self.shape[d] as usize).max(1);
            w.idx[d] = rest % ext;
            rest /= ext;
            w.ao += w.idx[d] * self.a_strides[d] as usize;
            w.bo += w.idx[d] * self.b_strides[d] as usize;
        }
        w
    }

    /// One step: the innermost dim first, carrying outwards (`gapc_bcast_step`).
    pub fn step(&self, w: &mut Walk) {
        for d in (0..self.shape.len()).rev() {
            let (ext, sa, sb) = (
                self.shape[d] as usize,
                self.a_strides[d] as usize,
                self.b_strides[d] as usize,
            );
            w.ao += sa;
            w.bo += sb;
            w.idx[d] += 1;
            if w.idx[d] < ext {
                return;
            }
            w.ao -= ext * sa;
            w.bo -= ext * sb;
            w.idx[d] = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walk_matches_index_arithmetic_from_any_start() {
        // [2,1,4] + [3,1] -> [2,3,4]
        let (shape, sa, sb) = ([2u32, 3, 4], [4u32, 0, 1], [0u32, 1, 0]);
        let bc = Bcast::new("t", &shape, &sa, &sb).unwrap();
        assert_eq!((bc.n, bc.a_reach, bc.b_reach), (24, 8, 3));
        for start in 0..24 {
            let mut w = bc.start(start);
            for i in start..24 {
                let (x, j, k) = (i / 12, (i / 4) % 3, i % 4);
                assert_eq!((w.ao, w.bo), (x * 4 + k, j), "i={i} from {start}");
                bc.step(&mut w);
            }
        }
    }

    #[test]
    fn rejects_bad_ranks() {
        assert!(Bcast::new("t", &[], &[], &[]).is_err());
        assert!(Bcast::new("t", &[2, 2], &[1], &[1, 1]).is_err());
        assert!(Bcast::new("t", &[1; 7], &[0; 7], &[0; 7]).is_err());
    }
}
