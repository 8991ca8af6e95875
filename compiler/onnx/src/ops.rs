//! ONNX node → [`gapc_ir::Op`] plus inputs, in the one normalised form per op
//! that `gapc_ir::op` documents: attributes that older opsets carried (axes)
//! become constant inputs, `Constant` becomes a constant value.

use crate::attrs::Attrs;
use crate::error::{ImportError, NodeRef};
use crate::external::ExternalData;
use crate::tensor::{dtype_from_onnx, tensor_from_proto};
use gapc_ir::{
    Activation, AutoPad, BinaryOp, ConvAttrs, GemmAttrs, Layout, Op, PadMode, PoolAttrs,
    ReduceAttrs, ReduceOp, ScatterReduction, Tensor, UnaryOp, ValueId,
};

/// ONNX op types gapc imports (default domain), sorted, for messages.
pub const SUPPORTED_OPS: &[&str] = &[
    "Add",
    "AveragePool",
    "BatchNormalization",
    "Cast",
    "Clip",
    "Concat",
    "Constant",
    "ConstantOfShape",
    "Conv",
    "Div",
    "Dropout",
    "Equal",
    "Exp",
    "Expand",
    "Flatten",
    "Gather",
    "Gemm",
    "GlobalAveragePool",
    "HardSigmoid",
    "HardSwish",
    "Identity",
    "InstanceNormalization",
    "LayerNormalization",
    "LeakyRelu",
    "MatMul",
    "MaxPool",
    "Mul",
    "Not",
    "Pad",
    "Pow",
    "ReduceMax",
    "ReduceMean",
    "ReduceSum",
    "Relu",
    "Reshape",
    "ScatterElements",
    "Shape",
    "Sigmoid",
    "Slice",
    "Softmax",
    "Sqrt",
    "Squeeze",
    "Sub",
    "Tanh",
    "Transpose",
    "Unsqueeze",
    "Where",
];

/// Attributes each op understands (including ones it reads and deliberately
/// ignores); anything else on a node becomes a notice.
pub(crate) fn known_attrs(op_type: &str) -> &'static [&'static str] {
    match op_type {
        "PatchCorr" => &["radius"],
        "BundleAdjust" => &["t0", "iterations", "lmbda", "ep"],
        "Conv" => &[
            "kernel_shape",
            "strides",
            "pads",
            "dilations",
            "auto_pad",
            "group",
        ],
        "MaxPool" => &[
            "kernel_shape",
            "strides",
            "pads",
            "dilations",
            "auto_pad",
            "ceil_mode",
            "storage_order",
        ],
        "AveragePool" => &[
            "kernel_shape",
            "strides",
            "pads",
            "dilations",
            "auto_pad",
            "ceil_mode",
            "count_include_pad",
        ],
        "Gemm" => &["alpha", "beta", "transA", "transB"],
        "LeakyRelu" => &["alpha"],
        "HardSigmoid" => &["alpha", "beta"],
        "BatchNormalization" => &["epsilon", "momentum", "training_mode"],
        "InstanceNormalization" => &["epsilon"],
        "LayerNormalization" => &["axis", "epsilon", "stash_type"],
        "Softmax" | "Flatten" | "Concat" | "Gather" => &["axis"],
        "Reshape" => &["allowzero"],
        "Transpose" => &["perm"],
        "Squeeze" | "Unsqueeze" => &["axes"],
        "ScatterElements" => &["axis", "reduction"],
        "Shape" => &["start", "end"],
        "Constant" => &[
            "value",
            "value_float",
            "value_floats",
            "value_int",
            "value_ints",
            "value_string",
            "value_strings",
            "sparse_value",
        ],
        "ConstantOfShape" => &["value"],
        "ReduceSum" | "ReduceMean" | "ReduceMax" => &["axes", "keepdims", "noop_with_empty_axes"],
        "Cast" => &["to", "saturate"],
        "Pad" => &["mode"],
        "Dropout" => &["ratio", "seed"],
        _ => &[],
    }
}

/// What a node turns into.
pub(crate) enum Mapped {
    Node {
        op: Op,
        inputs: Vec<Option<ValueId>>,
    },
    /// `Constant`: the output becomes this constant value.
    Constant(Tensor),
}

/// What the mapper needs from the graph being built.
pub(crate) trait Builder {
    fn constant(&self, v: ValueId) -> Option<&Tensor>;
    /// Adds a constant for an attribute turned into an input.
    fn add_const(&mut self, base: &str, t: Tensor) -> ValueId;
}

