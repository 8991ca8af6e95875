//! ModelProto → [`gapc_ir::Graph`]: opset and domain checks, initializers,
//! graph inputs/outputs, then every node in file order, then a topological
//! sort (which finds cycles) and the IR verifier.

use crate::attrs::Attrs;
use crate::error::{ImportError, NodeRef};
use crate::external::ExternalData;
use crate::ops::{known_attrs, map_gapc_node, map_node, Builder, Mapped, NodeCtx};
use crate::proto::{
    tensor_shape_proto::dimension, type_proto, ModelProto, TypeProto, ValueInfoProto,
};
use crate::tensor::{dtype_from_onnx, tensor_from_proto, MAX_DIM, MAX_ELEMENTS, MAX_RANK};
use gapc_ir::{DType, Dim, Graph, NodeId, Op, Shape, Tensor, TensorType, ValueId};
use prost::Message;
use std::collections::{BTreeMap, BTreeSet};

/// Default-domain opsets gapc imports.
pub const MIN_OPSET: i64 = 11;
pub const MAX_OPSET: i64 = 18;

/// The custom domain of gapc's own ops (PatchCorr, BundleAdjust).
pub const GAPC_DOMAIN: &str = "ai.gapc";

/// An imported model.
#[derive(Debug, Clone)]
pub struct Imported {
    pub graph: Graph,
    /// Things the user may want to know that did not stop the import
    /// (ignored attributes, ignored training info, ...), in file order.
    pub notices: Vec<String>,
}

fn is_default_domain(d: &str) -> bool {
    d.is_empty() || d == "ai.onnx"
}

/// Decodes an ONNX model and imports its graph. Never panics; external
/// tensors are read through `external`.
pub fn import(bytes: &[u8], external: &dyn ExternalData) -> Result<Imported, ImportError> {
    if bytes.is_empty() {
        return Err(ImportError::Decode("the file is empty".into()));
    }
    let model = ModelProto::decode(bytes).map_err(|e| ImportError::Decode(e.to_string()))?;
    import_model(&model, external)
}

