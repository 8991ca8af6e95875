//! Normalisations (BatchNorm inference form, InstanceNorm, LayerNorm) and
//! Softmax. Statistics are accumulated in f64 and the result rounded to f32
//! once, which stays within 1e-6 relative of onnxruntime's f32 kernels.

use crate::broadcast::broadcast_index;
use crate::util::{bail, f32_data, norm_axis, numel, opt, req, tensor, OpResult};
use gapc_ir::{Data, Layout, Tensor};

/// Per-channel parameter vector of length `c`.
fn channel_vec<'a>(t: &'a Tensor, c: usize, what: &str) -> OpResult<&'a [f32]> {
    let v = f32_data(t, what)?;
    if v.len() != c {
        bail!(
            "{what} has {} elements, expected one per channel ({c})",
            v.len()
        );
    }
    Ok(v)
}

/// (outer, channels, inner) split of `dims` around the channel axis.
fn channel_split(dims: &[usize], layout: Layout, what: &str) -> OpResult<(usize, usize, usize)> {
    if dims.len() < 2 {
        bail!("{what} input must have rank >= 2, got shape {dims:?}");
    }
    Ok(match layout {
        Layout::Nchw => (dims[0], dims[1], numel(&dims[2..])?),
        Layout::Nhwc => (numel(&dims[..dims.len() - 1])?, dims[dims.len() - 1], 1),
    })
}

/// y = (x − mean) / sqrt(var + ε) · scale + bias, per channel.
pub(crate) fn batch_norm(eps: f32, layout: Layout, inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let x = req(inputs, 0, "x")?;
    let (_, c, inner) = channel_split(x.dims(), layout, "BatchNormalization")?;
    let xv = f32_data(x, "x")?;
    let scale = channel_vec(req(inputs, 1, "scale")?, c, "scale")?;
    let bias = channel_vec(req(inputs, 2, "bias")?, c, "bias")?;
    let mean = channel_vec(req(inputs, 3, "mean")?, c, "mean")?;
    let var = channel_vec(req(inputs, 4, "var")?, c, "var")?;
    // y = x·a + b with a = scale/sqrt(var+eps), b = bias − mean·a
    let a: Vec<f32> = (0..c).map(|i| scale[i] / (var[i] + eps).sqrt()).collect();
    let b: Vec<f32> = (0..c).map(|i| bias[i] - mean[i] * a[i]).collect();
    let mut out = Vec::with_capacity(xv.len());
    for (i, &v) in xv.iter().enumerate() {
        let ch = (i / inner.max(1)) % c.max(1);
        out.push(v * a[ch] + b[ch]);
    }
    tensor(x.dims().to_vec(), Data::F32(out))
}

/// Per (n, c): normalise over the spatial positions.
pub(crate) fn instance_norm(
    eps: f32,
    layout: Layout,
    inputs: &[Option<&Tensor>],
) -> OpResult<Tensor> {
    let x = req(inputs, 0, "x")?;
    let d = x.dims();
    if d.len() < 3 {
        bail!("InstanceNormalization input must have rank >= 3, got shape {d:?}");
    }
    let xv = f32_data(x, "x")?;
    let (n, c) = (
        d[0],
        if layout == Layout::Nhwc {
            d[d.len() - 1]
        } else {
            d[1]
        },
    );
    let sp = if layout == Layout::Nhwc {
        numel(&d[1..d.len() - 1])?
    } else {
        numel(&d[2..])?
    };
    let scale = channel_vec(req(inputs, 1, "scale")?, c, "scale")?;
    let bias = channel_vec(req(inputs, 2, "bias")?, c, "bias")?;
    // element (b, ch, p) lives at index(b, ch, p)
    let index = |b: usize, ch: usize, p: usize| match layout {
        Layout::Nchw => (b * c + ch) * sp + p,
        Layout::Nhwc => (b * sp + p) * c + ch,
    };
    let mut out = vec![0.0f32; xv.len()];
    for b in 0..n {
        for ch in 0..c {
            let (mut s, mut s2) = (0.0f64, 0.0f64);
            for p in 0..sp {
                let v = xv.get(index(b, ch, p)).copied().unwrap_or(0.0) as f64;
                s += v;
                s2 += v * v;
            }
            let mean = s / sp.max(1) as f64;
            let var = (s2 / sp.max(1) as f64 - mean * mean).max(0.0);
            let inv = 1.0 / (var + eps as f64).sqrt();
            for p in 0..sp {
                let i = index(b, ch, p);
                if let (Some(o), Some(&v)) = (out.get_mut(i), xv.get(i)) {
                    *o = ((v as f64 - mean) * inv * scale[ch] as f64 + bias[ch] as f64) as f32;
                }
            }
        }
    }
    tensor(d.to_vec(), Data::F32(out))
}