pub(crate) struct NodeCtx<'a> {
    pub node: &'a NodeRef,
    pub attrs: Attrs<'a>,
    /// Resolved inputs in file order; `None` for empty names.
    pub inputs: Vec<Option<ValueId>>,
    /// Name of the first output, to name added constants after.
    pub out_name: &'a str,
    pub opset: i64,
    pub external: &'a dyn ExternalData,
}

impl NodeCtx<'_> {
    fn req(&self, i: usize, what: &'static str) -> Result<ValueId, ImportError> {
        self.inputs
            .get(i)
            .copied()
            .flatten()
            .ok_or_else(|| ImportError::MissingInput {
                node: self.node.clone(),
                index: i,
                what,
            })
    }

    /// Inputs beyond what the op reads (trailing empty names aside) are an
    /// error rather than silently dropped.
    fn check_max(&self, max: usize) -> Result<(), ImportError> {
        let got = self
            .inputs
            .iter()
            .rposition(Option::is_some)
            .map_or(0, |i| i + 1);
        if got > max {
            return Err(ImportError::TooManyInputs {
                node: self.node.clone(),
                got,
                max,
            });
        }
        Ok(())
    }

    fn opt(&self, i: usize) -> Option<ValueId> {
        self.inputs.get(i).copied().flatten()
    }

    /// The first `n` inputs, the required ones checked.
    fn take(
        &self,
        n: usize,
        names: &[&'static str],
        required: usize,
    ) -> Result<Vec<Option<ValueId>>, ImportError> {
        self.check_max(n)?;
        let mut v = Vec::with_capacity(n);
        for i in 0..n {
            if i < required {
                v.push(Some(self.req(i, names.get(i).copied().unwrap_or("input"))?));
            } else {
                v.push(self.opt(i));
            }
        }
        Ok(v)
    }

    fn invalid_node(&self, reason: impl Into<String>) -> ImportError {
        ImportError::InvalidNode {
            node: self.node.clone(),
            reason: reason.into(),
        }
    }

    fn auto_pad(&self) -> Result<AutoPad, ImportError> {
        match self.attrs.string("auto_pad")?.as_deref() {
            None | Some("NOTSET") => Ok(AutoPad::NotSet),
            Some("SAME_UPPER") => Ok(AutoPad::SameUpper),
            Some("SAME_LOWER") => Ok(AutoPad::SameLower),
            Some("VALID") => Ok(AutoPad::Valid),
            Some(other) => Err(self.attrs.invalid(
                "auto_pad",
                format!("is '{other}'; expected NOTSET, SAME_UPPER, SAME_LOWER or VALID"),
            )),
        }
    }

    fn pool(&self, avg: bool) -> Result<PoolAttrs, ImportError> {
        let kernel =
            self.attrs
                .pair("kernel_shape", None, 1)?
                .ok_or(ImportError::MissingAttribute {
                    node: self.node.clone(),
                    attr: "kernel_shape",
                })?;
        Ok(PoolAttrs {
            kernel,
            strides: self
                .attrs
                .pair("strides", Some([1, 1]), 1)?
                .unwrap_or([1, 1]),
            pads: self.attrs.pads4("pads")?,
            dilations: self
                .attrs
                .pair("dilations", Some([1, 1]), 1)?
                .unwrap_or([1, 1]),
            auto_pad: self.auto_pad()?,
            ceil_mode: self.attrs.flag("ceil_mode", false)?,
            count_include_pad: avg && self.attrs.flag("count_include_pad", false)?,
            layout: Layout::Nchw,
        })
    }

    /// The opset-13+ axes input: from the `axes` attribute in older opsets
    /// (an added constant), from input #1 otherwise.
    fn axes_input(
        &self,
        b: &mut dyn Builder,
        attr_until: i64,
        required: bool,
    ) -> Result<Option<ValueId>, ImportError> {
        self.check_max(if self.opset < attr_until { 1 } else { 2 })?;
        if self.opset < attr_until {
            match self.attrs.ints("axes")? {
                Some(axes) => Ok(Some(b.add_const(
                    &format!("{}.axes", self.out_name),
                    Tensor::vec_i64(axes.to_vec()),
                ))),
                None if required => Err(ImportError::MissingAttribute {
                    node: self.node.clone(),
                    attr: "axes",
                }),
                None => Ok(None),
            }
        } else {
            if self.attrs.has("axes") {
                return Err(self.attrs.invalid(
                    "axes",
                    format!(
                        "is an attribute, but from opset {attr_until} on axes are input #1 (model opset {})",
                        self.opset
                    ),
                ));
            }
            if required {
                self.req(1, "axes").map(Some)
            } else {
                Ok(self.opt(1))
            }
        }
    }
}

