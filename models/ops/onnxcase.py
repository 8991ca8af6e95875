"""Shared machinery for the ONNX test-case generators in models/ops and models/thirdparty.

A case is a tiny ONNX model plus inputs drawn from a seed derived from its name, goldens from
onnxruntime (all graph optimizations off, one thread, so the reference is op by op), and a manifest
entry. Everything written is deterministic: regenerating gives byte-identical files.
"""

from __future__ import annotations

import json
import os
import re
import zlib

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, helper, numpy_helper

F = TensorProto.FLOAT
F16 = TensorProto.FLOAT16
I64 = TensorProto.INT64
I32 = TensorProto.INT32
B = TensorProto.BOOL

INT64_MAX = np.iinfo(np.int64).max
INT64_MIN = np.iinfo(np.int64).min

# Lowest IR version that carries each default-domain opset (onnx/helper.py VERSION_TABLE).
IR_FOR_OPSET = {11: 6, 12: 7, 13: 7, 14: 7, 15: 8, 16: 8, 17: 8, 18: 8}

NP_OF = {F: np.float32, F16: np.float16, I64: np.int64, I32: np.int32, B: np.bool_}


def sanitize(name: str) -> str:
    """A graph value name as a file-name fragment: keep [A-Za-z0-9_.-], map the rest to '_'."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "_"


def seed_of(name: str) -> int:
    return zlib.crc32(name.encode("utf-8"))


def ort_run(model_path: str, feeds: dict) -> list:
    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.log_severity_level = 3
    sess = ort.InferenceSession(model_path, so, providers=["CPUExecutionProvider"])
    names = [o.name for o in sess.get_outputs()]
    return names, sess.run(names, feeds)


def write_npy(path: str, arr: np.ndarray) -> None:
    # np.save writes a fixed header for a given dtype/shape, so files are reproducible.
    with open(path, "wb") as f:
        np.save(f, np.array(arr, order="C", copy=True), allow_pickle=False)  # keeps rank 0


def io_files(prefix: str, names: list[str]) -> dict[str, str]:
    """Map graph value names to unique sanitized file names `<prefix>.<name>.npy`."""
    out, used = {}, set()
    for n in names:
        base = f"{prefix}.{sanitize(n)}"
        cand, k = base, 1
        while cand in used:
            k += 1
            cand = f"{base}~{k}"
        used.add(cand)
        out[n] = cand + ".npy"
    return out


def write_case_files(case_dir: str, rel_dir: str, model_file: str, feeds: dict, outputs: dict) -> tuple:
    """Write inputs and goldens beside the model; return manifest-style {name: relpath} maps."""
    in_files = io_files("in", list(feeds))
    out_files = io_files("out", list(outputs))
    for n, a in feeds.items():
        write_npy(os.path.join(case_dir, in_files[n]), a)
    for n, a in outputs.items():
        write_npy(os.path.join(case_dir, out_files[n]), a)
    rel = lambda f: f"{rel_dir}/{f}"  # noqa: E731
    return ({n: rel(f) for n, f in in_files.items()}, {n: rel(f) for n, f in out_files.items()})


def write_manifest(path: str, entries: list[dict]) -> None:
    entries = sorted(entries, key=lambda e: e["case"])
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        json.dump(entries, f, indent=1, sort_keys=True, ensure_ascii=True)
        f.write("\n")


def update_manifest(path: str, entries: list[dict]) -> None:
    """Replace the entries of these cases in a manifest shared by several generators; drop entries whose
    model file is gone."""
    old = []
    if os.path.exists(path):
        with open(path, encoding="utf-8") as f:
            old = json.load(f)
    names = {e["case"] for e in entries}
    base = os.path.dirname(path)
    kept = [e for e in old if e["case"] not in names and os.path.exists(os.path.join(base, e["model"]))]
    write_manifest(path, kept + entries)


def i64_array(*v) -> np.ndarray:
    return np.array(v, dtype=np.int64)


def op_histogram(model: onnx.ModelProto) -> dict[str, int]:
    hist: dict[str, int] = {}
    for n in model.graph.node:
        key = n.op_type if n.domain in ("", "ai.onnx") else f"{n.domain}:{n.op_type}"
        hist[key] = hist.get(key, 0) + 1
    return dict(sorted(hist.items()))


class Case:
    """One op test: declare inputs, initializers, nodes and outputs, then `build`."""

    def __init__(self, name: str, op: str, opset: int, notes: str = ""):
        self.name, self.op, self.opset, self.notes = name, op, opset, notes
        self.rng = np.random.default_rng(seed_of(name))
        self.inputs: list = []  # (name, elem_type, declared shape, array)
        self.inits: list = []
        self.nodes: list = []
        self.outputs: list = []  # (name, elem_type, declared shape or None = take from onnxruntime)
        self.dims: dict = {}
        self.external = False
        self.producer = ("gapc-models-ops", "")
        self.extra_opsets: list = []  # (domain, version) beyond the default domain

    # -- data -------------------------------------------------------------------------------------
    def rand(self, shape, dtype=np.float32, lo=None, hi=None):
        shape = tuple(shape)
        if dtype in (np.int64, np.int32):
            return self.rng.integers(0 if lo is None else lo, 5 if hi is None else hi, size=shape).astype(dtype)
        if dtype == np.bool_:
            return self.rng.integers(0, 2, size=shape).astype(np.bool_)
        if lo is None:
            return self.rng.standard_normal(shape).astype(dtype)
        return self.rng.uniform(lo, hi, size=shape).astype(dtype)

    # -- declarations -----------------------------------------------------------------------------
    def input(self, name, elem, shape, value=None, decl_shape=None, **rand_kw):
        if value is None:
            value = self.rand(shape, NP_OF[elem], **rand_kw)
        value = np.asarray(value, dtype=NP_OF[elem])
        assert tuple(value.shape) == tuple(shape), (self.name, name, value.shape, shape)
        self.inputs.append((name, elem, list(shape) if decl_shape is None else decl_shape, value))
        return name

    def init(self, name, value, typed=False, elem=None):
        """Initializer as raw_data (default, what exporters write) or as typed repeated fields."""
        value = np.asarray(value)
        if typed:
            elem = elem or helper.np_dtype_to_tensor_dtype(value.dtype)
            t = helper.make_tensor(name, elem, list(value.shape), value.flatten().tolist(), raw=False)
        else:
            t = numpy_helper.from_array(value, name)
        self.inits.append(t)
        return name

    def node(self, op, inputs, outputs, name=None, domain=None, **attrs):
        idx = len(self.nodes)
        n = helper.make_node(op, inputs, outputs, name=name or f"{op}_{idx}", domain=domain, **attrs)
        self.nodes.append(n)
        return outputs[0] if len(outputs) == 1 else outputs

    def output(self, name, elem, shape=None):
        self.outputs.append((name, elem, shape))

    # -- building ---------------------------------------------------------------------------------
    def make_model(self, out_shapes: dict) -> onnx.ModelProto:
        g_inputs = [helper.make_tensor_value_info(n, e, s) for n, e, s, _ in self.inputs]
        g_outputs = []
        for n, e, s in self.outputs:
            shape = s if s is not None else out_shapes.get(n)
            g_outputs.append(helper.make_tensor_value_info(n, e, shape))
        graph = helper.make_graph(self.nodes, self.name, g_inputs, g_outputs, initializer=self.inits)
        model = helper.make_model(
            graph,
            opset_imports=[helper.make_opsetid("", self.opset)]
            + [helper.make_opsetid(d, v) for d, v in self.extra_opsets],
            ir_version=IR_FOR_OPSET[self.opset],
            producer_name=self.producer[0],
        )
        if self.producer[1]:
            model.producer_version = self.producer[1]
        return model

    def build(self, root: str, rel_root: str) -> dict:
        case_dir = os.path.join(root, self.name)
        os.makedirs(case_dir, exist_ok=True)
        for f in os.listdir(case_dir):
            os.remove(os.path.join(case_dir, f))
        model_path = os.path.join(case_dir, "model.onnx")
        feeds = {n: v for n, _, _, v in self.inputs}

        # Pass 1: outputs without shapes, to learn the shapes onnxruntime produces.
        probe = self.make_model({})
        onnx.save(probe, model_path)
        names, results = ort_run(model_path, feeds)
        shapes = {n: list(r.shape) for n, r in zip(names, results)}

        # Pass 2: the committed model, with declared output shapes, checked in full.
        model = self.make_model(shapes)
        onnx.checker.check_model(model, full_check=True)
        if self.external:
            onnx.save(model, model_path, save_as_external_data=True, all_tensors_to_one_file=True,
                      location="model.onnx.data", size_threshold=16, convert_attribute=False)
        else:
            onnx.save(model, model_path)
        names, results = ort_run(model_path, feeds)
        for (n, e, _), got in zip(self.outputs, results):
            assert got.dtype == NP_OF[e], (self.name, n, got.dtype)
        outputs = dict(zip(names, results))

        rel_dir = f"{rel_root}/{self.name}" if rel_root else self.name
        return manifest_entry(case_dir, rel_dir, self.name, self.op, self.opset, feeds,
                              outputs, self.dims, self.notes)


def manifest_entry(case_dir, rel_dir, name, op, opset, feeds, outputs, dims, notes) -> dict:
    """Write inputs and goldens beside `model.onnx` in case_dir and return its manifest entry."""
    ins, outs = write_case_files(case_dir, rel_dir, "model.onnx", feeds, outputs)
    return {
        "case": name,
        "op": op,
        "opset": opset,
        "model": f"{rel_dir}/model.onnx",
        "inputs": ins,
        "outputs": outs,
        "dims": dict(sorted(dims.items())),
        "notes": notes,
    }
