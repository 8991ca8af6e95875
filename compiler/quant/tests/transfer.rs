//! Calibrating the TinyDEVO update graph at the calibration data's edge count
//! (424) and quantizing it at other edge counts (1616: the test data, 4848:
//! what `gapc compile` builds).
mod common;
use gapc_ir::{Activation, DType, Graph, Op, Shape, Tensor, TensorType};
use gapc_quant::{
    calibrate, dims_of_samples, evaluate, quantize_transferred, QuantOptions, QuantizedGraph,
};
use std::collections::BTreeMap;

const MODEL: &str = "onnx/tinydevo_update.onnx";

/// name → (dtype, what produces it) for every used value; names are unique.
fn structure(g: &Graph) -> BTreeMap<String, (DType, String)> {
    let mut m = BTreeMap::new();
    for (v, val) in g.values.iter() {
        let what = match val.producer() {
            Some(n) => {
                let node = g.node(n);
                let ins: Vec<String> = node
                    .inputs
                    .iter()
                    .map(|i| i.map(|i| g.value(i).name.clone()).unwrap_or_default())
                    .collect();
                format!("{} {} [{}]", node.name, node.op.name(), ins.join(","))
            }
            None if g.const_data(v).is_some() => "const".into(),
            None if g.inputs.contains(&v) => "input".into(),
            None => continue,
        };
        assert!(
            m.insert(val.name.clone(), (val.ty.dtype, what)).is_none(),
            "value name '{}' is not unique",
            val.name
        );
    }
    m
}

/// The claim the transfer rests on: canonicalizing with other dims keeps
/// every value name and what computes it; the only difference is constant
/// folding of size-dependent values (at 4848 edges the four ConstantOfShape
/// zero tensors are too big to fold).
#[test]
fn value_names_are_stable_across_dim_bindings() {
    let base = structure(&common::load(MODEL, &[("edges", 424)]));
    for e in [1616, 4848] {
        let other = structure(&common::load(MODEL, &[("edges", e)]));
        assert_eq!(
            base.keys().collect::<Vec<_>>(),
            other.keys().collect::<Vec<_>>(),
            "edges={e}"
        );
        let mut differ = vec![];
        for (k, a) in &base {
            let b = &other[k];
            if a != b {
                assert_eq!(a.0, b.0, "{k}: dtype differs at edges={e}");
                assert_eq!(a.1, "const", "{k}: {a:?} vs {b:?} at edges={e}");
                assert!(b.1.contains("ConstantOfShape"), "{k}: {b:?}");
                differ.push(k.clone());
            }
        }
        assert_eq!(differ.len(), if e == 4848 { 4 } else { 0 }, "{differ:?}");
    }
}

/// Per node name its NodeQuant and per value name its storage.
fn params(qg: &QuantizedGraph) -> (BTreeMap<String, String>, BTreeMap<String, String>) {
    let g = &qg.graph;
    let nodes = g
        .order()
        .iter()
        .map(|&n| (g.node(n).name.clone(), format!("{:?}", qg.nodes[n])))
        .collect();
    let values = g
        .values
        .iter()
        .filter(|(v, _)| g.const_data(*v).is_none())
        .map(|(v, val)| (val.name.clone(), format!("{:?}", qg.values[v])))
        .collect();
    (nodes, values)
}