fn epsilon(c: &NodeCtx) -> Result<f32, ImportError> {
    c.attrs.float_or("epsilon", 1e-5)
}

fn scalar_or_vec(
    dims: Vec<usize>,
    t: Result<Tensor, gapc_ir::TensorError>,
    c: &NodeCtx,
) -> Result<Tensor, ImportError> {
    t.map_err(|e| c.invalid_node(format!("constant {dims:?}: {e}")))
}

/// Maps one node of the `ai.gapc` domain (docs/custom-ops.md). `Ok(None)`:
/// the op type is not one of ours.
pub(crate) fn map_gapc_node(op_type: &str, c: &NodeCtx) -> Result<Option<Mapped>, ImportError> {
    let a = &c.attrs;
    let count = |name: &'static str, default: i64, min: i64| -> Result<usize, ImportError> {
        let v = a.int_or(name, default)?;
        if v < min || v > 1 << 20 {
            return Err(a.invalid(name, format!("must be in {min}..=2^20, is {v}")));
        }
        Ok(v as usize)
    };
    let positive = |name: &'static str, default: f32| -> Result<f32, ImportError> {
        let v = a.float_or(name, default)?;
        if !(v.is_finite() && v >= 0.0) {
            return Err(a.invalid(name, format!("must be a finite number ≥ 0, is {v}")));
        }
        Ok(v)
    };
    let (op, inputs) = match op_type {
        "PatchCorr" => (
            Op::PatchCorr {
                radius: count("radius", 3, 0)?,
            },
            c.take(5, &["gmap", "fmap", "coords", "kk", "jj"], 5)?,
        ),
        "BundleAdjust" => (
            Op::BundleAdjust {
                t0: count("t0", 1, 0)?,
                iterations: count("iterations", 2, 0)?,
                lmbda: positive("lmbda", 1e-4)?,
                ep: positive("ep", 1e-4)?,
            },
            c.take(
                8,
                &[
                    "poses",
                    "patches",
                    "intrinsics",
                    "target",
                    "weight",
                    "ii",
                    "jj",
                    "kk",
                ],
                8,
            )?,
        ),
        _ => return Ok(None),
    };
    Ok(Some(Mapped::Node { op, inputs }))
}

