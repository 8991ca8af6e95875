use crate::DType;
use std::fmt;

/// One dimension of a tensor shape.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Dim {
    /// A known extent.
    Known(usize),
    /// A symbolic extent named in the model (ONNX `dim_param`), bound later
    /// with `--dim NAME=VALUE`.
    Named(String),
    /// An extent nobody named or knows yet (to be inferred).
    Unknown,
}

impl Dim {
    pub fn known(&self) -> Option<usize> {
        match self {
            Dim::Known(n) => Some(*n),
            _ => None,
        }
    }
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Dim::Known(n) => write!(f, "{n}"),
            Dim::Named(s) => f.write_str(s),
            Dim::Unknown => f.write_str("?"),
        }
    }
}

/// A tensor shape: a list of dims, or `None` when even the rank is unknown.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Default)]
pub struct Shape(pub Option<Vec<Dim>>);

impl Shape {
    pub fn unknown() -> Self {
        Shape(None)
    }

    pub fn known(dims: &[usize]) -> Self {
        Shape(Some(dims.iter().map(|&d| Dim::Known(d)).collect()))
    }

    pub fn from_dims(dims: Vec<Dim>) -> Self {
        Shape(Some(dims))
    }

    pub fn rank(&self) -> Option<usize> {
        self.0.as_ref().map(Vec::len)
    }

    pub fn dims(&self) -> Option<&[Dim]> {
        self.0.as_deref()
    }

    /// All extents, if every one is known.
    pub fn static_dims(&self) -> Option<Vec<usize>> {
        self.0.as_ref()?.iter().map(Dim::known).collect()
    }

    pub fn is_static(&self) -> bool {
        self.static_dims().is_some()
    }

    /// Number of elements, if static (saturating on absurd shapes).
    pub fn num_elements(&self) -> Option<usize> {
        self.static_dims()
            .map(|d| d.iter().fold(1usize, |acc, &x| acc.saturating_mul(x)))
    }
}

impl fmt::Display for Shape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.0 {
            None => f.write_str("[*]"),
            Some(dims) => {
                f.write_str("[")?;
                for (i, d) in dims.iter().enumerate() {
                    if i > 0 {
                        f.write_str(",")?;
                    }
                    write!(f, "{d}")?;
                }
                f.write_str("]")
            }
        }
    }
}

/// Element type plus shape.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct TensorType {
    pub dtype: DType,
    pub shape: Shape,
}

impl TensorType {
    pub fn new(dtype: DType, shape: Shape) -> Self {
        TensorType { dtype, shape }
    }

    /// Bytes the tensor occupies, if its shape is static.
    pub fn size_bytes(&self) -> Option<usize> {
        self.shape
            .num_elements()
            .map(|n| n.saturating_mul(self.dtype.size_bytes()))
    }
}

impl fmt::Display for TensorType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", self.dtype, self.shape)
    }
}
