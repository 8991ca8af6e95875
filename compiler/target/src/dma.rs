//! DMA transfer cost: setup per command, bytes at the engine's bandwidth, and a per-row cost
//! for 2D transfers. All results are cluster cycles at the default operating point.

use crate::{Target, TargetError};

/// A memory level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    L1,
    L2,
    L3,
}

impl Target {
    /// Cluster cycles to move `bytes` from `from` to `to` as one logical transfer of `rows`
    /// rows (`rows <= 1` means a 1D transfer).
    ///
    /// L2<->L1 uses the cluster DMA:
    /// `n_cmd * setup + ceil(bytes / bytes_per_cycle) + row_term`, where
    /// `n_cmd = ceil(bytes / max_bytes_per_transfer)` because a larger transfer must be split
    /// into several commands, and `row_term = rows * row_cycles` for 2D (`rows > 1`), else 0.
    /// L3<->L2 uses the micro-DMA: `setup + ceil(bytes * cluster_hz / bandwidth) + row_term`.
    ///
    /// Zero bytes cost zero cycles. Any other pair of levels is an error: there is no direct
    /// L3<->L1 path, and same-level copies are not DMA jobs.
    pub fn dma_cycles(
        &self,
        from: Level,
        to: Level,
        bytes: u64,
        rows: u64,
    ) -> Result<u64, TargetError> {
        let row_cost = |per_row: u32| {
            if rows > 1 {
                rows * u64::from(per_row)
            } else {
                0
            }
        };
        match (from, to) {
            (Level::L2, Level::L1) | (Level::L1, Level::L2) => {
                if bytes == 0 {
                    return Ok(0);
                }
                let d = &self.dma.cluster;
                let commands = bytes.div_ceil(d.max_bytes_per_transfer);
                // bytes_per_cycle is validated finite and > 0; bytes < 2^53 in any real program.
                let transfer = (bytes as f64 / d.bytes_per_cycle).ceil() as u64;
                Ok(commands * u64::from(d.setup_cycles) + transfer + row_cost(d.row_cycles))
            }
            (Level::L3, Level::L2) | (Level::L2, Level::L3) => {
                if bytes == 0 {
                    return Ok(0);
                }
                let d = &self.dma.l3;
                let hz = u128::from(self.cluster_hz());
                let bw = u128::from(d.bandwidth_bytes_per_s);
                let transfer = (u128::from(bytes) * hz).div_ceil(bw);
                let transfer = u64::try_from(transfer).unwrap_or(u64::MAX);
                Ok(u64::from(d.setup_cycles)
                    .saturating_add(transfer)
                    .saturating_add(row_cost(d.row_cycles)))
            }
            _ => Err(TargetError::NoDmaPath {
                target: self.name.clone(),
                from,
                to,
            }),
        }
    }
}
