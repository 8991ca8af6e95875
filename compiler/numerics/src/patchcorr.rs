//! PatchCorr in fp16 storage (docs/custom-ops.md, docs/numerics.md
//! "PatchCorr"): f16 `gmap`/`fmap`, f32 `coords`, int32 indices, f16 output.
//!
//! ```text
//! c' = NaN ? −2^20 : clamp(c, −2^20, 2^20)        for c = x, y (f32)
//! t  = (int32)c' (truncation); if (float)t > c': t = t − 1      floor
//! a  = c' − (float)t                              exact
//! raw[b][a'] = Σ_ch f32(g[ch])·f32(f[ch][y0+b−R][x0+a'−R])  f32, ch ascending, from 0
//!              (0 when the tap is outside the map)
//! w00 = (1−ay)·(1−ax), w01 = (1−ay)·ax, w10 = ay·(1−ax), w11 = ay·ax
//! out = f16(((w00·r00 + w01·r01) + w10·r10) + w11·r11)
//! ```
//! Every operation is one rounded f32 operation (no fused multiply-add);
//! f16×f16 products are exact in f32, so a kernel may use `fmadd.s` for the
//! dot products. The map is computed one tap row at a time (two rows of
//! `2R+2` sums live), which gives the same sums.

use crate::float::{f16_from_f32, f16_to_f32};
use half::f16;

/// Largest radius the kernels support (two tap rows of `2·7+2 = 16` f32 on
/// the core's stack).
pub const PATCHCORR_MAX_RADIUS: usize = 7;

/// Coordinates are clamped to ±2^20 before the floor, so the integer
/// conversion is always defined; every tap of a clamped coordinate on a map
/// smaller than 2^19 pixels is outside and reads 0.
const COORD_LIMIT: f32 = 1_048_576.0;

/// Shapes of one PatchCorr call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PatchCorrDims {
    pub edges: usize,
    pub patches: usize,
    pub frames: usize,
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    pub radius: usize,
}

impl PatchCorrDims {
    /// Output offsets per axis, `2R+1`.
    pub fn n(&self) -> usize {
        2 * self.radius + 1
    }
    /// Output elements: `edges·n·n·9`.
    pub fn out_len(&self) -> usize {
        self.edges * self.n() * self.n() * 9
    }
}

/// floor of a clamped coordinate and its fractional part (both exact).
pub fn coord_floor(c: f32) -> (i32, f32) {
    let c = if c.is_nan() {
        -COORD_LIMIT
    } else {
        c.clamp(-COORD_LIMIT, COORD_LIMIT)
    };
    // In range: the cast truncates towards zero, as C's (int32_t) does.
    let mut t = c as i32;
    if t as f32 > c {
        t -= 1;
    }
    (t, c - t as f32)
}

/// One row of dot-product taps: `row[a] = raw[b][a]` for tap row `yy`.
#[allow(clippy::too_many_arguments)]
fn tap_row(
    d: &PatchCorrDims,
    g: &[f16],
    gbase: usize,
    f: &[f16],
    fbase: usize,
    yy: i64,
    x0: i64,
    row: &mut [f32],
) {
    let plane = d.height * d.width;
    let r = d.radius as i64;
    for (a, out) in row.iter_mut().enumerate() {
        let xx = x0 + a as i64 - r;
        *out = if (0..d.height as i64).contains(&yy) && (0..d.width as i64).contains(&xx) {
            let off = fbase + yy as usize * d.width + xx as usize;
            let mut acc = 0.0f32;
            for ch in 0..d.channels {
                acc += f16_to_f32(g[gbase + ch * 9]) * f16_to_f32(f[off + ch * plane]);
            }
            acc
        } else {
            0.0
        };
    }
}

/// Outputs of edge `e`, patch pixel `pix` (`out[(dy·n + dx)·9]`, stride 9),
/// with `k = kk[e]`, `j = jj[e]` already checked against patches/frames.
#[allow(clippy::too_many_arguments)]
pub fn patch_corr_pixel_f16(
    d: &PatchCorrDims,
    gmap: &[f16],
    fmap: &[f16],
    x: f32,
    y: f32,
    k: usize,
    j: usize,
    pix: usize,
    out: &mut [f16],
) {
    let n = d.n();
    let taps = n + 1;
    let (x0, ax) = coord_floor(x);
    let (y0, ay) = coord_floor(y);
    let (x0, y0) = (i64::from(x0), i64::from(y0));
    let r = d.radius as i64;
    let gbase = k * d.channels * 9 + pix;
    let fbase = j * d.channels * d.height * d.width;
    let w00 = (1.0 - ay) * (1.0 - ax);
    let w01 = (1.0 - ay) * ax;
    let w10 = ay * (1.0 - ax);
    let w11 = ay * ax;
    let mut top = [0f32; 2 * PATCHCORR_MAX_RADIUS + 2];
    let mut bot = [0f32; 2 * PATCHCORR_MAX_RADIUS + 2];
    tap_row(d, gmap, gbase, fmap, fbase, y0 - r, x0, &mut top[..taps]);
    for dy in 0..n {
        tap_row(
            d,
            gmap,
            gbase,
            fmap,
            fbase,
            y0 + dy as i64 + 1 - r,
            x0,
            &mut bot[..taps],
        );
        for dx in 0..n {
            let v = w00 * top[dx] + w01 * top[dx + 1] + w10 * bot[dx] + w11 * bot[dx + 1];
            out[(dy * n + dx) * 9] = f16_from_f32(v);
        }
        top = bot;
    }
}

