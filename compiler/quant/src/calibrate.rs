//! Calibration: run the f32 interpreter over calibration samples and observe
//! the range of every float value.
//!
//! Each value keeps its exact min/max and a deterministic strided subsample
//! (at most [`SAMPLES_PER_TENSOR`] elements per sample), from which the
//! percentile and MSE-optimal observers pick their clipping range. The
//! stride is coprime with every dimension, so a channels-last tensor is
//! sampled evenly over its channels (a stride of 8 over 96 channels would
//! only ever see channels 0, 8, 16, ...).

use crate::QuantError;
use gapc_ir::{Data, Graph, NodeId, Tensor, ValueId};
use std::collections::BTreeMap;

/// Elements kept per tensor and sample for percentile/MSE range search.
pub const SAMPLES_PER_TENSOR: usize = 1 << 15;

/// How an activation's clipping range is chosen from calibration data.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum Observer {
    /// The exact minimum and maximum seen.
    MinMax,
    /// The `p` and `100 − p` percentiles (p in (50, 100]).
    Percentile(f64),
    /// The range (a shrink of min/max) minimising int8 quantization MSE.
    Mse,
}

impl std::fmt::Display for Observer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Observer::MinMax => f.write_str("minmax"),
            Observer::Percentile(p) => write!(f, "percentile:{p}"),
            Observer::Mse => f.write_str("mse"),
        }
    }
}

impl std::str::FromStr for Observer {
    type Err = QuantError;
    fn from_str(s: &str) -> Result<Self, QuantError> {
        let bad = || {
            QuantError::Options(format!(
            "observer '{s}' is not one of minmax, mse, percentile, percentile:P (P in (50, 100])"
        ))
        };
        match s {
            "minmax" => Ok(Observer::MinMax),
            "mse" => Ok(Observer::Mse),
            "percentile" => Ok(Observer::Percentile(99.99)),
            _ => {
                let p: f64 = s
                    .strip_prefix("percentile:")
                    .ok_or_else(bad)?
                    .parse()
                    .map_err(|_| bad())?;
                if p > 50.0 && p <= 100.0 {
                    Ok(Observer::Percentile(p))
                } else {
                    Err(bad())
                }
            }
        }
    }
}

/// What calibration saw of one value.
#[derive(Clone, Debug, Default)]
pub struct ValueStats {
    pub min: f32,
    pub max: f32,
    /// Strided subsample of finite elements, over all samples.
    pub samples: Vec<f32>,
    pub seen: bool,
    /// Shape of the observed tensor (for strides that do not alias channels).
    pub dims: Vec<usize>,
}

impl ValueStats {
    pub(crate) fn observe(&mut self, v: &[f32], dims: &[usize]) {
        let finite = v.iter().copied().filter(|x| x.is_finite());
        let (lo, hi) = finite.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        if lo > hi {
            return;
        }
        if self.seen {
            self.min = self.min.min(lo);
            self.max = self.max.max(hi);
        } else {
            self.min = lo;
            self.max = hi;
            self.seen = true;
        }
        let step = sample_stride(v.len(), dims);
        self.dims = dims.to_vec();
        self.samples
            .extend(v.iter().step_by(step).copied().filter(|x| x.is_finite()));
    }

    /// The clipping range `[lo, hi]` the observer picks; always contains 0.
    pub fn range(&self, observer: Observer) -> (f32, f32) {
        let (lo, hi) = match observer {
            Observer::MinMax => (self.min, self.max),
            Observer::Percentile(p) => {
                let mut s = self.samples.clone();
                s.sort_by(f32::total_cmp);
                if s.is_empty() {
                    (self.min, self.max)
                } else {
                    let at = |q: f64| {
                        let i = ((q / 100.0) * (s.len() - 1) as f64).round() as usize;
                        s[i.min(s.len() - 1)]
                    };
                    (at(100.0 - p), at(p))
                }
            }
            Observer::Mse => mse_range(self.min, self.max, &self.samples, &self.dims),
        };
        (lo.min(0.0), hi.max(0.0))
    }
}

/// The smallest stride ≥ `len / SAMPLES_PER_TENSOR` sharing no factor with
/// any dimension: element `i·stride` then cycles through every index of
/// every axis, instead of aliasing onto a subset of the channels.
pub fn sample_stride(len: usize, dims: &[usize]) -> usize {
    coprime_stride(len.div_ceil(SAMPLES_PER_TENSOR), dims)
}