/// Maps one default-domain node. `Ok(None)`: the op type is not supported.
pub(crate) fn map_node(
    op_type: &str,
    c: &NodeCtx,
    b: &mut dyn Builder,
) -> Result<Option<Mapped>, ImportError> {
    let a = &c.attrs;
    let node = |op: Op, inputs: Vec<Option<ValueId>>| Ok(Some(Mapped::Node { op, inputs }));
    let binary = |op: BinaryOp| -> Result<Option<Mapped>, ImportError> {
        node(Op::Binary(op), c.take(2, &["A", "B"], 2)?)
    };
    let unary = |op: UnaryOp| -> Result<Option<Mapped>, ImportError> {
        node(Op::Unary(op), c.take(1, &["X"], 1)?)
    };
    match op_type {
        "Conv" => {
            let inputs = c.take(3, &["X", "W", "B"], 2)?;
            let w = c.req(1, "W")?;
            let attr_kernel = a.pair("kernel_shape", None, 1)?;
            let weight_kernel = match b.constant(w).map(|t| t.dims().to_vec()) {
                Some(d) => match d.as_slice() {
                    [_, _, kh, kw] if *kh >= 1 && *kw >= 1 => Some([*kh, *kw]),
                    _ => {
                        return Err(c.invalid_node(format!(
                            "weight has shape {d:?} (rank {}); gapc supports only 2-D Conv (rank-4 weight)",
                            d.len()
                        )))
                    }
                },
                None => None,
            };
            let kernel = match (attr_kernel, weight_kernel) {
                (Some(k), Some(wk)) if k != wk => {
                    return Err(a.invalid(
                        "kernel_shape",
                        format!("is {k:?} but the weight's kernel is {wk:?}"),
                    ))
                }
                (Some(k), _) | (None, Some(k)) => k,
                (None, None) => return Err(c.invalid_node(
                    "kernel_shape is not given and the weight is not a constant to read it from",
                )),
            };
            let group = a.int_or("group", 1)?;
            if !(1..=i32::MAX as i64).contains(&group) {
                return Err(a.invalid("group", format!("must be ≥ 1, is {group}")));
            }
            let attrs = ConvAttrs {
                kernel,
                strides: a.pair("strides", Some([1, 1]), 1)?.unwrap_or([1, 1]),
                pads: a.pads4("pads")?,
                dilations: a.pair("dilations", Some([1, 1]), 1)?.unwrap_or([1, 1]),
                auto_pad: c.auto_pad()?,
                group: group as usize,
                layout: Layout::Nchw,
                activation: Activation::None,
            };
            node(Op::Conv(attrs), inputs)
        }
        "Gemm" => node(
            Op::Gemm(GemmAttrs {
                alpha: a.float_or("alpha", 1.0)?,
                beta: a.float_or("beta", 1.0)?,
                trans_a: a.flag("transA", false)?,
                trans_b: a.flag("transB", false)?,
            }),
            c.take(3, &["A", "B", "C"], 2)?,
        ),
        "MatMul" => node(Op::MatMul, c.take(2, &["A", "B"], 2)?),
        "Add" => binary(BinaryOp::Add),
        "Sub" => binary(BinaryOp::Sub),
        "Mul" => binary(BinaryOp::Mul),
        "Div" => binary(BinaryOp::Div),
        "Pow" => binary(BinaryOp::Pow),
        "Equal" => binary(BinaryOp::Equal),
        "Relu" => unary(UnaryOp::Relu),
        "Sigmoid" => unary(UnaryOp::Sigmoid),
        "Tanh" => unary(UnaryOp::Tanh),
        "Exp" => unary(UnaryOp::Exp),
        "Sqrt" => unary(UnaryOp::Sqrt),
        "Not" => unary(UnaryOp::Not),
        "LeakyRelu" => node(
            Op::LeakyRelu {
                alpha: a.float_or("alpha", 0.01)?,
            },
            c.take(1, &["X"], 1)?,
        ),
        "HardSigmoid" => node(
            Op::HardSigmoid {
                alpha: a.float_or("alpha", 0.2)?,
                beta: a.float_or("beta", 0.5)?,
            },
            c.take(1, &["X"], 1)?,
        ),
        "HardSwish" => node(Op::HardSwish, c.take(1, &["X"], 1)?),
        "Clip" => node(Op::Clip, c.take(3, &["input", "min", "max"], 1)?),
        "MaxPool" => node(Op::MaxPool(c.pool(false)?), c.take(1, &["X"], 1)?),
        "AveragePool" => node(Op::AveragePool(c.pool(true)?), c.take(1, &["X"], 1)?),
        "GlobalAveragePool" => node(
            Op::GlobalAveragePool {
                layout: Layout::Nchw,
            },
            c.take(1, &["X"], 1)?,
        ),
        "BatchNormalization" => {
            if a.flag("training_mode", false)? {
                return Err(a.invalid(
                    "training_mode",
                    "is 1; gapc imports inference-mode BatchNormalization only",
                ));
            }
            node(
                Op::BatchNorm {
                    epsilon: epsilon(c)?,
                    layout: Layout::Nchw,
                },
                c.take(5, &["X", "scale", "B", "input_mean", "input_var"], 5)?,
            )
        }
        "InstanceNormalization" => node(
            Op::InstanceNorm {
                epsilon: epsilon(c)?,
                layout: Layout::Nchw,
            },
            c.take(3, &["input", "scale", "B"], 3)?,
        ),
        "LayerNormalization" => node(
            Op::LayerNorm {
                axis: a.int_or("axis", -1)?,
                epsilon: epsilon(c)?,
            },
            c.take(3, &["X", "Scale", "B"], 2)?,
        ),
        "Softmax" => {
            let legacy = c.opset < 13;
            node(
                Op::Softmax {
                    axis: a.int_or("axis", if legacy { 1 } else { -1 })?,
                    legacy_2d: legacy,
                },
                c.take(1, &["input"], 1)?,
            )
        }
        "Reshape" => {
            let inputs = c.take(2, &["data", "shape"], 2)?;
            if let Some(shape) = b.constant(c.req(1, "shape")?) {
                let dims = shape.data().to_i64_vec().ok_or_else(|| {
                    c.invalid_node(format!(
                        "shape input is {}, not an integer tensor",
                        shape.dtype()
                    ))
                })?;
                if dims.iter().filter(|&&d| d == -1).count() > 1 {
                    return Err(c.invalid_node(format!(
                        "shape {dims:?} has more than one -1 (only one extent can be inferred)"
                    )));
                }
                if let Some(d) = dims.iter().find(|&&d| d < -1) {
                    return Err(
                        c.invalid_node(format!("shape {dims:?} has the invalid extent {d}"))
                    );
                }
            }
            node(
                Op::Reshape {
                    allowzero: a.flag("allowzero", false)?,
                },
                inputs,
            )
        }
        "Flatten" => node(
            Op::Flatten {
                axis: a.int_or("axis", 1)?,
            },
            c.take(1, &["input"], 1)?,
        ),
        "Transpose" => {
            let perm = match a.ints("perm")? {
                None => None,
                Some(p) => {
                    let mut seen = vec![false; p.len()];
                    let mut out = Vec::with_capacity(p.len());
                    for &x in p {
                        let slot = usize::try_from(x)
                            .ok()
                            .and_then(|i| seen.get_mut(i).map(|s| (i, s)));
                        match slot {
                            Some((i, s)) if !*s => {
                                *s = true;
                                out.push(i);
                            }
                            _ => {
                                return Err(a.invalid(
                                    "perm",
                                    format!("{p:?} is not a permutation of 0..{}", p.len()),
                                ))
                            }
                        }
                    }
                    Some(out)
                }
            };
            node(Op::Transpose { perm }, c.take(1, &["data"], 1)?)
        }
        "Concat" => {
            let axis = a.int("axis")?.ok_or(ImportError::MissingAttribute {
                node: c.node.clone(),
                attr: "axis",
            })?;
            if c.inputs.is_empty() {
                return Err(ImportError::MissingInput {
                    node: c.node.clone(),
                    index: 0,
                    what: "inputs",
                });
            }
            let mut inputs = Vec::with_capacity(c.inputs.len());
            for i in 0..c.inputs.len() {
                inputs.push(Some(c.req(i, "inputs")?));
            }
            node(Op::Concat { axis }, inputs)
        }
        "Slice" => node(
            Op::Slice,
            c.take(5, &["data", "starts", "ends", "axes", "steps"], 3)?,
        ),
        "Squeeze" => {
            let data = c.req(0, "data")?;
            let axes = c.axes_input(b, 13, false)?;
            node(Op::Squeeze, vec![Some(data), axes])
        }
        "Unsqueeze" => {
            let data = c.req(0, "data")?;
            let axes = c.axes_input(b, 13, true)?;
            node(Op::Unsqueeze, vec![Some(data), axes])
        }
        "Gather" => node(
            Op::Gather {
                axis: a.int_or("axis", 0)?,
            },
            c.take(2, &["data", "indices"], 2)?,
        ),
        "ScatterElements" => {
            let reduction = match a.string("reduction")?.as_deref() {
                None | Some("none") => ScatterReduction::None,
                Some(r @ ("add" | "mul" | "max" | "min")) => {
                    let since = if matches!(r, "add" | "mul") { 16 } else { 18 };
                    if c.opset < since {
                        return Err(a.invalid(
                            "reduction",
                            format!("'{r}' needs opset {since}, the model has opset {}", c.opset),
                        ));
                    }
                    match r {
                        "add" => ScatterReduction::Add,
                        "mul" => ScatterReduction::Mul,
                        "max" => ScatterReduction::Max,
                        _ => ScatterReduction::Min,
                    }
                }
                Some(other) => {
                    return Err(a.invalid(
                        "reduction",
                        format!("is '{other}'; expected none, add, mul, max or min"),
                    ))
                }
            };
            node(
                Op::ScatterElements {
                    axis: a.int_or("axis", 0)?,
                    reduction,
                },
                c.take(3, &["data", "indices", "updates"], 3)?,
            )
        }
        "Shape" => {
            let (start, end) = if c.opset >= 15 {
                (a.int_or("start", 0)?, a.int("end")?)
            } else {
                (0, None)
            };
            node(Op::Shape { start, end }, c.take(1, &["data"], 1)?)
        }
        "Constant" => {
            c.check_max(0)?;
            constant(c).map(|t| Some(Mapped::Constant(t)))
        }
        "ConstantOfShape" => {
            let value = match a.tensor("value")? {
                None => Tensor::from_f32(vec![1], vec![0.0])
                    .map_err(|e| c.invalid_node(e.to_string()))?,
                Some(t) => {
                    let t = tensor_from_proto(t, c.external).map_err(|e| a.invalid("value", e))?;
                    if t.len() != 1 {
                        return Err(a.invalid(
                            "value",
                            format!("must hold one element, holds {}", t.len()),
                        ));
                    }
                    t
                }
            };
            node(Op::ConstantOfShape { value }, c.take(1, &["input"], 1)?)
        }
        "Expand" => node(Op::Expand, c.take(2, &["input", "shape"], 2)?),
        "Where" => node(Op::Where, c.take(3, &["condition", "X", "Y"], 3)?),
        "ReduceSum" | "ReduceMean" | "ReduceMax" => {
            let (op, attr_until) = match op_type {
                "ReduceSum" => (ReduceOp::Sum, 13),
                "ReduceMean" => (ReduceOp::Mean, 18),
                _ => (ReduceOp::Max, 18),
            };
            let data = c.req(0, "data")?;
            let axes = c.axes_input(b, attr_until, false)?;
            node(
                Op::Reduce(ReduceAttrs {
                    op,
                    keepdims: a.flag("keepdims", true)?,
                    noop_with_empty_axes: a.flag("noop_with_empty_axes", false)?,
                }),
                vec![Some(data), axes],
            )
        }
        "Cast" => {
            let to = a.int("to")?.ok_or(ImportError::MissingAttribute {
                node: c.node.clone(),
                attr: "to",
            })?;
            let code = i32::try_from(to)
                .map_err(|_| a.invalid("to", format!("{to} is not a type code")))?;
            let to = dtype_from_onnx(code).map_err(|e| {
                a.invalid(
                    "to",
                    format!("names a target type gapc cannot cast to: {e}"),
                )
            })?;
            node(Op::Cast { to }, c.take(1, &["input"], 1)?)
        }
        "Pad" => {
            let mode = match a.string("mode")?.as_deref() {
                None | Some("constant") => PadMode::Constant,
                Some("reflect") => PadMode::Reflect,
                Some("edge") => PadMode::Edge,
                Some("wrap") => {
                    return Err(a.invalid(
                        "mode",
                        "'wrap' is not supported by gapc (use constant, reflect or edge)",
                    ))
                }
                Some(other) => {
                    return Err(a.invalid(
                        "mode",
                        format!("is '{other}'; expected constant, reflect or edge"),
                    ))
                }
            };
            node(
                Op::Pad { mode },
                c.take(4, &["data", "pads", "constant_value", "axes"], 2)?,
            )
        }
        "Identity" => node(Op::Identity, c.take(1, &["input"], 1)?),
        "Dropout" => node(
            Op::Dropout,
            c.take(3, &["data", "ratio", "training_mode"], 1)?,
        ),
        _ => Ok(None),
    }
}

