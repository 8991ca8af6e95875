#!/usr/bin/env python3
"""Regenerate every committed artefact under models/: ONNX graphs, data sets, goldens, manifest.json,
accounting.json.  Usage:
    python models/export.py                 # everything committed (deterministic; ~10 min on 1 core)
    python models/export.py --only NAME ... # just those manifest entries
    python models/export.py --extra CONFIG  # also export the patchifier+update of any named config to models/build/
Weights are seeded; torch runs with 1 thread; files are byte-identical across runs (see README)."""
from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402
import onnx  # noqa: E402
import torch  # noqa: E402
from onnx import TensorProto, helper  # noqa: E402

from gapc_models import config as C, events, nets, onnx_utils as ou, patchgraph, pipeline, refops  # noqa: E402

torch.set_num_threads(1)
torch.use_deterministic_algorithms(True)

CFG = C.named_configs()

# Committed graphs: (entry name, kind, config name).  Update graphs do not depend on the resolution.
PATCHIFIERS = ["devo", "tinydevo_346x260", "tinydevo_240x180", "tinydevo_bn_240x180"]
# Not committed (size budget; reproducible with --extra): t1_* and t2_bypass1 patchifiers, the Ch_CF=192 update.
UPDATES = ["devo", "tinydevo_346x260"] + [
    n for n in sorted(CFG) if n.startswith("t3_") and n != "t3_tc1_pyr0_sa1_gru0"]  # that one == tinydevo
UPDATE_ALIASES = {"t3_tc1_pyr0_sa1_gru0": "tinydevo_update", "t1_mf64_cf384": "devo_update", "t1_mf64_cf96": "t3_tc1_pyr1_sa1_gru1_update",
                  "t2_bypass1": "t3_tc1_pyr1_sa1_gru1_update", "t2_bypass0": "t3_tc1_pyr1_sa1_gru1_update",
                  "tinydevo_240x180": "tinydevo_update"}

# Patch graphs used for data (n_patches, r_w, p_lt): test sample and calibration samples.
SMALL = (4, 4, 3)    # E = 88
MID = (8, 6, 5)      # E = 424
DATA = {
    # the real TinyDEVO window (R_w=12, P_LT=10) with 8 instead of 24 patches per frame: E = 1616
    "tinydevo_update": dict(test=(8, 12, 10), calib=MID, n_calib=3),
    "devo_update": dict(test=SMALL, calib=SMALL, n_calib=2),
}
# Full-size edge lists (indices only) of the configured patch graphs, committed for compile-time use.
FULL_GRAPHS = {"tinydevo_update": "tinydevo_346x260", "devo_update": "devo"}
N_CALIB_EVG = 4


def w(path, data: bytes):
    path = os.path.join(HERE, path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(data)


def npz_bytes(d: dict) -> bytes:
    """np.savez_compressed with fixed member timestamps (zipfile stamps 1980-01-01 for in-memory writes)."""
    b = io.BytesIO()
    np.savez_compressed(b, **{k: d[k] for k in sorted(d)})
    return b.getvalue()


def npy_bytes(a) -> bytes:
    b = io.BytesIO()
    np.save(b, np.ascontiguousarray(a))
    return b.getvalue()


def sha(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()


# ------------------------------------------------------------------------------------------- graphs
def patchifier_onnx(cfg):
    p = nets.build_patchifier(cfg)
    x = torch.zeros(1, 5, cfg.height, cfg.width)
    meta = {"gapc.kind": "patchifier", "gapc.config": cfg.as_dict()}
    return ou.export(p, (x,), ["evg"], p.output_names(), None, 17, meta), p.output_names()


def update_onnx(cfg, dims):
    u = nets.build_update(cfg)
    E, D = 16, cfg.ch_cf
    ar = torch.arange(E)
    args = (torch.zeros(1, E, D), torch.zeros(1, E, D), torch.zeros(1, E, cfg.corr_dim), ar, ar, ar, ar)
    dyn = {n: {1: "edges"} for n in ["net", "inp", "corr", "net_out", "delta", "weight"]}
    dyn.update({n: {0: "edges"} for n in ["nbr_prev", "nbr_next", "grp_patch", "grp_pair"]})
    shapes = {"net": [1, "edges", D], "inp": [1, "edges", D], "corr": [1, "edges", cfg.corr_dim],
              "nbr_prev": ["edges"], "nbr_next": ["edges"], "grp_patch": ["edges"], "grp_pair": ["edges"],
              "net_out": [1, "edges", D], "delta": [1, "edges", 2], "weight": [1, "edges", 2]}
    meta = {"gapc.kind": "update", "gapc.config": cfg.as_dict(), "gapc.dims": dims,
            "gapc.group_ids": "grp_patch/grp_pair hold ids in [0, patch_groups) / [0, pair_groups); "
                              "scatter buffers have `edges` slots (groups <= edges)"}
    return ou.export(u, args, nets.Update.input_names, nets.Update.output_names, dyn, 18, meta, shapes)


def custom_onnx(op, inputs, outputs, attrs, doc):
    node = helper.make_node(op, [i[0] for i in inputs], [o[0] for o in outputs], domain="ai.gapc", **attrs)
    vi = lambda n, t, s: helper.make_tensor_value_info(n, t, s)
    graph = helper.make_graph([node], op, [vi(*i) for i in inputs], [vi(*o) for o in outputs])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18), helper.make_opsetid("ai.gapc", 1)])
    model.ir_version = 8
    return ou.finalize(model, {"gapc.kind": op, "gapc.doc": doc})


