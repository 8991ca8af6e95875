//! Kernel mappings of the `ai.gapc` custom ops (docs/custom-ops.md): which
//! runtime-c call a Program kernel job of PatchCorr becomes. Kept apart from
//! `kernels.rs` so the custom ops' geometry checks live in one place.

use crate::kernels::{array, contiguous, f32_bits, int, operand, ptr, KernelCall, Op_};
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
    let (gm, fm, mut co, mut kk, mut jj, y) = (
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
    // A per-edge operand is either the tile's edges or whole (then read
    // from the tile's first edge on); its inner dims must be `inner`.
    let e0 = k.geometry.out_origin.first().copied().unwrap_or(0);
    let edge_view = |o: &mut Op_, inner: &[u64]| -> bool {
        let (Some((&rows, rest)), Some(&stride)) = (o.shape.split_first(), o.strides.first())
        else {
            return false;
        };
        if rest != inner || !flat(o) {
            return false;
        }
        if rows == edges {
            true
        } else if rows >= e0 + edges {
            o.offset += e0 * stride;
            true
        } else {
            false
        }
    };
    let views =
        edge_view(&mut co, &[2, 3, 3]) && edge_view(&mut kk, &[]) && edge_view(&mut jj, &[]);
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
    if y.shape != [edges, n, n, 3, 3] || !flat(&y) || !views {
        return Err("coords/kk/jj/corr tiles do not cover the same contiguous edges".into());
    }
    let (&[patches, channels, _, _], &[frames, _, height, width]) = (gd.as_slice(), fd.as_slice())
    else {
        return Err("gmap/fmap are not rank 4".into());
    };
    if channels > 128 {
        return Err(format!(
            "{channels} channels > 128 (GAPC_PATCHCORR_MAX_CHANNELS)"
        ));
    }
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

/// BundleAdjust f32: every input and both outputs whole and contiguous, the
/// work arrays in the job's scratch (`kernel_cost::bundle_adjust_scratch_floats`).
pub(crate) fn bundle_adjust(
    p: &Program,
    k: &Kernel,
    op: Option<&Op>,
    c: &mut KernelCall,
) -> Result<(), String> {
    let Some(Op::BundleAdjust {
        t0,
        iterations,
        lmbda,
        ep,
    }) = op
    else {
        return Err("not a BundleAdjust node".into());
    };
    let need =
        |role: OperandRole| operand(p, k, role).ok_or_else(|| format!("no {role:?} operand"));
    let ins: Vec<Op_> = (0..8)
        .map(|i| need(OperandRole::Input(i)))
        .collect::<Result<_, _>>()?;
    let (po, xo, scr) = (
        need(OperandRole::Output(0))?,
        need(OperandRole::Output(1))?,
        need(OperandRole::Scratch)?,
    );
    let flat = |o: &Op_| contiguous(o.shape, o.strides, o.dtype.size_bytes() as u64);
    let want = [
        DType::F32,
        DType::F32,
        DType::F32,
        DType::F32,
        DType::F32,
        DType::I32,
        DType::I32,
        DType::I32,
    ];
    if ins.iter().zip(want).any(|(o, d)| o.dtype != d || !flat(o))
        || po.dtype != DType::F32
        || xo.dtype != DType::F32
        || !flat(&po)
        || !flat(&xo)
    {
        return Err("operands are not contiguous f32 tensors and int32 indices".into());
    }
    let rows = |o: &Op_| o.shape.first().copied().unwrap_or(0);
    let (poses, patches, edges) = (rows(&ins[0]), rows(&ins[1]), rows(&ins[3]));
    let t0 = *t0 as u64;
    if t0 > poses || poses - t0 > gapc_numerics::bundle::BUNDLE_MAX_FREE_POSES as u64 {
        return Err(format!(
            "{} optimised poses exceed the kernel's maximum",
            poses.saturating_sub(t0)
        ));
    }
    let dim = 6 * (poses - t0);
    let words = gapc_program::kernel_cost::bundle_adjust_scratch_floats(dim, poses, patches);
    let scratch_bytes: u64 = scr.shape.iter().product::<u64>() * scr.dtype.size_bytes() as u64;
    if scratch_bytes < 4 * words {
        return Err(format!(
            "scratch has {scratch_bytes} bytes, the kernel needs {}",
            4 * words
        ));
    }
    c.call = "fork";
    c.args_type = "gapc_bundle_adjust_f32_args_t";
    c.entry = "gapc_bundle_adjust_f32";
    let names = ["poses", "patches", "intrinsics", "target", "weight"];
    let mut fields: Vec<_> = names
        .iter()
        .zip(&ins)
        .map(|(n, o)| ptr(n, "const float", o.level, o.offset))
        .collect();
    for (n, o) in ["ii", "jj", "kk"].iter().zip(&ins[5..]) {
        fields.push(ptr(n, "const int32_t", o.level, o.offset));
    }
    fields.extend([
        ptr("poses_out", "float", po.level, po.offset),
        ptr("patches_out", "float", xo.level, xo.offset),
        ptr("scratch", "float", scr.level, scr.offset),
        int("n_poses", poses),
        int("n_patches", patches),
        int("edges", edges),
        int("t0", t0),
        int("iterations", *iterations as u64),
        f32_bits("lmbda", *lmbda),
        f32_bits("ep", *ep),
    ]);
    c.fields = fields;
    Ok(())
}

/// A copy call's shell (what `rust::translate` needs to read copy fields).
pub(crate) fn copy_call() -> KernelCall {
    KernelCall {
        call: "fork",
        args_type: "gapc_cg_copy_args_t",
        entry: "gapc_cg_copy_nd",
        fields: Vec::new(),
        slot: 0,
        cores: 1,
        missing_fn: String::new(),
        reason: String::new(),
        channels: 0,
        ne16_shift: None,
        tables: Vec::new(),
        batch: 1,
        copies: Vec::new(),
    }
}

/// gapc-rt's BundleAdjust leaves poses and patches at the end of its
/// scratch (after the work arrays); the two copies to the outputs.
pub(crate) fn bundle_adjust_rs_copies(
    fields: &[crate::kernels::Field],
) -> Result<Vec<Vec<crate::kernels::Field>>, String> {
    let get = |n: &str| {
        fields
            .iter()
            .find(|f| f.name == n)
            .ok_or(format!("no field '{n}'"))
    };
    let num = |n: &str| -> Result<u64, String> {
        get(n)?
            .value
            .parse()
            .map_err(|_| format!("field '{n}' is not a number"))
    };
    let (poses, patches, t0) = (num("n_poses")?, num("n_patches")?, num("t0")?);
    let dim = 6 * poses.saturating_sub(t0);
    let results = gapc_program::kernel_cost::bundle_adjust_scratch_floats(dim, poses, patches)
        - 7 * poses
        - 3 * patches;
    let scr = get("scratch")?;
    let mut at = scr.offset + 4 * results;
    let mut out = Vec::new();
    for (dst, n) in [("poses_out", 7 * poses), ("patches_out", 3 * patches)] {
        let d = get(dst)?;
        out.push(vec![
            ptr("dst", "uint8_t", d.level, d.offset),
            ptr("src", "const uint8_t", scr.level, at),
            int("rank", 1),
            int("elem_bytes", 4),
            array("shape", &[n]),
            array("dst_strides", &[4]),
            array("src_strides", &[4]),
        ]);
        at += 4 * n;
    }
    Ok(out)
}
