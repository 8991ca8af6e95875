#!/usr/bin/env python3
"""Malformed ONNX inputs the importer must reject with a clear error, never a panic.

Writes tests/corpus/malformed/<name>.onnx (plus the one external-data file some of them point at) and
tests/corpus/malformed/README.md. Every file but the broken-protobuf ones starts from the same valid model
(x[1,3,8,8] -> Conv 3x3 pad 1 (w, b) -> Relu -> y[1,4,8,8], opset 13) and breaks exactly one thing.

  /work/venv-ops/bin/python models/ops/make_malformed.py          # write the corpus
  /work/venv-ops/bin/python models/ops/make_malformed.py --check  # also report what onnx/onnxruntime say
"""

from __future__ import annotations

import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "..", "tests", "corpus", "malformed")
EXT_DATA = "weights_16_bytes.bin"  # the one existing external-data file, 16 bytes

CORPUS: list[tuple[str, bytes, str]] = []  # (file name, bytes, README line)


def add(name: str, data: bytes | onnx.ModelProto, why: str) -> None:
    if isinstance(data, onnx.ModelProto):
        data = data.SerializeToString(deterministic=True)
    CORPUS.append((name, data, why))


# ---------------------------------------------------------------------------------------------
# Protobuf wire encoding, for files onnx.helper cannot produce
# ---------------------------------------------------------------------------------------------
VARINT, FIXED64, LEN, FIXED32 = 0, 1, 2, 5


def varint(v: int) -> bytes:
    v &= (1 << 64) - 1
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        out.append(b | (0x80 if v else 0))
        if not v:
            return bytes(out)


def key(field: int, wire: int) -> bytes:
    return varint(field << 3 | wire)


def f_len(field: int, payload: bytes) -> bytes:
    return key(field, LEN) + varint(len(payload)) + payload


def f_varint(field: int, v: int) -> bytes:
    return key(field, VARINT) + varint(v)


# ---------------------------------------------------------------------------------------------
# The valid base model
# ---------------------------------------------------------------------------------------------
def base_parts(rng):
    w = numpy_helper.from_array(rng.standard_normal((4, 3, 3, 3)).astype(np.float32), "w")
    b = numpy_helper.from_array(rng.standard_normal(4).astype(np.float32), "b")
    nodes = [helper.make_node("Conv", ["x", "w", "b"], ["h"], name="conv0", kernel_shape=[3, 3], pads=[1, 1, 1, 1]),
             helper.make_node("Relu", ["h"], ["y"], name="relu0")]
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, 8, 8])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 4, 8, 8])
    return nodes, [x], [y], [w, b]


def model(nodes, inputs, outputs, inits, opset=13, extra_opsets=(), ir=7) -> onnx.ModelProto:
    g = helper.make_graph(nodes, "malformed", inputs, outputs, initializer=inits)
    return helper.make_model(g, opset_imports=[helper.make_opsetid("", opset)]
                             + [helper.make_opsetid(d, v) for d, v in extra_opsets],
                             ir_version=ir, producer_name="gapc-malformed")


def base(rng) -> onnx.ModelProto:
    return model(*base_parts(rng))


