//! 2-D convolution (1-D as a 2-D with one unit spatial axis), both layouts,
//! with fused ReLU.
//!
//! NCHW is computed as GEMMs: per (batch, group) `out[oc, pixel] =
//! W[oc, (ic,kh,kw)] · col[(ic,kh,kw), pixel]`, where `col` is the im2col
//! matrix built for a band of output rows at a time (bounded memory), or the
//! input itself for an unpadded stride-1 1×1 conv. Depthwise convs use a
//! direct loop. Either way each output element is the f32 sum over
//! (ic, kh, kw) in that order from 0.0, then + bias, then the activation:
//! the matmul.rs determinism invariant.
//!
//! NHWC (weights OHWI) is relaid to NCHW/OIHW, computed, and relaid back, so
//! its results equal the NCHW ones bit for bit.

use crate::matmul::gemm;
use crate::spatial::{nchw_dims, nchw_to_nhwc, nhwc_to_nchw, out_extent, resolve_pads};
use crate::util::{bail, f32_data, numel, opt, req, tensor, OpResult};
use gapc_ir::{Activation, ConvAttrs, Data, Layout, Tensor};

/// Upper bound on im2col elements per band (1 M floats = 4 MB).
const COL_BUDGET: usize = 1 << 20;

pub(crate) fn conv(c: &ConvAttrs, inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let x = req(inputs, 0, "x")?;
    let w = req(inputs, 1, "weight")?;
    let bias = match opt(inputs, 2) {
        Some(b) => Some(f32_data(b, "bias")?),
        None => None,
    };
    let nhwc = c.layout == Layout::Nhwc;
    let (xd, wd, one_d) = lift_1d(c, x.dims(), w.dims())?;
    let [n, ci, h, wi] = nchw_dims(&xd, nhwc, "Conv input")?;
    // weight as [O, I/g, KH, KW]
    let [co, cig, kh, kw] = match (wd.as_slice(), nhwc) {
        ([o, a, b, i], true) => [*o, *i, *a, *b],
        ([o, i, a, b], false) => [*o, *i, *a, *b],
        (d, _) => bail!("Conv weight must be 4-D, got shape {d:?}"),
    };
    let xv = f32_data(x, "Conv input")?;
    let wv = f32_data(w, "Conv weight")?;
    let (xn, wn);
    let (xs, ws): (&[f32], &[f32]) = if nhwc {
        xn = nhwc_to_nchw(xv, n, h, wi, ci);
        wn = nhwc_to_nchw(wv, co, kh, kw, cig);
        (&xn, &wn)
    } else {
        (xv, wv)
    };
    let geo = Geometry::new(c, [n, ci, h, wi], [co, cig, kh, kw])?;
    if let Some(b) = bias {
        if b.len() != co {
            bail!("Conv bias has {} elements, expected {co}", b.len());
        }
    }
    let mut out = conv_nchw(&geo, xs, ws, bias)?;
    if c.activation == Activation::Relu {
        out.iter_mut().for_each(|v| *v = v.max(0.0));
    }
    let (oh, ow) = (geo.oh, geo.ow);
    let (dims, data) = if nhwc {
        (vec![n, oh, ow, co], nchw_to_nhwc(&out, n, co, oh, ow))
    } else {
        (vec![n, co, oh, ow], out)
    };
    let dims = match one_d {
        OneD::No => dims,
        // drop the unit spatial axis we added
        OneD::InW => drop_axis(dims, if nhwc { 1 } else { 2 }),
        OneD::InH => drop_axis(dims, if nhwc { 2 } else { 3 }),
    };
    tensor(dims, Data::F32(data))
}

#[derive(Clone, Copy, PartialEq)]
enum OneD {
    No,
    /// The 1-D extent is the W axis (H = 1 was inserted).
    InW,
    /// The 1-D extent is the H axis (W = 1 was inserted).
    InH,
}

fn drop_axis(mut d: Vec<usize>, ax: usize) -> Vec<usize> {
    if ax < d.len() {
        d.remove(ax);
    }
    d
}

