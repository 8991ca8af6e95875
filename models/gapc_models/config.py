"""Model configurations: every knob the TinyDEVO paper varies, and the named points of its tables."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

GRU_MODES = ("gated", "light", "off")
NORMS = ("instance", "batch")


@dataclass(frozen=True)
class ModelConfig:
    name: str
    ch_mf: int = 128          # matching-feature channels (fnet output)
    ch_cf: int = 384          # context-feature channels (inet output) = update hidden size D
    bypass: bool = True       # residual by-pass connections in the patchifier encoders
    pyr: bool = True          # second matching-feature level avg_pool(fmap, 4, 4); corr 882 instead of 441
    tc: bool = True           # temporal convolutions in the update block
    sa: bool = True           # the two softmax aggregations in the update block
    gru: str = "gated"        # "gated" (DEVO GatedResidual x2) | "light" (TinyDEVO: LN,Linear,ReLU,Linear x2) | "off"
    fnorm: str = "instance"   # matching-encoder norm: "instance" (DEVO, affine off) | "batch" (foldable)
    n_patches: int = 96
    r_w: int = 22             # removal window
    p_lt: int = 13            # patch lifetime
    height: int = 260
    width: int = 346
    seed: int = 0             # weight seed

    def __post_init__(self):
        assert self.gru in GRU_MODES, self.gru
        assert self.fnorm in NORMS, self.fnorm

    @property
    def corr_dim(self) -> int:
        return 49 * 9 * (2 if self.pyr else 1)

    @property
    def levels(self) -> int:
        return 2 if self.pyr else 1

    def replace(self, **kw) -> "ModelConfig":
        return dataclasses.replace(self, **kw)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def n_edges(n_patches: int, r_w: int, p_lt: int) -> int:
    """Paper eq. (1): N_edges = N_p((R_w+1)P_LT + m(2(R_w+1)-1-m)/2), m = min(P_LT-1, R_w)."""
    m = min(p_lt - 1, r_w)
    twice = 2 * (r_w + 1) * p_lt + m * (2 * (r_w + 1) - 1 - m)
    assert twice % 2 == 0
    return n_patches * twice // 2


def n_pair_groups(r_w: int, p_lt: int) -> int:
    return n_edges(1, r_w, p_lt)


def n_patch_groups(n_patches: int, r_w: int) -> int:
    return n_patches * (r_w + 1)


DEVO = ModelConfig("devo")
TINYDEVO = ModelConfig("tinydevo", ch_mf=64, ch_cf=96, bypass=False, pyr=False, tc=True, sa=True,
                       gru="light", n_patches=24, r_w=12, p_lt=10)


def _t3_name(tc, pyr, sa, gru):
    return "t3_tc%d_pyr%d_sa%d_gru%d" % (tc, pyr, sa, gru)


def table_configs() -> list[tuple[str, str, ModelConfig, dict]]:
    """(table, row label, config, paper values) for every configuration of Tables 1-3 and TinyDEVO.
    Table 1 has no e_sigma column: its values come from the text (36.6 / 18.3) and, for 64/96, from Tables 2-3
    (9.2; the text says 9.1 = 9.16 truncated).
    Paper values: params [M], macs [G], esigma [M], edges."""
    rows = []
    t1 = [(128, 384, 3.39, 154.7, 36.6), (64, 384, 3.39, 151.1, 36.6), (128, 192, 1.22, 51.2, 18.3),
          (64, 192, 1.21, 47.7, 18.3), (64, 96, 0.62, 19.7, 9.2)]
    for mf, cf, p, m, e in t1:
        name = "devo" if (mf, cf) == (128, 384) else "t1_mf%d_cf%d" % (mf, cf)
        rows.append(("T1", "Ch %d/%d" % (mf, cf), DEVO.replace(name=name, ch_mf=mf, ch_cf=cf),
                     dict(params=p, macs=m, esigma=e, edges=47712)))
    base = DEVO.replace(ch_mf=64, ch_cf=96)
    rows.append(("T2", "by-pass yes", base.replace(name="t2_bypass1"), dict(macs=19.7, esigma=9.2, edges=47712)))
    rows.append(("T2", "by-pass no", base.replace(name="t2_bypass0", bypass=False),
                 dict(macs=19.7, esigma=9.2, edges=47712)))
    t3 = [(1, 1, 1, 1, 19.7, 9.2), (1, 1, 1, 0, 18.8, 9.2), (1, 1, 0, 1, 17.0, 0.0), (1, 1, 0, 0, 16.2, 0.0),
          (1, 0, 1, 1, 15.9, 9.2), (1, 0, 1, 0, 15.0, 9.2), (1, 0, 0, 1, 13.3, 0.0), (1, 0, 0, 0, 12.4, 0.0),
          (0, 1, 1, 1, 17.9, 9.2), (0, 1, 1, 0, 17.0, 9.2), (0, 1, 0, 1, 15.3, 0.0), (0, 1, 0, 0, 14.4, 0.0),
          (0, 0, 1, 1, 14.2, 9.2), (0, 0, 1, 0, 13.3, 9.2), (0, 0, 0, 1, 11.5, 0.0), (0, 0, 0, 0, 10.6, 0.0)]
    for tc, pyr, sa, gru, m, e in t3:
        cfg = base.replace(name=_t3_name(tc, pyr, sa, gru), bypass=False, tc=bool(tc), pyr=bool(pyr),
                           sa=bool(sa), gru="gated" if gru else "light")
        label = "TC%s PYR%s SA%s GRU%s" % tuple("+" if v else "-" for v in (tc, pyr, sa, gru))
        rows.append(("T3", label, cfg, dict(macs=m, esigma=e, edges=47712)))
    rows.append(("TinyDEVO", "346x260", TINYDEVO.replace(name="tinydevo_346x260"),
                 dict(macs=5.2, esigma=0.93, edges=4848)))
    rows.append(("TinyDEVO", "240x180", TINYDEVO.replace(name="tinydevo_240x180", height=180, width=240),
                 dict(edges=4848)))
    return rows


def named_configs() -> dict[str, ModelConfig]:
    out = {c.name: c for _, _, c, _ in table_configs()}
    out["tinydevo_bn_240x180"] = TINYDEVO.replace(name="tinydevo_bn_240x180", height=180, width=240, fnorm="batch")
    return out
