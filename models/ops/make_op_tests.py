#!/usr/bin/env python3
"""One tiny ONNX model per supported op and attribute combination, with inputs and onnxruntime goldens.

Writes models/ops/cases/<case>/{model.onnx,in.*.npy,out.*.npy} and models/ops/manifest.json.
Run with the venv of models/ops/README.md:  /work/venv-ops/bin/python models/ops/make_op_tests.py
"""

from __future__ import annotations

import os
import shutil
import sys

import numpy as np
from onnx import helper

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from onnxcase import B, F, F16, I32, I64, INT64_MAX, INT64_MIN, Case, write_manifest  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
CASES: list[Case] = []


def case(name, op, opset, notes=""):
    c = Case(name, op, opset, notes)
    CASES.append(c)
    return c


def i64(*v):
    return np.array(v, dtype=np.int64)


# ---------------------------------------------------------------------------------------------
# Conv
# ---------------------------------------------------------------------------------------------
def conv(name, opset, x_shape, w_shape, bias=True, notes="", **attrs):
    c = case(name, "Conv", opset, notes)
    c.input("x", F, x_shape)
    ins = ["x", c.init("w", c.rand(w_shape) * 0.5)]
    if bias:
        ins.append(c.init("b", c.rand([w_shape[0]])))
    c.node("Conv", ins, ["y"], **attrs)
    c.output("y", F)


conv("conv_3x3_pad1_bias", 11, [1, 4, 8, 8], [6, 4, 3, 3], kernel_shape=[3, 3], pads=[1, 1, 1, 1])
conv("conv_3x3_nobias", 11, [1, 4, 8, 8], [6, 4, 3, 3], bias=False, kernel_shape=[3, 3])
conv("conv_no_kernel_shape_attr", 13, [1, 3, 6, 6], [4, 3, 3, 3],
     notes="kernel_shape omitted: must be taken from the weight dims", pads=[1, 1, 1, 1])
conv("conv_stride2", 11, [2, 3, 9, 9], [5, 3, 3, 3], kernel_shape=[3, 3], strides=[2, 2], pads=[1, 1, 1, 1],
     notes="batch 2, odd input size")
conv("conv_dilation2", 13, [1, 3, 9, 9], [4, 3, 3, 3], kernel_shape=[3, 3], dilations=[2, 2], pads=[2, 2, 2, 2])
conv("conv_pads_asymmetric", 13, [1, 2, 7, 6], [3, 2, 3, 3], kernel_shape=[3, 3], pads=[0, 1, 2, 1],
     notes="pads = [top, left, bottom, right] = [0, 1, 2, 1]")
conv("conv_group2", 11, [1, 4, 6, 6], [6, 2, 3, 3], kernel_shape=[3, 3], pads=[1, 1, 1, 1], group=2)
conv("conv_depthwise", 13, [1, 4, 8, 8], [4, 1, 3, 3], kernel_shape=[3, 3], pads=[1, 1, 1, 1], group=4)
conv("conv_depthwise_mult2_stride2", 13, [1, 4, 8, 8], [8, 1, 3, 3], kernel_shape=[3, 3],
     pads=[1, 1, 1, 1], strides=[2, 2], group=4, notes="depthwise with channel multiplier 2")
conv("conv_autopad_same_upper", 11, [1, 2, 8, 8], [3, 2, 3, 3], kernel_shape=[3, 3], strides=[2, 2],
     auto_pad="SAME_UPPER", notes="total pad 1 per axis: the extra pad goes at the end")
conv("conv_autopad_same_lower", 11, [1, 2, 8, 8], [3, 2, 3, 3], kernel_shape=[3, 3], strides=[2, 2],
     auto_pad="SAME_LOWER", notes="total pad 1 per axis: the extra pad goes at the beginning")
conv("conv_autopad_valid", 13, [1, 2, 7, 7], [3, 2, 3, 3], kernel_shape=[3, 3], strides=[2, 2],
     auto_pad="VALID")
conv("conv_1x1", 13, [1, 8, 5, 5], [4, 8, 1, 1], kernel_shape=[1, 1])
conv("conv_rect_kernel_stride", 17, [1, 2, 9, 8], [3, 2, 3, 1], kernel_shape=[3, 1], strides=[2, 1],
     pads=[1, 0, 1, 0])
conv("conv_7x7_stride2_pad3", 18, [1, 5, 16, 16], [4, 5, 7, 7], kernel_shape=[7, 7], strides=[2, 2],
     pads=[3, 3, 3, 3], notes="TinyDEVO conv1 geometry, scaled down")
conv("conv1d", 13, [1, 3, 10], [4, 3, 3], kernel_shape=[3], pads=[1, 1], notes="1-D convolution (rank-3 input)")

# ---------------------------------------------------------------------------------------------
# Gemm / MatMul
# ---------------------------------------------------------------------------------------------
def gemm(name, opset, a_shape, b_shape, c_shape, notes="", b_init=True, **attrs):
    c = case(name, "Gemm", opset, notes)
    c.input("a", F, a_shape)
    ins = ["a", c.init("b", c.rand(b_shape)) if b_init else c.input("b", F, b_shape)]
    if c_shape is not None:
        ins.append(c.init("c", c.rand(c_shape)))
    c.node("Gemm", ins, ["y"], **attrs)
    c.output("y", F)


gemm("gemm_plain", 11, [3, 5], [5, 4], [3, 4])
gemm("gemm_transB_bias_vector", 13, [2, 6], [4, 6], [4], transB=1, notes="torch Linear form; C of shape [N]")
gemm("gemm_transA", 13, [5, 3], [5, 4], [1, 4], transA=1, notes="C of shape [1, N]")
gemm("gemm_transA_transB", 11, [5, 3], [4, 5], [3, 1], transA=1, transB=1, notes="C of shape [M, 1]")
gemm("gemm_alpha_beta_scalar_c", 13, [3, 5], [5, 4], [], alpha=0.5, beta=2.0, notes="C is a rank-0 scalar")
gemm("gemm_no_c", 13, [3, 5], [5, 4], None, b_init=False, alpha=1.5, notes="C omitted (optional since opset 11)")