/// Imports an already decoded model.
pub fn import_model(
    model: &ModelProto,
    external: &dyn ExternalData,
) -> Result<Imported, ImportError> {
    let mut opsets: BTreeMap<&str, i64> = BTreeMap::new();
    for o in &model.opset_import {
        let d = if is_default_domain(&o.domain) {
            ""
        } else {
            o.domain.as_str()
        };
        let e = opsets.entry(d).or_insert(o.version);
        *e = (*e).max(o.version);
    }
    let opset = *opsets.get("").ok_or(ImportError::NoDefaultOpset {
        min: MIN_OPSET,
        max: MAX_OPSET,
    })?;
    if !(MIN_OPSET..=MAX_OPSET).contains(&opset) {
        return Err(ImportError::UnsupportedOpset {
            opset,
            min: MIN_OPSET,
            max: MAX_OPSET,
        });
    }
    let g = model.graph.as_ref().ok_or(ImportError::NoGraph)?;

    let mut b = GraphBuilder {
        graph: Graph::new(g.name.clone()),
        names: BTreeMap::new(),
        defined_by: BTreeMap::new(),
        notices: Vec::new(),
    };
    b.graph.opset = opset;
    b.graph.metadata = model
        .metadata_props
        .iter()
        .map(|e| (e.key.clone(), e.value.clone()))
        .collect();
    if !model.training_info.is_empty() {
        b.notices
            .push("the model's training_info is ignored (gapc compiles inference only)".into());
    }
    if !model.functions.is_empty() {
        b.notices.push(format!(
            "the model defines {} local function(s); gapc ignores them (nodes calling them fail as unsupported ops)",
            model.functions.len()
        ));
    }

    if let Some(s) = g.sparse_initializer.first() {
        let name = s
            .values
            .as_ref()
            .map(|v| v.name.clone())
            .unwrap_or_default();
        return Err(ImportError::SparseInitializer { name });
    }

    // Initializers first: graph inputs that share a name are constants.
    for t in &g.initializer {
        let tensor = tensor_from_proto(t, external).map_err(|reason| ImportError::Initializer {
            name: t.name.clone(),
            reason,
        })?;
        if t.name.is_empty() {
            return Err(ImportError::Initializer {
                name: String::new(),
                reason: "has no name".into(),
            });
        }
        let v = b.graph.add_const(t.name.clone(), tensor);
        b.define(&t.name, v, "initializer".into())?;
    }

    for vi in &g.input {
        let is_const = b
            .names
            .get(&vi.name)
            .is_some_and(|&v| b.graph.const_data(v).is_some());
        if is_const {
            continue; // an initializer also listed as input (older exporters)
        }
        if vi.name.is_empty() {
            return Err(ImportError::ValueInfo {
                what: "graph input",
                name: String::new(),
                reason: "has no name".into(),
            });
        }
        let ty = match &vi.r#type {
            Some(t) => tensor_type(t).map_err(|reason| ImportError::ValueInfo {
                what: "graph input",
                name: vi.name.clone(),
                reason,
            })?,
            None => {
                return Err(ImportError::ValueInfo {
                    what: "graph input",
                    name: vi.name.clone(),
                    reason: "has no type".into(),
                })
            }
        };
        let v = b.graph.add_input(vi.name.clone(), ty);
        b.define(&vi.name, v, "graph input".into())?;
    }

    // Declared types of intermediate values and outputs.
    let mut declared: BTreeMap<&str, TensorType> = BTreeMap::new();
    for (what, list) in [("value_info", &g.value_info), ("graph output", &g.output)] {
        for vi in list.iter() {
            if let Some(ty) = declared_type(what, vi)? {
                declared.insert(vi.name.as_str(), ty);
            }
        }
    }

    // Every node output exists before any node is mapped, so inputs may name
    // outputs of later nodes (the sort below fixes the order) and a name that
    // nothing defines is known to dangle.
    let refs: Vec<NodeRef> = g
        .node
        .iter()
        .enumerate()
        .map(|(index, n)| NodeRef {
            index,
            name: n.name.clone(),
            op_type: n.op_type.clone(),
        })
        .collect();
    let mut outputs_of: Vec<Vec<Option<ValueId>>> = Vec::with_capacity(g.node.len());
    let mut typed: BTreeSet<ValueId> = BTreeSet::new();
    for (n, r) in g.node.iter().zip(&refs) {
        let mut outs = Vec::with_capacity(n.output.len());
        for name in &n.output {
            if name.is_empty() {
                outs.push(None);
                continue;
            }
            let ty = match declared.get(name.as_str()) {
                Some(t) => t.clone(),
                None => TensorType::new(DType::F32, Shape::unknown()),
            };
            let v = b.graph.add_value(name.clone(), ty);
            if declared.contains_key(name.as_str()) {
                typed.insert(v);
            }
            b.define(name, v, r.to_string())?;
            outs.push(Some(v));
        }
        outputs_of.push(outs);
    }

    let mut file_index: BTreeMap<NodeId, usize> = BTreeMap::new();
    for ((n, r), outs) in g.node.iter().zip(&refs).zip(&outputs_of) {
        let domain = if is_default_domain(&n.domain) {
            ""
        } else {
            n.domain.as_str()
        };
        let is_gapc = domain == GAPC_DOMAIN;
        if !domain.is_empty() && !is_gapc {
            return Err(ImportError::UnsupportedDomain {
                node: r.clone(),
                domain: domain.into(),
                opset: opsets
                    .get(domain)
                    .map_or("not imported".into(), |v| v.to_string()),
            });
        }
        let mut inputs = Vec::with_capacity(n.input.len());
        for name in &n.input {
            if name.is_empty() {
                inputs.push(None);
                continue;
            }
            match b.names.get(name) {
                Some(&v) => inputs.push(Some(v)),
                None => {
                    return Err(ImportError::DanglingInput {
                        node: r.clone(),
                        value: name.clone(),
                    })
                }
            }
        }
        let attrs = Attrs::new(r, &n.attribute)?;
        let known = known_attrs(&n.op_type);
        let unknown: Vec<String> = attrs
            .names()
            .filter(|a| !known.contains(a))
            .map(|a| format!("{r}: attribute '{a}' is not known to gapc and is ignored"))
            .collect();
        let first_out = n.output.first().map_or("", String::as_str);
        let ctx = NodeCtx {
            node: r,
            attrs,
            inputs,
            out_name: if first_out.is_empty() {
                &r.name
            } else {
                first_out
            },
            opset,
            external,
        };
        let mapped = if is_gapc {
            map_gapc_node(&n.op_type, &ctx)?
        } else {
            map_node(&n.op_type, &ctx, &mut b)?
        };
        let mapped = mapped.ok_or_else(|| ImportError::UnsupportedOp {
            node_index: r.index,
            node_name: r.name.clone(),
            op_type: n.op_type.clone(),
            domain: n.domain.clone(),
            opset,
        })?;
        b.notices.extend(unknown);
        let first = match outs.first() {
            Some(Some(v)) => *v,
            _ => {
                return Err(ImportError::UnsupportedOutputs {
                    node: r.clone(),
                    reason: "has no (named) first output".into(),
                })
            }
        };
        match mapped {
            Mapped::Constant(t) => {
                check_outputs(r, outs, 1)?;
                let v = b.graph.value_mut(first);
                v.ty = t.ty();
                v.init = Some(t);
            }
            Mapped::Node { op, mut inputs } => {
                let (_, max_out) = op.output_arity();
                check_outputs(r, outs, max_out)?;
                let (required, max_in) = op.input_arity();
                while inputs.len() > required && inputs.last() == Some(&None) {
                    inputs.pop();
                }
                if let Some(max) = max_in {
                    if inputs.len() > max {
                        return Err(ImportError::TooManyInputs {
                            node: r.clone(),
                            got: inputs.len(),
                            max,
                        });
                    }
                }
                let outputs: Vec<ValueId> = outs.iter().take(max_out).flatten().copied().collect();
                let id = b.graph.add_node(r.name.clone(), op, inputs, outputs);
                file_index.insert(id, r.index);
            }
        }
    }

    b.graph.sort_topologically().map_err(|c| {
        let index = file_index.get(&c.0).copied().unwrap_or_default();
        ImportError::Cycle {
            node: refs.get(index).cloned().unwrap_or(NodeRef {
                index,
                name: String::new(),
                op_type: String::new(),
            }),
        }
    })?;

    if g.output.is_empty() {
        return Err(ImportError::NoOutputs);
    }
    for vi in &g.output {
        let v = *b
            .names
            .get(&vi.name)
            .ok_or_else(|| ImportError::UndefinedOutput {
                name: vi.name.clone(),
            })?;
        b.graph.outputs.push(v);
    }

    infer_dtypes(&mut b.graph, &typed);

    gapc_ir::verify(&b.graph).map_err(|e| ImportError::Internal(e.to_string()))?;
    Ok(Imported {
        graph: b.graph,
        notices: b.notices,
    })
}

