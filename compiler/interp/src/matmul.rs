//! Dense products: the shared f32 GEMM kernel, MatMul (numpy semantics),
//! Gemm and FullyConnected.
//!
//! Determinism invariant (also relied on by conv.rs): every output element is
//! `sum_{p=0..K} a[i,p]·b[p,j]`, accumulated in f32 in increasing `p`
//! starting from 0.0, with no fused multiply-add; blocking only changes which
//! elements are computed together, never the order of one element's sum, so
//! results are identical whatever the blocking (and would stay so if row
//! blocks were spread across threads).

use crate::broadcast::broadcast_shape;
use crate::util::{bail, f32_data, numel, opt, req, tensor, OpResult};
use gapc_ir::{Activation, Data, GemmAttrs, Tensor};

/// Columns of C processed together: a 4×NB block of C (4 kB) stays in L1
/// while the K rows of B stream past it.
const NB: usize = 256;

/// `c[m×n] = a[m×k] · b[k×n]`, all row-major and contiguous. `c` is
/// overwritten.
pub(crate) fn gemm(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    c: &mut [f32],
) -> OpResult<()> {
    let (ma, mb, mc) = (m.checked_mul(k), k.checked_mul(n), m.checked_mul(n));
    if ma != Some(a.len()) || mb != Some(b.len()) || mc != Some(c.len()) {
        bail!("internal: gemm operand sizes disagree with {m}x{k}·{k}x{n}");
    }
    c.fill(0.0);
    if n == 0 {
        return Ok(());
    }
    let mut i0 = 0;
    // Four rows of C at a time: each loaded element of B feeds four FMAs.
    while i0 + 4 <= m {
        let block = &mut c[i0 * n..(i0 + 4) * n];
        let (r0, rest) = block.split_at_mut(n);
        let (r1, rest) = rest.split_at_mut(n);
        let (r2, r3) = rest.split_at_mut(n);
        let arows = &a[i0 * k..(i0 + 4) * k];
        for j0 in (0..n).step_by(NB) {
            let j1 = (j0 + NB).min(n);
            let (c0, c1, c2, c3) = (
                &mut r0[j0..j1],
                &mut r1[j0..j1],
                &mut r2[j0..j1],
                &mut r3[j0..j1],
            );
            for p in 0..k {
                let bv = &b[p * n + j0..p * n + j1];
                let (a0, a1, a2, a3) = (arows[p], arows[k + p], arows[2 * k + p], arows[3 * k + p]);
                for ((((x, o0), o1), o2), o3) in bv
                    .iter()
                    .zip(c0.iter_mut())
                    .zip(c1.iter_mut())
                    .zip(c2.iter_mut())
                    .zip(c3.iter_mut())
                {
                    *o0 += a0 * x;
                    *o1 += a1 * x;
                    *o2 += a2 * x;
                    *o3 += a3 * x;
                }
            }
        }
        i0 += 4;
    }
    for i in i0..m {
        let row = &mut c[i * n..(i + 1) * n];
        let arow = &a[i * k..(i + 1) * k];
        for j0 in (0..n).step_by(NB) {
            let j1 = (j0 + NB).min(n);
            let cr = &mut row[j0..j1];
            for (p, &av) in arow.iter().enumerate() {
                let bv = &b[p * n + j0..p * n + j1];
                for (o, x) in cr.iter_mut().zip(bv) {
                    *o += av * x;
                }
            }
        }
    }
    Ok(())
}

/// Row-major transpose of an `r×c` matrix.
pub(crate) fn transpose2d(v: &[f32], r: usize, c: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; r * c];
    for i in 0..r {
        for j in 0..c {
            if let (Some(o), Some(&x)) = (out.get_mut(j * r + i), v.get(i * c + j)) {
                *o = x;
            }
        }
    }
    out
}