def matmul(name, opset, a_shape, b_shape, notes=""):
    c = case(name, "MatMul", opset, notes)
    c.input("a", F, a_shape)
    c.input("b", F, b_shape)
    c.node("MatMul", ["a", "b"], ["y"])
    c.output("y", F)


matmul("matmul_2d", 13, [3, 5], [5, 4])
matmul("matmul_batched_3d", 13, [2, 3, 5], [2, 5, 4])
matmul("matmul_broadcast_batch", 13, [2, 1, 3, 4], [3, 4, 2], notes="batch dims [2,1] x [3] broadcast to [2,3]")
matmul("matmul_3d_by_2d", 11, [2, 3, 5], [5, 4], notes="weight shared across the batch (Linear on 3-D input)")
matmul("matmul_1d_by_2d", 13, [5], [5, 4], notes="1-D left operand: prepended 1 then removed")
matmul("matmul_3d_by_1d", 13, [2, 3, 5], [5], notes="1-D right operand: appended 1 then removed")
matmul("matmul_1d_by_1d", 13, [6], [6], notes="dot product, rank-0 output")

# ---------------------------------------------------------------------------------------------
# Elementwise binary with broadcasting
# ---------------------------------------------------------------------------------------------
def binary(name, op, opset, a_shape, b_shape, notes="", elem=F, a_kw=None, b_kw=None):
    c = case(name, op, opset, notes)
    c.input("a", elem, a_shape, **(a_kw or {}))
    c.input("b", elem, b_shape, **(b_kw or {}))
    c.node(op, ["a", "b"], ["y"])
    c.output("y", elem)


DIV_KW = {"lo": 0.5, "hi": 2.0}
binary("add_same_shape", "Add", 13, [2, 3, 4], [2, 3, 4])
binary("add_rank_mismatch", "Add", 14, [2, 3, 4], [4], notes="[2,3,4] + [4]")
binary("add_both_broadcast", "Add", 11, [2, 1, 4], [3, 1], notes="[2,1,4] + [3,1] -> [2,3,4]")
binary("add_scalar", "Add", 13, [2, 3], [], notes="rank-0 right operand")
binary("add_int64", "Add", 13, [3, 2], [2], elem=I64, notes="int64 add, as in shape arithmetic")
binary("sub_rank_mismatch", "Sub", 13, [4], [2, 3, 4], notes="[4] - [2,3,4]: broadcast on the left operand")
binary("sub_scalar_left", "Sub", 14, [], [3, 2], notes="rank-0 left operand")
binary("mul_channel_broadcast", "Mul", 13, [1, 3, 4, 4], [3, 1, 1], notes="per-channel scale")
binary("mul_scalar", "Mul", 11, [2, 5], [])
binary("div_broadcast", "Div", 13, [2, 3, 4], [3, 1], b_kw=DIV_KW, notes="denominator in [0.5, 2)")
binary("div_scalar", "Div", 14, [2, 3], [], b_kw=DIV_KW)
binary("pow_tensor_exponent", "Pow", 13, [2, 3], [3], notes="positive base, broadcast exponent",
       a_kw={"lo": 0.5, "hi": 2.0}, b_kw={"lo": -2.0, "hi": 2.0})

c = case("pow_scalar_exponent", "Pow", 15, "x ** 2 with a constant rank-0 exponent; negative bases allowed")
c.input("x", F, [2, 4])
c.node("Pow", ["x", c.init("e", np.array(2.0, dtype=np.float32))], ["y"])
c.output("y", F)

c = case("pow_sqrt_exponent", "Pow", 13, "x ** 0.5 on positive x")
c.input("x", F, [6], lo=0.1, hi=3.0)
c.node("Pow", ["x", c.init("e", np.array([0.5], dtype=np.float32))], ["y"])
c.output("y", F)

# ---------------------------------------------------------------------------------------------
# Unary activations and math
# ---------------------------------------------------------------------------------------------
def unary(name, op, opset, shape, notes="", in_kw=None, **attrs):
    c = case(name, op, opset, notes)
    c.input("x", F, shape, **(in_kw or {}))
    c.node(op, ["x"], ["y"], **attrs)
    c.output("y", F)


unary("relu", "Relu", 14, [2, 3, 4])
unary("sigmoid", "Sigmoid", 13, [2, 8], in_kw={"lo": -8.0, "hi": 8.0})
unary("tanh", "Tanh", 13, [2, 8], in_kw={"lo": -4.0, "hi": 4.0})
unary("leakyrelu_default", "LeakyRelu", 11, [3, 5], notes="default alpha 0.01")
unary("leakyrelu_alpha", "LeakyRelu", 16, [3, 5], alpha=0.2)
unary("sqrt", "Sqrt", 13, [3, 4], in_kw={"lo": 0.0, "hi": 4.0})
unary("exp", "Exp", 13, [3, 4], in_kw={"lo": -3.0, "hi": 3.0})
unary("identity", "Identity", 16, [2, 3])

# Clip: min/max are optional inputs since opset 11.
c = case("clip_no_bounds", "Clip", 11, "no min, no max: identity")
c.input("x", F, [2, 6], lo=-8.0, hi=8.0)
c.node("Clip", ["x"], ["y"])
c.output("y", F)

c = case("clip_only_max_empty_min", "Clip", 12, "min given as the empty name '', max as initializer")
c.input("x", F, [2, 6], lo=-8.0, hi=8.0)
c.node("Clip", ["x", "", c.init("max", np.array(1.5, dtype=np.float32))], ["y"])
c.output("y", F)

c = case("clip_relu6", "Clip", 13, "min 0, max 6 (ReLU6 as exported by torch)")
c.input("x", F, [2, 8], lo=-8.0, hi=10.0)
c.node("Clip", ["x", c.init("min", np.array(0.0, dtype=np.float32)),
                c.init("max", np.array(6.0, dtype=np.float32))], ["y"])
