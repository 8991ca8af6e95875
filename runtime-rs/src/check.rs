//! Argument checks shared by the kernels: every size a kernel indexes with is
//! computed here with checked arithmetic and compared with the slices, so the
//! loops that follow stay in bounds (their `get`s never miss).

use crate::error::Error;

/// Product of `dims` as usize, or a shape error naming `what` on overflow.
pub(crate) fn product(
    kernel: &'static str,
    what: &'static str,
    dims: &[u32],
) -> Result<usize, Error> {
    dims.iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d as usize))
        .ok_or(Error::Shape { kernel, what })
}

/// `got >= need`, else an operand error.
pub(crate) fn operand(
    kernel: &'static str,
    operand: &'static str,
    need: usize,
    got: usize,
) -> Result<(), Error> {
    if got < need {
        return Err(Error::Operand {
            kernel,
            operand,
            need,
            got,
        });
    }
    Ok(())
}

/// Bytes of `n` elements of `elem_bytes` each.
pub(crate) fn bytes(kernel: &'static str, n: usize, elem_bytes: usize) -> Result<usize, Error> {
    n.checked_mul(elem_bytes).ok_or(Error::Shape {
        kernel,
        what: "operand size overflows",
    })
}

/// Largest input coordinate a window reaches, `(out − 1)·stride + (k − 1)·dil`,
/// must stay below 2^31 so the loops' i64/usize coordinates cannot overflow.
pub(crate) fn window_reach(
    kernel: &'static str,
    out: u32,
    stride: u32,
    k: u32,
    dil: u32,
) -> Result<(), Error> {
    let reach = (u64::from(out.saturating_sub(1)) * u64::from(stride))
        .saturating_add(u64::from(k.saturating_sub(1)) * u64::from(dil));
    if reach > i32::MAX as u64 {
        return Err(Error::Shape {
            kernel,
            what: "window coordinates exceed 2^31",
        });
    }
    Ok(())
}
