//! Precision overrides reach the quantized graph, and an assignment built
//! without the options' overrides is refused instead of silently ignored.

use gapc_ir::{Activation, DType, Graph, Op, Shape, Tensor, TensorType, ValueId};
use gapc_quant::policy::{assign, parse_override};
use gapc_quant::{calibrate, quantize, random_samples, run_reference, Prec, QuantOptions, Storage};

fn fc(g: &mut Graph, name: &str, x: ValueId, k: usize, n: usize, relu: bool) -> ValueId {
    let w: Vec<f32> = (0..n * k)
        .map(|i| ((i * 7 % 11) as f32 - 5.0) / 10.0)
        .collect();
    let w = g.add_const(
        format!("{name}.w"),
        Tensor::from_f32(vec![n, k], w).unwrap(),
    );
    let b = g.add_const(
        format!("{name}.b"),
        Tensor::from_f32(vec![n], vec![0.1; n]).unwrap(),
    );
    let y = g.add_value(
        format!("{name}.y"),
        TensorType::new(DType::F32, Shape::known(&[4, n])),
    );
    let activation = if relu {
        Activation::Relu
    } else {
        Activation::None
    };
    g.add_node(
        name,
        Op::FullyConnected { activation },
        vec![Some(x), Some(w), Some(b)],
        vec![y],
    );
    y
}

/// `/fnet/fc` → `/fnet/ln` (LayerNorm) → `/head/fc`.
fn graph() -> Graph {
    let mut g = Graph::new("ov");
    let x = g.add_input("x", TensorType::new(DType::F32, Shape::known(&[4, 8])));
    let h = fc(&mut g, "/fnet/fc", x, 8, 8, false);
    let gamma = g.add_const("gamma", Tensor::from_f32(vec![8], vec![1.0; 8]).unwrap());
    let beta = g.add_const("beta", Tensor::from_f32(vec![8], vec![0.0; 8]).unwrap());
    let n = g.add_value("ln.y", TensorType::new(DType::F32, Shape::known(&[4, 8])));
    g.add_node(
        "/fnet/ln",
        Op::LayerNorm {
            axis: -1,
            epsilon: 1e-5,
        },
        vec![Some(h), Some(gamma), Some(beta)],
        vec![n],
    );
    let y = fc(&mut g, "/head/fc", n, 8, 4, true);
    g.outputs.push(y);
    g
}

fn node(g: &Graph, name: &str) -> gapc_ir::NodeId {
    *g.order().iter().find(|&&n| g.node(n).name == name).unwrap()
}

#[test]
fn precision_override_reaches_the_quantized_graph() {
    let g = graph();
    let samples = random_samples(&g, 3).unwrap();
    let cal = calibrate(&g, &samples, &mut |_, _| {}).unwrap();
    let (f, head) = (node(&g, "/fnet/fc"), node(&g, "/head/fc"));
    // Default: an FC read only by a LayerNorm runs in fp16, the head in int8.
    let default = QuantOptions::default();
    let qd = quantize(&g, &cal, &assign(&g, &[]).unwrap(), &default).unwrap();
    assert_eq!(qd.prec[&f], Prec::Fp16);
    assert_eq!(qd.values[g.node(f).outputs[0]], Storage::F16);
    assert_eq!(qd.prec[&head], Prec::Int8);

    let opts = QuantOptions {
        overrides: vec![parse_override("/fnet/fc=int8").unwrap()],
        ..QuantOptions::default()
    };
    let a = assign(&g, &opts.overrides).unwrap();
    assert!(a.notices.is_empty(), "{:?}", a.notices);
    let qg = quantize(&g, &cal, &a, &opts).unwrap();
    assert_eq!(qg.prec[&f], Prec::Int8);
    assert!(matches!(
        qg.values[g.node(f).outputs[0]],
        Storage::Int8 { .. }
    ));
    assert_eq!(qg.prec[&head], Prec::Int8);
    // The override changes the computed result, not just the labels.
    let run = |q| {
        run_reference(q, &samples[0], &mut |_, _| {}).unwrap()[0]
            .1
            .clone()
    };
    assert_ne!(run(&qg), run(&qd));
}

#[test]
fn assignment_without_the_options_overrides_is_refused() {
    let g = graph();
    let cal = calibrate(&g, &random_samples(&g, 2).unwrap(), &mut |_, _| {}).unwrap();
    let opts = QuantOptions {
        overrides: vec![parse_override("/fnet/*=fp16").unwrap()],
        ..QuantOptions::default()
    };
    let stale = assign(&g, &[]).unwrap();
    let e = quantize(&g, &cal, &stale, &opts).unwrap_err().to_string();
    assert!(e.contains("policy::assign"), "{e}");
}