c.output("y", F)

c = case("clip_only_min", "Clip", 11, "only min (trailing optional max omitted)")
c.input("x", F, [2, 6], lo=-4.0, hi=4.0)
c.node("Clip", ["x", c.init("min", np.array(-1.0, dtype=np.float32))], ["y"])
c.output("y", F)

# ---------------------------------------------------------------------------------------------
# Pools
# ---------------------------------------------------------------------------------------------
def pool(name, op, opset, x_shape, notes="", **attrs):
    c = case(name, op, opset, notes)
    c.input("x", F, x_shape)
    c.node(op, ["x"], ["y"], **attrs)
    c.output("y", F)


pool("maxpool_2x2_s2", "MaxPool", 12, [1, 3, 8, 8], kernel_shape=[2, 2], strides=[2, 2])
pool("maxpool_3x3_s2_pad1", "MaxPool", 11, [1, 2, 9, 9], kernel_shape=[3, 3], strides=[2, 2], pads=[1, 1, 1, 1],
     notes="padding never wins the max (padded with -inf)")
pool("maxpool_ceil_mode", "MaxPool", 12, [1, 2, 7, 7], kernel_shape=[2, 2], strides=[2, 2], ceil_mode=1,
     notes="7x7 -> 4x4 with a partial last window")
pool("maxpool_dilation2", "MaxPool", 12, [1, 2, 8, 8], kernel_shape=[2, 2], dilations=[2, 2])
pool("maxpool_asym_pads_stride1", "MaxPool", 12, [1, 2, 5, 6], kernel_shape=[3, 2], pads=[0, 1, 1, 0])
pool("maxpool_autopad_same_upper", "MaxPool", 11, [1, 2, 7, 7], kernel_shape=[2, 2], strides=[2, 2],
     auto_pad="SAME_UPPER")
pool("maxpool_4x4", "MaxPool", 18, [1, 1, 12, 12], kernel_shape=[4, 4], strides=[4, 4],
     notes="score-network max-pool 4")
pool("avgpool_2x2_s2", "AveragePool", 11, [1, 3, 8, 8], kernel_shape=[2, 2], strides=[2, 2])
pool("avgpool_pads_exclude_pad", "AveragePool", 11, [1, 2, 6, 6], kernel_shape=[3, 3], pads=[1, 1, 1, 1],
     count_include_pad=0, notes="border windows divide by the number of real elements")
pool("avgpool_pads_include_pad", "AveragePool", 11, [1, 2, 6, 6], kernel_shape=[3, 3], pads=[1, 1, 1, 1],
     count_include_pad=1, notes="border windows divide by the full kernel size")
pool("avgpool_ceil_mode", "AveragePool", 11, [1, 2, 7, 7], kernel_shape=[3, 3], strides=[2, 2], ceil_mode=1,
     notes="last window hangs past the input; it divides by the elements inside the input")
pool("avgpool_4x4_s4", "AveragePool", 18, [1, 4, 8, 12], kernel_shape=[4, 4], strides=[4, 4],
     notes="PYR avg_pool(fmap, 4, 4)")
pool("globalavgpool", "GlobalAveragePool", 11, [2, 3, 5, 4])

# ---------------------------------------------------------------------------------------------
# Normalizations
# ---------------------------------------------------------------------------------------------
for name, opset, eps in (("batchnorm_default_eps", 11, None), ("batchnorm_eps_1e-3", 15, 1e-3)):
    c = case(name, "BatchNormalization", opset, "inference mode, non-trivial running stats")
    c.input("x", F, [2, 3, 4, 4])
    ins = ["x", c.init("scale", c.rand([3], lo=0.5, hi=1.5)), c.init("bias", c.rand([3])),
           c.init("mean", c.rand([3])), c.init("var", c.rand([3], lo=0.2, hi=2.0))]
    c.node("BatchNormalization", ins, ["y"], **({} if eps is None else {"epsilon": eps}))
    c.output("y", F)

c = case("batchnorm_2d_input", "BatchNormalization", 15, "rank-2 input [N, C] (BatchNorm1d)")
c.input("x", F, [4, 5])
c.node("BatchNormalization", ["x", c.init("scale", c.rand([5], lo=0.5, hi=1.5)), c.init("bias", c.rand([5])),
                              c.init("mean", c.rand([5])), c.init("var", c.rand([5], lo=0.2, hi=2.0))],
       ["y"], epsilon=1e-5)
c.output("y", F)

for name, opset, eps, affine in (("instancenorm_eps", 11, 1e-5, True), ("instancenorm_no_affine", 13, 1e-3, False)):
    c = case(name, "InstanceNormalization", opset,
             "scale 1 / bias 0 (torch affine=False)" if not affine else "learned scale and bias")
    c.input("x", F, [2, 3, 5, 5], lo=-2.0, hi=3.0)
    scale = c.rand([3], lo=0.5, hi=1.5) if affine else np.ones(3, np.float32)
    bias = c.rand([3]) if affine else np.zeros(3, np.float32)
    c.node("InstanceNormalization", ["x", c.init("scale", scale), c.init("bias", bias)], ["y"], epsilon=eps)
    c.output("y", F)

c = case("layernorm_axis_last", "LayerNormalization", 17, "axis=-1, eps 1e-3 (update block)")
c.input("x", F, [2, 3, 8], lo=-2.0, hi=3.0)
c.node("LayerNormalization", ["x", c.init("gamma", c.rand([8], lo=0.5, hi=1.5)), c.init("beta", c.rand([8]))],
       ["y"], axis=-1, epsilon=1e-3)
c.output("y", F)

c = case("layernorm_axis1", "LayerNormalization", 17, "axis=1: normalize over dims [1:] = [3, 4]")
c.input("x", F, [2, 3, 4], lo=-2.0, hi=3.0)
c.node("LayerNormalization", ["x", c.init("gamma", c.rand([3, 4], lo=0.5, hi=1.5)), c.init("beta", c.rand([3, 4]))],
       ["y"], axis=1, epsilon=1e-5)