/// Rank-3 (1-D) conv: insert a unit spatial axis. The IR's kernel is 2-D;
/// the 1-D extent sits in W unless the attributes put it in H.
fn lift_1d(c: &ConvAttrs, x: &[usize], w: &[usize]) -> OpResult<(Vec<usize>, Vec<usize>, OneD)> {
    if x.len() != 3 {
        return Ok((x.to_vec(), w.to_vec(), OneD::No));
    }
    if w.len() != 3 {
        bail!("1-D Conv needs a 3-D weight, got shape {w:?}");
    }
    let nhwc = c.layout == Layout::Nhwc;
    let k = if nhwc { w[1] } else { w[2] };
    let in_h = c.kernel[1] == 1 && c.kernel[0] == k && k != 1;
    let ins = |d: &[usize], spatial: usize| -> Vec<usize> {
        let mut v = d.to_vec();
        // spatial index of the single spatial axis in this rank-3 layout
        let at = if in_h { spatial + 1 } else { spatial };
        v.insert(at, 1);
        v
    };
    let sp = if nhwc { 1 } else { 2 };
    Ok((
        ins(x, sp),
        ins(w, sp),
        if in_h { OneD::InH } else { OneD::InW },
    ))
}

/// Resolved shapes of one convolution in NCHW terms.
struct Geometry {
    n: usize,
    ci: usize,
    h: usize,
    w: usize,
    co: usize,
    cig: usize,
    kh: usize,
    kw: usize,
    group: usize,
    s: [usize; 2],
    d: [usize; 2],
    /// top, left, bottom, right
    p: [usize; 4],
    oh: usize,
    ow: usize,
}

impl Geometry {
    fn new(
        c: &ConvAttrs,
        [n, ci, h, w]: [usize; 4],
        [co, cig, kh, kw]: [usize; 4],
    ) -> OpResult<Geometry> {
        let group = c.group.max(1);
        if c.kernel != [0, 0]
            && c.kernel != [kh, kw]
            && !(c.kernel == [kw, kh] && (kh == 1 || kw == 1))
        {
            bail!(
                "Conv kernel attribute {:?} disagrees with weight kernel {kh}x{kw}",
                c.kernel
            );
        }
        if ci != cig * group || co % group != 0 {
            bail!(
                "Conv channels do not match groups: input has {ci}, weight [{co}, {cig}, {kh}, {kw}], group {group}"
            );
        }
        let (s, d) = (c.strides, c.dilations);
        if s.contains(&0) || d.contains(&0) {
            bail!("Conv strides {s:?} and dilations {d:?} must be positive");
        }
        let p = resolve_pads(c.auto_pad, c.pads, [h, w], [kh, kw], s, d)?;
        let oh = out_extent(h, p[0], p[2], kh, d[0], s[0], false)?;
        let ow = out_extent(w, p[1], p[3], kw, d[1], s[1], false)?;
        Ok(Geometry {
            n,
            ci,
            h,
            w,
            co,
            cig,
            kh,
            kw,
            group,
            s,
            d,
            p,
            oh,
            ow,
        })
    }

    /// Input column read by output column `o` at kernel tap `k` (None in padding).
    fn src_col(&self, o: usize, k: usize) -> Option<usize> {
        (o * self.s[1] + k * self.d[1])
            .checked_sub(self.p[1])
            .filter(|&i| i < self.w)
    }

    fn src_row(&self, o: usize, k: usize) -> Option<usize> {
        (o * self.s[0] + k * self.d[0])
            .checked_sub(self.p[0])
            .filter(|&i| i < self.h)
    }
}

fn conv_nchw(g: &Geometry, x: &[f32], w: &[f32], bias: Option<&[f32]>) -> OpResult<Vec<f32>> {
    let (hw, ohw) = (g.h * g.w, g.oh * g.ow);
    if x.len() != numel(&[g.n, g.ci, hw])? || w.len() != numel(&[g.co, g.cig, g.kh, g.kw])? {
        bail!("internal: Conv buffer sizes disagree with shapes");
    }
    let cog = g.co / g.group;
    let kk = g.cig * g.kh * g.kw;
    let mut out = vec![0.0f32; numel(&[g.n, g.co, ohw])?];
    let pointwise = g.kh == 1 && g.kw == 1 && g.s == [1, 1] && g.p == [0; 4];
    for b in 0..g.n {
        for grp in 0..g.group {
            let xg = &x[(b * g.ci + grp * g.cig) * hw..(b * g.ci + (grp + 1) * g.cig) * hw];
            let wg = &w[grp * cog * kk..(grp + 1) * cog * kk];
            let og = &mut out[(b * g.co + grp * cog) * ohw..(b * g.co + (grp + 1) * cog) * ohw];
            if pointwise {
                gemm(cog, ohw, kk, wg, xg, og)?;
            } else if g.cig == 1 {
                depthwise(g, xg, wg, og);
            } else {
                banded_im2col_gemm(g, xg, wg, og, cog, kk)?;
            }
        }
    }
    if let Some(bv) = bias {
        for (plane, &bb) in out.chunks_mut(ohw.max(1)).zip(bv.iter().cycle()) {
            plane.iter_mut().for_each(|v| *v += bb);
        }
    }
    Ok(out)
}