fn constant(c: &NodeCtx) -> Result<Tensor, ImportError> {
    let a = &c.attrs;
    for unsupported in ["sparse_value", "value_string", "value_strings"] {
        if a.has(unsupported) {
            return Err(a.invalid(
                unsupported,
                "is not supported by gapc (only dense numeric constants)",
            ));
        }
    }
    let mut found = Vec::new();
    if let Some(t) = a.tensor("value")? {
        found.push(tensor_from_proto(t, c.external).map_err(|e| a.invalid("value", e))?);
    }
    if let Some(f) = a.float("value_float")? {
        found.push(Tensor::scalar_f32(f));
    }
    if let Some(v) = a.floats("value_floats")? {
        found.push(scalar_or_vec(
            vec![v.len()],
            Tensor::from_f32(vec![v.len()], v.to_vec()),
            c,
        )?);
    }
    if let Some(i) = a.int("value_int")? {
        found.push(scalar_or_vec(vec![], Tensor::from_i64(vec![], vec![i]), c)?);
    }
    if let Some(v) = a.ints("value_ints")? {
        found.push(Tensor::vec_i64(v.to_vec()));
    }
    match found.len() {
        1 => found
            .pop()
            .ok_or_else(|| c.invalid_node("constant without a value")),
        0 => Err(c.invalid_node("has none of the attributes value, value_float(s), value_int(s)")),
        n => Err(c.invalid_node(format!("has {n} value attributes; exactly one is allowed"))),
    }
}