c.output("y", F)

c = case("layernorm_no_bias_default", "LayerNormalization", 17, "default axis (-1) and eps (1e-5), no bias input")
c.input("x", F, [3, 6])
c.node("LayerNormalization", ["x", c.init("gamma", c.rand([6], lo=0.5, hi=1.5))], ["y"])
c.output("y", F)

# ---------------------------------------------------------------------------------------------
# Softmax: opset < 13 flattens to 2-D at `axis`; opset >= 13 is per axis.
# ---------------------------------------------------------------------------------------------
unary("softmax_op11_axis1_3d", "Softmax", 11, [2, 3, 4],
      notes="legacy: coerced to [2, 12], softmax over 12 elements, NOT over axis 1 alone", axis=1)
unary("softmax_op11_default_axis", "Softmax", 11, [2, 3, 4], notes="legacy default axis=1: over the last 12")
unary("softmax_op12_last_axis", "Softmax", 12, [2, 3, 4], notes="legacy with axis=-1 (== per-axis)", axis=-1)
unary("softmax_op13_axis1_3d", "Softmax", 13, [2, 3, 4], notes="per-axis softmax over axis 1 (3 elements)", axis=1)
unary("softmax_op13_default", "Softmax", 13, [2, 3, 4], notes="default axis=-1")

# ---------------------------------------------------------------------------------------------
# Shape manipulation
# ---------------------------------------------------------------------------------------------
def reshape(name, opset, x_shape, shape, notes="", **attrs):
    c = case(name, "Reshape", opset, notes)
    c.input("x", F, x_shape)
    c.node("Reshape", ["x", c.init("shape", i64(*shape))], ["y"], **attrs)
    c.output("y", F)


reshape("reshape_minus1", 13, [2, 3, 4], [4, -1])
reshape("reshape_zero_copies_dim", 13, [2, 3, 4], [0, -1], notes="0 copies the input dim (allowzero=0)")
reshape("reshape_zero_and_minus1_4d", 14, [2, 3, 4, 2], [0, 0, -1], notes="[2,3,4,2] -> [2,3,8]")
reshape("reshape_allowzero1_no_zero", 14, [2, 3, 4], [3, -1, 2], allowzero=1,
        notes="allowzero=1 but no 0 in shape: same as plain reshape")
c = case("reshape_allowzero1_empty", "Reshape", 14, "allowzero=1: 0 means an empty dim; [0,4] -> [4,0]")
c.input("x", F, [0, 4])
c.node("Reshape", ["x", c.init("shape", i64(4, 0))], ["y"], allowzero=1)
c.output("y", F)


def flatten(name, opset, x_shape, axis, notes=""):
    c = case(name, "Flatten", opset, notes)
    c.input("x", F, x_shape)
    c.node("Flatten", ["x"], ["y"], **({} if axis is None else {"axis": axis}))
    c.output("y", F)


for ax in range(0, 4):
    flatten(f"flatten_axis{ax}", 13, [2, 3, 2, 2], ax, notes=f"output [prod(dims[:{ax}]), prod(dims[{ax}:])]")
flatten("flatten_axis_neg1", 11, [2, 3, 4], -1)
flatten("flatten_default", 11, [2, 3, 4], None, notes="default axis=1")

c = case("transpose_default", "Transpose", 13, "no perm: reverse the dims")
c.input("x", F, [2, 3, 4])
c.node("Transpose", ["x"], ["y"])
c.output("y", F)
c = case("transpose_nchw_to_nhwc", "Transpose", 13, "perm [0,2,3,1]")
c.input("x", F, [1, 3, 4, 5])
c.node("Transpose", ["x"], ["y"], perm=[0, 2, 3, 1])
c.output("y", F)

c = case("concat_neg_axis", "Concat", 13, "axis=-1 over three inputs")
c.input("a", F, [2, 3, 2])
c.input("b", F, [2, 3, 1])
c.input("c", F, [2, 3, 4])
c.node("Concat", ["a", "b", "c"], ["y"], axis=-1)
c.output("y", F)
c = case("concat_axis0_with_init", "Concat", 11, "axis=0; one operand is an initializer")
c.input("a", F, [1, 4])
c.node("Concat", ["a", c.init("k", c.rand([2, 4]))], ["y"], axis=0)
c.output("y", F)


def slice_case(name, opset, x_shape, starts, ends, axes=None, steps=None, notes=""):
    c = case(name, "Slice", opset, notes)
    c.input("x", F, x_shape)
    ins = ["x", c.init("starts", i64(*starts)), c.init("ends", i64(*ends))]
    if axes is not None:
        ins.append(c.init("axes", i64(*axes)))
    elif steps is not None:
        ins.append("")
    if steps is not None:
        ins.append(c.init("steps", i64(*steps)))
    c.node("Slice", ins, ["y"])
    c.output("y", F)


slice_case("slice_basic", 13, [4, 6], [1, 2], [3, 5], axes=[0, 1])
slice_case("slice_negative_starts_ends", 13, [4, 6], [-3], [-1], axes=[1], notes="x[:, -3:-1]")
slice_case("slice_step2", 13, [5, 7], [0, 1], [5, 7], axes=[0, 1], steps=[2, 3])
slice_case("slice_negative_step", 13, [3, 6], [4], [0], axes=[1], steps=[-1], notes="x[:, 4:0:-1]")
slice_case("slice_reverse_int64_min", 13, [3, 5], [-1], [INT64_MIN], axes=[1], steps=[-1],
           notes="x[:, ::-1] as torch.flip exports it (ends = INT64_MIN)")