/// numpy matmul: 1-D operands are promoted and the added axis removed,
/// batch axes broadcast.
pub(crate) fn matmul(a: &Tensor, b: &Tensor) -> OpResult<Tensor> {
    let (av, bv) = (f32_data(a, "MatMul A")?, f32_data(b, "MatMul B")?);
    if a.rank() == 0 || b.rank() == 0 {
        bail!(
            "MatMul operands must have rank >= 1, got {:?} and {:?}",
            a.dims(),
            b.dims()
        );
    }
    let mut ad = a.dims().to_vec();
    let mut bd = b.dims().to_vec();
    let a_vec = ad.len() == 1;
    let b_vec = bd.len() == 1;
    if a_vec {
        ad.insert(0, 1);
    }
    if b_vec {
        bd.push(1);
    }
    let (m, k) = (ad[ad.len() - 2], ad[ad.len() - 1]);
    let (k2, n) = (bd[bd.len() - 2], bd[bd.len() - 1]);
    if k != k2 {
        bail!(
            "MatMul inner dimensions differ: {:?} · {:?}",
            a.dims(),
            b.dims()
        );
    }
    let abatch = &ad[..ad.len() - 2];
    let bbatch = &bd[..bd.len() - 2];
    let batch = broadcast_shape(&[abatch, bbatch])?;
    let nb = numel(&batch)?;
    let bsa = crate::broadcast::broadcast_index(abatch, &batch)?;
    let bsb = crate::broadcast::broadcast_index(bbatch, &batch)?;
    let (sa, sb, sc) = (m * k, k * n, m * n);
    let mut out = vec![0.0f32; numel(&[nb, m, n])?];
    for (bi, o) in out.chunks_mut(sc.max(1)).enumerate().take(nb) {
        let (ia, ib) = (
            bsa.get(bi).copied().unwrap_or(0),
            bsb.get(bi).copied().unwrap_or(0),
        );
        let (Some(asl), Some(bsl)) = (
            av.get(ia * sa..(ia + 1) * sa),
            bv.get(ib * sb..(ib + 1) * sb),
        ) else {
            bail!("internal: MatMul batch index out of range");
        };
        gemm(m, n, k, asl, bsl, &mut o[..sc])?;
    }
    let mut dims = batch;
    if !a_vec {
        dims.push(m);
    }
    if !b_vec {
        dims.push(n);
    }
    tensor(dims, Data::F32(out))
}

fn as_matrix(t: &Tensor, what: &str) -> OpResult<(usize, usize)> {
    match t.dims() {
        [r, c] => Ok((*r, *c)),
        d => bail!("Gemm {what} must be 2-D, got shape {d:?}"),
    }
}

/// `alpha·op(A)·op(B) + beta·C`, C broadcast to [M, N].
pub(crate) fn gemm_op(g: &GemmAttrs, inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let a = req(inputs, 0, "A")?;
    let b = req(inputs, 1, "B")?;
    let (ar, ac) = as_matrix(a, "A")?;
    let (br, bc) = as_matrix(b, "B")?;
    let (av, bv) = (f32_data(a, "Gemm A")?, f32_data(b, "Gemm B")?);
    let (m, k, at) = if g.trans_a {
        (ac, ar, transpose2d(av, ar, ac))
    } else {
        (ar, ac, av.to_vec())
    };
    let (k2, n, bt) = if g.trans_b {
        (bc, br, transpose2d(bv, br, bc))
    } else {
        (br, bc, bv.to_vec())
    };
    if k != k2 {
        bail!("Gemm inner dimensions differ: op(A) is {m}x{k}, op(B) is {k2}x{n}");
    }
    let mut y = vec![0.0f32; numel(&[m, n])?];
    gemm(m, n, k, &at, &bt, &mut y)?;
    if g.alpha != 1.0 {
        y.iter_mut().for_each(|v| *v *= g.alpha);
    }
    if let Some(c) = opt(inputs, 2) {
        let cv = f32_data(c, "Gemm C")?;
        let idx = crate::broadcast::broadcast_index(c.dims(), &[m, n])
            .map_err(|e| crate::OpError(format!("Gemm C of shape {:?}: {}", c.dims(), e.0)))?;
        for (v, &i) in y.iter_mut().zip(&idx) {
            if let Some(&cx) = cv.get(i) {
                *v += g.beta * cx;
            }
        }
    }
    tensor(vec![m, n], Data::F32(y))
}

