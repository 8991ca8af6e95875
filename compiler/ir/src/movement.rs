//! What the constant inputs of Slice and Pad mean per axis (ONNX semantics:
//! negative indices count from the end, starts/ends clamp, INT64 extremes as
//! "to the end", negative steps, omitted axes/steps, negative pads crop).
//! The interpreter and the back end both resolve them here, so the emitted
//! index arithmetic cannot disagree with the reference.

/// One axis of a Slice: output index `j` reads input index `start + j * step`
/// for `j in 0..count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SliceAxis {
    pub start: i64,
    pub step: i64,
    pub count: usize,
}

impl SliceAxis {
    /// Whether the axis is copied unchanged (input extent `dim`).
    pub fn is_identity(&self, dim: usize) -> bool {
        self.start == 0 && self.step == 1 && self.count == dim
    }
}

fn norm_axis(axis: i64, rank: usize) -> Result<usize, String> {
    let a = if axis < 0 { axis + rank as i64 } else { axis };
    if a < 0 || a >= rank as i64 {
        return Err(format!("axis {axis} is out of range for rank {rank}"));
    }
    Ok(a as usize)
}

/// Per input axis of `dims`, what the Slice reads (axes it does not name are
/// whole). `axes`/`steps` default to `0..n` and ones.
pub fn slice_axes(
    dims: &[usize],
    starts: &[i64],
    ends: &[i64],
    axes: Option<&[i64]>,
    steps: Option<&[i64]>,
) -> Result<Vec<SliceAxis>, String> {
    let r = dims.len();
    let n = starts.len();
    let axes: Vec<i64> = axes.map_or_else(|| (0..n as i64).collect(), <[i64]>::to_vec);
    let steps: Vec<i64> = steps.map_or_else(|| vec![1; n], <[i64]>::to_vec);
    if ends.len() != n || axes.len() != n || steps.len() != n {
        return Err(format!(
            "Slice starts {starts:?}, ends {ends:?}, axes {axes:?}, steps {steps:?} differ in length"
        ));
    }
    let mut plan: Vec<SliceAxis> = dims
        .iter()
        .map(|&e| SliceAxis {
            start: 0,
            step: 1,
            count: e,
        })
        .collect();
    let mut done = vec![false; r];
    for i in 0..n {
        let ax = norm_axis(axes[i], r)?;
        if std::mem::replace(&mut done[ax], true) {
            return Err(format!("Slice axes {axes:?} repeat axis {ax}"));
        }
        let dim = dims[ax] as i128;
        let step = steps[i] as i128;
        if step == 0 {
            return Err(format!("Slice step on axis {ax} is 0"));
        }
        let norm = |v: i64| {
            let v = v as i128;
            if v < 0 {
                v + dim
            } else {
                v
            }
        };
        let (s, e) = if step > 0 {
            (norm(starts[i]).clamp(0, dim), norm(ends[i]).clamp(0, dim))
        } else {
            (
                norm(starts[i]).clamp(0, (dim - 1).max(0)),
                norm(ends[i]).clamp(-1, dim - 1),
            )
        };
        let count = if step > 0 {
            if e > s {
                (e - s + step - 1) / step
            } else {
                0
            }
        } else if s > e {
            (s - e + (-step) - 1) / (-step)
        } else {
            0
        };
        // |step| beyond the extent reads one element: keep it in i64.
        let step = step.clamp(-dim.max(1), dim.max(1));
        plan[ax] = SliceAxis {
            start: s as i64,
            step: step as i64,
            count: count as usize,
        };
    }
    Ok(plan)
}

/// Per axis of a rank-`rank` Pad, the elements added before and after
/// (negative: cropped). `pads` is begins then ends for `axes` (default all).
pub fn pad_amounts(
    rank: usize,
    pads: &[i64],
    axes: Option<&[i64]>,
) -> Result<(Vec<i64>, Vec<i64>), String> {
    let axes: Vec<usize> = match axes {
        Some(a) => a
            .iter()
            .map(|&v| norm_axis(v, rank))
            .collect::<Result<_, _>>()?,
        None => (0..rank).collect(),
    };
    if pads.len() != 2 * axes.len() {
        return Err(format!(
            "Pad has {} pads for {} axes (need begins then ends)",
            pads.len(),
            axes.len()
        ));
    }
    let mut begin = vec![0i64; rank];
    let mut end = vec![0i64; rank];
    for (i, &ax) in axes.iter().enumerate() {
        begin[ax] = pads[i];
        end[ax] = pads[i + axes.len()];
    }
    Ok((begin, end))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slice_clamps_extremes_and_reverses() {
        let p = slice_axes(&[3, 5], &[-1], &[i64::MIN], Some(&[1]), Some(&[-1])).unwrap();
        assert_eq!(
            p[0],
            SliceAxis {
                start: 0,
                step: 1,
                count: 3
            }
        );
        assert_eq!(
            p[1],
            SliceAxis {
                start: 4,
                step: -1,
                count: 5
            }
        );
        assert!(p[0].is_identity(3) && !p[1].is_identity(5));
        let p = slice_axes(&[4, 6], &[2], &[i64::MAX], Some(&[-1]), None).unwrap();
        assert_eq!(
            p[1],
            SliceAxis {
                start: 2,
                step: 1,
                count: 4
            }
        );
        let p = slice_axes(&[5, 7], &[0, 1], &[5, 7], None, Some(&[2, 3])).unwrap();
        assert_eq!((p[0].count, p[1].count), (3, 2));
        assert!(slice_axes(&[4], &[0], &[4], Some(&[0]), Some(&[0])).is_err());
        assert!(slice_axes(&[4], &[0, 1], &[4], None, None).is_err());
    }

    #[test]
    fn pads_per_axis() {
        let (b, e) = pad_amounts(3, &[1, 2], Some(&[-1])).unwrap();
        assert_eq!((b, e), (vec![0, 0, 1], vec![0, 0, 2]));
        let (b, e) = pad_amounts(2, &[-1, 1, 0, -2], None).unwrap();
        assert_eq!((b, e), (vec![-1, 1], vec![0, -2]));
        assert!(pad_amounts(2, &[1, 2, 3], None).is_err());
    }
}