slice_case("slice_omitted_axes", 11, [4, 5, 3], [1, 0], [3, 4], notes="axes omitted: starts/ends apply to dims 0..1")
slice_case("slice_int64_max_end", 13, [4, 6], [2], [INT64_MAX], axes=[-1], notes="x[..., 2:] (ends = INT64_MAX, axis -1)")
slice_case("slice_steps_axes_omitted", 13, [6, 4], [0], [6], steps=[2], notes="axes '' (empty name) with steps")
slice_case("slice_clamped_out_of_range", 13, [4, 6], [-100, 1], [100, 1000], axes=[0, 1],
           notes="starts/ends far outside the dims are clamped")


def squeeze_like(name, op, opset, x_shape, axes, as_input, notes=""):
    c = case(name, op, opset, notes)
    c.input("x", F, x_shape)
    ins, attrs = ["x"], {}
    if axes is not None:
        if as_input:
            ins.append(c.init("axes", i64(*axes)))
        else:
            attrs["axes"] = list(axes)
    c.node(op, ins, ["y"], **attrs)
    c.output("y", F)


squeeze_like("squeeze_attr_op11", "Squeeze", 11, [1, 3, 1, 4], [0, 2], False, "axes attribute (opset <= 12)")
squeeze_like("squeeze_input_op13", "Squeeze", 13, [1, 3, 1, 4], [-2], True, "axes input (opset >= 13), negative")
squeeze_like("squeeze_all_ones", "Squeeze", 13, [1, 3, 1, 4, 1], None, True, "no axes: drop every 1")
squeeze_like("unsqueeze_attr_op11", "Unsqueeze", 11, [3, 4], [0, 3], False, "axes attribute: [3,4] -> [1,3,4,1]")
squeeze_like("unsqueeze_input_op13", "Unsqueeze", 13, [3, 4], [1, -1], True,
             "axes input, negative axis counted in the output rank")
c = case("unsqueeze_scalar", "Unsqueeze", 13, "rank-0 input -> [1]")
c.input("x", F, [])
c.node("Unsqueeze", ["x", c.init("axes", i64(0))], ["y"])
c.output("y", F)

# ---------------------------------------------------------------------------------------------
# Reductions
# ---------------------------------------------------------------------------------------------
def reduce_case(name, op, opset, x_shape, axes, as_input, notes="", **attrs):
    c = case(name, op, opset, notes)
    c.input("x", F, x_shape)
    ins = ["x"]
    if axes is not None:
        if as_input:
            ins.append(c.init("axes", np.array(axes, dtype=np.int64)))
        else:
            attrs["axes"] = list(axes)
    c.node(op, ins, ["y"], **attrs)
    c.output("y", F)


reduce_case("reducesum_attr_op11", "ReduceSum", 11, [2, 3, 4], [1], False, "axes attribute, keepdims default 1")
reduce_case("reducesum_attr_op12_keepdims0", "ReduceSum", 12, [2, 3, 4], [0, 2], False, keepdims=0)
reduce_case("reducesum_input_op13", "ReduceSum", 13, [2, 3, 4], [-1], True, "axes input, negative", keepdims=1)
reduce_case("reducesum_input_op13_keepdims0", "ReduceSum", 13, [2, 3, 4], [0, 1], True, keepdims=0)
reduce_case("reducesum_no_axes_reduce_all", "ReduceSum", 13, [2, 3, 4], None, True,
            "no axes, noop_with_empty_axes=0: reduce all", keepdims=0)
reduce_case("reducesum_empty_axes_noop", "ReduceSum", 13, [2, 3, 4], np.zeros([0], np.int64), True,
            "empty axes tensor and noop_with_empty_axes=1: identity", noop_with_empty_axes=1)
reduce_case("reducemean_attr_op11", "ReduceMean", 11, [2, 3, 4], [2], False)
reduce_case("reducemean_attr_op17_keepdims0", "ReduceMean", 17, [2, 3, 4, 2], [2, 3], False, keepdims=0)
reduce_case("reducemean_attr_all", "ReduceMean", 13, [2, 3, 4], None, False, "no axes attribute: reduce all")
reduce_case("reducemean_input_op18", "ReduceMean", 18, [2, 3, 4], [1], True, "axes input (opset 18)")
reduce_case("reducemean_input_op18_keepdims0", "ReduceMean", 18, [2, 3, 4], [-1, 0], True, keepdims=0)
reduce_case("reducemax_attr_op13", "ReduceMax", 13, [2, 3, 4], [1], False)
reduce_case("reducemax_attr_op11_keepdims0", "ReduceMax", 11, [2, 3, 4], [-1], False, keepdims=0)
reduce_case("reducemax_input_op18", "ReduceMax", 18, [2, 3, 4], [0, 2], True, keepdims=1)
reduce_case("reducemax_input_op18_noop", "ReduceMax", 18, [2, 3], None, True,
            "no axes input and noop_with_empty_axes=1: identity", noop_with_empty_axes=1)

# ---------------------------------------------------------------------------------------------
# Gather / ScatterElements
# ---------------------------------------------------------------------------------------------
c = case("gather_axis0", "Gather", 13, "indices input [2, 2] with negatives")
c.input("x", F, [5, 3])
c.input("idx", I64, [2, 2], value=i64(0, -1, 3, -5).reshape(2, 2))
c.node("Gather", ["x", "idx"], ["y"], axis=0)
c.output("y", F)

c = case("gather_axis1_negative", "Gather", 13, "axis=1, negative indices")
c.input("x", F, [2, 4, 3])
c.input("idx", I64, [3], value=i64(-1, 0, 2))
c.node("Gather", ["x", "idx"], ["y"], axis=1)
c.output("y", F)

c = case("gather_scalar_index", "Gather", 11, "rank-0 index removes the axis: [3,4] -> [4]")
c.input("x", F, [3, 4])
c.node("Gather", ["x", c.init("idx", np.array(-2, dtype=np.int64))], ["y"], axis=0)
c.output("y", F)

c = case("gather_axis_neg1_scalar", "Gather", 13, "axis=-1 with rank-0 index")
c.input("x", F, [2, 3, 4])
c.node("Gather", ["x", c.init("idx", np.array(3, dtype=np.int64))], ["y"], axis=-1)
c.output("y", F)