/// The smallest stride ≥ `min` (and ≥ 1) coprime with every dimension.
fn coprime_stride(min: usize, dims: &[usize]) -> usize {
    fn gcd(a: usize, b: usize) -> usize {
        if b == 0 {
            a
        } else {
            gcd(b, a % b)
        }
    }
    let mut step = min.max(1);
    while dims.iter().any(|&d| d > 1 && gcd(step, d) != 1) {
        step += 1;
    }
    step
}

/// Asymmetric 8-bit quantization of `[lo, hi]` (containing 0): scale and zero
/// point such that `lo ↦ −128`, `hi ↦ 127` (up to rounding of the zero point).
pub fn int8_params(lo: f32, hi: f32) -> (f32, i32) {
    let (lo, hi) = (lo.min(0.0) as f64, hi.max(0.0) as f64);
    let span = hi - lo;
    if !(span > 0.0 && span.is_finite()) {
        return (1.0, 0);
    }
    let scale = span / 255.0;
    let zp = (-128.0 - lo / scale).round().clamp(-128.0, 127.0) as i32;
    (scale as f32, zp)
}

/// Squared error of quantizing `xs` with the int8 grid of `[lo, hi]`.
fn quant_mse(xs: &[f32], lo: f32, hi: f32) -> f64 {
    let (s, zp) = int8_params(lo, hi);
    let s = s as f64;
    xs.iter()
        .map(|&x| {
            let q = ((x as f64 / s).round() + zp as f64).clamp(-128.0, 127.0);
            let d = (q - zp as f64) * s - x as f64;
            d * d
        })
        .sum()
}

/// Coordinate search over shrink factors of each end of `[min, max]`
/// (upper end first, then lower, each over 60 steps down to 10 %), on at
/// most 8192 of the kept samples. The kept samples are already strided by a
/// stride coprime with `dims`, so thinning them by another such stride still
/// visits every channel.
fn mse_range(min: f32, max: f32, all: &[f32], dims: &[usize]) -> (f32, f32) {
    if all.is_empty() {
        return (min, max);
    }
    let step = coprime_stride(all.len().div_ceil(8192), dims);
    let xs: Vec<f32> = all.iter().step_by(step).copied().collect();
    let (mut lo, mut hi) = (min.min(0.0), max.max(0.0));
    let mut best = quant_mse(&xs, lo, hi);
    for end in 0..2 {
        let (base_lo, base_hi) = (lo, hi);
        for i in 1..=60 {
            let a = 1.0 - i as f32 * 0.015;
            let (l, h) = if end == 0 {
                (base_lo, base_hi * a)
            } else {
                (base_lo * a, base_hi)
            };
            let e = quant_mse(&xs, l, h);
            if e < best {
                best = e;
                lo = l;
                hi = h;
            }
        }
    }
    (lo, hi)
}

/// Calibration statistics of every float value (graph inputs and node outputs).
#[derive(Clone, Debug, Default)]
pub struct Calibration {
    pub stats: BTreeMap<ValueId, ValueStats>,
    pub samples: usize,
}

impl Calibration {
    pub fn get(&self, v: ValueId) -> Option<&ValueStats> {
        self.stats.get(&v).filter(|s| s.seen)
    }
}

fn as_f32(t: &Tensor) -> Option<Vec<f32>> {
    match t.data() {
        Data::F32(v) => Some(v.clone()),
        Data::F16(_) | Data::BF16(_) | Data::F64(_) => Some(
            t.data()
                .to_f64_vec()
                .into_iter()
                .map(|x| x as f32)
                .collect(),
        ),
        _ => None,
    }
}