/// One input channel per group: for each output channel, accumulate the
/// kernel taps in (kh, kw) order over whole output rows.
fn depthwise(g: &Geometry, xg: &[f32], wg: &[f32], og: &mut [f32]) {
    let (hw, ohw, kk) = (g.h * g.w, g.oh * g.ow, g.kh * g.kw);
    // per kernel column: the output columns whose tap lands in the input
    let ranges: Vec<(usize, usize)> = (0..g.kw)
        .map(|kx| {
            let valid: Vec<usize> = (0..g.ow)
                .filter(|&ox| g.src_col(ox, kx).is_some())
                .collect();
            match (valid.first(), valid.last()) {
                (Some(&lo), Some(&hi)) => (lo, hi + 1),
                _ => (0, 0),
            }
        })
        .collect();
    let Some(plane) = xg.get(..hw) else { return };
    // every output channel of the group (channel multiplier) reads the same plane
    for (oplane, taps) in og.chunks_mut(ohw.max(1)).zip(wg.chunks(kk.max(1))) {
        for ky in 0..g.kh {
            for kx in 0..g.kw {
                let wt = taps[ky * g.kw + kx];
                let (lo, hi) = ranges[kx];
                if lo >= hi {
                    continue;
                }
                // input column of output column `lo`; later ones step by the stride
                let Some(ix0) = g.src_col(lo, kx) else {
                    continue;
                };
                for oy in 0..g.oh {
                    let Some(iy) = g.src_row(oy, ky) else {
                        continue;
                    };
                    let irow = &plane[iy * g.w + ix0..(iy + 1) * g.w];
                    let orow = &mut oplane[oy * g.ow + lo..oy * g.ow + hi];
                    if g.s[1] == 1 {
                        for (o, x) in orow.iter_mut().zip(irow) {
                            *o += wt * x;
                        }
                    } else {
                        for (o, x) in orow.iter_mut().zip(irow.iter().step_by(g.s[1])) {
                            *o += wt * x;
                        }
                    }
                }
            }
        }
    }
}