/// x [.., K] · weight[N, K]ᵀ + bias[N], then the fused activation.
pub(crate) fn fully_connected(act: Activation, inputs: &[Option<&Tensor>]) -> OpResult<Tensor> {
    let x = req(inputs, 0, "x")?;
    let w = req(inputs, 1, "weight")?;
    let (n, k) = match w.dims() {
        [n, k] => (*n, *k),
        d => bail!("FullyConnected weight must be [N, K], got {d:?}"),
    };
    let Some((&xk, lead)) = x.dims().split_last() else {
        bail!("FullyConnected input must have rank >= 1");
    };
    if xk != k {
        bail!("FullyConnected input has K={xk} but weight is [{n}, {k}]");
    }
    let m = numel(lead)?;
    let wt = transpose2d(f32_data(w, "weight")?, n, k);
    let mut y = vec![0.0f32; numel(&[m, n])?];
    gemm(m, n, k, f32_data(x, "x")?, &wt, &mut y)?;
    if let Some(b) = opt(inputs, 2) {
        let bv = f32_data(b, "bias")?;
        if bv.len() != n {
            bail!(
                "FullyConnected bias has {} elements, expected {n}",
                bv.len()
            );
        }
        for row in y.chunks_mut(n.max(1)) {
            for (v, &bb) in row.iter_mut().zip(bv) {
                *v += bb;
            }
        }
    }
    if act == Activation::Relu {
        y.iter_mut().for_each(|v| *v = v.max(0.0));
    }
    let mut dims = lead.to_vec();
    dims.push(n);
    tensor(dims, Data::F32(y))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(m: usize, n: usize, k: usize, a: &[f32], b: &[f32]) -> Vec<f32> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = 0.0f32;
                for p in 0..k {
                    s += a[i * k + p] * b[p * n + j];
                }
                c[i * n + j] = s;
            }
        }
        c
    }

    #[test]
    fn blocked_gemm_is_bit_identical_to_naive_order() {
        let (m, n, k) = (7, 300, 13);
        let a: Vec<f32> = (0..m * k)
            .map(|i| ((i * 37 % 101) as f32 - 50.0) / 17.0)
            .collect();
        let b: Vec<f32> = (0..k * n)
            .map(|i| ((i * 53 % 97) as f32 - 48.0) / 13.0)
            .collect();
        let mut c = vec![1.0; m * n];
        gemm(m, n, k, &a, &b, &mut c).unwrap();
        assert_eq!(c, naive(m, n, k, &a, &b));
    }

    #[test]
    fn matmul_vectors_and_batch_broadcast() {
        let a = Tensor::from_f32(vec![3], vec![1.0, 2.0, 3.0]).unwrap();
        let r = matmul(&a, &a).unwrap();
        assert_eq!(r.dims(), &[] as &[usize]);
        assert_eq!(r.as_f32().unwrap(), &[14.0]);
        // [2,1,2,2] · [3,2,1] -> [2,3,2,1]
        let x = Tensor::from_f32(vec![2, 1, 2, 2], (0..8).map(|i| i as f32).collect()).unwrap();
        let y = Tensor::from_f32(vec![3, 2, 1], vec![1.0, 0.0, 0.0, 1.0, 1.0, 1.0]).unwrap();
        let r = matmul(&x, &y).unwrap();
        assert_eq!(r.dims(), &[2, 3, 2, 1]);
        assert_eq!(&r.as_f32().unwrap()[..6], &[0.0, 2.0, 1.0, 3.0, 1.0, 5.0]);
        assert!(matmul(&x, &a).is_err());
    }

    #[test]
    fn gemm_transposes_and_scales() {
        let a = Tensor::from_f32(vec![2, 1], vec![1.0, 2.0]).unwrap(); // Aᵀ = [1,2]
        let b = Tensor::from_f32(vec![2, 2], vec![1.0, 2.0, 3.0, 4.0]).unwrap();
        let c = Tensor::scalar_f32(1.0);
        let g = GemmAttrs {
            alpha: 2.0,
            beta: 0.5,
            trans_a: true,
            trans_b: true,
        };
        let r = gemm_op(&g, &[Some(&a), Some(&b), Some(&c)]).unwrap();
        // [1,2]·Bᵀ = [5, 11]; 2·that + 0.5
        assert_eq!(r.as_f32().unwrap(), &[10.5, 22.5]);
    }

    #[test]
    fn fully_connected_with_bias_and_relu() {
        let x = Tensor::from_f32(vec![1, 2, 2], vec![1.0, 2.0, -1.0, -2.0]).unwrap();
        let w = Tensor::from_f32(vec![3, 2], vec![1.0, 0.0, 0.0, 1.0, 1.0, 1.0]).unwrap();
        let b = Tensor::from_f32(vec![3], vec![0.0, 0.0, 1.0]).unwrap();
        let r = fully_connected(Activation::Relu, &[Some(&x), Some(&w), Some(&b)]).unwrap();
        assert_eq!(r.dims(), &[1, 2, 3]);
        assert_eq!(r.as_f32().unwrap(), &[1.0, 2.0, 4.0, 0.0, 0.0, 0.0]);
    }
}