# --------------------------------------------------------------------------------------------- main
def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--extra", nargs="*", default=[])
    args = ap.parse_args()
    want = lambda n: not args.only or n in args.only

    manifest_path = os.path.join(HERE, "manifest.json")
    manifest = {"models": {}}
    if args.only and os.path.exists(manifest_path):
        manifest = json.load(open(manifest_path))
    acc_path = os.path.join(HERE, "accounting.json")
    acc = json.load(open(acc_path)) if args.only and os.path.exists(acc_path) else {}

    seqs = {}

    def seq(h, wd):
        if (h, wd) not in seqs:
            print("simulating events %dx%d" % (wd, h), flush=True)
            seqs[(h, wd)] = events.simulate(h, wd, 24, seed=0)
        return seqs[(h, wd)]

    feats_cache = {}

    def feats(cfg):
        key = (cfg.ch_mf, cfg.ch_cf, cfg.bypass, cfg.pyr, cfg.fnorm, cfg.height, cfg.width)
        if key not in feats_cache:
            print("running patchifier", cfg.name, flush=True)
            feats_cache[key] = pipeline.run_patchifier(cfg, seq(cfg.height, cfg.width).voxels)
        return feats_cache[key]

    import onnxruntime as ort

    def ort_run(b, inputs):
        so = ort.SessionOptions(); so.intra_op_num_threads = 1; so.inter_op_num_threads = 1
        s = ort.InferenceSession(b, so, providers=["CPUExecutionProvider"])
        names = [o.name for o in s.get_outputs()]
        feed = {i.name: inputs[i.name] for i in s.get_inputs()}  # graphs without TC/SA have fewer inputs
        return dict(zip(names, s.run(None, feed)))

    def record(name, kind, cfg, b, test_rel, calib_rel, gold, dims=None, data_dims=None):
        m = onnx.load_from_string(b)
        files = {}
        for k, v in gold.items():
            rel = "golden/%s/%s.npy" % (name, k)
            w(rel, npy_bytes(v))
            files[k] = rel
        if name in FULL_GRAPHS:
            c = CFG[FULL_GRAPHS[name]]
            extra_files = {"full_graph": "data/%s/graph_%d.npz" % (name, C.n_edges(c.n_patches, c.r_w, c.p_lt))}
        else:
            extra_files = {}
        entry = dict(**extra_files, file="onnx/%s.onnx" % name, kind=kind, config=cfg.as_dict() if cfg else None,
                     sha256=sha(b), ops=ou.op_histogram(m), test=test_rel, calib=calib_rel, golden=files)
        if dims:
            entry["dims"] = dims
        if data_dims:
            entry["data_dims"] = data_dims
        manifest["models"][name] = entry
        if kind in ("patchifier", "update"):
            acc[name] = ou.mac_count(m, dims or {})
            if dims and data_dims:
                acc[name + "@test"] = ou.mac_count(m, data_dims["test"])
        print("  %-32s %8.1f kB  %s" % (name, len(b) / 1e3, entry["ops"]), flush=True)

    # --- event data (shared by all patchifiers of a resolution)
    evg_sets = {}
    for h, wd in [(260, 346), (180, 240)]:
        s = seq(h, wd)
        d = "data/evg_%dx%d" % (wd, h)
        w(d + "/test.npz", npz_bytes({"evg": s.voxels[23:24]}))
        w(d + "/calib.npz", npz_bytes({"evg": s.voxels[[3, 9, 15, 20]]}))
        evg_sets[(h, wd)] = d

    for pname in PATCHIFIERS:
        name = pname + "_patchifier"
        if not want(name):
            continue
        cfg = CFG[pname]
        b, outs = patchifier_onnx(cfg)
        w("onnx/%s.onnx" % name, b)
        d = evg_sets[(cfg.height, cfg.width)]
        x = seq(cfg.height, cfg.width).voxels[23:24]
        gold = ort_run(b, {"evg": x})
        record(name, "patchifier", cfg, b, d + "/test.npz", d + "/calib.npz", gold)

    # --- update graphs and their data
    shared = {}
    for uname in UPDATES:
        name = ("tinydevo" if uname == "tinydevo_346x260" else uname) + "_update"
        if not want(name):
            continue
        cfg = CFG[uname]
        dims = patchgraph.steady_state(cfg.n_patches, cfg.r_w, cfg.p_lt).update_indices()["dims"]
        b = update_onnx(cfg, dims)
        w("onnx/%s.onnx" % name, b)
        if name in DATA:
            spec, dname, net_cfg = DATA[name], "data/" + name, cfg
        else:  # Table-3 ablations share one data set per input signature; `net` from the full-block model
            ref = "t3_tc1_pyr%d_sa1_gru1" % cfg.pyr
            spec, dname, net_cfg = dict(test=SMALL, calib=SMALL, n_calib=2), "data/update_cf96_corr%d" % cfg.corr_dim, CFG[ref]
        fcfg = cfg if name in DATA else CFG[ref]
        if name in FULL_GRAPHS:
            c = CFG[FULL_GRAPHS[name]]
            g = patchgraph.steady_state(c.n_patches, c.r_w, c.p_lt)
            ix = g.update_indices()
            w("data/%s/graph_%d.npz" % (name, g.edges), npz_bytes(dict(
                ii=g.ii, jj=g.jj, kk=g.kk, **{k: ix[k] for k in ("nbr_prev", "nbr_next", "grp_patch", "grp_pair")})))
        if dname not in shared:
            f = feats(fcfg)
            s = seq(fcfg.height, fcfg.width)
            test, tdims, _ = pipeline.update_sample(fcfg, s, f, 24 - sum(spec["test"][1:]), *spec["test"], net_model_cfg=net_cfg)
            cal = [pipeline.update_sample(fcfg, s, f, 2 * i, *spec["calib"], net_model_cfg=net_cfg)
                   for i in range(spec["n_calib"])]
            calib = {k: np.stack([c[0][k] if c[0][k].ndim == 1 else c[0][k][0] for c in cal]) for k in cal[0][0]}
            calib = {k: (v if v.ndim > 2 or k in ("nbr_prev", "nbr_next", "grp_patch", "grp_pair") else v) for k, v in calib.items()}
            testb = {k: (v[None] if v.ndim == 1 else v) for k, v in test.items()}
            w(dname + "/test.npz", npz_bytes(testb))
            w(dname + "/calib.npz", npz_bytes(calib))
            shared[dname] = (test, tdims, cal[0][1])
        test, tdims, cdims = shared[dname]
        gold = ort_run(b, test)
        record(name, "update", cfg, b, dname + "/test.npz", dname + "/calib.npz", gold, dims,
               dict(test=tdims, calib=cdims))
    if not args.only:
        manifest["aliases"] = {k + ("" if v.endswith("_update") else ""): v for k, v in sorted(UPDATE_ALIASES.items())}

    # --- custom ops: one-node graphs, NumPy goldens on a small instance cut from the TinyDEVO pipeline
    if want("patchcorr"):
        cfg = CFG["tinydevo_346x260"]
        _, _, ex = pipeline.update_sample(cfg, seq(260, 346), feats(cfg), 0, *SMALL)
        rng = np.random.default_rng(3)
        Es, P, F_, H4, W4, Cm = 24, 12, 2, 24, 32, 64
        fm = ex["fmap"][:F_, :, 8:8 + H4, 16:16 + W4]
        inputs = dict(gmap=ex["gmap"][:P].astype(np.float32), fmap=np.ascontiguousarray(fm).astype(np.float32),
                      coords=rng.uniform(-3.0, [W4 + 2.0, H4 + 2.0], (Es, 3, 3, 2)).transpose(0, 3, 1, 2).astype(np.float32),
                      kk=rng.integers(0, P, Es).astype(np.int64), jj=rng.integers(0, F_, Es).astype(np.int64))
        b = custom_onnx("PatchCorr", [("gmap", TensorProto.FLOAT, ["patches", Cm, 3, 3]),
                                      ("fmap", TensorProto.FLOAT, ["frames", Cm, "height", "width"]),
                                      ("coords", TensorProto.FLOAT, ["edges", 2, 3, 3]),
                                      ("kk", TensorProto.INT64, ["edges"]), ("jj", TensorProto.INT64, ["edges"])],
                        [("corr", TensorProto.FLOAT, ["edges", 7, 7, 3, 3])], dict(radius=3),
                        "see docs/custom-ops.md")
        w("onnx/patchcorr.onnx", b)
        w("data/patchcorr/test.npz", npz_bytes({k: v[None] for k, v in inputs.items()}))
        gold = {"corr": refops.patch_corr(**inputs, radius=3)}
        record("patchcorr", "corr", None, b, "data/patchcorr/test.npz", None, gold,
               data_dims=dict(test=dict(edges=Es, patches=P, frames=F_, height=H4, width=W4)))
    if want("bundleadjust"):
        s = seq(260, 346)
        g = patchgraph.steady_state(*SMALL)
        rng = np.random.default_rng(5)
        N = g.n_frames
        P = N * SMALL[0]
        K4 = (s.intrinsics / 4.0)
        uv = np.stack([rng.uniform(8, 79, P), rng.uniform(8, 57, P)], -1)
        pf = np.repeat(np.arange(N), SMALL[0])
        invd = np.array([s.inverse_depth(pf[k], 4 * uv[k, 0], 4 * uv[k, 1]) for k in range(P)]).reshape(-1)
        tgt = np.stack([pipeline._project(s, s.poses[g.ii[e]], s.poses[g.jj[e]], uv[g.kk[e]][None], invd[g.kk[e]][None], K4)[0]
                        for e in range(g.edges)]) + rng.normal(0, 0.05, (g.edges, 2))
        poses0 = s.poses[:N].copy()
        poses0[1:, :3] += rng.normal(0, 0.01, (N - 1, 3))
        patches0 = np.concatenate([uv, (invd * rng.uniform(0.8, 1.2, P))[:, None]], -1)
        inputs = dict(poses=poses0.astype(np.float32), patches=patches0.astype(np.float32),
                      intrinsics=K4.astype(np.float32), target=tgt.astype(np.float32),
                      weight=rng.uniform(0.2, 1.0, (g.edges, 2)).astype(np.float32), ii=g.ii, jj=g.jj, kk=g.kk)
        attrs = dict(t0=1, iterations=2, lmbda=1e-4, ep=1e-4)
        b = custom_onnx("BundleAdjust", [("poses", TensorProto.FLOAT, ["poses", 7]), ("patches", TensorProto.FLOAT, ["patches", 3]),
                                         ("intrinsics", TensorProto.FLOAT, [4]), ("target", TensorProto.FLOAT, ["edges", 2]),
                                         ("weight", TensorProto.FLOAT, ["edges", 2]), ("ii", TensorProto.INT64, ["edges"]),
                                         ("jj", TensorProto.INT64, ["edges"]), ("kk", TensorProto.INT64, ["edges"])],
                        [("poses_out", TensorProto.FLOAT, ["poses", 7]), ("patches_out", TensorProto.FLOAT, ["patches", 3])],
                        attrs, "see docs/custom-ops.md")
        w("onnx/bundleadjust.onnx", b)
        w("data/bundleadjust/test.npz", npz_bytes({k: v[None] for k, v in inputs.items()}))
        po, pa = refops.bundle_adjust(**inputs, **attrs)
        record("bundleadjust", "ba", None, b, "data/bundleadjust/test.npz", None, {"poses_out": po, "patches_out": pa},
               data_dims=dict(test=dict(edges=g.edges, poses=N, patches=P)))

    for name in args.extra:
        cfg = CFG[name]
        b, _ = patchifier_onnx(cfg)
        w("build/%s_patchifier.onnx" % name, b)
        dims = patchgraph.steady_state(cfg.n_patches, cfg.r_w, cfg.p_lt).update_indices()["dims"]
        w("build/%s_update.onnx" % name, update_onnx(cfg, dims))
        print("  extra", name, "-> models/build/")

    manifest["models"] = dict(sorted(manifest["models"].items()))
    manifest["relative_error"] = "max|a-b| / max|b| over an output, b = onnxruntime"
    w("manifest.json", (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode())
    w("accounting.json", (json.dumps(dict(sorted(acc.items())), indent=1, sort_keys=True) + "\n").encode())


if __name__ == "__main__":
    main()
