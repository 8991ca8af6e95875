//! Typed access to a node's attributes, with errors that name the node, the
//! attribute, the expected and the found type.

use crate::error::{ImportError, NodeRef};
use crate::proto::{AttributeProto, AttributeType, TensorProto};

pub(crate) struct Attrs<'a> {
    node: &'a NodeRef,
    list: &'a [AttributeProto],
}

/// The attribute's declared type; files from before IR version 2 leave it
/// UNDEFINED, so then it is guessed from the field that carries data.
fn attr_type(a: &AttributeProto) -> Result<AttributeType, i32> {
    match AttributeType::try_from(a.r#type) {
        Ok(AttributeType::Undefined) => Ok(if !a.ints.is_empty() {
            AttributeType::Ints
        } else if !a.floats.is_empty() {
            AttributeType::Floats
        } else if !a.strings.is_empty() {
            AttributeType::Strings
        } else if a.t.is_some() {
            AttributeType::Tensor
        } else if a.g.is_some() {
            AttributeType::Graph
        } else if !a.s.is_empty() {
            AttributeType::String
        } else if a.f != 0.0 {
            AttributeType::Float
        } else {
            AttributeType::Int
        }),
        Ok(t) => Ok(t),
        Err(_) => Err(a.r#type),
    }
}

impl<'a> Attrs<'a> {
    pub(crate) fn new(node: &'a NodeRef, list: &'a [AttributeProto]) -> Result<Self, ImportError> {
        let mut seen = std::collections::BTreeSet::new();
        for a in list {
            if !seen.insert(a.name.as_str()) {
                return Err(ImportError::InvalidAttribute {
                    node: node.clone(),
                    attr: a.name.clone(),
                    reason: "appears more than once".into(),
                });
            }
            if !a.ref_attr_name.is_empty() {
                return Err(ImportError::InvalidAttribute {
                    node: node.clone(),
                    attr: a.name.clone(),
                    reason: "refers to a function attribute (ref_attr_name), which is only valid inside functions".into(),
                });
            }
        }
        Ok(Attrs { node, list })
    }

    pub(crate) fn names(&self) -> impl Iterator<Item = &str> {
        self.list.iter().map(|a| a.name.as_str())
    }

    pub(crate) fn has(&self, name: &str) -> bool {
        self.list.iter().any(|a| a.name == name)
    }

    fn get(
        &self,
        name: &str,
        want: AttributeType,
    ) -> Result<Option<&'a AttributeProto>, ImportError> {
        let Some(a) = self.list.iter().find(|a| a.name == name) else {
            return Ok(None);
        };
        match attr_type(a) {
            Ok(t) if t == want => Ok(Some(a)),
            found => Err(ImportError::AttributeType {
                node: self.node.clone(),
                attr: name.to_string(),
                expected: want.onnx_name(),
                found: match found {
                    Ok(t) => t.onnx_name().to_string(),
                    Err(code) => format!("unknown type code {code}"),
                },
            }),
        }
    }

    pub(crate) fn invalid(&self, attr: &str, reason: impl Into<String>) -> ImportError {
        ImportError::InvalidAttribute {
            node: self.node.clone(),
            attr: attr.to_string(),
            reason: reason.into(),
        }
    }

    pub(crate) fn int(&self, name: &str) -> Result<Option<i64>, ImportError> {
        Ok(self.get(name, AttributeType::Int)?.map(|a| a.i))
    }

    pub(crate) fn int_or(&self, name: &str, default: i64) -> Result<i64, ImportError> {
        Ok(self.int(name)?.unwrap_or(default))
    }

    /// A 0/1 flag.
    pub(crate) fn flag(&self, name: &str, default: bool) -> Result<bool, ImportError> {
        match self.int(name)? {
            None => Ok(default),
            Some(0) => Ok(false),
            Some(1) => Ok(true),
            Some(v) => Err(self.invalid(name, format!("must be 0 or 1, is {v}"))),
        }
    }

    pub(crate) fn float_or(&self, name: &str, default: f32) -> Result<f32, ImportError> {
        Ok(self
            .get(name, AttributeType::Float)?
            .map_or(default, |a| a.f))
    }

    pub(crate) fn float(&self, name: &str) -> Result<Option<f32>, ImportError> {
        Ok(self.get(name, AttributeType::Float)?.map(|a| a.f))
    }

    pub(crate) fn ints(&self, name: &str) -> Result<Option<&'a [i64]>, ImportError> {
        Ok(self
            .get(name, AttributeType::Ints)?
            .map(|a| a.ints.as_slice()))
    }

    pub(crate) fn floats(&self, name: &str) -> Result<Option<&'a [f32]>, ImportError> {
        Ok(self
            .get(name, AttributeType::Floats)?
            .map(|a| a.floats.as_slice()))
    }

    pub(crate) fn string(&self, name: &str) -> Result<Option<String>, ImportError> {
        match self.get(name, AttributeType::String)? {
            None => Ok(None),
            Some(a) => String::from_utf8(a.s.clone())
                .map(Some)
                .map_err(|_| self.invalid(name, "is not valid UTF-8")),
        }
    }

    pub(crate) fn tensor(&self, name: &str) -> Result<Option<&'a TensorProto>, ImportError> {
        match self.get(name, AttributeType::Tensor)? {
            None => Ok(None),
            Some(a) => match &a.t {
                Some(t) => Ok(Some(t)),
                None => Err(self.invalid(name, "is a TENSOR attribute without a tensor")),
            },
        }
    }

    /// A list of `n` positive extents (kernel, strides, dilations).
    pub(crate) fn pair(
        &self,
        name: &str,
        default: Option<[usize; 2]>,
        min: i64,
    ) -> Result<Option<[usize; 2]>, ImportError> {
        let Some(v) = self.ints(name)? else {
            return Ok(default);
        };
        match v {
            [a, b] if *a >= min && *b >= min && *a <= i32::MAX as i64 && *b <= i32::MAX as i64 => {
                Ok(Some([*a as usize, *b as usize]))
            }
            [_, _] => Err(self.invalid(name, format!("must be 2 values ≥ {min}, is {v:?}"))),
            _ => Err(self.invalid(
                name,
                format!(
                    "has {} values {v:?}; gapc supports only 2-D (2 values)",
                    v.len()
                ),
            )),
        }
    }

    /// ONNX pads [x1_begin, x2_begin, x1_end, x2_end] = [top, left, bottom, right].
    pub(crate) fn pads4(&self, name: &str) -> Result<[usize; 4], ImportError> {
        let Some(v) = self.ints(name)? else {
            return Ok([0; 4]);
        };
        match v {
            [t, l, b, r] => {
                let ok = |x: i64| (0..=i32::MAX as i64).contains(&x);
                if ok(*t) && ok(*l) && ok(*b) && ok(*r) {
                    Ok([*t as usize, *l as usize, *b as usize, *r as usize])
                } else {
                    Err(self.invalid(name, format!("must be non-negative, is {v:?}")))
                }
            }
            _ => Err(self.invalid(
                name,
                format!(
                    "has {} values {v:?}; gapc supports only 2-D (4 values)",
                    v.len()
                ),
            )),
        }
    }
}
