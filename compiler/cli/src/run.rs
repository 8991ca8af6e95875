//! `gapc run`: execute a model with the f32 reference interpreter.

use anyhow::{bail, Result};
use gapc_ir::{Graph, Tensor};

/// Checks that the given inputs are exactly the graph's, by name.
pub fn check_input_names(g: &Graph, inputs: &[(String, Tensor)]) -> Result<()> {
    let expected: Vec<&str> = g.inputs.iter().map(|&v| g.value(v).name.as_str()).collect();
    for (name, _) in inputs {
        if !expected.contains(&name.as_str()) {
            bail!(
                "--input {name}: the model has no input of that name; its inputs are: {}",
                expected.join(", ")
            );
        }
    }
    let missing: Vec<&str> = expected
        .iter()
        .copied()
        .filter(|e| !inputs.iter().any(|(n, _)| n == e))
        .collect();
    if !missing.is_empty() {
        bail!(
            "missing --input for: {} (give each as --input NAME=FILE.npy)",
            missing.join(", ")
        );
    }
    Ok(())
}

/// A file name for an output: ONNX names may contain '/' and ':'.
pub fn output_file_name(name: &str) -> String {
    let clean: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{clean}.npy")
}