/// im2col over bands of output rows, then one GEMM per band.
fn banded_im2col_gemm(
    g: &Geometry,
    xg: &[f32],
    wg: &[f32],
    og: &mut [f32],
    cog: usize,
    kk: usize,
) -> OpResult<()> {
    let hw = g.h * g.w;
    let ohw = g.oh * g.ow;
    let rows_per_band = (COL_BUDGET / (kk * g.ow).max(1)).clamp(1, g.oh.max(1));
    // Input column per (output column, kernel column), computed once.
    let cols: Vec<Option<usize>> = (0..g.kw)
        .flat_map(|kx| (0..g.ow).map(move |ox| (kx, ox)))
        .map(|(kx, ox)| g.src_col(ox, kx))
        .collect();
    let mut col = Vec::new();
    let mut tmp = Vec::new();
    let mut r0 = 0;
    while r0 < g.oh {
        let r1 = (r0 + rows_per_band).min(g.oh);
        let np = (r1 - r0) * g.ow;
        col.clear();
        col.resize(kk * np, 0.0f32);
        for ic in 0..g.cig {
            let plane = &xg[ic * hw..(ic + 1) * hw];
            for ky in 0..g.kh {
                for kx in 0..g.kw {
                    let row = (ic * g.kh + ky) * g.kw + kx;
                    let dst = &mut col[row * np..(row + 1) * np];
                    let srcs = &cols[kx * g.ow..(kx + 1) * g.ow];
                    for oy in r0..r1 {
                        let Some(iy) = g.src_row(oy, ky) else {
                            continue;
                        };
                        let irow = &plane[iy * g.w..(iy + 1) * g.w];
                        let drow = &mut dst[(oy - r0) * g.ow..(oy - r0 + 1) * g.ow];
                        for (d, s) in drow.iter_mut().zip(srcs) {
                            if let Some(ix) = *s {
                                *d = irow[ix];
                            }
                        }
                    }
                }
            }
        }
        if r0 == 0 && r1 == g.oh {
            gemm(cog, np, kk, wg, &col, og)?;
        } else {
            tmp.clear();
            tmp.resize(cog * np, 0.0f32);
            gemm(cog, np, kk, wg, &col, &mut tmp)?;
            for oc in 0..cog {
                og[oc * ohw + r0 * g.ow..oc * ohw + r1 * g.ow]
                    .copy_from_slice(&tmp[oc * np..(oc + 1) * np]);
            }
        }
        r0 = r1;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use gapc_ir::AutoPad;

    fn attrs(
        k: [usize; 2],
        s: [usize; 2],
        p: [usize; 4],
        d: [usize; 2],
        group: usize,
        layout: Layout,
    ) -> ConvAttrs {
        ConvAttrs {
            kernel: k,
            strides: s,
            pads: p,
            dilations: d,
            auto_pad: AutoPad::NotSet,
            group,
            layout,
            activation: Activation::None,
        }
    }

    /// Straightforward reference: every output element summed directly.
    fn reference(
        c: &ConvAttrs,
        x: &[f32],
        xd: [usize; 4],
        w: &[f32],
        wd: [usize; 4],
        b: Option<&[f32]>,
    ) -> (Vec<usize>, Vec<f32>) {
        let [n, ci, h, wi] = xd;
        let [co, cig, kh, kw] = wd;
        let cog = co / c.group;
        let oh = (h + c.pads[0] + c.pads[2] - (kh - 1) * c.dilations[0] - 1) / c.strides[0] + 1;
        let ow = (wi + c.pads[1] + c.pads[3] - (kw - 1) * c.dilations[1] - 1) / c.strides[1] + 1;
        let mut out = vec![0.0; n * co * oh * ow];
        for bb in 0..n {
            for oc in 0..co {
                let grp = oc / cog;
                for oy in 0..oh {
                    for ox in 0..ow {
                        let mut s = 0.0f32;
                        for icg in 0..cig {
                            let ic = grp * cig + icg;
                            for ky in 0..kh {
                                for kx in 0..kw {
                                    let iy = (oy * c.strides[0] + ky * c.dilations[0]) as isize
                                        - c.pads[0] as isize;
                                    let ix = (ox * c.strides[1] + kx * c.dilations[1]) as isize
                                        - c.pads[1] as isize;
                                    if iy < 0 || ix < 0 || iy >= h as isize || ix >= wi as isize {
                                        continue;
                                    }
                                    s += x[((bb * ci + ic) * h + iy as usize) * wi + ix as usize]
                                        * w[((oc * cig + icg) * kh + ky) * kw + kx];
                                }
                            }
                        }
                        out[((bb * co + oc) * oh + oy) * ow + ox] = s + b.map_or(0.0, |b| b[oc]);
                    }
                }
            }
        }
        (vec![n, co, oh, ow], out)
    }

    fn data(n: usize, seed: usize) -> Vec<f32> {
        (0..n)
            .map(|i| (((i * 7919 + seed * 31) % 23) as f32 - 11.0) / 8.0)
            .collect()
    }

    fn check(
        k: [usize; 2],
        s: [usize; 2],
        p: [usize; 4],
        d: [usize; 2],
        group: usize,
        xd: [usize; 4],
        co: usize,
    ) {
        let cig = xd[1] / group;
        let wd = [co, cig, k[0], k[1]];
        let x = data(xd.iter().product(), 1);
        let w = data(wd.iter().product(), 2);
        let b = data(co, 3);
        let c = attrs(k, s, p, d, group, Layout::Nchw);
        let xt = Tensor::from_f32(xd.to_vec(), x.clone()).unwrap();
        let wt = Tensor::from_f32(wd.to_vec(), w.clone()).unwrap();
        let bt = Tensor::from_f32(vec![co], b.clone()).unwrap();
        let got = conv(&c, &[Some(&xt), Some(&wt), Some(&bt)]).unwrap();
        let (rd, rv) = reference(&c, &x, xd, &w, wd, Some(&b));
        assert_eq!(got.dims(), rd.as_slice());
        for (a, r) in got.as_f32().unwrap().iter().zip(&rv) {
            assert!((a - r).abs() <= 1e-4 * r.abs().max(1.0), "{a} vs {r}");
        }
        // NHWC with OHWI weights gives the same numbers after relayout.
        let cn = attrs(k, s, p, d, group, Layout::Nhwc);
        let xh = Tensor::from_f32(
            vec![xd[0], xd[2], xd[3], xd[1]],
            nchw_to_nhwc(&x, xd[0], xd[1], xd[2], xd[3]),
        )
        .unwrap();
        let wh = Tensor::from_f32(
            vec![co, k[0], k[1], cig],
            nchw_to_nhwc(&w, co, cig, k[0], k[1]),
        )
        .unwrap();
        let gh = conv(&cn, &[Some(&xh), Some(&wh), Some(&bt)]).unwrap();
        let [n, oc, oh, ow] = [rd[0], rd[1], rd[2], rd[3]];
        assert_eq!(gh.dims(), &[n, oh, ow, oc]);
        assert_eq!(
            nhwc_to_nchw(gh.as_f32().unwrap(), n, oh, ow, oc),
            got.as_f32().unwrap()
        );
    }

    #[test]
    fn conv_matches_direct_reference_in_both_layouts() {
        check([3, 3], [1, 1], [1, 1, 1, 1], [1, 1], 1, [1, 3, 6, 5], 4); // padded 3x3
        check([3, 3], [2, 2], [0, 0, 0, 0], [1, 1], 1, [2, 2, 7, 7], 3); // stride 2, batch 2
        check([3, 2], [2, 1], [1, 0, 2, 1], [1, 1], 1, [1, 2, 6, 5], 2); // rect, asymmetric pads
        check([3, 3], [1, 1], [2, 2, 2, 2], [2, 2], 1, [1, 2, 7, 6], 2); // dilation 2
        check([3, 3], [1, 1], [1, 1, 1, 1], [1, 1], 2, [1, 4, 5, 5], 6); // group 2
        check([3, 3], [2, 2], [1, 1, 1, 1], [1, 1], 4, [1, 4, 6, 6], 8); // depthwise, mult 2
        check([1, 1], [1, 1], [0, 0, 0, 0], [1, 1], 1, [1, 5, 3, 4], 3); // pointwise
        check([1, 1], [2, 2], [0, 0, 0, 0], [1, 1], 1, [1, 5, 5, 4], 3); // strided 1x1
    }

    #[test]
    fn hand_computed_padded_conv_with_relu() {
        // 1x1x2x2 input, 2x2 kernel of ones, pad 1 on top/left only, bias -3
        let x = Tensor::from_f32(vec![1, 1, 2, 2], vec![1.0, 2.0, 3.0, 4.0]).unwrap();
        let w = Tensor::from_f32(vec![1, 1, 2, 2], vec![1.0; 4]).unwrap();
        let b = Tensor::from_f32(vec![1], vec![-3.0]).unwrap();
        let mut c = attrs([2, 2], [1, 1], [1, 1, 0, 0], [1, 1], 1, Layout::Nchw);
        c.activation = Activation::Relu;
        let r = conv(&c, &[Some(&x), Some(&w), Some(&b)]).unwrap();
        assert_eq!(r.dims(), &[1, 1, 2, 2]);
        // sums: [1, 3, 4, 10] - 3, relu
        assert_eq!(r.as_f32().unwrap(), &[0.0, 0.0, 1.0, 7.0]);
    }

    #[test]
    fn same_upper_and_one_d() {
        let x = Tensor::from_f32(vec![1, 1, 5], vec![1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        let w = Tensor::from_f32(vec![1, 1, 2], vec![1.0, 10.0]).unwrap();
        let mut c = attrs([1, 2], [1, 2], [0; 4], [1, 1], 1, Layout::Nchw);
        c.auto_pad = AutoPad::SameUpper;
        let r = conv(&c, &[Some(&x), Some(&w)]).unwrap();
        // out = ceil(5/2) = 3, need (2*2+2-5)=1 pad at the end: windows [1,2],[3,4],[5,0]
        assert_eq!(r.dims(), &[1, 1, 3]);
        assert_eq!(r.as_f32().unwrap(), &[21.0, 43.0, 5.0]);
    }

    #[test]
    fn bad_shapes_are_errors() {
        let x = Tensor::from_f32(vec![1, 3, 4, 4], vec![0.0; 48]).unwrap();
        let w = Tensor::from_f32(vec![2, 2, 3, 3], vec![0.0; 36]).unwrap();
        let c = attrs([3, 3], [1, 1], [0; 4], [1, 1], 1, Layout::Nchw);
        assert!(conv(&c, &[Some(&x), Some(&w)])
            .unwrap_err()
            .0
            .contains("channels"));
        let small = Tensor::from_f32(vec![1, 2, 2, 2], vec![0.0; 8]).unwrap();
        assert!(conv(&c, &[Some(&small), Some(&w)]).is_err());
    }
}