/// Named outputs beyond what the op makes are training outputs and the like
/// that gapc does not compute.
fn check_outputs(r: &NodeRef, outs: &[Option<ValueId>], max: usize) -> Result<(), ImportError> {
    if let Some(extra) = outs.iter().skip(max).position(Option::is_some) {
        let index = extra + max;
        let reason = match r.op_type.as_str() {
            "BatchNormalization" => format!(
                "output #{index} (running mean/var) is a training-mode output; gapc imports inference-mode BatchNormalization only"
            ),
            "LayerNormalization" => format!(
                "output #{index} (Mean/InvStdDev) is not supported; only output Y may be named"
            ),
            "MaxPool" => "output #1 (Indices) is not supported".to_string(),
            _ => format!("has {} outputs; gapc supports {max} for this op", outs.len()),
        };
        return Err(ImportError::UnsupportedOutputs {
            node: r.clone(),
            reason,
        });
    }
    Ok(())
}

/// Element types of node outputs the file did not declare, from the op and
/// its inputs (shapes are left to shape inference).
fn infer_dtypes(g: &mut Graph, typed: &BTreeSet<ValueId>) {
    let order = g.order().to_vec();
    for n in order {
        let node = g.node(n);
        let in_dtype = |i: usize| node.input(i).map(|v| g.value(v).ty.dtype);
        let first = in_dtype(0).unwrap_or(DType::F32);
        let dtype = match &node.op {
            Op::Shape { .. } => DType::I64,
            Op::Binary(gapc_ir::BinaryOp::Equal) | Op::Unary(gapc_ir::UnaryOp::Not) => DType::Bool,
            Op::Cast { to } => *to,
            Op::ConstantOfShape { value } => value.dtype(),
            Op::Where => in_dtype(1).unwrap_or(DType::F32),
            _ => first,
        };
        let outs: Vec<(usize, ValueId)> = node.outputs.iter().copied().enumerate().collect();
        for (i, o) in outs {
            if !typed.contains(&o) {
                // Dropout's second output is the mask.
                g.value_mut(o).ty.dtype = if i == 1 { DType::Bool } else { dtype };
            }
        }
    }
}

