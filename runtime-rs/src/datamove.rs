//! The strided N-d copy of data-movement jobs (transpose, reshape copy;
//! the emitted C's `gapc_cg_copy_nd`): `dst[idx] = src[idx]` over an index
//! space of `shape`, each side addressed with its own byte strides; and
//! the Slice/Pad remap (runtime-c `gapc_remap_nd`).

use crate::check;
use crate::error::Error;
use crate::split::Split;

/// Largest rank [`copy_nd`] takes.
pub const MAX_RANK: usize = 8;

/// A strided copy; `shape`, `dst_strides` and `src_strides` have the rank's
/// length (strides in bytes; a transpose permutes the source strides).
#[derive(Debug, Clone, Copy)]
pub struct CopyNd<'a> {
    pub src: &'a [u8],
    pub elem_bytes: u32,
    pub shape: &'a [u32],
    pub dst_strides: &'a [u32],
    pub src_strides: &'a [u32],
}

/// Highest byte offset + 1 an index space reaches with `strides`
/// (0 for an empty space).
fn reach(shape: &[u32], strides: &[u32], elem: u64) -> Option<u64> {
    if shape.contains(&0) {
        return Some(0);
    }
    shape.iter().zip(strides).try_fold(elem, |acc, (&n, &s)| {
        acc.checked_add(u64::from(n - 1).checked_mul(u64::from(s))?)
    })
}

/// Copies into `dst`; splits the outermost dimension. Rank 1..=[`MAX_RANK`].
pub fn copy_nd(a: &CopyNd<'_>, dst: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "copy_nd";
    let rank = a.shape.len();
    if rank == 0 || rank > MAX_RANK {
        return Err(Error::Shape {
            kernel: K,
            what: "rank must be 1..=8",
        });
    }
    if a.dst_strides.len() != rank || a.src_strides.len() != rank {
        return Err(Error::Shape {
            kernel: K,
            what: "one stride per dimension on each side",
        });
    }
    let elem = a.elem_bytes as usize;
    let too_big = Error::Shape {
        kernel: K,
        what: "addresses overflow",
    };
    let src_need = reach(a.shape, a.src_strides, elem as u64).ok_or(too_big)?;
    let dst_need = reach(a.shape, a.dst_strides, elem as u64).ok_or(too_big)?;
    let src_need = usize::try_from(src_need).map_err(|_| too_big)?;
    let dst_need = usize::try_from(dst_need).map_err(|_| too_big)?;
    check::operand(K, "src", src_need, a.src.len())?;
    check::operand(K, "dst", dst_need, dst.len())?;
    if src_need == 0 || elem == 0 {
        return Ok(()); // empty index space or elements
    }
    // Odometer over the inner dims, innermost fastest; offsets stay below
    // the reaches checked above.
    let (Some((&n0, shape_in)), Some((&s0, ss_in)), Some((&d0, ds_in))) = (
        a.shape.split_first(),
        a.src_strides.split_first(),
        a.dst_strides.split_first(),
    ) else {
        return Ok(());
    };
    let mut buf = [0u32; MAX_RANK];
    let idx = buf.get_mut(..shape_in.len()).unwrap_or(&mut []);
    for i0 in split.range(n0 as usize) {
        idx.fill(0);
        loop {
            let (mut so, mut dof) = (i0 * s0 as usize, i0 * d0 as usize);
            for ((&i, &s), &d) in idx.iter().zip(ss_in).zip(ds_in) {
                so += i as usize * s as usize;
                dof += i as usize * d as usize;
            }
            if let (Some(s), Some(o)) = (a.src.get(so..so + elem), dst.get_mut(dof..dof + elem)) {
                o.copy_from_slice(s);
            }
            let mut wrapped = true;
            for (i, &n) in idx.iter_mut().zip(shape_in).rev() {
                *i += 1;
                if *i < n {
                    wrapped = false;
                    break;
                }
                *i = 0;
            }
            if wrapped {
                break;
            }
        }
    }
    Ok(())
}

/// Border of a [`remap_nd`] (runtime-c `gapc_border_t`): what an input
/// index outside the input reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Border {
    /// The constant `value`.
    Constant,
    /// The nearest edge element.
    Edge,
    /// The reflection without repeating the edge (period `2 * (extent - 1)`).
    Reflect,
}

