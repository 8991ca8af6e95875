//! Max/average pooling over 2-D windows and global average pooling.
//!
//! The window geometry follows onnxruntime: windows live in padded
//! coordinates; with `ceil_mode` a window may run past the padded end and is
//! clipped to it. AveragePool divides by the taps inside the padded extent
//! (`count_include_pad`) or inside the real input (otherwise).

use crate::spatial::{nchw_dims, nchw_to_nhwc, nhwc_to_nchw, out_extent, resolve_pads};
use crate::util::{bail, f32_data, tensor, OpResult};
use gapc_ir::{Data, Layout, PoolAttrs, Tensor};

#[derive(Clone, Copy, PartialEq)]
pub(crate) enum PoolKind {
    Max,
    Average,
}

/// One axis of a pooling window: the taps' input positions and how many
/// count toward the padded divisor.
struct Window {
    /// Input positions of the taps that hit the real input.
    taps: Vec<usize>,
    /// Taps inside the padded extent (input + both pads).
    padded_count: usize,
}

fn windows(
    input: usize,
    pb: usize,
    pe: usize,
    k: usize,
    d: usize,
    s: usize,
    out: usize,
) -> Vec<Window> {
    (0..out)
        .map(|o| {
            let mut taps = Vec::with_capacity(k);
            let mut padded_count = 0;
            for t in 0..k {
                let pos = o * s + t * d; // padded coordinates
                if pos < input + pb + pe {
                    padded_count += 1;
                }
                if pos >= pb && pos - pb < input {
                    taps.push(pos - pb);
                }
            }
            Window { taps, padded_count }
        })
        .collect()
}

pub(crate) fn pool(kind: PoolKind, p: &PoolAttrs, x: &Tensor) -> OpResult<Tensor> {
    let nhwc = p.layout == Layout::Nhwc;
    let [n, c, h, w] = nchw_dims(x.dims(), nhwc, "pooling input")?;
    let xv = f32_data(x, "pooling input")?;
    let xn;
    let xs: &[f32] = if nhwc {
        xn = nhwc_to_nchw(xv, n, h, w, c);
        &xn
    } else {
        xv
    };
    let (k, s, d) = (p.kernel, p.strides, p.dilations);
    if k.contains(&0) || s.contains(&0) || d.contains(&0) {
        bail!("pooling kernel {k:?}, strides {s:?} and dilations {d:?} must be positive");
    }
    let pads = resolve_pads(p.auto_pad, p.pads, [h, w], k, s, d)?;
    let oh = out_extent(h, pads[0], pads[2], k[0], d[0], s[0], p.ceil_mode)?;
    let ow = out_extent(w, pads[1], pads[3], k[1], d[1], s[1], p.ceil_mode)?;
    let wy = windows(h, pads[0], pads[2], k[0], d[0], s[0], oh);
    let wx = windows(w, pads[1], pads[3], k[1], d[1], s[1], ow);
    let mut out = Vec::with_capacity(n * c * oh * ow);
    for plane in xs.chunks(h * w).take(n * c) {
        for yw in &wy {
            for xw in &wx {
                let mut acc = match kind {
                    PoolKind::Max => f32::NEG_INFINITY,
                    PoolKind::Average => 0.0,
                };
                for &iy in &yw.taps {
                    for &ix in &xw.taps {
                        let v = plane.get(iy * w + ix).copied().unwrap_or(0.0);
                        acc = match kind {
                            PoolKind::Max => acc.max(v),
                            PoolKind::Average => acc + v,
                        };
                    }
                }
                if kind == PoolKind::Average {
                    let count = if p.count_include_pad {
                        yw.padded_count * xw.padded_count
                    } else {
                        yw.taps.len() * xw.taps.len()
                    };
                    acc = if count == 0 { 0.0 } else { acc / count as f32 };
                }
                out.push(acc);
            }
        }
    }
    if nhwc {
        tensor(
            vec![n, oh, ow, c],
            Data::F32(nchw_to_nhwc(&out, n, c, oh, ow)),
        )
    } else {
        tensor(vec![n, c, oh, ow], Data::F32(out))
    }
}

