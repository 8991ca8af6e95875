//! Limits of the `ai.gapc` custom ops' cluster kernels, checked before
//! planning so an instance that cannot run says why in its own terms
//! (instead of a generic "layer does not fit" of some conversion before it).

use crate::{place::value_dims, PlanError, PlanOptions};
use gapc_ir::{Graph, Op};
use gapc_program::{ExecPrecision, Precisions};
use gapc_target::Target;

/// Largest PatchCorr radius the kernels take (gapc-numerics, runtime-c, gapc-rt).
const PATCHCORR_MAX_RADIUS: usize = 7;
/// Largest PatchCorr channel count of runtime-c/gapc-rt (a gmap column on the core's stack).
const PATCHCORR_MAX_CHANNELS: u64 = 128;

/// PatchCorr reads data-dependent 8×8 windows of `fmap` for every edge, so
/// `fmap` and `gmap` must stay resident in L2 for the whole layer (the edges
/// are tiled through L1); this checks that they fit beside nothing else.
pub fn check(
    g: &Graph,
    precisions: &Precisions,
    target: &Target,
    opts: &PlanOptions,
) -> Result<(), PlanError> {
    let l2 = opts.l2_usable.unwrap_or(target.l2_usable_bytes());
    let l1 = opts.l1_usable.unwrap_or(target.l1_usable_bytes());
    for &n in g.order() {
        let node = g.node(n);
        let (want, what) = match node.op {
            Op::BundleAdjust { .. } => (ExecPrecision::F32, "f32"),
            Op::PatchCorr { .. } => (ExecPrecision::Fp16, "fp16"),
            _ => continue,
        };
        if precisions.exec(n) != want {
            return Err(PlanError::Unsupported {
                layer: g.describe_node(n),
                why: format!(
                    "{} has only an {what} kernel, {} requested (docs/quantization.md)",
                    node.op.name(),
                    precisions.exec(n)
                ),
            });
        }
        if let Op::BundleAdjust { t0, .. } = node.op {
            bundle_adjust(g, n, t0, l1)?;
            continue;
        }
        let Op::PatchCorr { radius } = node.op else {
            continue;
        };
        let layer = g.describe_node(n);
        if radius > PATCHCORR_MAX_RADIUS {
            return Err(PlanError::Unsupported {
                layer,
                why: format!(
                    "PatchCorr radius {radius} exceeds the kernels' maximum {PATCHCORR_MAX_RADIUS}"
                ),
            });
        }
        let elem = precisions.exec(n).storage().size_bytes() as u64;
        let bytes = |i: usize| -> (u64, Vec<u64>) {
            let d = node.input(i).map(|v| value_dims(g, v)).unwrap_or_default();
            (d.iter().product::<u64>() * elem, d)
        };
        let ((gb, gd), (fb, fd)) = (bytes(0), bytes(1));
        let channels = gd.get(1).copied().unwrap_or(0);
        if channels > PATCHCORR_MAX_CHANNELS {
            return Err(PlanError::Unsupported {
                layer,
                why: format!(
                    "PatchCorr has {channels} channels; the kernels take at most {PATCHCORR_MAX_CHANNELS}"
                ),
            });
        }
        let needed = gb + fb;
        if needed > l2 {
            return Err(PlanError::Unsupported {
                layer,
                why: format!(
                    "PatchCorr needs fmap and gmap resident in L2 (it reads data-dependent \
                     windows of fmap): fmap {fd:?} {fb} bytes + gmap {gd:?} {gb} bytes = \
                     {needed} bytes, {l2} available (short by {}); help: fewer frames or \
                     patches per call, or a board with more L2",
                    needed - l2
                ),
            });
        }
    }
    Ok(())
}

/// Largest optimised pose count of the BundleAdjust kernels (gapc-numerics,
/// runtime-c, gapc-rt).
const BUNDLE_MAX_FREE_POSES: u64 = 16;

/// BundleAdjust runs as one job with its work arrays (the Schur system and
/// the pose-depth block E) in L1.
fn bundle_adjust(g: &Graph, n: gapc_ir::NodeId, t0: usize, l1: u64) -> Result<(), PlanError> {
    let node = g.node(n);
    let rows = |i: usize| {
        node.input(i)
            .map(|v| value_dims(g, v))
            .and_then(|d| d.first().copied())
            .unwrap_or(0)
    };
    let (poses, patches) = (rows(0), rows(1));
    let free = poses.saturating_sub(t0 as u64);
    if free > BUNDLE_MAX_FREE_POSES {
        return Err(PlanError::Unsupported {
            layer: g.describe_node(n),
            why: format!(
                "BundleAdjust optimises {free} poses (poses {poses}, t0 {t0}); the kernel takes at most {BUNDLE_MAX_FREE_POSES}"
            ),
        });
    }
    let dim = 6 * free;
    let needed = 4 * gapc_program::kernel_cost::bundle_adjust_scratch_floats(dim, poses, patches);
    if needed > l1 {
        return Err(PlanError::Unsupported {
            layer: g.describe_node(n),
            why: format!(
                "BundleAdjust runs as one job with its work arrays in L1: {dim} pose unknowns and \
                 {patches} patches need {needed} bytes, {l1} available (short by {}); help: fewer \
                 patches or poses per call",
                needed - l1
            ),
        });
    }
    Ok(())
}
