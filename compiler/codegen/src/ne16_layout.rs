//! NE16's memory layouts, written at compile time (docs/ne16.md): the
//! bit-plane weights and the normquant arrays the register driver
//! (runtime-c `ne16_hal.c`) points the hardware at. runtime-c's
//! `gapc_ne16_pack_weights` / `gapc_ne16_pack_norm` write the same bytes.

use gapc_program::KernelKind;

/// Taps of a kernel's filter (1x1 and linear: 1).
fn taps(kind: KernelKind) -> usize {
    match kind {
        KernelKind::Ne16Conv3x3 | KernelKind::Ne16Depthwise3x3 => 9,
        _ => 1,
    }
}

/// Bytes of one output channel's packed weights: per group of 16 input
/// channels, 8 bit planes × taps × 2 bytes (depthwise: one group of 16
/// channels per 16 output channels, kept in the first channel's slot).
pub fn weight_slot_bytes(kind: KernelKind, in_c: usize) -> usize {
    let t = taps(kind);
    match kind {
        KernelKind::Ne16Depthwise3x3 => 8 * t * 2,
        _ => in_c.div_ceil(16) * 8 * t * 2,
    }
}

/// Lane `lane` (0..16) of the 16-bit plane word starting at `at`.
fn set_lane(out: &mut [u8], at: usize, lane: usize) -> Result<(), String> {
    let b = out.get_mut(at + lane / 8).ok_or_else(|| {
        format!(
            "packed NE16 weight byte {} is outside the buffer",
            at + lane / 8
        )
    })?;
    *b |= 1 << (lane % 8);
    Ok(())
}

/// Packs int8 weights (`[cout][taps][in_c]`, depthwise `[cout][taps]`)
/// into `out` (`cout` slots of `slot` bytes): NE16 reads unsigned
/// `w + 128` with a layer-wise weight offset of −128, bit `b` of input
/// lane `i` at byte `(i/16)·8·taps·2 + (b·taps + t)·2 + (i%16)/8`, bit `i%8`.
pub fn pack_weights(
    kind: KernelKind,
    w: &[i8],
    in_c: usize,
    cout: usize,
    slot: usize,
    out: &mut [u8],
) -> Result<(), String> {
    let t = taps(kind);
    if slot < weight_slot_bytes(kind, in_c) || out.len() < cout * slot {
        return Err(format!(
            "{slot} bytes per output channel for NE16's {} packed bytes",
            weight_slot_bytes(kind, in_c)
        ));
    }
    out.fill(0);
    let dw = kind == KernelKind::Ne16Depthwise3x3;
    let per = if dw { t } else { t * in_c };
    if w.len() < cout * per {
        return Err(format!("{} weights for {cout} filters of {per}", w.len()));
    }
    for o in 0..cout {
        for tap in 0..t {
            let lanes = if dw { 1 } else { in_c };
            for i in 0..lanes {
                let u = (i32::from(w[o * per + tap * lanes + i]) + 128) as u32;
                let (base, lane) = if dw {
                    ((o / 16) * 16 * slot, o % 16)
                } else {
                    (o * slot + (i / 16) * 8 * t * 2, i % 16)
                };
                for b in 0..8 {
                    if (u >> b) & 1 == 1 {
                        set_lane(out, base + (b * t + tap) * 2, lane)?;
                    }
                }
            }
        }
    }
    Ok(())
}

/// Bytes reserved per output channel for the normquant arrays.
pub const NORM_SLOT: usize = 12;

