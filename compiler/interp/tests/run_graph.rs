//! Whole-graph execution: input binding and checking, error attribution,
//! tracing, outputs in graph-output order, constants and passthroughs.

use gapc_interp::{run, run_traced, InterpError};
use gapc_ir::{BinaryOp, DType, Dim, Graph, Op, Shape, Tensor, TensorType, UnaryOp};

fn f32_ty(dims: Vec<Dim>) -> TensorType {
    TensorType::new(DType::F32, Shape::from_dims(dims))
}

/// y = relu(x + c), z = exp(y); outputs (z, y, x)
fn graph() -> Graph {
    let mut g = Graph::new("t");
    let x = g.add_input("x", f32_ty(vec![Dim::Named("N".into()), Dim::Known(2)]));
    let c = g.add_const("c", Tensor::from_f32(vec![2], vec![1.0, -10.0]).unwrap());
    let s = g.add_value("s", f32_ty(vec![Dim::Unknown, Dim::Known(2)]));
    let y = g.add_value("y", f32_ty(vec![Dim::Unknown, Dim::Known(2)]));
    let z = g.add_value("z", f32_ty(vec![Dim::Unknown, Dim::Known(2)]));
    g.add_node(
        "add",
        Op::Binary(BinaryOp::Add),
        vec![Some(x), Some(c)],
        vec![s],
    );
    g.add_node("relu", Op::Unary(UnaryOp::Relu), vec![Some(s)], vec![y]);
    g.add_node("exp", Op::Unary(UnaryOp::Exp), vec![Some(y)], vec![z]);
    g.outputs = vec![z, y, x];
    g
}

#[test]
fn runs_and_orders_outputs() {
    let x = Tensor::from_f32(vec![3, 2], vec![1.0, 2.0, -5.0, 20.0, 0.0, 0.0]).unwrap();
    let out = run(&graph(), &[("x".into(), x.clone())]).unwrap();
    let names: Vec<&str> = out.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["z", "y", "x"]);
    assert_eq!(out[1].1.as_f32().unwrap(), &[2.0, 0.0, 0.0, 10.0, 1.0, 0.0]);
    assert_eq!(out[0].1.as_f32().unwrap()[3], 10f32.exp());
    assert_eq!(out[2].1, x);
}

#[test]
fn traced_sees_every_node_in_order() {
    let g = graph();
    let x = Tensor::from_f32(vec![1, 2], vec![1.0, 2.0]).unwrap();
    let mut seen = Vec::new();
    run_traced(&g, &[("x".into(), x)], &mut |id, outs| {
        seen.push((g.node(id).name.clone(), outs.len(), outs[0].dims().to_vec()));
    })
    .unwrap();
    let names: Vec<&str> = seen.iter().map(|s| s.0.as_str()).collect();
    assert_eq!(names, ["add", "relu", "exp"]);
    assert!(seen.iter().all(|s| s.1 == 1 && s.2 == [1, 2]));
}

#[test]
fn input_checks_name_the_input() {
    let g = graph();
    let wrong_dim = Tensor::from_f32(vec![1, 3], vec![0.0; 3]).unwrap();
    match run(&g, &[("x".into(), wrong_dim)]) {
        Err(InterpError::InputMismatch {
            name,
            expected,
            got,
        }) => {
            assert_eq!(name, "x");
            assert_eq!(expected, "f32[N,2]");
            assert_eq!(got, "f32[1,3]");
        }
        other => panic!("{other:?}"),
    }
    let wrong_type = Tensor::from_i64(vec![1, 2], vec![0, 0]).unwrap();
    assert!(matches!(
        run(&g, &[("x".into(), wrong_type)]),
        Err(InterpError::InputMismatch { .. })
    ));
    assert!(matches!(run(&g, &[]), Err(InterpError::MissingInput(n)) if n == "x"));
}

#[test]
fn op_errors_are_attributed_to_the_node() {
    let mut g = Graph::new("t");
    let x = g.add_input("x", f32_ty(vec![Dim::Known(3)]));
    let i = g.add_const("i", Tensor::from_i64(vec![1], vec![7]).unwrap());
    let y = g.add_value("y", f32_ty(vec![Dim::Known(1)]));
    g.add_node(
        "/pick/Gather",
        Op::Gather { axis: 0 },
        vec![Some(x), Some(i)],
        vec![y],
    );
    g.outputs = vec![y];
    let x = Tensor::from_f32(vec![3], vec![0.0; 3]).unwrap();
    let e = run(&g, &[("x".into(), x)]).unwrap_err().to_string();
    assert!(e.starts_with("node #0 '/pick/Gather' (Gather):"), "{e}");
    assert!(e.contains("index 7"), "{e}");
}

#[test]
fn dropout_mask_output_and_constant_output() {
    let mut g = Graph::new("t");
    let x = g.add_input("x", f32_ty(vec![Dim::Known(2)]));
    let y = g.add_value("y", f32_ty(vec![Dim::Known(2)]));
    let m = g.add_value("m", TensorType::new(DType::Bool, Shape::known(&[2])));
    let k = g.add_const("k", Tensor::vec_i64(vec![4]));
    g.add_node("drop", Op::Dropout, vec![Some(x)], vec![y, m]);
    g.outputs = vec![m, k, y];
    let x = Tensor::from_f32(vec![2], vec![1.0, 2.0]).unwrap();
    let out = run(&g, &[("x".into(), x.clone())]).unwrap();
    assert_eq!(out[0].1.data(), &gapc_ir::Data::Bool(vec![true, true]));
    assert_eq!(out[1].1.as_i64().unwrap(), &[4]);
    assert_eq!(out[2].1, x);
}
