//! Work splitting across cluster cores, as `pi_cl_team_fork` runs a kernel:
//! core `c` of `n` computes rows `[c·⌈R/n⌉, (c+1)·⌈R/n⌉)`. Kernels compute
//! each output element with one loop in a fixed order, so the bytes do not
//! depend on the split.

use core::ops::Range;

/// Which share of a kernel's rows this call computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Split {
    pub core: u32,
    /// 0 is taken as 1.
    pub n_cores: u32,
}

impl Split {
    /// Everything in one call (a kernel called outside a fork).
    pub const ALL: Split = Split {
        core: 0,
        n_cores: 1,
    };

    pub const fn new(core: u32, n_cores: u32) -> Split {
        Split { core, n_cores }
    }

    /// Rows `[start, end)` of `rows` this core computes (empty when the
    /// core has none, including `core >= n_cores`).
    pub fn range(self, rows: usize) -> Range<usize> {
        let n = (self.n_cores.max(1)) as usize;
        let chunk = rows / n + usize::from(rows % n != 0);
        let start = (self.core as usize).saturating_mul(chunk).min(rows);
        let end = start.saturating_add(chunk).min(rows);
        start..end
    }
}

impl Default for Split {
    fn default() -> Self {
        Split::ALL
    }
}

/// The splits of a fork over `n_cores` cores (0 is taken as 1), in core order.
pub fn team(n_cores: u32) -> impl Iterator<Item = Split> {
    let n = n_cores.max(1);
    (0..n).map(move |core| Split { core, n_cores: n })
}
