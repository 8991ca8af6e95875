//! Binds symbolic dims to the values given with `--dim NAME=VALUE`.
//!
//! Every `Dim::Named` in the graph whose name is bound becomes `Known`. A
//! dim the model left unnamed is bound with a key `INPUT[AXIS]` (for example
//! `--dim 'x[0]=3'`), which also works for named and known input dims. A
//! graph input's first dim that is still named or unknown is taken to be the
//! batch and becomes 1 (the name, if any, is bound to 1 everywhere), with a
//! [`Notice`]. Any other unbound input dim is an error telling which flag to
//! pass. Names or unknown dims left on intermediate values become `Unknown`:
//! shape inference computes them.

use crate::{Notice, PassError};
use gapc_ir::{Dim, Graph};
use std::collections::{BTreeMap, BTreeSet};

pub const NAME: &str = "bind_dims";

pub fn run(g: &mut Graph, dims: &BTreeMap<String, usize>) -> Result<Vec<Notice>, PassError> {
    let model_names: BTreeSet<String> = g
        .values
        .values()
        .filter_map(|v| v.ty.shape.dims())
        .flatten()
        .filter_map(|d| match d {
            Dim::Named(s) => Some(s.clone()),
            _ => None,
        })
        .collect();
    let by_position = |key: &str| -> Option<(usize, usize)> {
        let (input, rest) = key.strip_suffix(']')?.rsplit_once('[')?;
        let axis: usize = rest.parse().ok()?;
        let i = g.inputs.iter().position(|&v| g.value(v).name == input)?;
        let rank = g.value(g.inputs[i]).ty.shape.rank()?;
        (axis < rank).then_some((i, axis))
    };
    let mut positional = Vec::new();
    for (name, &value) in dims {
        if let Some((i, axis)) = by_position(name) {
            positional.push((i, axis, value));
            continue;
        }
        if !model_names.contains(name) {
            return Err(PassError::UnknownDimName {
                name: name.clone(),
                known: model_names.iter().cloned().collect(),
            });
        }
    }

    // Positional bindings first: they turn an input dim into a known one
    // (and bind its name, if it has one).
    let mut bound = dims.clone();
    for (i, axis, value) in positional {
        let v = g.inputs[i];
        if let Some(ds) = g.value_mut(v).ty.shape.0.as_mut() {
            if let Dim::Named(s) = &ds[axis] {
                bound.insert(s.clone(), value);
            }
            ds[axis] = Dim::Known(value);
        }
    }
    let mut notices = Vec::new();
    for &v in &g.inputs {
        let val = g.value(v);
        let shape = val.ty.shape.dims().ok_or_else(|| PassError::UnknownRank {
            input: val.name.clone(),
        })?;
        for (axis, d) in shape.iter().enumerate() {
            let unbound = match d {
                Dim::Known(_) => None,
                Dim::Named(s) if bound.contains_key(s) => None,
                Dim::Named(s) => Some(s.clone()),
                Dim::Unknown => Some(format!("{}[{axis}]", val.name)),
            };
            let Some(dim) = unbound else { continue };
            let unnamed = matches!(d, Dim::Unknown);
            if axis == 0 {
                let what = if unnamed {
                    "is unknown".to_string()
                } else {
                    format!("'{dim}' is unbound")
                };
                notices.push(Notice {
                    pass: NAME,
                    message: format!(
                        "input '{}' dim 0 {what}; taken as the batch and bound to 1",
                        val.name
                    ),
                });
                if !unnamed {
                    bound.insert(dim, 1);
                }
            } else {
                return Err(PassError::UnboundDim {
                    input: val.name.clone(),
                    axis,
                    dim,
                });
            }
        }
    }

    let inputs = g.inputs.clone();
    for (v, val) in g.values.iter_mut() {
        let is_input = inputs.contains(&v);
        if let Some(ds) = val.ty.shape.0.as_mut() {
            for (axis, d) in ds.iter_mut().enumerate() {
                let new = match d {
                    Dim::Named(s) => match bound.get(s) {
                        Some(&n) => Dim::Known(n),
                        None => Dim::Unknown,
                    },
                    Dim::Unknown if is_input && axis == 0 => Dim::Known(1),
                    _ => continue,
                };
                *d = new;
            }
        }
    }
    Ok(notices)
}

#[cfg(test)]
mod tests {
    use super::*;
    use gapc_ir::{DType, Shape, TensorType};

    fn graph(dims: Vec<Dim>) -> Graph {
        let mut g = Graph::new("t");
        g.add_input("x", TensorType::new(DType::F32, Shape::from_dims(dims)));
        g
    }

    #[test]
    fn binds_named_and_defaults_batch() {
        let mut g = graph(vec![
            Dim::Named("batch".into()),
            Dim::Named("h".into()),
            Dim::Known(3),
        ]);
        let y = g.add_value(
            "y",
            TensorType::new(
                DType::F32,
                Shape::from_dims(vec![Dim::Named("batch".into()), Dim::Named("other".into())]),
            ),
        );
        let dims = BTreeMap::from([("h".to_string(), 7)]);
        let notes = run(&mut g, &dims).unwrap();
        assert_eq!(notes.len(), 1);
        assert!(notes[0].message.contains("'batch'"), "{}", notes[0].message);
        assert_eq!(g.value(g.inputs[0]).ty.shape, Shape::known(&[1, 7, 3]));
        assert_eq!(
            g.value(y).ty.shape,
            Shape::from_dims(vec![Dim::Known(1), Dim::Unknown])
        );
    }

    #[test]
    fn unknown_batch_becomes_one() {
        let mut g = graph(vec![Dim::Unknown, Dim::Known(4)]);
        let notes = run(&mut g, &BTreeMap::new()).unwrap();
        assert!(notes[0].message.contains("unknown"));
        assert_eq!(g.value(g.inputs[0]).ty.shape, Shape::known(&[1, 4]));
    }

    #[test]
    fn errors_name_the_flag_and_the_dims() {
        let mut g = graph(vec![Dim::Known(1), Dim::Named("w".into())]);
        let e = run(&mut g, &BTreeMap::new()).unwrap_err();
        assert!(matches!(&e, PassError::UnboundDim { axis: 1, .. }));
        assert!(e.to_string().contains("--dim w=VALUE"), "{e}");

        let mut g = graph(vec![Dim::Known(1), Dim::Named("w".into())]);
        let e = run(&mut g, &BTreeMap::from([("q".to_string(), 2)])).unwrap_err();
        assert!(e.to_string().contains("its dims are: w"), "{e}");

        let mut g = graph(vec![Dim::Known(1), Dim::Unknown]);
        let e = run(&mut g, &BTreeMap::new()).unwrap_err();
        assert!(e.to_string().contains("--dim x[1]=VALUE"), "{e}");
        run(&mut g, &BTreeMap::from([("x[1]".to_string(), 5)])).unwrap();
        assert_eq!(g.value(g.inputs[0]).ty.shape, Shape::known(&[1, 5]));
        // Out of range axis is not a binding of that input.
        let e = run(
            &mut graph(vec![Dim::Unknown]),
            &BTreeMap::from([("x[3]".to_string(), 5)]),
        );
        assert!(matches!(e, Err(PassError::UnknownDimName { .. })));
    }
}
