//! Builders for small ONNX models made with the crate's own prost types.
#![allow(dead_code)]

use gapc_onnx::proto::*;
use prost::Message;

pub fn attr_int(name: &str, i: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Int as i32,
        i,
        ..Default::default()
    }
}
pub fn attr_float(name: &str, f: f32) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Float as i32,
        f,
        ..Default::default()
    }
}
pub fn attr_ints(name: &str, ints: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Ints as i32,
        ints: ints.to_vec(),
        ..Default::default()
    }
}
pub fn attr_floats(name: &str, floats: &[f32]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Floats as i32,
        floats: floats.to_vec(),
        ..Default::default()
    }
}
pub fn attr_str(name: &str, s: &str) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::String as i32,
        s: s.as_bytes().to_vec(),
        ..Default::default()
    }
}
pub fn attr_tensor(name: &str, t: TensorProto) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Tensor as i32,
        t: Some(t),
        ..Default::default()
    }
}

pub fn node(
    op: &str,
    name: &str,
    inputs: &[&str],
    outputs: &[&str],
    attrs: Vec<AttributeProto>,
) -> NodeProto {
    NodeProto {
        op_type: op.into(),
        name: name.into(),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: outputs.iter().map(|s| s.to_string()).collect(),
        attribute: attrs,
        ..Default::default()
    }
}

pub fn f32_tensor(name: &str, dims: &[i64], v: &[f32]) -> TensorProto {
    TensorProto {
        name: name.into(),
        dims: dims.to_vec(),
        data_type: DataType::Float as i32,
        float_data: v.to_vec(),
        ..Default::default()
    }
}
pub fn f32_raw(name: &str, dims: &[i64], v: &[f32]) -> TensorProto {
    TensorProto {
        name: name.into(),
        dims: dims.to_vec(),
        data_type: DataType::Float as i32,
        raw_data: v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        ..Default::default()
    }
}
pub fn i64_tensor(name: &str, dims: &[i64], v: &[i64]) -> TensorProto {
    TensorProto {
        name: name.into(),
        dims: dims.to_vec(),
        data_type: DataType::Int64 as i32,
        int64_data: v.to_vec(),
        ..Default::default()
    }
}

pub enum D {
    V(i64),
    P(&'static str),
    U,
}

pub fn vi(name: &str, elem: DataType, dims: &[D]) -> ValueInfoProto {
    use tensor_shape_proto::{dimension::Value, Dimension};
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(type_proto::Value::TensorType(type_proto::Tensor {
                elem_type: elem as i32,
                shape: Some(TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|d| Dimension {
                            value: match d {
                                D::V(v) => Some(Value::DimValue(*v)),
                                D::P(p) => Some(Value::DimParam(p.to_string())),
                                D::U => None,
                            },
                            ..Default::default()
                        })
                        .collect(),
                }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

pub fn fvi(name: &str, dims: &[i64]) -> ValueInfoProto {
    let d: Vec<D> = dims.iter().map(|&v| D::V(v)).collect();
    vi(name, DataType::Float, &d)
}

/// A model around `nodes` with the given inputs, initializers and output names.
pub struct M {
    pub opset: i64,
    pub inputs: Vec<ValueInfoProto>,
    pub inits: Vec<TensorProto>,
    pub nodes: Vec<NodeProto>,
    pub outputs: Vec<ValueInfoProto>,
    pub extra_opsets: Vec<(String, i64)>,
}

impl M {
    pub fn new(opset: i64) -> M {
        M {
            opset,
            inputs: vec![],
            inits: vec![],
            nodes: vec![],
            outputs: vec![],
            extra_opsets: vec![],
        }
    }
    pub fn input(mut self, v: ValueInfoProto) -> M {
        self.inputs.push(v);
        self
    }
    pub fn init(mut self, t: TensorProto) -> M {
        self.inits.push(t);
        self
    }
    pub fn node(mut self, n: NodeProto) -> M {
        self.nodes.push(n);
        self
    }
    pub fn output(mut self, name: &str) -> M {
        self.outputs.push(ValueInfoProto {
            name: name.into(),
            ..Default::default()
        });
        self
    }
    pub fn model(&self) -> ModelProto {
        let mut opset_import = vec![OperatorSetIdProto {
            domain: String::new(),
            version: self.opset,
        }];
        for (d, v) in &self.extra_opsets {
            opset_import.push(OperatorSetIdProto {
                domain: d.clone(),
                version: *v,
            });
        }
        ModelProto {
            ir_version: 8,
            opset_import,
            producer_name: "gapc-onnx tests".into(),
            graph: Some(GraphProto {
                name: "g".into(),
                node: self.nodes.clone(),
                initializer: self.inits.clone(),
                input: self.inputs.clone(),
                output: self.outputs.clone(),
                ..Default::default()
            }),
            ..Default::default()
        }
    }
    pub fn bytes(&self) -> Vec<u8> {
        self.model().encode_to_vec()
    }
}

/// One node `op` reading the f32 input `x` [1,3,8,8] (plus initializers),
/// writing `y`.
pub fn one_node(opset: i64, n: NodeProto, inits: Vec<TensorProto>) -> M {
    let mut m = M::new(opset)
        .input(fvi("x", &[1, 3, 8, 8]))
        .node(n)
        .output("y");
    for t in inits {
        m = m.init(t);
    }
    m
}