/// Packs per-channel `(folded bias, scale, shift)` into NE16's arrays,
/// 32 channels per block of `32·12` bytes: a block of `n` channels holds
/// `scale[n]` (`scale_bits` wide, little-endian) at 0, int32 `bias[n]` at
/// `4n` and uint8 `shift[n]` at `8n`. The driver points SCALE_PTR,
/// SCALE_BIAS_PTR and SCALE_SHIFT_PTR of each 32-channel task there.
pub fn pack_norm(params: &[(i32, u32, u8)], scale_bits: u32, out: &mut [u8]) -> Result<(), String> {
    let sb = (scale_bits / 8) as usize;
    if !matches!(sb, 1 | 2 | 4) || out.len() < params.len() * NORM_SLOT {
        return Err(format!(
            "{} normquant bytes for {} channels of {scale_bits}-bit scales",
            out.len(),
            params.len()
        ));
    }
    out.fill(0);
    let c_total = params.len();
    for (c, &(bias, scale, shift)) in params.iter().enumerate() {
        if sb < 4 && scale >> (8 * sb) != 0 {
            return Err(format!(
                "channel {c}: scale {scale} does not fit {scale_bits} bits"
            ));
        }
        let b0 = c / 32 * 32;
        let n = (c_total - b0).min(32);
        let blk = b0 * NORM_SLOT;
        let k = c - b0;
        out[blk + k * sb..blk + (k + 1) * sb].copy_from_slice(&scale.to_le_bytes()[..sb]);
        out[blk + 4 * n + 4 * k..blk + 4 * n + 4 * k + 4].copy_from_slice(&bias.to_le_bytes());
        out[blk + 8 * n + k] = shift;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reads back weight (o, tap, i) from the packed bytes.
    fn unpack(kind: KernelKind, p: &[u8], slot: usize, o: usize, tap: usize, i: usize) -> i32 {
        let t = taps(kind);
        let (base, lane) = if kind == KernelKind::Ne16Depthwise3x3 {
            ((o / 16) * 16 * slot, o % 16)
        } else {
            (o * slot + (i / 16) * 8 * t * 2, i % 16)
        };
        let u: u32 = (0..8)
            .map(|b| u32::from((p[base + (b * t + tap) * 2 + lane / 8] >> (lane % 8)) & 1) << b)
            .sum();
        u as i32 - 128
    }

    #[test]
    fn weights_round_trip_every_mode() {
        for kind in [
            KernelKind::Ne16Conv3x3,
            KernelKind::Ne16Conv1x1,
            KernelKind::Ne16Linear,
            KernelKind::Ne16Depthwise3x3,
        ] {
            let (in_c, cout) = (21, 37);
            let dw = kind == KernelKind::Ne16Depthwise3x3;
            let t = taps(kind);
            let per = if dw { t } else { t * in_c };
            let w: Vec<i8> = (0..cout * per)
                .map(|i| (i * 37 % 256) as u8 as i8)
                .collect();
            let slot = weight_slot_bytes(kind, in_c);
            let mut p = vec![0u8; cout * slot];
            pack_weights(kind, &w, in_c, cout, slot, &mut p).unwrap();
            for o in 0..cout {
                for tap in 0..t {
                    for i in 0..(if dw { 1 } else { in_c }) {
                        let lanes = if dw { 1 } else { in_c };
                        assert_eq!(
                            unpack(kind, &p, slot, o, tap, i),
                            i32::from(w[o * per + tap * lanes + i]),
                            "{kind:?} o{o} t{tap} i{i}"
                        );
                    }
                }
            }
            assert!(pack_weights(kind, &w, in_c, cout, slot - 1, &mut p).is_err());
        }
    }

    #[test]
    fn norm_blocks() {
        let params: Vec<(i32, u32, u8)> =
            (0..40).map(|c| (-(c as i32), 1000 + c, c as u8)).collect();
        let mut out = vec![0u8; 40 * NORM_SLOT];
        pack_norm(&params, 16, &mut out).unwrap();
        // Block 0: 32 channels; channel 5's scale, bias and shift.
        assert_eq!(u16::from_le_bytes([out[10], out[11]]), 1005);
        assert_eq!(
            i32::from_le_bytes(out[128 + 20..128 + 24].try_into().unwrap()),
            -5
        );
        assert_eq!(out[256 + 5], 5);
        // Block 1 at 384: 8 channels; channel 33.
        let b = 384;
        assert_eq!(u16::from_le_bytes([out[b + 2], out[b + 3]]), 1033);
        assert_eq!(
            i32::from_le_bytes(out[b + 32 + 4..b + 32 + 8].try_into().unwrap()),
            -33
        );
        assert_eq!(out[b + 64 + 1], 33);
        assert!(pack_norm(&[(0, 70000, 0)], 16, &mut out).is_err());
    }
}
