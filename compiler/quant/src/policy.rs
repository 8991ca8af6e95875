//! Precision assignment: the default policy, per-node overrides from a TOML
//! policy file and from `--precision GLOB=TYPE`.

use crate::QuantError;
use gapc_ir::{BinaryOp, Graph, NodeId, Op, UnaryOp, ValueId};
use std::collections::{BTreeMap, BTreeSet};

/// Arithmetic a node runs with in the quantized graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
pub enum Prec {
    Int8,
    Fp16,
    Bf16,
    F32,
}

impl Prec {
    pub fn name(self) -> &'static str {
        match self {
            Prec::Int8 => "int8",
            Prec::Fp16 => "fp16",
            Prec::Bf16 => "bf16",
            Prec::F32 => "f32",
        }
    }
}

impl std::str::FromStr for Prec {
    type Err = QuantError;
    fn from_str(s: &str) -> Result<Prec, QuantError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "int8" | "i8" => Ok(Prec::Int8),
            "fp16" | "f16" => Ok(Prec::Fp16),
            "bf16" => Ok(Prec::Bf16),
            "f32" | "fp32" => Ok(Prec::F32),
            _ => Err(QuantError::Options(format!(
                "precision '{s}' is not one of int8, fp16, bf16, f32"
            ))),
        }
    }
}

/// One override: nodes whose name matches `glob` run at `prec`.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    pub glob: String,
    pub prec: Prec,
    /// Where it came from, for messages ("--precision", "policy.toml").
    pub origin: String,
}

