//! Numpy broadcasting: the output shape of several operands and, per
//! operand, the strides to walk it with (0 along broadcast axes).

use crate::util::{bail, numel, strides, OpResult};

/// The broadcast shape of all `shapes` (right-aligned, 1 stretches).
pub(crate) fn broadcast_shape(shapes: &[&[usize]]) -> OpResult<Vec<usize>> {
    let rank = shapes.iter().map(|s| s.len()).max().unwrap_or(0);
    let mut out = vec![1usize; rank];
    for s in shapes {
        let off = rank - s.len();
        for (i, &d) in s.iter().enumerate() {
            let o = &mut out[off + i];
            if *o == 1 {
                *o = d;
            } else if d != 1 && d != *o {
                bail!("shapes {:?} cannot be broadcast together", shapes);
            }
        }
    }
    Ok(out)
}

/// Strides of an operand of shape `dims` read as the broadcast shape `out`.
pub(crate) fn broadcast_strides(dims: &[usize], out: &[usize]) -> Vec<usize> {
    let st = strides(dims);
    let off = out.len() - dims.len();
    let mut r = vec![0usize; out.len()];
    for (i, &d) in dims.iter().enumerate() {
        if d != 1 {
            r[off + i] = st[i];
        }
    }
    r
}

/// For every element of the broadcast shape `out`, the flat index it reads
/// in an operand of shape `dims`.
pub(crate) fn broadcast_index(dims: &[usize], out: &[usize]) -> OpResult<Vec<usize>> {
    let off = out.len().checked_sub(dims.len());
    let fits = off.is_some_and(|off| {
        dims.iter()
            .enumerate()
            .all(|(i, &d)| d == 1 || d == out[off + i])
    });
    if !fits {
        bail!("cannot broadcast shape {dims:?} to {out:?}");
    }
    let n = numel(out)?;
    let st = broadcast_strides(dims, out);
    let mut idx = Vec::with_capacity(n);
    walk(out, &st, |i| idx.push(i));
    Ok(idx)
}

/// Calls `f(src_index)` for every element of `out` in row-major order, where
/// `src_index` follows `st`.
pub(crate) fn walk(out: &[usize], st: &[usize], mut f: impl FnMut(usize)) {
    if out.contains(&0) {
        return;
    }
    let rank = out.len();
    if rank == 0 {
        f(0);
        return;
    }
    let last = rank - 1;
    let (inner, inner_st) = (out[last], st[last]);
    let mut counter = vec![0usize; rank];
    let mut base = 0usize;
    loop {
        for j in 0..inner {
            f(base + j * inner_st);
        }
        // advance the outer odometer
        let mut ax = last;
        loop {
            if ax == 0 {
                return;
            }
            ax -= 1;
            counter[ax] += 1;
            base += st[ax];
            if counter[ax] < out[ax] {
                break;
            }
            base -= st[ax] * out[ax];
            counter[ax] = 0;
        }
    }
}

/// Elementwise `f(a, b)` with broadcasting; fast paths for equal shapes and
/// scalar operands, otherwise a strided walk with a contiguous inner loop.
pub(crate) fn binary_map<A: Copy, B: Copy, O>(
    a: &[A],
    ad: &[usize],
    b: &[B],
    bd: &[usize],
    f: impl Fn(A, B) -> O,
) -> OpResult<(Vec<usize>, Vec<O>)> {
    let out = broadcast_shape(&[ad, bd])?;
    let n = numel(&out)?;
    if a.len() != numel(ad)? || b.len() != numel(bd)? {
        bail!("internal: operand length disagrees with its shape");
    }
    if ad == bd {
        return Ok((out, a.iter().zip(b).map(|(&x, &y)| f(x, y)).collect()));
    }
    if b.len() == 1 && n == a.len() {
        let y = b[0];
        return Ok((out, a.iter().map(|&x| f(x, y)).collect()));
    }
    if a.len() == 1 && n == b.len() {
        let x = a[0];
        return Ok((out, b.iter().map(|&y| f(x, y)).collect()));
    }
    let sa = broadcast_strides(ad, &out);
    let sb = broadcast_strides(bd, &out);
    let mut res = Vec::with_capacity(n);
    if n == 0 {
        return Ok((out, res));
    }
    let rank = out.len();
    let last = rank - 1;
    let inner = out[last];
    let (ia, ib) = (sa[last], sb[last]);
    let mut counter = vec![0usize; rank];
    let (mut ba, mut bb) = (0usize, 0usize);
    loop {
        for j in 0..inner {
            // indices stay below the operand lengths by construction of the strides
            let x = a.get(ba + j * ia).copied();
            let y = b.get(bb + j * ib).copied();
            match (x, y) {
                (Some(x), Some(y)) => res.push(f(x, y)),
                _ => bail!("internal: broadcast index out of range"),
            }
        }
        let mut ax = last;
        loop {
            if ax == 0 {
                return Ok((out, res));
            }
            ax -= 1;
            counter[ax] += 1;
            ba += sa[ax];
            bb += sb[ax];
            if counter[ax] < out[ax] {
                break;
            }
            ba -= sa[ax] * out[ax];
            bb -= sb[ax] * out[ax];
            counter[ax] = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_broadcast_right_aligned() {
        assert_eq!(
            broadcast_shape(&[&[2, 1, 4], &[3, 1]]).unwrap(),
            vec![2, 3, 4]
        );
        assert_eq!(broadcast_shape(&[&[], &[5]]).unwrap(), vec![5]);
        assert!(broadcast_shape(&[&[2, 3], &[4]]).is_err());
    }

    #[test]
    fn binary_broadcasts_both_sides() {
        // [2,1] - [3] -> [2,3]
        let (d, v) =
            binary_map(&[10, 20], &[2, 1], &[1, 2, 3], &[3], |x: i64, y: i64| x - y).unwrap();
        assert_eq!(d, vec![2, 3]);
        assert_eq!(v, vec![9, 8, 7, 19, 18, 17]);
    }

    #[test]
    fn index_of_middle_broadcast() {
        // [2,1,2] read as [2,3,2]
        let idx = broadcast_index(&[2, 1, 2], &[2, 3, 2]).unwrap();
        assert_eq!(idx, vec![0, 1, 0, 1, 0, 1, 2, 3, 2, 3, 2, 3]);
    }
}
