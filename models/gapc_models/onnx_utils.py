"""torch.onnx export (TorchScript exporter, dynamo=False), made byte-deterministic, plus graph statistics."""
from __future__ import annotations

import collections
import io
import json

import numpy as np
import onnx
from onnx import helper, numpy_helper, shape_inference

ALLOWED_OPS = set("""Conv Gemm MatMul Add Sub Mul Div Relu Clip Sigmoid Tanh LeakyRelu MaxPool AveragePool
GlobalAveragePool BatchNormalization InstanceNormalization LayerNormalization Softmax Reshape Flatten Transpose
Concat Slice Squeeze Unsqueeze Gather ScatterElements Shape Constant ConstantOfShape Expand Where Equal Not
ReduceSum ReduceMean ReduceMax Sqrt Pow Exp Cast Pad Identity Dropout""".split())


def _scatter_reduce_symbolic(g, self, dim, index, src, reduce, include_self):
    """aten::scatter_reduce -> one ScatterElements (opset 18 reduction add/max/min/mul). The stock symbolic
    wraps it in If/Size nodes for 0-d inputs; our inputs are never 0-d. Only include_self=True is supported
    (that is what ScatterElements computes)."""
    from torch.onnx import symbolic_helper as sh
    dim = sh._get_const(dim, "i", "dim")
    reduce = sh._get_const(reduce, "s", "reduce")
    assert sh._get_const(include_self, "b", "include_self"), "only include_self=True maps to ScatterElements"
    red = {"sum": "add", "amax": "max", "amin": "min", "prod": "mul"}[reduce]
    return g.op("ScatterElements", self, index, src, axis_i=dim, reduction_s=red)


def _set_io_shapes(model, shapes: dict):
    for vi in list(model.graph.input) + list(model.graph.output):
        if vi.name not in shapes:
            continue
        dims = vi.type.tensor_type.shape.dim
        spec = shapes[vi.name]
        assert len(dims) == len(spec), (vi.name, len(dims), spec)
        for d, s in zip(dims, spec):
            d.Clear()
            if isinstance(s, str):
                d.dim_param = s
            else:
                d.dim_value = int(s)


def export(module, args, input_names, output_names, dynamic_axes, opset, metadata: dict, io_shapes=None) -> bytes:
    import torch
    # PRESERVE (module in eval mode) skips the exporter's eval peephole, which would fold BatchNorm into the
    # preceding Conv: the compiler is meant to do that folding itself.
    assert not module.training
    if opset >= 18:
        torch.onnx.register_custom_op_symbolic("aten::scatter_reduce", _scatter_reduce_symbolic, opset)
    buf = io.BytesIO()
    with torch.no_grad():
        torch.onnx.export(module, args, buf, input_names=input_names, output_names=output_names,
                          dynamic_axes=dynamic_axes, opset_version=opset, do_constant_folding=True,
                          dynamo=False, training=torch.onnx.TrainingMode.PRESERVE)
    model = onnx.load_from_string(buf.getvalue())
    if io_shapes:
        _set_io_shapes(model, io_shapes)
    return finalize(model, metadata)


def finalize(model: onnx.ModelProto, metadata: dict) -> bytes:
    """Strip everything that varies between torch versions/runs, set sorted metadata, check, serialize."""
    model.producer_name = "gapc_models"
    model.producer_version = "1"
    model.doc_string = ""
    model.graph.doc_string = ""
    for n in model.graph.node:
        n.doc_string = ""
    del model.metadata_props[:]
    for k in sorted(metadata):
        v = metadata[k]
        model.metadata_props.add(key=k, value=v if isinstance(v, str) else json.dumps(v, sort_keys=True))
    onnx.checker.check_model(model)
    return model.SerializeToString(deterministic=True)


def op_histogram(model: onnx.ModelProto) -> dict:
    c = collections.Counter((n.domain + "." if n.domain else "") + n.op_type for n in model.graph.node)
    return dict(sorted(c.items()))


def disallowed_ops(model: onnx.ModelProto) -> list:
    return sorted({n.op_type for n in model.graph.node if n.domain in ("", "ai.onnx") and n.op_type not in ALLOWED_OPS})


def _static_shapes(model, dims: dict):
    """Shape-infer with the named dims bound to concrete values."""
    m = onnx.ModelProto()
    m.CopyFrom(model)
    for vi in list(m.graph.input) + list(m.graph.output):
        for d in vi.type.tensor_type.shape.dim:
            if d.dim_param:
                v = dims[d.dim_param]
                d.Clear()
                d.dim_value = v
    m = shape_inference.infer_shapes(m, data_prop=True)
    shapes = {}
    for vi in list(m.graph.value_info) + list(m.graph.input) + list(m.graph.output):
        sh = [d.dim_value if d.HasField("dim_value") else None for d in vi.type.tensor_type.shape.dim]
        shapes[vi.name] = sh
    for init in m.graph.initializer:
        shapes[init.name] = list(init.dims)
    return shapes


def mac_count(model: onnx.ModelProto, dims: dict) -> dict:
    """MACs as the ONNX graph is: Conv Cout*Cin/group*kh*kw*Hout*Wout, MatMul/Gemm M*K*N (times batch),
    everything else 0. Returns per-op-type totals and the grand total."""
    shapes = _static_shapes(model, dims)
    per = collections.Counter()
    for n in model.graph.node:
        if n.op_type == "Conv":
            w = shapes[n.input[1]]
            y = shapes[n.output[0]]
            per["Conv"] += int(np.prod(w)) * y[2] * y[3]
        elif n.op_type in ("MatMul", "Gemm"):
            a, b = shapes[n.input[0]], shapes[n.input[1]]
            if n.op_type == "Gemm":
                ta = [x.i for x in n.attribute if x.name == "transA"]
                tb = [x.i for x in n.attribute if x.name == "transB"]
                m_, k = (a[1], a[0]) if ta and ta[0] else (a[0], a[1])
                nn_ = b[0] if tb and tb[0] else b[1]
                per["Gemm"] += m_ * k * nn_
            else:
                batch = int(np.prod(a[:-2])) if len(a) > 2 else 1
                per["MatMul"] += batch * a[-2] * a[-1] * b[-1]
    out = dict(sorted(per.items()))
    out["total"] = int(sum(per.values()))
    return out