/// Parses `GLOB=TYPE` (`--precision '/gru/*=fp16'`); the last `=` splits.
pub fn parse_override(s: &str) -> Result<Override, QuantError> {
    let (glob, ty) = s.rsplit_once('=').ok_or_else(|| {
        QuantError::Options(format!(
            "--precision '{s}' is not of the form GLOB=TYPE (for example '/scorer/*=fp16')"
        ))
    })?;
    if glob.is_empty() {
        return Err(QuantError::Options(format!(
            "--precision '{s}': empty glob"
        )));
    }
    Ok(Override {
        glob: glob.to_string(),
        prec: ty.parse()?,
        origin: "--precision".into(),
    })
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyFile {
    #[serde(default, rename = "override")]
    overrides: Vec<FileOverride>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FileOverride {
    nodes: String,
    precision: String,
}

/// Parses a policy file:
/// ```toml
/// [[override]]
/// nodes = "/scorer/*"
/// precision = "fp16"
/// ```
/// Overrides apply in file order; a later match wins.
pub fn parse_policy_toml(text: &str, origin: &str) -> Result<Vec<Override>, QuantError> {
    let f: PolicyFile = toml::from_str(text)
        .map_err(|e| QuantError::Options(format!("policy file {origin}: {e}")))?;
    f.overrides
        .into_iter()
        .map(|o| {
            Ok(Override {
                glob: o.nodes,
                prec: o.precision.parse().map_err(|e: QuantError| {
                    QuantError::Options(format!("policy file {origin}: {e}"))
                })?,
                origin: origin.to_string(),
            })
        })
        .collect()
}

pub use gapc_program::glob_match;

/// Can the int8 reference executor (and the int8 kernels) run this op?
/// A ReduceMean over the trailing axes (constant axes): `(rows, n)` with
/// `n` the reduced elements per row. As int8 it is an average pool of rows.
pub fn trailing_mean(g: &Graph, n: NodeId) -> Option<(usize, usize)> {
    let node = g.node(n);
    let Op::Reduce(r) = &node.op else {
        return None;
    };
    if r.op != gapc_ir::ReduceOp::Mean {
        return None;
    }
    let d = g.value(node.input(0)?).ty.shape.static_dims()?;
    let axes = g.const_data(node.input(1)?)?.data().to_i64_vec()?;
    let rank = d.len() as i64;
    let mut ax: Vec<i64> = axes
        .iter()
        .map(|&a| if a < 0 { a + rank } else { a })
        .collect();
    ax.sort_unstable();
    ax.dedup();
    let k = ax.len() as i64;
    if k == 0
        || ax
            .iter()
            .enumerate()
            .any(|(i, &a)| a != rank - k + i as i64)
    {
        return None;
    }
    let split = (rank - k) as usize;
    Some((d[..split].iter().product(), d[split..].iter().product()))
}

pub fn int8_capable(g: &Graph, n: NodeId) -> bool {
    let node = g.node(n);
    match &node.op {
        Op::Reduce(_) => trailing_mean(g, n).is_some(),
        Op::Conv(_) | Op::FullyConnected { .. } | Op::MatMul => true,
        Op::Binary(BinaryOp::Add) => true,
        Op::Binary(BinaryOp::Mul | BinaryOp::Div) => {
            crate::ptq::positive_scalar_const(g, node).is_some()
        }
        // Lookup-table unaries (int8 in, int8 out, 256-entry table).
        Op::LeakyRelu { .. }
        | Op::HardSigmoid { .. }
        | Op::HardSwish
        | Op::Unary(UnaryOp::Sigmoid | UnaryOp::Tanh) => true,
        Op::Unary(UnaryOp::Relu)
        | Op::MaxPool(_)
        | Op::AveragePool(_)
        | Op::GlobalAveragePool { .. }
        | Op::Concat { .. }
        | Op::Reshape { .. }
        | Op::Flatten { .. }
        | Op::Transpose { .. }
        | Op::Slice
        | Op::Squeeze
        | Op::Unsqueeze
        | Op::Expand
        | Op::Gather { .. }
        | Op::Identity
        | Op::Dropout
        // Every pad mode moves elements (constant: the value on the input's grid).
        | Op::Pad { .. } => true,
        // ReLU6-style clips: constant (scalar) bounds only.
        Op::Clip => node.inputs.iter().skip(1).flatten().all(|v| {
            g.const_data(*v)
                .is_some_and(|t| t.dims().iter().product::<usize>() == 1)
        }),
        _ => false,
    }
}

/// Conv/FC nodes whose output is read only by LayerNorms (and is no graph
/// output). Their int8 output rounding is what the LayerNorm amplifies:
/// TinyDEVO's `corr.2` → `corr.3` costs delta 4.2 dB in int8
/// (docs/quantization.md, "Default policy").
fn feeds_only_layernorm(g: &Graph) -> BTreeSet<NodeId> {
    let mut readers: BTreeMap<ValueId, Vec<NodeId>> = BTreeMap::new();
    for &n in g.order() {
        for &v in g.node(n).inputs.iter().flatten() {
            readers.entry(v).or_default().push(n);
        }
    }
    g.order()
        .iter()
        .copied()
        .filter(|&n| {
            let node = g.node(n);
            matches!(node.op, Op::Conv(_) | Op::FullyConnected { .. })
                && node.outputs.iter().all(|o| {
                    !g.outputs.contains(o)
                        && readers.get(o).is_some_and(|r| {
                            r.iter()
                                .all(|&m| matches!(g.node(m).op, Op::LayerNorm { .. }))
                        })
                })
        })
        .collect()
}

/// What the default policy says for one op, given whether any of its float
/// activation inputs is stored as a float type (`None`: all int8 or none).
fn default_for(
    g: &Graph,
    n: NodeId,
    float_in: Option<Prec>,
    before_layernorm: &BTreeSet<NodeId>,
) -> Prec {
    let node = g.node(n);
    let follow = |g: &Graph| {
        if let Some(p) = float_in {
            p
        } else if int8_capable(g, n) {
            Prec::Int8
        } else {
            Prec::Fp16
        }
    };
    match &node.op {
        Op::Conv(_) | Op::FullyConnected { .. } if before_layernorm.contains(&n) => Prec::Fp16,
        Op::Conv(_) | Op::FullyConnected { .. } => Prec::Int8,
        // Gemm/MatMul left after canonicalization multiply two activations:
        // fp16 by default (int8 MatMul on request; docs/quantization.md says why).
        Op::Gemm(_) | Op::MatMul => Prec::Fp16,
        // bf16 storage moves depths by more than a Gauss-Newton step
        // (docs/quantization.md "BundleAdjust"): f32 on the cluster FPU.
        Op::BundleAdjust { .. } => Prec::F32,
        Op::PatchCorr { .. } => Prec::Fp16,
        // Mean over trailing axes (dynamo's global average pool): int8 after int8.
        Op::Reduce(_) if trailing_mean(g, n).is_some() => follow(g),
        Op::LayerNorm { .. }
        | Op::InstanceNorm { .. }
        | Op::BatchNorm { .. }
        | Op::Softmax { .. }
        | Op::ScatterElements { .. }
        | Op::Reduce(_)
        | Op::Unary(_)
            if !matches!(node.op, Op::Unary(UnaryOp::Relu)) =>
        {
            float_in.filter(|p| *p != Prec::F32).unwrap_or(Prec::Fp16)
        }
        _ => follow(g),
    }
}

/// The per-node precision table, with the notices the overrides produced.
#[derive(Clone, Debug, Default)]
pub struct Assignment {
    pub node: BTreeMap<NodeId, Prec>,
    /// Which override decided a node (index into the override list).
    pub overridden: BTreeMap<NodeId, usize>,
    pub notices: Vec<String>,
    /// The overrides this assignment was built from; `quantize` checks they
    /// are the options' overrides, so an override cannot silently be lost
    /// between the options and the assignment.
    pub overrides: Vec<Override>,
}

/// Assigns a precision to every live node: overrides first (last match
/// wins), else the default policy, propagating in topological order
/// (`follow` ops take the float type of any float input).
pub fn assign(g: &Graph, overrides: &[Override]) -> Result<Assignment, QuantError> {
    let mut a = Assignment {
        overrides: overrides.to_vec(),
        ..Assignment::default()
    };
    let mut used = vec![false; overrides.len()];
    let before_layernorm = feeds_only_layernorm(g);
    let mut value_prec: BTreeMap<gapc_ir::ValueId, Prec> = BTreeMap::new();
    for &n in g.order() {
        let node = g.node(n);
        let mut float_in: Option<Prec> = None;
        for v in node.inputs.iter().flatten() {
            if let Some(&p) = value_prec.get(v) {
                if p != Prec::Int8 {
                    float_in = Some(match float_in {
                        Some(q) if q != p => Prec::Fp16.max(q.min(p)),
                        _ => p,
                    });
                }
            }
        }
        let mut prec = default_for(g, n, float_in, &before_layernorm);
        if let Some(i) = overrides
            .iter()
            .rposition(|o| glob_match(&o.glob, &node.name))
        {
            used[i] = true;
            // Every earlier match counts as used too (it matched something).
            for (j, o) in overrides.iter().enumerate().take(i) {
                if glob_match(&o.glob, &node.name) {
                    used[j] = true;
                }
            }
            let want = overrides[i].prec;
            if want == Prec::Int8 && !int8_capable(g, n) {
                return Err(QuantError::Options(format!(
                    "{}: {} '{}' asks for int8, but {} has no int8 kernel; help: use fp16 or bf16 for it",
                    g.describe_node(n),
                    overrides[i].origin,
                    overrides[i].glob,
                    node.op.name()
                )));
            }
            prec = want;
            a.overridden.insert(n, i);
        }
        a.node.insert(n, prec);
        for &o in &node.outputs {
            if g.value(o).ty.dtype.is_float() {
                value_prec.insert(o, prec);
            }
        }
    }
    for (o, u) in overrides.iter().zip(&used) {
        if !*u {
            a.notices.push(format!(
                "{} '{}={}' matches no node name (names look like '{}')",
                o.origin,
                o.glob,
                o.prec.name(),
                g.order()
                    .first()
                    .map(|&n| g.node(n).name.as_str())
                    .unwrap_or("")
            ));
        }
    }
    Ok(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globs() {
        assert!(glob_match("/gru/*", "/gru/gru.1/MatMul"));
        assert!(glob_match("*MatMul", "/gru/gru.1/MatMul"));
        assert!(glob_match("/c?/*", "/c1/c1.0/MatMul"));
        assert!(!glob_match("/c?/*", "/corr/x"));
        assert!(glob_match("*", ""));
        assert!(glob_match("a*b*c", "aXXbYYc"));
        assert!(!glob_match("a*b*c", "aXXbYY"));
        assert!(glob_match("exact", "exact"));
        assert!(!glob_match("exact", "exactly"));
    }

    /// x → fc1 → LayerNorm; x → fc2 → (LayerNorm, Relu); fc3 → graph output.
    #[test]
    fn fc_read_only_by_layernorm_defaults_to_fp16() {
        use gapc_ir::{Activation, DType, Shape, Tensor, TensorType};
        let mut g = Graph::new("ln");
        let ty = TensorType::new(DType::F32, Shape::known(&[2, 4]));
        let x = g.add_input("x", ty.clone());
        let w = g.add_const("w", Tensor::from_f32(vec![4, 4], vec![0.5; 16]).unwrap());
        let gamma = g.add_const("g", Tensor::from_f32(vec![4], vec![1.0; 4]).unwrap());
        let fc = |g: &mut Graph, name: &str| {
            let y = g.add_value(format!("{name}.y"), ty.clone());
            g.add_node(
                name,
                Op::FullyConnected {
                    activation: Activation::None,
                },
                vec![Some(x), Some(w)],
                vec![y],
            );
            y
        };
        let ln = |g: &mut Graph, name: &str, v| {
            let y = g.add_value(format!("{name}.y"), ty.clone());
            let op = Op::LayerNorm {
                axis: -1,
                epsilon: 1e-5,
            };
            g.add_node(name, op, vec![Some(v), Some(gamma)], vec![y]);
            y
        };
        let h1 = fc(&mut g, "fc1");
        let o1 = ln(&mut g, "ln1", h1);
        let h2 = fc(&mut g, "fc2");
        let o2 = ln(&mut g, "ln2", h2);
        let r = g.add_value("r", ty.clone());
        g.add_node("relu", Op::Unary(UnaryOp::Relu), vec![Some(h2)], vec![r]);
        let o3 = fc(&mut g, "fc3");
        g.outputs.extend([o1, o2, r, o3]);
        let a = assign(&g, &[]).unwrap();
        let prec = |name: &str| {
            let n = g.order().iter().find(|&&n| g.node(n).name == name).unwrap();
            a.node[n]
        };
        assert_eq!(prec("fc1"), Prec::Fp16);
        assert_eq!(prec("fc2"), Prec::Int8, "also read by a ReLU");
        assert_eq!(prec("fc3"), Prec::Int8, "a graph output");
        assert_eq!(prec("relu"), Prec::Int8);
    }

    #[test]
    fn override_parsing() {
        let o = parse_override("/scorer/*=fp16").unwrap();
        assert_eq!((o.glob.as_str(), o.prec), ("/scorer/*", Prec::Fp16));
        let o = parse_override("a=b=BF16").unwrap();
        assert_eq!((o.glob.as_str(), o.prec), ("a=b", Prec::Bf16));
        assert!(parse_override("/scorer/*").is_err());
        assert!(parse_override("/x=int4").is_err());
        assert!(parse_override("=fp16").is_err());
    }

    #[test]
    fn policy_file_parsing() {
        let text = "[[override]]\nnodes = \"/gru/*\"\nprecision = \"fp16\"\n\n[[override]]\nnodes = \"/w/*\"\nprecision = \"f32\"\n";
        let o = parse_policy_toml(text, "p.toml").unwrap();
        assert_eq!(o.len(), 2);
        assert_eq!(o[1].prec, Prec::F32);
        assert!(parse_policy_toml(
            "[[override]]\nnodes = \"x\"\nprecision = \"int3\"\n",
            "p.toml"
        )
        .is_err());
        assert!(parse_policy_toml(
            "[[override]]\nnode = \"x\"\nprecision = \"fp16\"\n",
            "p.toml"
        )
        .is_err());
    }
}
