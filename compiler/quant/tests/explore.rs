//! Manual exploration (ignored): prints TinyDEVO reports per observer.
mod common;
use gapc_quant::{Observer, QuantOptions};

#[test]
#[ignore]
fn explore_tinydevo() {
    let which = std::env::var("WHICH").unwrap_or_else(|_| "both".into());
    let obs: Vec<Observer> = std::env::var("OBS")
        .unwrap_or_else(|_| "minmax,percentile:99.99,mse".into())
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let mut jobs = vec![];
    if which != "update" {
        jobs.push((
            "onnx/tinydevo_240x180_patchifier.onnx",
            vec![],
            "data/evg_240x180/calib.npz",
            "data/evg_240x180/test.npz",
        ));
    }
    if which != "patch" {
        jobs.push((
            "onnx/tinydevo_update.onnx",
            vec![("edges", 1616)],
            "data/tinydevo_update/calib.npz",
            "data/tinydevo_update/test.npz",
        ));
    }
    for (m, dims, c, t) in jobs {
        for o in &obs {
            let g = common::load(m, &dims);
            // Calibration data may have fewer edges than the test graph: calibrate on a graph bound to its dims.
            let calib_dims = if dims.is_empty() {
                vec![]
            } else {
                vec![("edges", 424)]
            };
            let gc = common::load(m, &calib_dims);
            let calib = common::samples(&gc, c);
            let test = common::samples(&g, t);
            let opts = QuantOptions {
                observer: *o,
                ..Default::default()
            };
            let cal = gapc_quant::calibrate(&gc, &calib, &mut |_, _| {}).unwrap();
            let a = gapc_quant::policy::assign(&g, &opts.overrides).unwrap();
            let qg = gapc_quant::quantize(&g, &cal, &a, &opts).unwrap();
            let r = gapc_quant::evaluate(&g, &qg, &test, &mut |_, _| {}).unwrap();
            println!("=== {m} {o}\n{}", r.to_markdown());
        }
    }
}

#[test]
#[ignore]
fn print_quantized_patchifier() {
    let g = common::load("onnx/tinydevo_240x180_patchifier.onnx", &[]);
    let calib = common::samples(&g, "data/evg_240x180/calib.npz");
    let cal = gapc_quant::calibrate(&g, &calib[..1], &mut |_, _| {}).unwrap();
    let opts = QuantOptions::default();
    let a = gapc_quant::policy::assign(&g, &opts.overrides).unwrap();
    let qg = gapc_quant::quantize(&g, &cal, &a, &opts).unwrap();
    let text = gapc_ir::print_graph(&qg.graph);
    for l in text.lines().filter(|l| !l.contains("const")).take(12) {
        println!("{l}");
    }
    for &n in qg.graph.order().iter().take(6) {
        println!("{:?} {:?}", qg.prec.get(&n), qg.nodes[n]);
    }
}
