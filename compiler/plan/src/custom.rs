//! Limits of the `ai.gapc` custom ops' cluster kernels, checked before
//! planning so an instance that cannot run says why in its own terms
//! (instead of a generic "layer does not fit" of some conversion before it).

use crate::{place::value_dims, PlanError, PlanOptions};
use gapc_ir::{Graph, Op};
use gapc_program::Precisions;
use gapc_target::Target;

/// Largest PatchCorr radius the kernels take (gapc-numerics, runtime-c, gapc-rt).
const PATCHCORR_MAX_RADIUS: usize = 7;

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
    for &n in g.order() {
        let node = g.node(n);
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