c = case("gather_int32_indices", "Gather", 13, "int32 indices (allowed by the spec)")
c.input("x", F, [6, 2])
c.input("idx", I32, [4], value=np.array([5, 0, -6, 2], dtype=np.int32))
c.node("Gather", ["x", "idx"], ["y"], axis=0)
c.output("y", F)


def scatter(name, opset, data_shape, indices, upd_shape, axis, reduction, notes=""):
    c = case(name, "ScatterElements", opset, notes)
    c.input("data", F, data_shape)
    c.input("indices", I64, list(np.shape(indices)), value=np.array(indices, dtype=np.int64))
    c.input("updates", F, upd_shape)
    attrs = {"axis": axis}
    if reduction is not None:
        attrs["reduction"] = reduction
    c.node("ScatterElements", ["data", "indices", "updates"], ["y"], **attrs)
    c.output("y", F)


scatter("scatter_none_axis0", 11, [3, 3], [[1, 0, 2], [0, 2, 1]], [2, 3], 0, None, "no reduction, unique targets")
scatter("scatter_none_axis1_negative", 13, [3, 5], [[-1, 0], [1, 3], [4, -3]], [3, 2], 1, None,
        "axis=1, negative indices (opset 13+)")
scatter("scatter_add_duplicates", 16, [4, 3], [[0, 1, 0], [0, 1, 2], [3, 1, 0]], [3, 3], 0, "add",
        "duplicate targets accumulate")
scatter("scatter_add_axis1", 18, [2, 4], [[0, 0, 3], [1, 1, 1]], [2, 3], 1, "add", "axis=1, duplicates")
scatter("scatter_max_duplicates", 18, [4, 2], [[0, 1], [0, 1], [2, 1], [0, 3]], [4, 2], 0, "max",
        "include_self semantics: max with the existing data")
scatter("scatter_max_axis1", 18, [3, 4], [[1, 1, 2], [0, 3, 0], [2, 2, 2]], [3, 3], 1, "max",
        "axis=1, scatter-softmax style")
scatter("scatter_none_op18", 18, [2, 3], [[2, 0]], [1, 2], 1, "none", "explicit reduction='none'")

# ---------------------------------------------------------------------------------------------
# Shape, Constant, ConstantOfShape, Expand
# ---------------------------------------------------------------------------------------------
for name, opset, attrs, notes in (("shape_plain", 13, {}, ""), ("shape_start1", 15, {"start": 1}, "start=1"),
                                  ("shape_start_end_negative", 15, {"start": -3, "end": -1}, "start=-3, end=-1")):
    c = case(name, "Shape", opset, notes)
    c.input("x", F, [2, 3, 4, 5])
    c.node("Shape", ["x"], ["y"], **attrs)
    c.output("y", I64)

c = case("constant_value_tensor", "Constant", 11, "Constant with a `value` tensor, added to x")
c.input("x", F, [2, 3])
c.node("Constant", [], ["k"], value=helper.make_tensor("k", F, [2, 3], c.rand([2, 3]).flatten().tolist()))
c.node("Add", ["x", "k"], ["y"])
c.output("y", F)

c = case("constant_value_float", "Constant", 13, "value_float (rank-0) times x; the constant is also an output")
c.input("x", F, [4])
c.node("Constant", [], ["k"], value_float=2.5)
c.node("Mul", ["x", "k"], ["y"])
c.output("y", F)
c.output("k", F)

c = case("constant_value_floats", "Constant", 12, "value_floats (rank-1)")
c.input("x", F, [2, 3])
c.node("Constant", [], ["k"], value_floats=[0.5, -1.0, 2.0])
c.node("Sub", ["x", "k"], ["y"])
c.output("y", F)

c = case("constant_value_int", "Constant", 13, "value_int (rank-0 int64)")
c.input("x", I64, [3])
c.node("Constant", [], ["k"], value_int=7)
c.node("Add", ["x", "k"], ["y"])
c.output("y", I64)

c = case("constant_value_ints_as_shape", "Constant", 13, "value_ints used as a Reshape target shape")
c.input("x", F, [2, 6])
c.node("Constant", [], ["shape"], value_ints=[3, -1])
c.node("Reshape", ["x", "shape"], ["y"])
c.output("y", F)

c = case("constantofshape_default", "ConstantOfShape", 13, "no value: float zeros, shape from Shape(x)")
c.input("x", F, [2, 3])
c.node("Shape", ["x"], ["s"])
c.node("ConstantOfShape", ["s"], ["z"])
c.node("Add", ["x", "z"], ["y"])
c.output("y", F)
c.output("z", F)

c = case("constantofshape_value_int64", "ConstantOfShape", 13, "value int64 7, shape from an initializer")
c.node("ConstantOfShape", [c.init("shape", i64(2, 3))], ["y"], value=helper.make_tensor("v", I64, [1], [7]))
c.output("y", I64)
c.input("x", I64, [2, 3])  # a graph input so the case has one; it is added to the constant
c.node("Add", ["y", "x"], ["z"])
c.output("z", I64)

c = case("constantofshape_value_float", "ConstantOfShape", 11, "value float -1.5")
c.input("x", F, [3, 2])
c.node("ConstantOfShape", [c.init("shape", i64(3, 2))], ["k"], value=helper.make_tensor("v", F, [1], [-1.5]))
c.node("Mul", ["x", "k"], ["y"])
c.output("y", F)

c = case("expand_broadcast", "Expand", 13, "[3,1] expanded to [2,3,4]")
c.input("x", F, [3, 1])
c.node("Expand", ["x", c.init("shape", i64(2, 3, 4))], ["y"])
c.output("y", F)
c = case("expand_shape_smaller_rank", "Expand", 13, "shape [1, 1] on [2, 3]: output keeps [2, 3] (bidirectional)")
c.input("x", F, [2, 3])
c.node("Expand", ["x", c.init("shape", i64(1, 1))], ["y"])
c.output("y", F)
c = case("expand_ones_to_shape", "Expand", 13, "[1,4] with shape [3,1] -> [3,4]")
c.input("x", F, [1, 4])
c.node("Expand", ["x", c.init("shape", i64(3, 1))], ["y"])
c.output("y", F)

