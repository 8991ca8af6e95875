//! gapc-rt (runtime-rs/), embedded: every emitted `OUT/rust/` carries the
//! runtime sources it was generated against in `gapc-rt/`, so the crate
//! builds offline on its own (`cargo build --offline`).

/// (path under `OUT/rust/`, contents), in a fixed order.
pub const FILES: &[(&str, &str)] = &[
    (
        "gapc-rt/Cargo.toml",
        include_str!("../../../templates/rust/gapc-rt.Cargo.toml"),
    ),
    (
        "gapc-rt/src/check.rs",
        include_str!("../../../runtime-rs/src/check.rs"),
    ),
    (
        "gapc-rt/src/convert.rs",
        include_str!("../../../runtime-rs/src/convert.rs"),
    ),
    (
        "gapc-rt/src/datamove.rs",
        include_str!("../../../runtime-rs/src/datamove.rs"),
    ),
    (
        "gapc-rt/src/error.rs",
        include_str!("../../../runtime-rs/src/error.rs"),
    ),
    (
        "gapc-rt/src/bcast.rs",
        include_str!("../../../runtime-rs/src/bcast.rs"),
    ),
    (
        "gapc-rt/src/bundle.rs",
        include_str!("../../../runtime-rs/src/bundle.rs"),
    ),
    (
        "gapc-rt/src/kernels_f16.rs",
        include_str!("../../../runtime-rs/src/kernels_f16.rs"),
    ),
    (
        "gapc-rt/src/kernels_i8.rs",
        include_str!("../../../runtime-rs/src/kernels_i8.rs"),
    ),
    (
        "gapc-rt/src/le.rs",
        include_str!("../../../runtime-rs/src/le.rs"),
    ),
    (
        "gapc-rt/src/lib.rs",
        include_str!("../../../runtime-rs/src/lib.rs"),
    ),
    (
        "gapc-rt/src/memory.rs",
        include_str!("../../../runtime-rs/src/memory.rs"),
    ),
    (
        "gapc-rt/src/ne16.rs",
        include_str!("../../../runtime-rs/src/ne16.rs"),
    ),
    (
        "gapc-rt/src/numerics/approx.rs",
        include_str!("../../../runtime-rs/src/numerics/approx.rs"),
    ),
    (
        "gapc-rt/src/numerics/float.rs",
        include_str!("../../../runtime-rs/src/numerics/float.rs"),
    ),
    (
        "gapc-rt/src/numerics/int8.rs",
        include_str!("../../../runtime-rs/src/numerics/int8.rs"),
    ),
    (
        "gapc-rt/src/numerics/mod.rs",
        include_str!("../../../runtime-rs/src/numerics/mod.rs"),
    ),
    (
        "gapc-rt/src/numerics/rows.rs",
        include_str!("../../../runtime-rs/src/numerics/rows.rs"),
    ),
    (
        "gapc-rt/src/split.rs",
        include_str!("../../../runtime-rs/src/split.rs"),
    ),
];

#[cfg(test)]
mod tests {
    /// Every source file of runtime-rs is shipped (a new module would
    /// otherwise break emitted crates only).
    #[test]
    fn every_runtime_rs_source_is_embedded() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../runtime-rs");
        let mut stack = vec![root.join("src")];
        let mut found = Vec::new();
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "rs") {
                    found.push(format!(
                        "gapc-rt/{}",
                        p.strip_prefix(&root).unwrap().display()
                    ));
                }
            }
        }
        for f in found {
            assert!(
                super::FILES.iter().any(|(p, _)| *p == f),
                "{f} is not embedded"
            );
        }
    }
}