def generate() -> None:
    rng = np.random.default_rng(20240611)
    good = base(rng)
    good_bytes = good.SerializeToString(deterministic=True)

    # -- broken bytes ------------------------------------------------------------------------------
    add("empty.onnx", b"", "empty file (0 bytes); error: empty input / not an ONNX model")
    # The graph field (ModelProto field 7) starts after ir_version and producer_name; cuts inside it leave a
    # length prefix that promises more bytes than remain.
    graph_start = good_bytes.index(key(7, LEN))
    for label, cut in (("in_graph_header", graph_start + 2), ("in_first_node", graph_start + 12),
                       ("in_initializer", len(good_bytes) // 2), ("last_byte_missing", len(good_bytes) - 1)):
        add(f"truncated_{label}.onnx", good_bytes[:cut],
            f"valid model cut to {cut} of {len(good_bytes)} bytes ({label.replace('_', ' ')}); "
            "error: protobuf decode, truncated / unexpected end of buffer")
    add("random_bytes.onnx", np.random.default_rng(99).integers(0, 256, 512, dtype=np.uint8).tobytes(),
        "512 random bytes; error: protobuf decode (invalid wire type / tag / length)")
    t = numpy_helper.from_array(np.arange(24, dtype=np.float32).reshape(2, 3, 4), "input_0")
    add("tensorproto_not_model.onnx", t.SerializeToString(deterministic=True),
        "a valid TensorProto (like onnx test-data input_0.pb), not a ModelProto; error: protobuf decode "
        "(wire type mismatch on field 1) or 'model has no graph'")
    add("graphproto_without_model.onnx", good.graph.SerializeToString(deterministic=True),
        "a bare GraphProto without the ModelProto wrapper; error: protobuf decode (field 1 ir_version has "
        "wire type LEN) or 'model has no graph / no opset_import'")

    # -- wrong wire types --------------------------------------------------------------------------
    opset = f_len(8, f_len(1, b"") + f_varint(2, 13))
    graph_payload = good.graph.SerializeToString(deterministic=True)
    add("wiretype_model_graph_as_varint.onnx", f_varint(1, 7) + opset + f_varint(7, 5),
        "ModelProto.graph (field 7) encoded as a varint instead of a message; error: protobuf decode naming "
        "ModelProto.graph, wire type")
    add("wiretype_model_ir_version_as_len.onnx", f_len(1, b"\x07") + opset + f_len(7, graph_payload),
        "ModelProto.ir_version (field 1) encoded length-delimited; error: protobuf decode naming "
        "ModelProto.ir_version, wire type")
    node_bytes = good.graph.node[0].SerializeToString(deterministic=True)
    bad_graph = key(1, FIXED32) + b"\x01\x02\x03\x04" + graph_payload
    add("wiretype_graph_node_as_fixed32.onnx", f_varint(1, 7) + opset + f_len(7, bad_graph),
        "GraphProto.node (field 1) with wire type fixed32; error: protobuf decode naming GraphProto.node, wire type")
    bad_node = f_len(1, b"x") + f_len(2, b"h") + f_varint(4, 3)
    bad_graph = f_len(1, bad_node) + graph_payload[graph_payload.index(f_len(1, node_bytes)) + len(f_len(1, node_bytes)):]
    add("wiretype_node_op_type_as_varint.onnx", f_varint(1, 7) + opset + f_len(7, bad_graph),
        "NodeProto.op_type (field 4) encoded as a varint; error: protobuf decode naming NodeProto.op_type, wire type")
    add("wiretype_invalid_7.onnx", f_varint(1, 7) + key(7, 7) + b"\x00" * 8,
        "a tag with wire type 7, which does not exist; error: protobuf decode, invalid wire type")

    # -- graph structure ---------------------------------------------------------------------------
    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    nodes[1].input[0] = "nowhere"
    add("dangling_input.onnx", model(nodes, ins, outs, inits),
        "node #1 'relu0' (Relu) reads 'nowhere', which no node, input or initializer defines; error names the "
        "node and the value")

    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    nodes = [helper.make_node("Add", ["x", "b_out"], ["a_out"], name="cyc_a"),
             helper.make_node("Relu", ["a_out"], ["b_out"], name="cyc_b"),
             helper.make_node("Identity", ["b_out"], ["y"], name="out")]
    outs = [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3, 8, 8])]
    add("cycle.onnx", model(nodes, ins, outs, []),
        "nodes 'cyc_a' (Add) and 'cyc_b' (Relu) feed each other; error: cycle, naming at least one of them")

    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    nodes.append(helper.make_node("Identity", ["h"], ["y"], name="second_producer"))
    add("duplicate_producer.onnx", model(nodes, ins, outs, inits),
        "'y' is produced by both 'relu0' (Relu) and 'second_producer' (Identity); error: value defined twice, "
        "naming 'y' and a node")

    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    add("no_outputs.onnx", model(nodes, ins, [], inits), "graph with zero outputs; error: graph has no outputs")

    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    outs.append(helper.make_tensor_value_info("ghost", TensorProto.FLOAT, [1]))
    add("output_never_produced.onnx", model(nodes, ins, outs, inits),
        "graph output 'ghost' is produced by nothing; error names the output 'ghost'")

    # -- shapes --------------------------------------------------------------------------------
    for name, shape, why in (
        ("dim_huge.onnx", [1, 3, 1 << 40, 8], "input 'x' has dim_value 2^40 on axis 2; error: dimension too large, naming 'x'"),
        ("dim_negative.onnx", [1, 3, -3, 8], "input 'x' has dim_value -3; error: negative dimension, naming 'x'"),
        ("rank_100.onnx", [1] * 100, "input 'x' has rank 100; error: rank too large / Conv input rank, naming 'x'"),
    ):
        nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
        ins = [helper.make_tensor_value_info("x", TensorProto.FLOAT, shape)]
        add(name, model(nodes, ins, outs, inits), why)

    # -- initializers --------------------------------------------------------------------------
    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    inits[0].raw_data = inits[0].raw_data[:100]
    add("raw_data_length_mismatch.onnx", model(nodes, ins, outs, inits),
        "initializer 'w' has dims [4,3,3,3] (432 bytes of FLOAT) but 100 bytes of raw_data; error names 'w' and "
        "both sizes")

    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    w = TensorProto(name="w", data_type=TensorProto.FLOAT, dims=[4, 3, 3, 3], float_data=[0.5] * 100)
    add("float_data_count_mismatch.onnx", model(nodes, ins, outs, [w, inits[1]]),
        "initializer 'w' has dims [4,3,3,3] (108 elements) but 100 float_data values; error names 'w'")

    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    big = TensorProto(name="w", data_type=TensorProto.FLOAT, dims=[1 << 32, 1 << 32, 4, 3], raw_data=b"\0" * 16)
    add("dims_product_overflow.onnx", model(nodes, ins, outs, [big, inits[1]]),
        "initializer 'w' has dims [2^32, 2^32, 4, 3]: the element count overflows u64; error: overflow / too "
        "large, naming 'w' (must not wrap around and then match 16 bytes)")

    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    add("missing_conv_weight.onnx", model(nodes, ins, outs, inits[1:]),
        "Conv 'conv0' weight 'w' is neither an initializer nor a graph input nor produced; error names node #0 "
        "'conv0' (Conv) and 'w'")

    def ext_init(location: str, offset: int | None, length: int | None) -> TensorProto:
        t = TensorProto(name="w", data_type=TensorProto.FLOAT, dims=[4, 3, 3, 3])
        t.data_location = TensorProto.EXTERNAL
        entries = [("location", location)]
        if offset is not None:
            entries.append(("offset", str(offset)))
        if length is not None:
            entries.append(("length", str(length)))
        for k, v in entries:
            e = t.external_data.add()
            e.key, e.value = k, v
        return t

    for name, loc, off, ln, why in (
        ("external_data_missing_file.onnx", "does_not_exist.bin", None, None,
         "initializer 'w' has external data in 'does_not_exist.bin', which is absent; error names 'w' and the file"),
        ("external_data_past_end.onnx", EXT_DATA, 0, 432,
         f"initializer 'w' wants 432 bytes at offset 0 of '{EXT_DATA}' (16 bytes long); error names 'w', the "
         "file and the range"),
        ("external_data_offset_past_end.onnx", EXT_DATA, 4096, None,
         f"initializer 'w' has offset 4096 in '{EXT_DATA}' (16 bytes long); error names 'w' and the offset"),
        ("external_data_path_escape.onnx", "../../../../etc/passwd", None, None,
         "initializer 'w' points at '../../../../etc/passwd', outside the model's folder; error: external data "
         "location escapes the model directory (must not read the file)"),
    ):
        nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
        add(name, model(nodes, ins, outs, [ext_init(loc, off, ln), inits[1]]), why)

    # -- ops, opsets, attributes -----------------------------------------------------------------
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [5, 1, 4])
    r = np.random.default_rng(2)
    lstm_inits = [numpy_helper.from_array(r.standard_normal((1, 32, 4)).astype(np.float32), "W"),
                  numpy_helper.from_array(r.standard_normal((1, 32, 8)).astype(np.float32), "R")]
    lstm = helper.make_node("LSTM", ["x", "W", "R"], ["Y"], name="lstm0", hidden_size=8)
    add("unsupported_op_lstm.onnx",
        model([lstm], [x], [helper.make_tensor_value_info("Y", TensorProto.FLOAT, [5, 1, 1, 8])], lstm_inits),
        "valid ONNX with an LSTM node; error: unsupported op, naming node #0 'lstm0' (LSTM)")

    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    nodes[1] = helper.make_node("FancyRelu", ["h"], ["y"], name="custom0", domain="com.example.custom")
    add("unknown_domain.onnx", model(nodes, ins, outs, inits, extra_opsets=[("com.example.custom", 1)]),
        "node #1 'custom0' is FancyRelu in domain 'com.example.custom'; error: unsupported domain, naming node and domain")

    for v, why in ((7, "too old (supported 11-18)"), (30, "too new (supported 11-18)")):
        nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
        add(f"opset_{v}.onnx", model(nodes, ins, outs, inits, opset=v, ir=3 if v == 7 else 10),
            f"default-domain opset {v}, {why}; error names the opset version and the supported range")

    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    inits[0] = numpy_helper.from_array(np.ones((4, 3, 9), np.float32), "w")
    nodes[0] = helper.make_node("Conv", ["x", "w", "b"], ["h"], name="conv0", pads=[1, 1, 1, 1])
    add("conv_weight_rank_wrong.onnx", model(nodes, ins, outs, inits),
        "Conv 'conv0' has a rank-3 weight [4,3,9] for a rank-4 input; error names node #0 'conv0' (Conv) and the "
        "weight rank")

    nodes, ins, outs, inits = base_parts(np.random.default_rng(1))
    nodes[0] = helper.make_node("Conv", ["x", "w", "b"], ["h"], name="conv0", pads=[1, 1, 1, 1])
    nodes[0].attribute.append(helper.make_attribute("kernel_shape", 3.0))
    add("attr_kernel_shape_float.onnx", model(nodes, ins, outs, inits),
        "Conv 'conv0' attribute kernel_shape is a FLOAT (3.0) instead of INTS; error names the node, the attribute "
        "and both types")

    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [2, 3, 4])
    shape = numpy_helper.from_array(np.array([-1, -1], np.int64), "shape")
    node = helper.make_node("Reshape", ["x", "shape"], ["y"], name="reshape0")
    add("reshape_two_minus1.onnx",
        model([node], [x], [helper.make_tensor_value_info("y", TensorProto.FLOAT, None)], [shape]),
        "Reshape 'reshape0' with constant shape [-1, -1]; error names node #0 'reshape0' (Reshape): more than one -1")