/// Mean over all spatial positions per (n, c); keeps unit spatial dims.
pub(crate) fn global_average_pool(layout: Layout, x: &Tensor) -> OpResult<Tensor> {
    let xv = f32_data(x, "GlobalAveragePool input")?;
    let d = x.dims();
    if d.len() < 3 {
        bail!("GlobalAveragePool input must have rank >= 3, got shape {d:?}");
    }
    let (n, c) = (
        d[0],
        if layout == Layout::Nhwc {
            d[d.len() - 1]
        } else {
            d[1]
        },
    );
    let sp: usize = if layout == Layout::Nhwc {
        d[1..d.len() - 1].iter().product()
    } else {
        d[2..].iter().product()
    };
    let mut out = vec![0.0f32; n * c];
    let mut dims = vec![1usize; d.len()];
    dims[0] = n;
    if layout == Layout::Nhwc {
        dims[d.len() - 1] = c;
        // sum in spatial order per channel, like the NCHW path
        for b in 0..n {
            for p in 0..sp {
                for ch in 0..c {
                    if let (Some(o), Some(&v)) =
                        (out.get_mut(b * c + ch), xv.get((b * sp + p) * c + ch))
                    {
                        *o += v;
                    }
                }
            }
        }
    } else {
        dims[1] = c;
        for (o, plane) in out.iter_mut().zip(xv.chunks(sp.max(1))) {
            *o = plane.iter().fold(0.0f32, |a, &v| a + v);
        }
    }
    if sp > 0 {
        out.iter_mut().for_each(|v| *v /= sp as f32);
    }
    tensor(dims, Data::F32(out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use gapc_ir::AutoPad;

    fn attrs(k: usize, s: usize, p: [usize; 4], ceil: bool, incl: bool) -> PoolAttrs {
        PoolAttrs {
            kernel: [k, k],
            strides: [s, s],
            pads: p,
            dilations: [1, 1],
            auto_pad: AutoPad::NotSet,
            ceil_mode: ceil,
            count_include_pad: incl,
            layout: Layout::Nchw,
        }
    }

    fn grid(h: usize, w: usize) -> Tensor {
        Tensor::from_f32(vec![1, 1, h, w], (1..=h * w).map(|i| i as f32).collect()).unwrap()
    }

    #[test]
    fn avg_pool_pad_counting() {
        // 2x2 grid [1 2; 3 4], 2x2 window, stride 1, pad 1 all round: 3x3 out
        let x = grid(2, 2);
        let ex = pool(PoolKind::Average, &attrs(2, 1, [1; 4], false, false), &x).unwrap();
        assert_eq!(ex.dims(), &[1, 1, 3, 3]);
        assert_eq!(
            ex.as_f32().unwrap(),
            &[1.0, 1.5, 2.0, 2.0, 2.5, 3.0, 3.0, 3.5, 4.0]
        );
        let inc = pool(PoolKind::Average, &attrs(2, 1, [1; 4], false, true), &x).unwrap();
        assert_eq!(
            inc.as_f32().unwrap(),
            &[0.25, 0.75, 0.5, 1.0, 2.5, 1.5, 0.75, 1.75, 1.0]
        );
    }

    #[test]
    fn ceil_mode_clips_last_window() {
        // 1x5 rows of a 5x5 grid, k2 s2: ceil gives 3 windows, the last holds one column
        let x = grid(5, 5);
        let r = pool(PoolKind::Average, &attrs(2, 2, [0; 4], true, false), &x).unwrap();
        assert_eq!(r.dims(), &[1, 1, 3, 3]);
        let v = r.as_f32().unwrap();
        assert_eq!(v[0], (1.0 + 2.0 + 6.0 + 7.0) / 4.0);
        assert_eq!(v[2], (5.0 + 10.0) / 2.0);
        assert_eq!(v[8], 25.0);
        // with count_include_pad the clipped window still divides by its in-bounds taps
        let r = pool(PoolKind::Average, &attrs(2, 2, [0; 4], true, true), &x).unwrap();
        assert_eq!(r.as_f32().unwrap()[8], 25.0);
        let m = pool(PoolKind::Max, &attrs(2, 2, [0; 4], true, false), &x).unwrap();
        assert_eq!(
            m.as_f32().unwrap(),
            &[7.0, 9.0, 10.0, 17.0, 19.0, 20.0, 22.0, 24.0, 25.0]
        );
    }

    #[test]
    fn max_pool_dilation_and_nhwc() {
        let x = grid(4, 4);
        let mut a = attrs(2, 1, [0; 4], false, false);
        a.dilations = [2, 2];
        let r = pool(PoolKind::Max, &a, &x).unwrap();
        assert_eq!(r.dims(), &[1, 1, 2, 2]);
        assert_eq!(r.as_f32().unwrap(), &[11.0, 12.0, 15.0, 16.0]);
        // two channels in NHWC equal the NCHW per-channel results
        let v: Vec<f32> = (0..32).map(|i| ((i * 13) % 17) as f32).collect();
        let xn = Tensor::from_f32(vec![1, 2, 4, 4], v.clone()).unwrap();
        let xh = Tensor::from_f32(vec![1, 4, 4, 2], nchw_to_nhwc(&v, 1, 2, 4, 4)).unwrap();
        let a = attrs(3, 2, [1, 1, 1, 1], false, false);
        let mut ah = a.clone();
        ah.layout = Layout::Nhwc;
        let rn = pool(PoolKind::Average, &a, &xn).unwrap();
        let rh = pool(PoolKind::Average, &ah, &xh).unwrap();
        assert_eq!(
            nhwc_to_nchw(rh.as_f32().unwrap(), 1, 2, 2, 2),
            rn.as_f32().unwrap()
        );
    }

    #[test]
    fn global_average_both_layouts() {
        let x = Tensor::from_f32(vec![1, 2, 1, 2], vec![1.0, 3.0, 10.0, 20.0]).unwrap();
        let r = global_average_pool(Layout::Nchw, &x).unwrap();
        assert_eq!(r.dims(), &[1, 2, 1, 1]);
        assert_eq!(r.as_f32().unwrap(), &[2.0, 15.0]);
        let x = Tensor::from_f32(vec![1, 1, 2, 2], vec![1.0, 10.0, 3.0, 20.0]).unwrap();
        let r = global_average_pool(Layout::Nhwc, &x).unwrap();
        assert_eq!(r.dims(), &[1, 1, 1, 2]);
        assert_eq!(r.as_f32().unwrap(), &[2.0, 15.0]);
    }
}
