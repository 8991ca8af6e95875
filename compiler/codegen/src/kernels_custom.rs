//! Kernel mappings of the `ai.gapc` custom ops (docs/custom-ops.md): which
//! runtime-c call a Program kernel job of PatchCorr becomes. Kept apart from
//! `kernels.rs` so the custom ops' geometry checks live in one place.

use crate::kernels::{contiguous, int, operand, ptr, KernelCall, Op_};
use gapc_ir::{DType, Graph, Op};
use gapc_program::{Kernel, OperandRole, Program};

/// PatchCorr fp16: gmap and fmap whole (read in place, usually from L2),
/// coords/kk/jj/corr the same range of edges, all contiguous.
pub(crate) fn patch_corr(
    p: &Program,
    g: &Graph,
    k: &Kernel,
    op: Option<&Op>,
    c: &mut KernelCall,
) -> Result<(), String> {
    let Some(Op::PatchCorr { radius }) = op else {
        return Err("not a PatchCorr node".into());
    };
    let need =
        |role: OperandRole| operand(p, k, role).ok_or_else(|| format!("no {role:?} operand"));
    let (gm, fm, co, kk, jj, y) = (
        need(OperandRole::Input(0))?,
        need(OperandRole::Input(1))?,
        need(OperandRole::Input(2))?,
        need(OperandRole::Input(3))?,
        need(OperandRole::Input(4))?,
        need(OperandRole::Output(0))?,
    );
    let full = |i: usize| -> Result<Vec<u64>, String> {
        let v = g.node(k.node).input(i).ok_or("missing input")?;
        let d = g.value(v).ty.shape.static_dims().ok_or("dynamic shape")?;
        Ok(d.iter().map(|&x| x as u64).collect())
    };
    let flat = |o: &Op_| contiguous(o.shape, o.strides, o.dtype.size_bytes() as u64);
    let (gd, fd) = (full(0)?, full(1)?);
    if gm.shape != gd.as_slice() || fm.shape != fd.as_slice() || !flat(&gm) || !flat(&fm) {
        return Err("gmap/fmap are not whole contiguous tensors".into());
    }
    let n = 2 * *radius as u64 + 1;
    let edges = *y.shape.first().ok_or("rank-0 output")?;
    if *radius > gapc_numerics::patchcorr::PATCHCORR_MAX_RADIUS {
        return Err(format!(
            "radius {radius} > {}",
            gapc_numerics::patchcorr::PATCHCORR_MAX_RADIUS
        ));
    }
    if [gm.dtype, fm.dtype, y.dtype] != [DType::F16; 3]
        || co.dtype != DType::F32
        || kk.dtype != DType::I32
        || jj.dtype != DType::I32
    {
        return Err("operands are not f16 maps, f32 coords, int32 indices, f16 output".into());
    }
    if y.shape != [edges, n, n, 3, 3]
        || co.shape != [edges, 2, 3, 3]
        || kk.shape != [edges]
        || jj.shape != [edges]
        || ![&co, &kk, &jj, &y].iter().all(|o| flat(o))
    {
        return Err("coords/kk/jj/corr tiles do not cover the same contiguous edges".into());
    }
    let (&[patches, channels, _, _], &[frames, _, height, width]) = (gd.as_slice(), fd.as_slice())
    else {
        return Err("gmap/fmap are not rank 4".into());
    };
    c.call = "fork";
    c.args_type = "gapc_patchcorr_f16_args_t";
    c.entry = "gapc_patchcorr_f16";
    c.fields = vec![
        ptr("gmap", "const gapc_f16_t", gm.level, gm.offset),
        ptr("fmap", "const gapc_f16_t", fm.level, fm.offset),
        ptr("coords", "const float", co.level, co.offset),
        ptr("kk", "const int32_t", kk.level, kk.offset),
        ptr("jj", "const int32_t", jj.level, jj.offset),
        ptr("y", "gapc_f16_t", y.level, y.offset),
        int("edges", edges),
        int("patches", patches),
        int("frames", frames),
        int("channels", channels),
        int("height", height),
        int("width", width),
        int("radius", *radius as u64),
    ];
    Ok(())
}