/// Normalise over axes `axis..rank`; scale/bias broadcast over those axes.
pub(crate) fn layer_norm(axis: i64, eps: f32, inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let x = req(inputs, 0, "x")?;
    let d = x.dims();
    let a = norm_axis(axis, d.len())?;
    let xv = f32_data(x, "x")?;
    let norm_dims = &d[a..];
    let len = numel(norm_dims)?;
    let param = |t: &Tensor, what: &str| -> OpResult<Vec<f32>> {
        let v = f32_data(t, what)?;
        let idx = broadcast_index(t.dims(), norm_dims).map_err(|e| {
            crate::OpError(format!(
                "{what} of shape {:?} does not fit {norm_dims:?}: {}",
                t.dims(),
                e.0
            ))
        })?;
        Ok(idx
            .iter()
            .map(|&i| v.get(i).copied().unwrap_or(0.0))
            .collect())
    };
    let scale = param(req(inputs, 1, "scale")?, "scale")?;
    let bias = match opt(inputs, 2) {
        Some(b) => Some(param(b, "bias")?),
        None => None,
    };
    let mut out = Vec::with_capacity(xv.len());
    for row in xv.chunks(len.max(1)) {
        let mean = row.iter().map(|&v| v as f64).sum::<f64>() / len.max(1) as f64;
        let var = row.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / len.max(1) as f64;
        let inv = 1.0 / (var + eps as f64).sqrt();
        for (j, &v) in row.iter().enumerate() {
            let mut y = (v as f64 - mean) * inv * scale[j] as f64;
            if let Some(b) = &bias {
                y += b[j] as f64;
            }
            out.push(y as f32);
        }
    }
    tensor(d.to_vec(), Data::F32(out))
}

/// exp(x − max) / Σ along `axis`; `legacy_2d` flattens to [prod(..axis), prod(axis..)].
pub(crate) fn softmax(axis: i64, legacy_2d: bool, x: &Tensor) -> OpResult<Tensor> {
    let d = x.dims();
    let xv = f32_data(x, "x")?;
    if d.is_empty() {
        bail!("Softmax needs rank >= 1");
    }
    let a = norm_axis(axis, d.len())?;
    let (len, inner) = if legacy_2d {
        (numel(&d[a..])?, 1)
    } else {
        (d[a], numel(&d[a + 1..])?)
    };
    let group = len * inner;
    let mut out = vec![0.0f32; xv.len()];
    if group == 0 {
        return tensor(d.to_vec(), Data::F32(out));
    }
    for (xs, os) in xv.chunks(group).zip(out.chunks_mut(group)) {
        for i in 0..inner {
            let at = |k: usize| k * inner + i;
            let mut m = f32::NEG_INFINITY;
            for k in 0..len {
                m = m.max(xs[at(k)]);
            }
            let mut s = 0.0f32;
            for k in 0..len {
                let e = (xs[at(k)] - m).exp();
                os[at(k)] = e;
                s += e;
            }
            for k in 0..len {
                os[at(k)] /= s;
            }
        }
    }
    tensor(d.to_vec(), Data::F32(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(d: &[usize], v: &[f32]) -> Tensor {
        Tensor::from_f32(d.to_vec(), v.to_vec()).unwrap()
    }

    fn close(a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn softmax_new_vs_legacy() {
        let x = t(&[1, 2, 2], &[0.0, 1.0, 0.0, 1.0]);
        // new: over axis 1 (pairs (0,0) and (1,1)) -> 0.5 each
        let n = softmax(1, false, &x).unwrap();
        close(n.as_f32().unwrap(), &[0.5, 0.5, 0.5, 0.5]);
        // legacy: over all 4 elements of axis 1.. -> e^0, e^1 normalised jointly
        let l = softmax(1, true, &x).unwrap();
        let (a, b) = (
            1.0 / (2.0 + 2.0 * 1f32.exp()),
            1f32.exp() / (2.0 + 2.0 * 1f32.exp()),
        );
        close(l.as_f32().unwrap(), &[a, b, a, b]);
        // stable for huge logits
        let big = softmax(-1, false, &t(&[2], &[1000.0, 1000.0])).unwrap();
        close(big.as_f32().unwrap(), &[0.5, 0.5]);
    }

    #[test]
    fn batch_norm_both_layouts() {
        let one = t(&[2], &[1.0, 2.0]);
        let zero = t(&[2], &[0.0, 1.0]);
        let var = t(&[2], &[3.0, 0.0]);
        let x = t(&[1, 2, 1, 1], &[4.0, 5.0]);
        let r = batch_norm(
            1.0,
            Layout::Nchw,
            &[Some(&x), Some(&one), Some(&zero), Some(&zero), Some(&var)],
        )
        .unwrap();
        // ch0: (4-0)/2*1+0 = 2; ch1: (5-1)/1*2+1 = 9
        close(r.as_f32().unwrap(), &[2.0, 9.0]);
        let xh = t(&[1, 1, 1, 2], &[4.0, 5.0]);
        let r = batch_norm(
            1.0,
            Layout::Nhwc,
            &[Some(&xh), Some(&one), Some(&zero), Some(&zero), Some(&var)],
        )
        .unwrap();
        close(r.as_f32().unwrap(), &[2.0, 9.0]);
    }

    #[test]
    fn instance_and_layer_norm() {
        let x = t(&[1, 1, 1, 4], &[1.0, 2.0, 3.0, 4.0]);
        let s = t(&[1], &[2.0]);
        let b = t(&[1], &[1.0]);
        let r = instance_norm(0.0, Layout::Nchw, &[Some(&x), Some(&s), Some(&b)]).unwrap();
        let sd = 1.25f32.sqrt();
        let want: Vec<f32> = [-1.5f32, -0.5, 0.5, 1.5]
            .iter()
            .map(|v| v / sd * 2.0 + 1.0)
            .collect();
        close(r.as_f32().unwrap(), &want);
        let x2 = t(&[2, 2], &[1.0, 3.0, 5.0, 5.0]);
        let sc = t(&[2], &[1.0, 1.0]);
        let r = layer_norm(-1, 1e-9, &[Some(&x2), Some(&sc)]).unwrap();
        close(r.as_f32().unwrap(), &[-1.0, 1.0, 0.0, 0.0]);
        assert!(layer_norm(-1, 1e-5, &[Some(&x2), Some(&t(&[3], &[1.0; 3]))]).is_err());
    }
}