#[test]
fn update_graph_calibrated_at_424_edges_quantizes_at_4848() {
    let dims = dims_of_samples(
        &common::import(MODEL),
        &common::samples(
            &common::load(MODEL, &[("edges", 424)]),
            "data/tinydevo_update/calib.npz",
        ),
    )
    .unwrap();
    assert_eq!(dims, BTreeMap::from([("edges".to_string(), 424)]));
    let g424 = common::load(MODEL, &[("edges", 424)]);
    let calib = common::samples(&g424, "data/tinydevo_update/calib.npz");
    let cal = calibrate(&g424, &calib, &mut |_, _| {}).unwrap();
    let opts = QuantOptions::default();
    let g4848 = common::load(MODEL, &[("edges", 4848)]);
    let q4848 = quantize_transferred(&g4848, &g424, &cal, &opts).unwrap();
    let g1616 = common::load(MODEL, &[("edges", 1616)]);
    let q1616 = quantize_transferred(&g1616, &g424, &cal, &opts).unwrap();
    // Same integer parameters and storage everywhere, except the values of the
    // four ConstantOfShape nodes that exist only at 4848 (fp16 zeros).
    let (n48, v48) = params(&q4848);
    let (n16, v16) = params(&q1616);
    for (k, p) in &n16 {
        assert_eq!(Some(p), n48.get(k), "node {k}");
    }
    for (k, s) in &v16 {
        assert_eq!(Some(s), v48.get(k), "value {k}");
    }
    let extra: Vec<&String> = n48.keys().filter(|k| !n16.contains_key(*k)).collect();
    assert!(
        extra.len() == 4 && extra.iter().all(|k| k.contains("ConstantOfShape")),
        "{extra:?}"
    );
    // The report at the test data's dims is the one the old path gave: the
    // calibration used as it is, which was only valid because canonicalizing at
    // 424 and 1616 edges happens to number the values identically.
    let test = common::samples(&g1616, "data/tinydevo_update/test.npz");
    let r = evaluate(&g1616, &q1616, &test, &mut |_, _| {}).unwrap();
    assert_eq!(g424.values.len(), g1616.values.len());
    for (v, val) in g1616.values.iter() {
        assert_eq!(val.name, g424.value(v).name);
    }
    let a = gapc_quant::policy::assign(&g1616, &opts.overrides).unwrap();
    let old = gapc_quant::quantize(&g1616, &cal, &a, &opts).unwrap();
    let r_old = evaluate(&g1616, &old, &test, &mut |_, _| {}).unwrap();
    assert_eq!(r.to_markdown(), r_old.to_markdown());
    // Measured with the default policy (docs/quantization.md): net_out 31.22,
    // delta 27.30, weight 47.03 dB (with NE16-exact requantizer widths).
    let got: BTreeMap<&str, f64> = r
        .outputs
        .iter()
        .map(|o| (o.name.as_str(), o.sqnr_db.unwrap_or(f64::INFINITY)))
        .collect();
    for (name, want) in [("net_out", 31.22), ("delta", 27.30), ("weight", 47.03)] {
        assert!((got[name] - want).abs() < 0.006, "{name}: {got:?}");
    }
}

fn relu_chain(names: [&str; 2], op2: Op) -> Graph {
    let mut g = Graph::new("t");
    let ty = TensorType::new(DType::F32, Shape::known(&[1, 4]));
    let x = g.add_input("x", ty.clone());
    let h = g.add_value(names[0], ty.clone());
    let y = g.add_value(names[1], ty);
    g.add_node(
        "/a",
        Op::Unary(gapc_ir::UnaryOp::Relu),
        vec![Some(x)],
        vec![h],
    );
    g.add_node("/b", op2, vec![Some(h)], vec![y]);
    g.outputs.push(y);
    g
}

#[test]
fn missing_statistics_and_other_models_are_named() {
    let from = relu_chain(["h", "y"], Op::Identity);
    let sample = vec![(
        "x".to_string(),
        Tensor::from_f32(vec![1, 4], vec![-1.0, 0.5, 2.0, 3.0]).unwrap(),
    )];
    let cal = calibrate(&from, &[sample], &mut |_, _| {}).unwrap();
    let opts = QuantOptions::default();
    assert!(quantize_transferred(&from, &from, &cal, &opts).is_ok());
    // Two values renamed: both named in one error, with the node needing them.
    let to = relu_chain(["h2", "y2"], Op::Identity);
    let e = quantize_transferred(&to, &from, &cal, &opts)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("2 value(s)") && e.contains("'h2'") && e.contains("'y2'") && e.contains("/a"),
        "{e}"
    );
    // Run in fp16, they need no statistics.
    let opts16 = QuantOptions {
        overrides: vec![gapc_quant::policy::parse_override("*=fp16").unwrap()],
        ..QuantOptions::default()
    };
    assert!(quantize_transferred(&to, &from, &cal, &opts16).is_ok());
    // Same name, other producer op: not the same model.
    let other = relu_chain(
        ["h", "y"],
        Op::FullyConnected {
            activation: Activation::None,
        },
    );
    let e = quantize_transferred(&other, &from, &cal, &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("'y'") && e.contains("not the same model"), "{e}");
}
