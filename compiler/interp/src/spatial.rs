//! Geometry shared by convolution and pooling: auto_pad resolution, output
//! extents, and NHWC⇄NCHW relayout (NHWC ops run the NCHW kernel between two
//! transposes, so both layouts give bit-identical results).

use crate::util::{bail, OpResult};
use gapc_ir::AutoPad;

/// Explicit pads (top, left, bottom, right) for one 2-D window op, honouring
/// `auto_pad` (ONNX: SAME_* pads so that out = ceil(in / stride), the odd
/// pixel going to the end for SAME_UPPER and to the start for SAME_LOWER).
pub(crate) fn resolve_pads(
    auto_pad: AutoPad,
    pads: [usize; 4],
    input: [usize; 2],
    kernel: [usize; 2],
    strides: [usize; 2],
    dilations: [usize; 2],
) -> OpResult<[usize; 4]> {
    match auto_pad {
        AutoPad::NotSet => Ok(pads),
        AutoPad::Valid => Ok([0; 4]),
        AutoPad::SameUpper | AutoPad::SameLower => {
            let mut p = [0usize; 4];
            for ax in 0..2 {
                let s = strides[ax].max(1);
                let out = input[ax].div_ceil(s);
                let eff = effective_kernel(kernel[ax], dilations[ax]);
                let need = (out.saturating_sub(1) * s + eff).saturating_sub(input[ax]);
                let (small, big) = (need / 2, need - need / 2);
                if auto_pad == AutoPad::SameUpper {
                    p[ax] = small;
                    p[ax + 2] = big;
                } else {
                    p[ax] = big;
                    p[ax + 2] = small;
                }
            }
            Ok(p)
        }
    }
}

/// Extent of a dilated kernel.
pub(crate) fn effective_kernel(k: usize, d: usize) -> usize {
    k.saturating_sub(1) * d.max(1) + 1
}

/// Output extent along one axis: floor (or ceil) of (in + pads − eff) / s + 1.
pub(crate) fn out_extent(
    input: usize,
    pad_begin: usize,
    pad_end: usize,
    k: usize,
    d: usize,
    s: usize,
    ceil: bool,
) -> OpResult<usize> {
    if s == 0 || k == 0 {
        bail!("kernel and stride must be positive (kernel {k}, stride {s})");
    }
    let eff = effective_kernel(k, d);
    let span = input + pad_begin + pad_end;
    if span < eff {
        bail!("window of extent {eff} does not fit the padded input of extent {span}");
    }
    let mut out = if ceil {
        (span - eff).div_ceil(s) + 1
    } else {
        (span - eff) / s + 1
    };
    // ONNX/PyTorch ceil_mode: the last window must start inside the input or
    // the left padding, not in the right padding.
    if ceil && (out - 1) * s >= input + pad_begin {
        out -= 1;
    }
    Ok(out)
}

/// [N, H, W, C] → [N, C, H, W].
pub(crate) fn nhwc_to_nchw<T: Copy + Default>(
    x: &[T],
    n: usize,
    h: usize,
    w: usize,
    c: usize,
) -> Vec<T> {
    let mut out = vec![T::default(); x.len()];
    let hw = h * w;
    for b in 0..n {
        for p in 0..hw {
            for ch in 0..c {
                if let (Some(o), Some(&v)) = (
                    out.get_mut((b * c + ch) * hw + p),
                    x.get((b * hw + p) * c + ch),
                ) {
                    *o = v;
                }
            }
        }
    }
    out
}

/// [N, C, H, W] → [N, H, W, C].
pub(crate) fn nchw_to_nhwc<T: Copy + Default>(
    x: &[T],
    n: usize,
    c: usize,
    h: usize,
    w: usize,
) -> Vec<T> {
    let mut out = vec![T::default(); x.len()];
    let hw = h * w;
    for b in 0..n {
        for ch in 0..c {
            for p in 0..hw {
                if let (Some(o), Some(&v)) = (
                    out.get_mut((b * hw + p) * c + ch),
                    x.get((b * c + ch) * hw + p),
                ) {
                    *o = v;
                }
            }
        }
    }
    out
}

/// A 4-D activation's dims as (n, c, h, w) for the given layout.
pub(crate) fn nchw_dims(dims: &[usize], nhwc: bool, what: &str) -> OpResult<[usize; 4]> {
    match dims {
        [n, a, b, c] => Ok(if nhwc {
            [*n, *c, *a, *b]
        } else {
            [*n, *a, *b, *c]
        }),
        d => bail!("{what} must be 4-D, got shape {d:?}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_pads_put_the_odd_pixel_where_onnx_says() {
        let up = resolve_pads(AutoPad::SameUpper, [9; 4], [5, 6], [2, 3], [1, 2], [1, 1]).unwrap();
        // H: out 5, need 1 -> (0, 1); W: out 3, need (2*2+3-6)=1 -> (0, 1)
        assert_eq!(up, [0, 0, 1, 1]);
        let lo = resolve_pads(AutoPad::SameLower, [9; 4], [5, 6], [2, 3], [1, 2], [1, 1]).unwrap();
        assert_eq!(lo, [1, 1, 0, 0]);
        assert_eq!(
            resolve_pads(AutoPad::Valid, [9; 4], [5, 6], [2, 3], [1, 1], [1, 1]).unwrap(),
            [0; 4]
        );
    }

    #[test]
    fn ceil_mode_drops_windows_starting_in_right_padding() {
        // in 5, k 2, s 2: floor -> 2, ceil -> 3
        assert_eq!(out_extent(5, 0, 0, 2, 1, 2, false).unwrap(), 2);
        assert_eq!(out_extent(5, 0, 0, 2, 1, 2, true).unwrap(), 3);
        // in 4, pad 1+1, k 2, s 2: ceil((6-2)/2)+1 = 3, last start 4 = in+pad_begin+... start 4 >= 5? no -> 3
        assert_eq!(out_extent(4, 1, 1, 2, 1, 2, true).unwrap(), 3);
        // in 3, pad 0+1, k 1, s 3: ceil(3/3)+1 = 2, but window 2 starts at 3 = right pad -> 1
        assert_eq!(out_extent(3, 0, 1, 1, 1, 3, true).unwrap(), 1);
        assert!(out_extent(1, 0, 0, 3, 1, 1, false).is_err());
    }
}