struct GraphBuilder {
    graph: Graph,
    names: BTreeMap<String, ValueId>,
    /// What defined each name, for duplicate-definition messages.
    defined_by: BTreeMap<ValueId, String>,
    notices: Vec<String>,
}

impl GraphBuilder {
    fn define(&mut self, name: &str, v: ValueId, by: String) -> Result<(), ImportError> {
        if let Some(prev) = self.names.get(name) {
            return Err(ImportError::DuplicateDefinition {
                value: name.to_string(),
                first: self.defined_by.get(prev).cloned().unwrap_or_default(),
                second: by,
            });
        }
        self.names.insert(name.to_string(), v);
        self.defined_by.insert(v, by);
        Ok(())
    }
}

impl Builder for GraphBuilder {
    fn constant(&self, v: ValueId) -> Option<&Tensor> {
        self.graph.const_data(v)
    }

    fn add_const(&mut self, base: &str, t: Tensor) -> ValueId {
        let mut name = base.to_string();
        let mut i = 1;
        while self.names.contains_key(&name) {
            name = format!("{base}_{i}");
            i += 1;
        }
        let v = self.graph.add_const(name.clone(), t);
        self.names.insert(name, v);
        self.defined_by
            .insert(v, "gapc (attribute turned into an input)".into());
        v
    }
}

fn declared_type(
    what: &'static str,
    vi: &ValueInfoProto,
) -> Result<Option<TensorType>, ImportError> {
    match &vi.r#type {
        // Non-tensor and untyped value infos say nothing gapc can use;
        // a node that really produces a sequence fails as unsupported.
        Some(
            t @ TypeProto {
                value: Some(type_proto::Value::TensorType(tt)),
                ..
            },
        ) if tt.elem_type != 0 => {
            tensor_type(t)
                .map(Some)
                .map_err(|reason| ImportError::ValueInfo {
                    what,
                    name: vi.name.clone(),
                    reason,
                })
        }
        _ => Ok(None),
    }
}

/// A tensor type; negative or absurd dims are errors.
fn tensor_type(t: &TypeProto) -> Result<TensorType, String> {
    let tt = match &t.value {
        Some(type_proto::Value::TensorType(tt)) => tt,
        Some(type_proto::Value::SequenceType(_)) => {
            return Err("is a sequence; gapc supports tensors only".into())
        }
        Some(type_proto::Value::MapType(_)) => {
            return Err("is a map; gapc supports tensors only".into())
        }
        Some(type_proto::Value::OptionalType(_)) => {
            return Err("is an optional; gapc supports tensors only".into())
        }
        Some(type_proto::Value::SparseTensorType(_)) => {
            return Err("is a sparse tensor; gapc supports dense tensors only".into())
        }
        Some(type_proto::Value::OpaqueType(_)) => {
            return Err("is an opaque type; gapc supports tensors only".into())
        }
        None => return Err("has an empty type".into()),
    };
    let dtype = dtype_from_onnx(tt.elem_type)?;
    let Some(shape) = &tt.shape else {
        return Ok(TensorType::new(dtype, Shape::unknown()));
    };
    if shape.dim.len() > MAX_RANK {
        return Err(format!(
            "has rank {}, more than gapc supports ({MAX_RANK})",
            shape.dim.len()
        ));
    }
    let mut dims = Vec::with_capacity(shape.dim.len());
    let mut numel: u64 = 1;
    for (i, d) in shape.dim.iter().enumerate() {
        dims.push(match &d.value {
            Some(dimension::Value::DimValue(v)) => {
                if *v < 0 {
                    return Err(format!("dimension #{i} is negative ({v})"));
                }
                if *v > MAX_DIM {
                    return Err(format!("dimension #{i} is {v}, more than 2^31"));
                }
                numel = numel.saturating_mul(*v as u64);
                if numel > MAX_ELEMENTS {
                    return Err("has more than 2^40 elements".into());
                }
                Dim::Known(*v as usize)
            }
            Some(dimension::Value::DimParam(p)) if !p.is_empty() => Dim::Named(p.clone()),
            _ => Dim::Unknown,
        });
    }
    Ok(TensorType::new(dtype, Shape::from_dims(dims)))
}