# ---------------------------------------------------------------------------------------------
# Where / Equal / Not
# ---------------------------------------------------------------------------------------------
c = case("where_broadcast", "Where", 16, "cond [2,1,4], x [3,1], y scalar")
c.input("cond", B, [2, 1, 4])
c.input("x", F, [3, 1])
c.input("y", F, [])
c.node("Where", ["cond", "x", "y"], ["out"])
c.output("out", F)

c = case("where_int64", "Where", 13, "int64 branches of the same shape")
c.input("cond", B, [2, 3])
c.input("x", I64, [2, 3])
c.input("y", I64, [3], lo=-5, hi=0)
c.node("Where", ["cond", "x", "y"], ["out"])
c.output("out", I64)

c = case("equal_int64", "Equal", 13, "int64 with broadcasting")
c.input("a", I64, [2, 4], lo=0, hi=3)
c.input("b", I64, [4], lo=0, hi=3)
c.node("Equal", ["a", "b"], ["y"])
c.output("y", B)

c = case("equal_float", "Equal", 11, "float, small integers so some match exactly")
c.input("a", F, [3, 4], value=np.random.default_rng(1).integers(0, 3, [3, 4]).astype(np.float32))
c.input("b", F, [3, 1], value=np.array([[0.0], [1.0], [2.0]], np.float32))
c.node("Equal", ["a", "b"], ["y"])
c.output("y", B)

c = case("not", "Not", 11)
c.input("x", B, [2, 5])
c.node("Not", ["x"], ["y"])
c.output("y", B)

c = case("equal_not_where_mask", "Where", 13, "x != 0 mask as exported from `torch.where(x != 0, ...)`")
c.input("x", F, [2, 6], value=np.array([[0, 1.5, 0, -2, 3, 0], [4, 0, 0, 1, -1, 0]], np.float32))
c.node("Equal", ["x", c.init("zero", np.array(0.0, np.float32))], ["eq"])
c.node("Not", ["eq"], ["nz"])
c.node("Where", ["nz", "x", c.init("fill", np.array(-9.0, np.float32))], ["y"])
c.output("y", F)

# ---------------------------------------------------------------------------------------------
# Cast
# ---------------------------------------------------------------------------------------------
def cast(name, src, dst, shape, value, notes=""):
    c = case(name, "Cast", 13, notes)
    c.input("x", src, shape, value=value)
    c.node("Cast", ["x"], ["y"], to=dst)
    c.output("y", dst)


FR = np.array([-2.7, -1.5, -0.5, 0.0, 0.4, 1.0, 1.9, 3.5], dtype=np.float32)
cast("cast_float_to_int64", F, I64, [8], FR, "truncation toward zero: -2.7 -> -2, 1.9 -> 1")
cast("cast_float_to_int32", F, I32, [2, 4], FR.reshape(2, 4), "truncation toward zero")
cast("cast_float_to_bool", F, B, [8], FR, "nonzero -> true, including -0.5 and 0.4")
cast("cast_int64_to_float", I64, F, [5], i64(-3, 0, 7, 1 << 20, -(1 << 24)))
cast("cast_bool_to_float", B, F, [4], np.array([True, False, False, True]))
cast("cast_bool_to_int64", B, I64, [4], np.array([False, True, True, False]))
cast("cast_int32_to_float", I32, F, [4], np.array([-5, 0, 3, 100000], np.int32))
cast("cast_int64_to_int32", I64, I32, [4], i64(-7, 0, 9, 123456))
cast("cast_int64_to_bool", I64, B, [4], i64(0, 2, -1, 0))

# ---------------------------------------------------------------------------------------------
# Pad
# ---------------------------------------------------------------------------------------------
def pad(name, opset, x_shape, pads, mode=None, value=None, notes="", axes=None):
    c = case(name, "Pad", opset, notes)
    c.input("x", F, x_shape)
    ins = ["x", c.init("pads", i64(*pads))]
    if value is not None:
        ins.append(c.init("value", np.array(value, np.float32)))
    if axes is not None:
        if value is None:
            ins.append("")
        ins.append(c.init("axes", i64(*axes)))
    c.node("Pad", ins, ["y"], **({} if mode is None else {"mode": mode}))
    c.output("y", F)


pad("pad_constant_default_zero", 11, [1, 2, 3, 3], [0, 0, 1, 2, 0, 0, 2, 1], notes="no constant_value: 0")
pad("pad_constant_value", 13, [2, 3], [1, 0, 0, 2], "constant", 1.25, "pads [begin..., end...]")
pad("pad_reflect", 13, [1, 1, 4, 4], [0, 0, 2, 1, 0, 0, 1, 2], "reflect")
pad("pad_edge", 11, [2, 3], [1, 2, 2, 1], "edge")
pad("pad_negative_crop", 13, [3, 5], [-1, 1, 0, -2], "constant", 0.5, "negative pads crop")
pad("pad_axes_input_op18", 18, [2, 3, 4], [1, 2], "constant", -1.0, "opset 18 axes input [-1]: pads only axis 2",
    axes=[-1])

# ---------------------------------------------------------------------------------------------
# Dropout (inference)
# ---------------------------------------------------------------------------------------------
c = case("dropout_op11_ratio_attr", "Dropout", 11,
         "ratio attribute (opset < 12); no mask output: onnxruntime returns an all-false mask at opset 10-11, "
         "the onnx reference all-true, and the old spec does not say")
c.input("x", F, [2, 4])
c.node("Dropout", ["x"], ["y"], ratio=0.3)
c.output("y", F)

c = case("dropout_op13_plain", "Dropout", 13, "no ratio/training_mode inputs: identity")
c.input("x", F, [2, 4])
c.node("Dropout", ["x"], ["y"])
c.output("y", F)

