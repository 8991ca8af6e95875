//! The strided N-d copy of data-movement jobs (transpose, reshape copy;
//! the emitted C's `gapc_cg_copy_nd`): `dst[idx] = src[idx]` over an index
//! space of `shape`, each side addressed with its own byte strides.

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