/// Why a PatchCorr call cannot run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PatchCorrError {
    #[error("radius {0} exceeds the supported maximum {PATCHCORR_MAX_RADIUS}")]
    Radius(usize),
    #[error("{what} has {got} elements, expected {want}")]
    Length {
        what: &'static str,
        got: usize,
        want: usize,
    },
    #[error("{what}[{edge}] = {value} is out of range 0..{bound}")]
    Index {
        what: &'static str,
        edge: usize,
        value: i64,
        bound: usize,
    },
}

/// The whole op: `corr[e, dy, dx, py, px]` (f16, `[edges, n, n, 3, 3]`).
pub fn patch_corr_f16(
    d: &PatchCorrDims,
    gmap: &[f16],
    fmap: &[f16],
    coords: &[f32],
    kk: &[i64],
    jj: &[i64],
) -> Result<Vec<f16>, PatchCorrError> {
    if d.radius > PATCHCORR_MAX_RADIUS {
        return Err(PatchCorrError::Radius(d.radius));
    }
    let checks = [
        ("gmap", gmap.len(), d.patches * d.channels * 9),
        (
            "fmap",
            fmap.len(),
            d.frames * d.channels * d.height * d.width,
        ),
        ("coords", coords.len(), d.edges * 18),
        ("kk", kk.len(), d.edges),
        ("jj", jj.len(), d.edges),
    ];
    for (what, got, want) in checks {
        if got != want {
            return Err(PatchCorrError::Length { what, got, want });
        }
    }
    let index = |what: &'static str, v: &[i64], e: usize, bound: usize| {
        usize::try_from(v[e])
            .ok()
            .filter(|&i| i < bound)
            .ok_or(PatchCorrError::Index {
                what,
                edge: e,
                value: v[e],
                bound,
            })
    };
    let n = d.n();
    let mut out = vec![f16::ZERO; d.out_len()];
    for e in 0..d.edges {
        let k = index("kk", kk, e, d.patches)?;
        let j = index("jj", jj, e, d.frames)?;
        for pix in 0..9 {
            let x = coords[e * 18 + pix];
            let y = coords[e * 18 + 9 + pix];
            let base = e * n * n * 9 + pix;
            patch_corr_pixel_f16(d, gmap, fmap, x, y, k, j, pix, &mut out[base..]);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_is_exact_and_clamped() {
        assert_eq!(coord_floor(2.75), (2, 0.75));
        assert_eq!(coord_floor(-0.25), (-1, 0.75));
        assert_eq!(coord_floor(-3.0), (-3, 0.0));
        assert_eq!(coord_floor(f32::NAN), (-1_048_576, 0.0));
        assert_eq!(coord_floor(1e30), (1_048_576, 0.0));
        assert_eq!(coord_floor(-1e30), (-1_048_576, 0.0));
    }

    /// A 1-channel map with f = 1 everywhere and g = 2: every inside tap is 2,
    /// so an output is 2·(sum of the weights of its inside taps).
    #[test]
    fn ones_map_gives_weight_sums() {
        let d = PatchCorrDims {
            edges: 1,
            patches: 1,
            frames: 1,
            channels: 1,
            height: 4,
            width: 4,
            radius: 1,
        };
        let g = vec![f16::from_f32(2.0); 9];
        let f = vec![f16::from_f32(1.0); 16];
        // Every pixel at (x, y) = (0.5, 0.25): taps x ∈ {−1, 0, 1, 2}.
        let mut coords = vec![0.5f32; 9];
        coords.extend([0.25f32; 9]);
        let out = patch_corr_f16(&d, &g, &f, &coords, &[0], &[0]).unwrap();
        let at = |dy: usize, dx: usize| out[(dy * 3 + dx) * 9].to_f32();
        // dx = 0 samples x − 1 = −0.5: taps −1 (outside, weight 0.5) and 0.
        assert_eq!(at(1, 0), 1.0);
        assert_eq!(at(1, 1), 2.0);
        // dy = 0 samples y − 1 = −0.75: taps −1 (outside, 0.75) and 0 (0.25).
        assert_eq!(at(0, 1), 0.5);
        assert_eq!(at(0, 0), 0.25);
    }

    #[test]
    fn bad_index_and_radius_are_errors() {
        let d = PatchCorrDims {
            edges: 1,
            patches: 1,
            frames: 1,
            channels: 1,
            height: 2,
            width: 2,
            radius: 1,
        };
        let g = vec![f16::ONE; 9];
        let f = vec![f16::ONE; 4];
        let c = vec![0.0f32; 18];
        assert!(matches!(
            patch_corr_f16(&d, &g, &f, &c, &[0], &[1]),
            Err(PatchCorrError::Index { what: "jj", .. })
        ));
        let big = PatchCorrDims { radius: 8, ..d };
        assert_eq!(
            patch_corr_f16(&big, &g, &f, &c, &[0], &[0]),
            Err(PatchCorrError::Radius(8))
        );
    }
}