c = case("dropout_op13_ratio_training_false_mask", "Dropout", 13,
         "ratio 0.5 and training_mode=false inputs; identity with an all-true mask")
c.input("x", F, [3, 3])
c.node("Dropout", ["x", c.init("ratio", np.array(0.5, np.float32)), c.init("training_mode", np.array(False))],
       ["y", "mask"])
c.output("y", F)
c.output("mask", B)

c = case("dropout_op12_ratio_only", "Dropout", 12, "ratio input only, no mask output")
c.input("x", F, [4])
c.node("Dropout", ["x", c.init("ratio", np.array(0.1, np.float32))], ["y"])
c.output("y", F)

# ---------------------------------------------------------------------------------------------
# Initializer encodings and graph-level features
# ---------------------------------------------------------------------------------------------
c = case("init_raw_data", "Conv", 13, "every initializer in raw_data (what exporters write)")
c.input("x", F, [1, 2, 5, 5])
c.node("Conv", ["x", c.init("w", c.rand([3, 2, 3, 3])), c.init("b", c.rand([3]))], ["h"], kernel_shape=[3, 3])
c.node("Reshape", ["h", c.init("shape", i64(1, -1))], ["y"])
c.output("y", F)

c = case("init_typed_fields", "Gather", 13,
         "initializers in float_data (Conv weight and Add term), int64_data (Reshape shape), int32_data (Gather indices)")
c.input("x", F, [1, 2, 4, 4])
c.node("Conv", ["x", c.init("w", c.rand([2, 2, 1, 1]), typed=True)], ["h"], kernel_shape=[1, 1])
c.node("Reshape", ["h", c.init("shape", i64(2, 16), typed=True)], ["r"])
c.node("Gather", ["r", c.init("idx", np.array([15, 0, 7], np.int32), typed=True)], ["g"], axis=1)
c.node("Add", ["g", c.init("k", c.rand([3]), typed=True)], ["y"])
c.output("y", F)

c = case("init_float16_raw_cast", "Cast", 13, "FLOAT16 initializer in raw_data, Cast to FLOAT, added to x")
c.input("x", F, [2, 3])
c.node("Cast", [c.init("h", np.array([[0.5, -1.25, 3.0], [65504.0, -0.0009765625, 1e-7]], np.float16))], ["hf"], to=F)
c.node("Add", ["x", "hf"], ["y"])
c.output("y", F)

c = case("init_float16_typed_cast", "Cast", 13,
         "FLOAT16 initializer in int32_data (one uint16 bit pattern per element), Cast to FLOAT")
c.input("x", F, [4])
c.node("Cast", [c.init("h", np.array([1.0, -2.5, 0.333, 1024.0], np.float16), typed=True)], ["hf"], to=F)
c.node("Mul", ["x", "hf"], ["y"])
c.output("y", F)

c = case("init_external_data", "Gemm", 13,
         "initializers > 16 bytes stored in model.onnx.data beside model.onnx (location, offset, length)")
c.external = True
c.input("x", F, [2, 8])
c.node("Gemm", ["x", c.init("w", c.rand([4, 8])), c.init("b", c.rand([4]))], ["h"], transB=1)
c.node("Relu", ["h"], ["y"])
c.output("y", F)

c = case("dim_param_named_batch", "Conv", 13, "input batch is the named dim N; bind N=2")
c.input("x", F, [2, 3, 6, 6], decl_shape=["N", 3, 6, 6])
c.node("Conv", ["x", c.init("w", c.rand([4, 3, 3, 3])), c.init("b", c.rand([4]))], ["h"], kernel_shape=[3, 3],
       pads=[1, 1, 1, 1])
c.node("Relu", ["h"], ["r"])
c.node("GlobalAveragePool", ["r"], ["p"])
c.node("Flatten", ["p"], ["y"])
c.output("y", F, ["N", 4])
c.dims = {"N": 2}

c = case("dim_unknown", "MatMul", 13,
         "input dim 0 has neither dim_value nor dim_param; bind it as 'x[0]' = 3 (input name, axis)")
c.input("x", F, [3, 5], decl_shape=[None, 5])
c.node("MatMul", ["x", c.init("w", c.rand([5, 2]))], ["h"])
c.node("Add", ["h", c.init("b", c.rand([2]))], ["y"])
c.output("y", F, [None, 2])
c.dims = {"x[0]": 3}

c = case("shape_subgraph_fold", "Reshape", 13,
         "Shape->Gather->Unsqueeze->Concat->Reshape from torch's x.view(x.size(0), -1); folds to a constant shape")
c.input("x", F, [2, 3, 4])
c.node("Shape", ["x"], ["s"])
c.node("Constant", [], ["i0"], value=helper.make_tensor("i0", I64, [], [0]))
c.node("Gather", ["s", "i0"], ["n"], axis=0)
c.node("Constant", [], ["ax"], value=helper.make_tensor("ax", I64, [1], [0]))
c.node("Unsqueeze", ["n", "ax"], ["n1"])
c.node("Constant", [], ["m1"], value=helper.make_tensor("m1", I64, [1], [-1]))
c.node("Concat", ["n1", "m1"], ["shape"], axis=0)
c.node("Reshape", ["x", "shape"], ["y"])
c.output("y", F)

c = case("graph_output_is_input_passthrough", "Identity", 13, "one output is produced by Identity of a graph input")
c.input("x", F, [2, 2])
c.node("Identity", ["x"], ["y"])
c.node("Relu", ["x"], ["z"])
c.output("y", F)
c.output("z", F)


def main() -> None:
    root = os.path.join(HERE, "cases")
    names = [c.name for c in CASES]
    assert len(names) == len(set(names)), "duplicate case names"
    if os.path.isdir(root):
        for d in os.listdir(root):
            if d not in names:
                shutil.rmtree(os.path.join(root, d))
    entries = [c.build(root, "cases") for c in CASES]
    write_manifest(os.path.join(HERE, "manifest.json"), entries)
    print(f"{len(entries)} cases written to {root}")


if __name__ == "__main__":
    main()