def check(path: str) -> str:
    """What the Python tools say about one file (informative only; never written to the corpus)."""
    import onnxruntime as ort

    verdicts = []
    try:
        m = onnx.load(path, load_external_data=False)
        try:
            onnx.checker.check_model(m, full_check=True)
            verdicts.append("checker ok")
        except Exception as e:  # noqa: BLE001
            verdicts.append(f"checker: {type(e).__name__}")
    except Exception as e:  # noqa: BLE001
        verdicts.append(f"load: {type(e).__name__}")
    try:
        so = ort.SessionOptions()
        so.log_severity_level = 4
        ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
        verdicts.append("onnxruntime ACCEPTS")
    except Exception as e:  # noqa: BLE001
        verdicts.append(f"onnxruntime: {str(e).splitlines()[0][:90]}")
    return "; ".join(verdicts)


def main() -> None:
    generate()
    os.makedirs(OUT, exist_ok=True)
    names = [n for n, _, _ in CORPUS]
    assert len(names) == len(set(names))
    for f in os.listdir(OUT):
        if f.endswith(".onnx") and f not in names:
            os.remove(os.path.join(OUT, f))
    for name, data, _ in CORPUS:
        with open(os.path.join(OUT, name), "wb") as f:
            f.write(data)
    with open(os.path.join(OUT, EXT_DATA), "wb") as f:
        f.write(np.arange(4, dtype=np.float32).tobytes())
    lines = [
        "# Malformed ONNX corpus",
        "",
        "Every `*.onnx` here must be rejected by the importer with an error (never a panic, never an abort).",
        "Each line: file: what is wrong; what the error should name. Generated by `models/ops/make_malformed.py`",
        f"(do not edit by hand). `{EXT_DATA}` is not a model: it is the 16-byte external-data file that",
        "`external_data_past_end.onnx` and `external_data_offset_past_end.onnx` point at.",
        "",
        "Some of these load in other tools: C++ protobuf skips a known field with the wrong wire type as an",
        "unknown field (onnxruntime then runs `wiretype_graph_node_as_fixed32.onnx`), onnxruntime also accepts",
        "`dim_huge`, `dim_negative`, `no_outputs`, `opset_7` and `unsupported_op_lstm`. gapc must reject them all:",
        "prost reports a wire-type mismatch as a decode error, the rest are checks of gapc's own importer.",
        "",
    ]
    lines += [f"- `{n}`: {why}" for n, _, why in sorted(CORPUS)]
    with open(os.path.join(OUT, "README.md"), "w", encoding="utf-8", newline="\n") as f:
        f.write("\n".join(lines) + "\n")
    print(f"{len(CORPUS)} malformed files written to {os.path.normpath(OUT)}")
    if "--check" in sys.argv:
        for n in sorted(names):
            print(f"{n}: {check(os.path.join(OUT, n))}")


if __name__ == "__main__":
    main()