/// Runs every sample through the f32 interpreter and records value stats.
/// `progress(done, total)` is called after each sample.
pub fn calibrate(
    g: &Graph,
    samples: &[Vec<(String, Tensor)>],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Calibration, QuantError> {
    let mut cal = Calibration::default();
    for (i, sample) in samples.iter().enumerate() {
        for &v in &g.inputs {
            let name = &g.value(v).name;
            if let Some((_, t)) = sample.iter().find(|(n, _)| n == name) {
                if let Some(x) = as_f32(t) {
                    cal.stats.entry(v).or_default().observe(&x, t.dims());
                }
            }
        }
        let mut observe = |n: NodeId, outs: &[Tensor]| {
            for (&v, t) in g.node(n).outputs.iter().zip(outs) {
                if let Some(x) = as_f32(t) {
                    cal.stats.entry(v).or_default().observe(&x, t.dims());
                }
            }
        };
        gapc_interp::run_traced(g, sample, &mut observe)?;
        cal.samples += 1;
        progress(i + 1, samples.len());
    }
    Ok(cal)
}

/// `--calib random:N`: N samples, every float input element drawn from the
/// standard normal distribution N(0, 1) (xorshift64* seeded with 0x5eed plus
/// the sample index, Box–Muller). Integer inputs have no meaningful random
/// distribution (they are indices), so they are an error.
pub fn random_samples(g: &Graph, n: usize) -> Result<Vec<Vec<(String, Tensor)>>, QuantError> {
    let mut out = Vec::with_capacity(n);
    for s in 0..n {
        let mut rng = Rng(0x5eed_0000 + s as u64 * 0x9E37_79B9);
        let mut sample = Vec::new();
        for &v in &g.inputs {
            let val = g.value(v);
            let dims = val.ty.shape.static_dims().ok_or_else(|| {
                QuantError::Options(format!("input '{}' has no static shape", val.name))
            })?;
            if !val.ty.dtype.is_float() {
                return Err(QuantError::Options(format!(
                    "--calib random:N cannot invent data for integer input '{}' ({}); give --calib FILE.npz",
                    val.name, val.ty
                )));
            }
            let len: usize = dims.iter().product();
            let data: Vec<f32> = (0..len).map(|_| rng.normal() as f32).collect();
            let t = Tensor::from_f32(dims, data).map_err(|e| QuantError::Options(e.to_string()))?;
            sample.push((val.name.clone(), t));
        }
        out.push(sample);
    }
    Ok(out)
}

/// xorshift64* (deterministic, no RNG crate needed).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-300), self.next());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn int8_params_map_range_ends() {
        let (s, zp) = int8_params(0.0, 2.55);
        assert!((s - 0.01).abs() < 1e-7);
        assert_eq!(zp, -128);
        let (s, zp) = int8_params(-1.0, 1.0);
        assert!((s - 2.0 / 255.0).abs() < 1e-7);
        assert_eq!(zp, -1); // −128 + 127.5 = −0.5 rounds half away from zero
    }

    #[test]
    fn percentile_and_mse_clip_outliers() {
        let mut st = ValueStats::default();
        let mut v: Vec<f32> = (0..10000).map(|i| (i % 100) as f32 / 100.0).collect();
        v.push(100.0);
        let n = v.len();
        st.observe(&v, &[n]);
        assert_eq!(st.range(Observer::MinMax), (0.0, 100.0));
        let (_, hi) = st.range(Observer::Percentile(99.9));
        assert!(hi < 1.0, "{hi}");
        // One outlier among 10 001 samples costs less unclipped than clipped:
        // MSE keeps (close to) the full range, never beyond it.
        let (lo, hi) = st.range(Observer::Mse);
        assert!(lo == 0.0 && hi <= 100.0 && hi > 50.0, "{hi}");
    }

    /// [1, 45, 60, 96] channels-last (TinyDEVO's imap): one channel in 8 holds
    /// the large values. A stride of 8 (the old `len / 32768`) saw channels
    /// 0, 8, 16, ... only, so the percentile range missed them entirely.
    #[test]
    fn subsample_covers_every_channel() {
        let dims = [1, 45, 60, 96];
        let len: usize = dims.iter().product();
        let v: Vec<f32> = (0..len)
            .map(|i| if i % 96 % 8 == 1 { 1.0 } else { 0.1 })
            .collect();
        let step = sample_stride(len, &dims);
        assert!(
            step >= len.div_ceil(SAMPLES_PER_TENSOR) && step % 2 == 1 && !step.is_multiple_of(3)
        );
        let mut st = ValueStats::default();
        // Four calibration samples: the MSE observer thins their concatenation again.
        for _ in 0..4 {
            st.observe(&v, &dims);
        }
        let mut per_channel = [0usize; 96];
        for i in (0..len).step_by(step) {
            per_channel[i % 96] += 1;
        }
        let (lo, hi) = (per_channel.iter().min(), per_channel.iter().max());
        assert!(
            lo.zip(hi).is_some_and(|(a, b)| *a > 0 && b - a <= 1),
            "{per_channel:?}"
        );
        assert_eq!(st.range(Observer::Percentile(99.99)), (0.0, 1.0));
        // Clipping the 1.0s (one element in 8) costs far more than coarse steps.
        let (lo, hi) = st.range(Observer::Mse);
        assert!(lo == 0.0 && hi > 0.9, "{hi}");
    }

    #[test]
    fn observer_parsing() {
        assert_eq!("mse".parse::<Observer>().unwrap(), Observer::Mse);
        assert_eq!(
            "percentile:99.9".parse::<Observer>().unwrap(),
            Observer::Percentile(99.9)
        );
        assert!("percentile:20".parse::<Observer>().is_err());
        assert!("max".parse::<Observer>().is_err());
    }
}
