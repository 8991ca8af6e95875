//! Manual exploration (ignored): prints TinyDEVO reports per observer.
//! Env: `WHICH=patch|update|both`, `OBS=minmax,percentile:99.99,mse`,
//! `PREC='GLOB=TYPE;GLOB=TYPE'` (precision overrides, later wins).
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
                overrides: prec_overrides(),
                ..Default::default()
            };
            let cal = gapc_quant::calibrate(&gc, &calib, &mut |_, _| {}).unwrap();
            let qg = gapc_quant::quantize_transferred(&g, &gc, &cal, &opts).unwrap();
            let r = gapc_quant::evaluate(&g, &qg, &test, &mut |_, _| {}).unwrap();
            println!("=== {m} {o}\n{}", r.to_markdown());
        }
    }
}

/// `PREC='GLOB=TYPE;GLOB=TYPE'`: overrides, in order (later wins).
fn prec_overrides() -> Vec<gapc_quant::Override> {
    std::env::var("PREC")
        .unwrap_or_default()
        .split(';')
        .filter(|s| !s.is_empty())
        .map(|s| gapc_quant::policy::parse_override(s).unwrap())
        .collect()
}

/// One layer at a time: every node f32 except one
/// (each Conv of the patchifier in int8 in turn; `NORM=only`: each
/// InstanceNorm in fp16 instead; `NORM=fp16`: all InstanceNorms in fp16 as
/// well; `ONLY=/fnet` restricts to matching names). Prints the SQNR of that layer's own output
/// and of the model outputs, so the loss each layer adds alone is visible.
#[test]
#[ignore]
fn isolate_patchifier_layers() {
    use gapc_ir::Op;
    let g = common::load("onnx/tinydevo_240x180_patchifier.onnx", &[]);
    let calib = common::samples(&g, "data/evg_240x180/calib.npz");
    let test = common::samples(&g, "data/evg_240x180/test.npz");
    let obs: Observer = std::env::var("OBS")
        .unwrap_or_else(|_| "minmax".into())
        .parse()
        .unwrap();
    let cal = gapc_quant::calibrate(&g, &calib, &mut |_, _| {}).unwrap();
    let only = std::env::var("ONLY").unwrap_or_default();
    let norm = std::env::var("NORM").unwrap_or_default();
    for &n in g.order() {
        let node = g.node(n);
        if !matches!(node.op, Op::Conv(_) | Op::InstanceNorm { .. }) || !node.name.contains(&only) {
            continue;
        }
        if matches!(node.op, Op::InstanceNorm { .. }) && norm != "only" {
            continue;
        }
        let mut ov = vec![gapc_quant::policy::parse_override("*=f32").unwrap()];
        let want = if matches!(node.op, Op::Conv(_)) {
            "int8"
        } else {
            "fp16"
        };
        ov.push(gapc_quant::policy::parse_override(&format!("{}={want}", node.name)).unwrap());
        if norm == "fp16" {
            ov.push(gapc_quant::policy::parse_override("*InstanceNormalization=fp16").unwrap());
        }
        let opts = QuantOptions {
            observer: obs,
            overrides: ov,
            ..Default::default()
        };
        let a = gapc_quant::policy::assign(&g, &opts.overrides).unwrap();
        let qg = gapc_quant::quantize(&g, &cal, &a, &opts).unwrap();
        let r = gapc_quant::evaluate(&g, &qg, &test, &mut |_, _| {}).unwrap();
        let own = r.layers.iter().find(|e| e.node == node.name);
        let outs: Vec<String> = r
            .outputs
            .iter()
            .map(|o| format!("{} {:.2}", o.name, o.sqnr_db.unwrap_or(f64::INFINITY)))
            .collect();
        println!(
            "{:60} own {:6.2}  {}",
            node.name,
            own.and_then(|e| e.sqnr_db).unwrap_or(f64::INFINITY),
            outs.join("  ")
        );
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
