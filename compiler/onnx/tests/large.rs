//! A ~5 MB model (one 1.3 M-element raw_data initializer plus a small typed
//! one) imports with every element intact. The elapsed time is printed
//! (run with `--release --nocapture` to see it); it is not asserted, timing
//! belongs in benchmarks.

mod common;
use common::*;
use gapc_onnx::{import, NoExternalData};
use std::time::Instant;

#[test]
fn five_megabyte_model_imports_intact() {
    let n = 5 * 1024 * 1024 / 4;
    let v: Vec<f32> = (0..n).map(|i| (i % 1000) as f32 * 0.001).collect();
    let m = M::new(17)
        .input(fvi("x", &[n as i64]))
        .init(f32_raw("w", &[n as i64], &v))
        .init(f32_tensor("b", &[1], &[0.5]))
        .node(node("Add", "a", &["x", "w"], &["s"], vec![]))
        .node(node("Add", "b", &["s", "b"], &["y"], vec![]))
        .output("y");
    let bytes = m.bytes();
    assert!(bytes.len() > 5_000_000);
    let t0 = Instant::now();
    let g = import(&bytes, &NoExternalData).unwrap().graph;
    let dt = t0.elapsed();
    println!(
        "imported {} bytes in {:.2} ms",
        bytes.len(),
        dt.as_secs_f64() * 1e3
    );
    let w = g.values.values().find(|x| x.name == "w").unwrap();
    assert_eq!(w.init.as_ref().unwrap().as_f32().unwrap(), &v[..]);
}