/// Slice and Pad of a tile (runtime-c `gapc_remap_args_t`): output element
/// `j` reads input index `first[d] + j[d] * step[d]` on every axis `d`;
/// indices outside `0..extent[d]` take the [`Border`]. The source tile
/// starts at input index `origin[d]`, `src_strides[d]` bytes per index.
/// All arrays have the rank's length.
#[derive(Debug, Clone, Copy)]
pub struct Remap<'a> {
    pub src: &'a [u8],
    pub elem_bytes: u32,
    pub shape: &'a [u32],
    pub dst_strides: &'a [u32],
    pub src_strides: &'a [u32],
    pub first: &'a [i32],
    pub step: &'a [i32],
    pub extent: &'a [u32],
    pub origin: &'a [u32],
    pub border: Border,
    /// The constant border element: its `elem_bytes` low bytes, little-endian.
    pub value: u32,
}

/// Input index of `i` on an axis of `n` elements, `None` for the constant.
fn border_index(i: i64, n: i64, border: Border) -> Option<i64> {
    if (0..n).contains(&i) {
        return Some(i);
    }
    match border {
        Border::Constant => None,
        Border::Edge => Some(if i < 0 { 0 } else { n - 1 }),
        Border::Reflect if n == 1 => Some(0),
        Border::Reflect => {
            let period = 2 * (n - 1);
            let m = i.rem_euclid(period);
            Some(if m >= n { period - m } else { m })
        }
    }
}

/// Writes the remapped tile into `dst`; splits the outermost dimension.
/// A source or destination byte outside its slice is an error; what was
/// written before it stays (the shapes are checked first).
pub fn remap_nd(a: &Remap<'_>, dst: &mut [u8], split: Split) -> Result<(), Error> {
    const K: &str = "remap_nd";
    let rank = a.shape.len();
    if rank == 0 || rank > MAX_RANK || !(1..=4).contains(&a.elem_bytes) {
        return Err(Error::Shape {
            kernel: K,
            what: "rank must be 1..=8 and elements 1..=4 bytes",
        });
    }
    let lens = [
        a.dst_strides.len(),
        a.src_strides.len(),
        a.first.len(),
        a.step.len(),
        a.extent.len(),
        a.origin.len(),
    ];
    if lens.iter().any(|&l| l != rank) {
        return Err(Error::Shape {
            kernel: K,
            what: "one stride, first, step, extent and origin per dimension",
        });
    }
    if a.shape.contains(&0) {
        return Ok(());
    }
    if a.border != Border::Constant && a.extent.contains(&0) {
        return Err(Error::Shape {
            kernel: K,
            what: "edge and reflect borders need a non-empty input",
        });
    }
    let dst_need = reach(a.shape, a.dst_strides, u64::from(a.elem_bytes)).unwrap_or(u64::MAX);
    check::operand(
        K,
        "dst",
        usize::try_from(dst_need).unwrap_or(usize::MAX),
        dst.len(),
    )?;
    let elem = a.elem_bytes as usize;
    let value = a.value.to_le_bytes();
    let outside = Error::Shape {
        kernel: K,
        what: "a source index lies outside the source tile",
    };
    let rows = split.range(a.shape[0] as usize);
    if rows.is_empty() {
        return Ok(());
    }
    let mut idx = [0u32; MAX_RANK];
    let idx = idx.get_mut(..rank).unwrap_or(&mut []);
    if let Some(i0) = idx.first_mut() {
        *i0 = rows.start as u32;
    }
    loop {
        let mut dof = 0usize;
        let mut so = 0i64;
        let mut fill = false;
        let axes = idx
            .iter()
            .zip(a.dst_strides)
            .zip(a.first.iter().zip(a.step))
            .zip(a.extent.iter().zip(a.origin).zip(a.src_strides));
        for (((&j, &ds), (&first, &step)), ((&n, &org), &ss)) in axes {
            dof += j as usize * ds as usize;
            let i = i64::from(first) + i64::from(j) * i64::from(step);
            match border_index(i, i64::from(n), a.border) {
                None => fill = true,
                Some(i) => so += (i - i64::from(org)) * i64::from(ss),
            }
        }
        let o = dst.get_mut(dof..dof + elem).ok_or(outside)?;
        if fill {
            o.copy_from_slice(value.get(..elem).ok_or(outside)?);
        } else {
            let so = usize::try_from(so).map_err(|_| outside)?;
            o.copy_from_slice(a.src.get(so..so + elem).ok_or(outside)?);
        }
        // Odometer: innermost fastest, the outermost up to this core's end.
        let mut d = rank;
        loop {
            d -= 1;
            let limit = if d == 0 { rows.end as u32 } else { a.shape[d] };
            idx[d] += 1;
            if idx[d] < limit {
                break;
            }
            if d == 0 {
                return Ok(());
            }
            idx[d] = 0;
        }
    }
}
