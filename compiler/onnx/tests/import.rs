//! Op mappings, attribute normalisation, tensor decoding and every error
//! kind, on models built in Rust with the crate's prost types.

mod common;
use common::*;
use gapc_ir::{AutoPad, DType, Dim, Graph, Op, PadMode, ReduceOp, ScatterReduction, Shape};
use gapc_onnx::proto::{DataType, StringStringEntryProto, TensorProto};
use gapc_onnx::{import, DirExternalData, ImportError, Imported, NoExternalData};
use prost::Message;

fn ok(m: &M) -> Imported {
    match import(&m.bytes(), &NoExternalData) {
        Ok(i) => {
            gapc_ir::verify(&i.graph).unwrap();
            i
        }
        Err(e) => panic!("import failed: {e}"),
    }
}

fn err(m: &M) -> String {
    match import(&m.bytes(), &NoExternalData) {
        Ok(_) => panic!("import succeeded"),
        Err(e) => e.to_string(),
    }
}

/// The single live node's op and its inputs' constant data (if any).
fn only_op(g: &Graph) -> (Op, Vec<Option<Vec<i64>>>) {
    assert_eq!(g.order().len(), 1, "{}", gapc_ir::print_graph(g));
    let n = g.node(g.order()[0]);
    let consts = n
        .inputs
        .iter()
        .map(|i| {
            i.and_then(|v| g.const_data(v))
                .and_then(|t| t.data().to_i64_vec())
        })
        .collect();
    (n.op.clone(), consts)
}

#[test]
fn conv_attributes_and_kernel_from_weight() {
    let w = f32_tensor("w", &[4, 3, 3, 5], &vec![0.5; 4 * 3 * 3 * 5]);
    let n = node(
        "Conv",
        "/conv1/Conv",
        &["x", "w"],
        &["y"],
        vec![
            attr_ints("pads", &[1, 2, 3, 4]),
            attr_ints("strides", &[2, 1]),
            attr_int("group", 1),
        ],
    );
    let g = ok(&one_node(13, n, vec![w])).graph;
    let (op, _) = only_op(&g);
    let Op::Conv(c) = op else { panic!("{op:?}") };
    assert_eq!(c.kernel, [3, 5]);
    assert_eq!(c.pads, [1, 2, 3, 4]); // [top, left, bottom, right]
    assert_eq!(c.strides, [2, 1]);
    assert_eq!(c.dilations, [1, 1]);
    assert_eq!(c.auto_pad, AutoPad::NotSet);
    assert_eq!(g.node(g.order()[0]).inputs.len(), 2);

    let n = node(
        "Conv",
        "c",
        &["x", "w", ""],
        &["y"],
        vec![
            attr_str("auto_pad", "SAME_UPPER"),
            attr_ints("kernel_shape", &[3, 5]),
        ],
    );
    let w = f32_tensor("w", &[4, 3, 3, 5], &vec![0.5; 180]);
    let g = ok(&one_node(13, n, vec![w])).graph;
    let Op::Conv(c) = only_op(&g).0 else { panic!() };
    assert_eq!(c.auto_pad, AutoPad::SameUpper);
    // the absent trailing bias is dropped
    assert_eq!(g.node(g.order()[0]).inputs.len(), 2);
}

#[test]
fn conv_kernel_mismatch_and_1d_are_errors() {
    let w = f32_tensor("w", &[4, 3, 3, 3], &vec![0.5; 108]);
    let n = node(
        "Conv",
        "c",
        &["x", "w"],
        &["y"],
        vec![attr_ints("kernel_shape", &[5, 5])],
    );
    let e = err(&one_node(13, n, vec![w]));
    assert!(e.contains("node #0 'c' (Conv): attribute 'kernel_shape' is [5, 5] but the weight's kernel is [3, 3]"), "{e}");
    let n = node(
        "Conv",
        "c",
        &["x", "w"],
        &["y"],
        vec![attr_ints("kernel_shape", &[3])],
    );
    let e = err(&one_node(
        13,
        n,
        vec![f32_tensor("w", &[4, 3, 3], &[0.0; 36])],
    ));
    assert!(e.contains("gapc supports only 2-D"), "{e}");
}

#[test]
fn elementwise_and_simple_ops_map() {
    let cases: &[(&str, &str)] = &[
        ("Add", "Add"),
        ("Sub", "Sub"),
        ("Mul", "Mul"),
        ("Div", "Div"),
        ("Pow", "Pow"),
        ("Equal", "Equal"),
        ("MatMul", "MatMul"),
    ];
    for (onnx, ir) in cases {
        let m = M::new(14)
            .input(fvi("a", &[2, 3]))
            .input(fvi("b", &[2, 3]))
            .node(node(onnx, "n", &["a", "b"], &["y"], vec![]))
            .output("y");
        let g = ok(&m).graph;
        assert_eq!(only_op(&g).0.name(), *ir);
    }
    for u in [
        "Relu",
        "Sigmoid",
        "Tanh",
        "Exp",
        "Sqrt",
        "Not",
        "Identity",
        "GlobalAveragePool",
    ] {
        let g = ok(&one_node(13, node(u, "n", &["x"], &["y"], vec![]), vec![])).graph;
        assert_eq!(only_op(&g).0.name(), u);
    }
    // Equal and Not produce bool, Shape int64
    let m = M::new(13)
        .input(fvi("a", &[2]))
        .node(node("Equal", "e", &["a", "a"], &["eq"], vec![]))
        .node(node("Not", "n", &["eq"], &["y"], vec![]))
        .node(node("Shape", "s", &["a"], &["z"], vec![]))
        .output("y")
        .output("z");
    let g = ok(&m).graph;
    assert_eq!(g.value(g.outputs[0]).ty.dtype, DType::Bool);
    assert_eq!(g.value(g.outputs[1]).ty.dtype, DType::I64);
}

#[test]
fn attribute_defaults() {
    let g = ok(&one_node(
        13,
        node("LeakyRelu", "n", &["x"], &["y"], vec![]),
        vec![],
    ))
    .graph;
    assert_eq!(only_op(&g).0, Op::LeakyRelu { alpha: 0.01 });
    let g = ok(&one_node(
        13,
        node("HardSigmoid", "n", &["x"], &["y"], vec![]),
        vec![],
    ))
    .graph;
    assert_eq!(
        only_op(&g).0,
        Op::HardSigmoid {
            alpha: 0.2,
            beta: 0.5
        }
    );
    let g = ok(&one_node(
        14,
        node("HardSwish", "n", &["x"], &["y"], vec![]),
        vec![],
    ))
    .graph;
    assert_eq!(only_op(&g).0, Op::HardSwish);
    let g = ok(&one_node(
        13,
        node("Flatten", "n", &["x"], &["y"], vec![]),
        vec![],
    ))
    .graph;
    assert_eq!(only_op(&g).0, Op::Flatten { axis: 1 });
    let g = ok(&one_node(
        13,
        node("Gather", "n", &["x", "i"], &["y"], vec![]),
        vec![i64_tensor("i", &[1], &[0])],
    ))
    .graph;
    assert_eq!(only_op(&g).0, Op::Gather { axis: 0 });
    let g = ok(&one_node(
        17,
        node("LayerNormalization", "n", &["x", "s"], &["y"], vec![]),
        vec![f32_tensor("s", &[8], &[1.0; 8])],
    ))
    .graph;
    assert_eq!(
        only_op(&g).0,
        Op::LayerNorm {
            axis: -1,
            epsilon: 1e-5
        }
    );
    let gemm = node(
        "Gemm",
        "n",
        &["a", "b"],
        &["y"],
        vec![attr_int("transB", 1), attr_float("alpha", 2.0)],
    );
    let m = M::new(13)
        .input(fvi("a", &[2, 3]))
        .input(fvi("b", &[4, 3]))
        .node(gemm)
        .output("y");
    let Op::Gemm(ga) = only_op(&ok(&m).graph).0 else {
        panic!()
    };
    assert_eq!(
        (ga.alpha, ga.beta, ga.trans_a, ga.trans_b),
        (2.0, 1.0, false, true)
    );
    let g = ok(&one_node(
        13,
        node("Transpose", "n", &["x"], &["y"], vec![]),
        vec![],
    ))
    .graph;
    assert_eq!(only_op(&g).0, Op::Transpose { perm: None });
    let g = ok(&one_node(
        13,
        node(
            "Transpose",
            "n",
            &["x"],
            &["y"],
            vec![attr_ints("perm", &[0, 2, 3, 1])],
        ),
        vec![],
    ))
    .graph;
    assert_eq!(
        only_op(&g).0,
        Op::Transpose {
            perm: Some(vec![0, 2, 3, 1])
        }
    );
    let e = err(&one_node(
        13,
        node(
            "Transpose",
            "n",
            &["x"],
            &["y"],
            vec![attr_ints("perm", &[0, 0, 3, 1])],
        ),
        vec![],
    ));
    assert!(e.contains("is not a permutation"), "{e}");
}

#[test]
fn pools_and_norms() {
    let mp = node(
        "MaxPool",
        "p",
        &["x"],
        &["y"],
        vec![
            attr_ints("kernel_shape", &[2, 2]),
            attr_ints("strides", &[2, 2]),
            attr_int("ceil_mode", 1),
        ],
    );
    let Op::MaxPool(p) = only_op(&ok(&one_node(12, mp, vec![])).graph).0 else {
        panic!()
    };
    assert_eq!(
        (p.kernel, p.strides, p.ceil_mode, p.count_include_pad),
        ([2, 2], [2, 2], true, false)
    );
    let ap = node(
        "AveragePool",
        "p",
        &["x"],
        &["y"],
        vec![
            attr_ints("kernel_shape", &[3, 3]),
            attr_ints("pads", &[1, 1, 1, 1]),
            attr_int("count_include_pad", 1),
        ],
    );
    let Op::AveragePool(p) = only_op(&ok(&one_node(12, ap, vec![])).graph).0 else {
        panic!()
    };
    assert_eq!((p.pads, p.count_include_pad), ([1, 1, 1, 1], true));
    let e = err(&one_node(
        12,
        node("MaxPool", "p", &["x"], &["y"], vec![]),
        vec![],
    ));
    assert_eq!(
        e,
        "node #0 'p' (MaxPool): required attribute 'kernel_shape' is missing"
    );
    let e = err(&one_node(
        12,
        node(
            "MaxPool",
            "p",
            &["x"],
            &["y", "idx"],
            vec![attr_ints("kernel_shape", &[2, 2])],
        ),
        vec![],
    ));
    assert!(e.contains("Indices"), "{e}");

    let c = |n: &str| f32_tensor(n, &[3], &[1.0, 1.0, 1.0]);
    let bn = node(
        "BatchNormalization",
        "bn",
        &["x", "s", "b", "m", "v"],
        &["y"],
        vec![attr_float("epsilon", 1e-3), attr_float("momentum", 0.9)],
    );
    let g = ok(&one_node(15, bn, vec![c("s"), c("b"), c("m"), c("v")])).graph;
    assert_eq!(
        only_op(&g).0,
        Op::BatchNorm {
            epsilon: 1e-3,
            layout: gapc_ir::Layout::Nchw
        }
    );
    let bn = node(
        "BatchNormalization",
        "bn",
        &["x", "s", "b", "m", "v"],
        &["y", "rm", "rv"],
        vec![],
    );
    let e = err(&one_node(15, bn, vec![c("s"), c("b"), c("m"), c("v")]));
    assert!(
        e.starts_with("node #0 'bn' (BatchNormalization): output #1")
            && e.contains("training-mode"),
        "{e}"
    );
    let bn = node(
        "BatchNormalization",
        "bn",
        &["x", "s", "b", "m", "v"],
        &["y"],
        vec![attr_int("training_mode", 1)],
    );
    assert!(err(&one_node(15, bn, vec![c("s"), c("b"), c("m"), c("v")])).contains("training_mode"));
    let ln = node(
        "LayerNormalization",
        "ln",
        &["x", "s"],
        &["y", "mean"],
        vec![],
    );
    assert!(
        err(&one_node(17, ln, vec![f32_tensor("s", &[8], &[1.0; 8])])).contains("Mean/InvStdDev")
    );
    let inorm = node(
        "InstanceNormalization",
        "in",
        &["x", "s", "b"],
        &["y"],
        vec![],
    );
    assert_eq!(
        only_op(&ok(&one_node(13, inorm, vec![c("s"), c("b")])).graph)
            .0
            .name(),
        "InstanceNormalization"
    );
}

#[test]
fn softmax_legacy_before_opset_13() {
    let g = ok(&one_node(
        11,
        node("Softmax", "s", &["x"], &["y"], vec![]),
        vec![],
    ))
    .graph;
    assert_eq!(
        only_op(&g).0,
        Op::Softmax {
            axis: 1,
            legacy_2d: true
        }
    );
    let g = ok(&one_node(
        13,
        node("Softmax", "s", &["x"], &["y"], vec![]),
        vec![],
    ))
    .graph;
    assert_eq!(
        only_op(&g).0,
        Op::Softmax {
            axis: -1,
            legacy_2d: false
        }
    );
}

#[test]
fn squeeze_axes_attribute_becomes_input() {
    let g = ok(&one_node(
        11,
        node(
            "Squeeze",
            "s",
            &["x"],
            &["y"],
            vec![attr_ints("axes", &[0])],
        ),
        vec![],
    ))
    .graph;
    let (op, consts) = only_op(&g);
    assert_eq!(op, Op::Squeeze);
    assert_eq!(consts, vec![None, Some(vec![0])]);
    // opset 13: axes is an input
    let g = ok(&one_node(
        13,
        node("Squeeze", "s", &["x", "ax"], &["y"], vec![]),
        vec![i64_tensor("ax", &[1], &[0])],
    ))
    .graph;
    assert_eq!(only_op(&g).1, vec![None, Some(vec![0])]);
    // no axes at all: squeeze every 1
    let g = ok(&one_node(
        11,
        node("Squeeze", "s", &["x"], &["y"], vec![]),
        vec![],
    ))
    .graph;
    assert_eq!(g.node(g.order()[0]).inputs.len(), 1);
    // the attribute form at opset 13 is an error
    let e = err(&one_node(
        13,
        node(
            "Squeeze",
            "s",
            &["x"],
            &["y"],
            vec![attr_ints("axes", &[0])],
        ),
        vec![],
    ));
    assert!(e.contains("from opset 13 on axes are input #1"), "{e}");
    // Unsqueeze needs axes
    let g = ok(&one_node(
        12,
        node(
            "Unsqueeze",
            "u",
            &["x"],
            &["y"],
            vec![attr_ints("axes", &[0, 4])],
        ),
        vec![],
    ))
    .graph;
    assert_eq!(only_op(&g).1, vec![None, Some(vec![0, 4])]);
    let e = err(&one_node(
        12,
        node("Unsqueeze", "u", &["x"], &["y"], vec![]),
        vec![],
    ));
    assert_eq!(
        e,
        "node #0 'u' (Unsqueeze): required attribute 'axes' is missing"
    );
    let e = err(&one_node(
        13,
        node("Unsqueeze", "u", &["x"], &["y"], vec![]),
        vec![],
    ));
    assert_eq!(
        e,
        "node #0 'u' (Unsqueeze): required input #1 (axes) is missing"
    );
}

#[test]
fn reduce_axes_attribute_until_opset_18() {
    let rm = |opset| {
        one_node(
            opset,
            node(
                "ReduceMean",
                "r",
                &["x"],
                &["y"],
                vec![attr_ints("axes", &[2, 3]), attr_int("keepdims", 0)],
            ),
            vec![],
        )
    };
    let (op, consts) = only_op(&ok(&rm(17)).graph);
    let Op::Reduce(r) = op else { panic!() };
    assert_eq!(
        (r.op, r.keepdims, r.noop_with_empty_axes),
        (ReduceOp::Mean, false, false)
    );
    assert_eq!(consts, vec![None, Some(vec![2, 3])]);
    assert!(err(&rm(18)).contains("from opset 18 on axes are input #1"));
    let g = ok(&one_node(
        18,
        node("ReduceMean", "r", &["x", "ax"], &["y"], vec![]),
        vec![i64_tensor("ax", &[2], &[2, 3])],
    ))
    .graph;
    let (Op::Reduce(r), consts) = only_op(&g) else {
        panic!()
    };
    assert!(r.keepdims);
    assert_eq!(consts, vec![None, Some(vec![2, 3])]);
    // ReduceSum switched at 13
    let g = ok(&one_node(
        12,
        node(
            "ReduceSum",
            "r",
            &["x"],
            &["y"],
            vec![attr_ints("axes", &[1])],
        ),
        vec![],
    ))
    .graph;
    assert_eq!(only_op(&g).1, vec![None, Some(vec![1])]);
    assert!(err(&one_node(
        13,
        node(
            "ReduceSum",
            "r",
            &["x"],
            &["y"],
            vec![attr_ints("axes", &[1])]
        ),
        vec![]
    ))
    .contains("opset 13"));
    let g = ok(&one_node(
        13,
        node(
            "ReduceMax",
            "r",
            &["x"],
            &["y"],
            vec![attr_ints("axes", &[1])],
        ),
        vec![],
    ))
    .graph;
    assert!(matches!(only_op(&g).0, Op::Reduce(r) if r.op == ReduceOp::Max));
}

#[test]
fn shape_ops_and_data_movement() {
    let g = ok(&one_node(
        15,
        node(
            "Shape",
            "s",
            &["x"],
            &["y"],
            vec![attr_int("start", 1), attr_int("end", -1)],
        ),
        vec![],
    ))
    .graph;
    assert_eq!(
        only_op(&g).0,
        Op::Shape {
            start: 1,
            end: Some(-1)
        }
    );
    let g = ok(&one_node(
        14,
        node(
            "Reshape",
            "r",
            &["x", "s"],
            &["y"],
            vec![attr_int("allowzero", 1)],
        ),
        vec![i64_tensor("s", &[2], &[1, -1])],
    ))
    .graph;
    assert_eq!(only_op(&g).0, Op::Reshape { allowzero: true });
    let m = M::new(13)
        .input(fvi("a", &[2]))
        .input(fvi("b", &[3]))
        .node(node(
            "Concat",
            "c",
            &["a", "b"],
            &["y"],
            vec![attr_int("axis", 0)],
        ))
        .output("y");
    assert_eq!(only_op(&ok(&m).graph).0, Op::Concat { axis: 0 });
    let sl = node("Slice", "s", &["x", "st", "en", "", "stp"], &["y"], vec![]);
    let g = ok(&one_node(
        13,
        sl,
        vec![
            i64_tensor("st", &[1], &[0]),
            i64_tensor("en", &[1], &[2]),
            i64_tensor("stp", &[1], &[1]),
        ],
    ))
    .graph;
    let n = g.node(g.order()[0]);
    assert_eq!(n.op, Op::Slice);
    assert_eq!(n.inputs.len(), 5);
    assert!(n.inputs[3].is_none());
    let ex = node("Expand", "e", &["x", "s"], &["y"], vec![]);
    assert_eq!(
        only_op(&ok(&one_node(13, ex, vec![i64_tensor("s", &[1], &[8])])).graph).0,
        Op::Expand
    );
    let m = M::new(13)
        .input(vi("c", DataType::Bool, &[D::V(2)]))
        .input(fvi("a", &[2]))
        .input(fvi("b", &[2]))
        .node(node("Where", "w", &["c", "a", "b"], &["y"], vec![]))
        .output("y");
    let g = ok(&m).graph;
    assert_eq!(only_op(&g).0, Op::Where);
    assert_eq!(g.value(g.outputs[0]).ty.dtype, DType::F32);
}

#[test]
fn scatter_reductions_follow_opset() {
    let sc = |opset, red: &str| {
        let mut attrs = vec![attr_int("axis", 1)];
        if !red.is_empty() {
            attrs.push(attr_str("reduction", red));
        }
        one_node(
            opset,
            node("ScatterElements", "s", &["x", "i", "u"], &["y"], attrs),
            vec![i64_tensor("i", &[1], &[0]), f32_tensor("u", &[1], &[1.0])],
        )
    };
    assert_eq!(
        only_op(&ok(&sc(13, "")).graph).0,
        Op::ScatterElements {
            axis: 1,
            reduction: ScatterReduction::None
        }
    );
    assert_eq!(
        only_op(&ok(&sc(16, "mul")).graph).0,
        Op::ScatterElements {
            axis: 1,
            reduction: ScatterReduction::Mul
        }
    );
    assert_eq!(
        only_op(&ok(&sc(18, "min")).graph).0,
        Op::ScatterElements {
            axis: 1,
            reduction: ScatterReduction::Min
        }
    );
    let e = err(&sc(16, "max"));
    assert_eq!(e, "node #0 's' (ScatterElements): attribute 'reduction' 'max' needs opset 18, the model has opset 16");
    assert!(err(&sc(13, "add")).contains("needs opset 16"));
}

#[test]
fn clip_pad_cast_dropout() {
    let g = ok(&one_node(
        13,
        node("Clip", "c", &["x", "", "mx"], &["y"], vec![]),
        vec![f32_tensor("mx", &[], &[6.0])],
    ))
    .graph;
    let n = g.node(g.order()[0]);
    assert_eq!(n.op, Op::Clip);
    assert!(n.inputs[1].is_none() && n.inputs[2].is_some());
    let g = ok(&one_node(
        13,
        node("Clip", "c", &["x", "", ""], &["y"], vec![]),
        vec![],
    ))
    .graph;
    assert_eq!(g.node(g.order()[0]).inputs.len(), 1);

    let pads = i64_tensor("p", &[8], &[0, 0, 1, 1, 0, 0, 1, 1]);
    let g = ok(&one_node(
        13,
        node(
            "Pad",
            "p",
            &["x", "p"],
            &["y"],
            vec![attr_str("mode", "reflect")],
        ),
        vec![pads.clone()],
    ))
    .graph;
    assert_eq!(
        only_op(&g).0,
        Op::Pad {
            mode: PadMode::Reflect
        }
    );
    let e = err(&one_node(
        13,
        node(
            "Pad",
            "p",
            &["x", "p"],
            &["y"],
            vec![attr_str("mode", "wrap")],
        ),
        vec![pads],
    ));
    assert!(e.contains("'wrap' is not supported"), "{e}");

    let g = ok(&one_node(
        13,
        node(
            "Cast",
            "c",
            &["x"],
            &["y"],
            vec![attr_int("to", DataType::Float16 as i64)],
        ),
        vec![],
    ))
    .graph;
    assert_eq!(only_op(&g).0, Op::Cast { to: DType::F16 });
    assert_eq!(g.value(g.outputs[0]).ty.dtype, DType::F16);
    let e = err(&one_node(
        13,
        node(
            "Cast",
            "c",
            &["x"],
            &["y"],
            vec![attr_int("to", DataType::String as i64)],
        ),
        vec![],
    ));
    assert!(e.contains("attribute 'to'") && e.contains("STRING"), "{e}");
    assert_eq!(
        err(&one_node(
            13,
            node("Cast", "c", &["x"], &["y"], vec![]),
            vec![]
        )),
        "node #0 'c' (Cast): required attribute 'to' is missing"
    );

    let g = ok(&one_node(
        13,
        node("Dropout", "d", &["x"], &["y", "mask"], vec![]),
        vec![],
    ))
    .graph;
    let n = g.node(g.order()[0]);
    assert_eq!(n.outputs.len(), 2);
    assert_eq!(g.value(n.outputs[1]).ty.dtype, DType::Bool);
    let g = ok(&one_node(
        13,
        node("Dropout", "d", &["x"], &["y", ""], vec![]),
        vec![],
    ))
    .graph;
    assert_eq!(g.node(g.order()[0]).outputs.len(), 1);
}

#[test]
fn constants_become_values() {
    let mut m = M::new(13).input(fvi("x", &[2]));
    m = m
        .node(node(
            "Constant",
            "k1",
            &[],
            &["c1"],
            vec![attr_tensor("value", f32_tensor("", &[2], &[1.0, 2.0]))],
        ))
        .node(node(
            "Constant",
            "k2",
            &[],
            &["c2"],
            vec![attr_float("value_float", 3.0)],
        ))
        .node(node(
            "Constant",
            "k3",
            &[],
            &["c3"],
            vec![attr_ints("value_ints", &[4, 5])],
        ))
        .node(node(
            "Constant",
            "k4",
            &[],
            &["c4"],
            vec![attr_int("value_int", 6)],
        ))
        .node(node(
            "Constant",
            "k5",
            &[],
            &["c5"],
            vec![attr_floats("value_floats", &[7.0])],
        ))
        .node(node("Add", "a", &["x", "c1"], &["y"], vec![]))
        .node(node("ConstantOfShape", "cs", &["c3"], &["z"], vec![]))
        .output("y")
        .output("z")
        .output("c2")
        .output("c4")
        .output("c5");
    let g = ok(&m).graph;
    assert_eq!(g.order().len(), 2);
    let val = |name: &str| {
        g.values
            .values()
            .find(|v| v.name == name)
            .unwrap()
            .init
            .clone()
            .unwrap()
    };
    assert_eq!(val("c1").as_f32(), Some(&[1.0f32, 2.0][..]));
    assert_eq!(val("c2").dims(), &[] as &[usize]);
    assert_eq!(val("c3").as_i64(), Some(&[4i64, 5][..]));
    assert_eq!(val("c4").as_i64(), Some(&[6i64][..]));
    assert_eq!(val("c5").dims(), &[1]);
    let cs = g.node(g.order()[1]);
    let Op::ConstantOfShape { value } = &cs.op else {
        panic!()
    };
    assert_eq!(value.as_f32(), Some(&[0.0f32][..]));

    let e = err(&M::new(13)
        .node(node(
            "Constant",
            "k",
            &[],
            &["c"],
            vec![attr_str("value_string", "hi")],
        ))
        .output("c"));
    assert!(
        e.starts_with("node #0 'k' (Constant): attribute 'value_string' is not supported"),
        "{e}"
    );
    let e = err(&M::new(13)
        .node(node("Constant", "k", &[], &["c"], vec![]))
        .output("c"));
    assert!(e.contains("has none of the attributes"), "{e}");
}

#[test]
fn raw_data_and_typed_fields_agree() {
    let v: Vec<f32> = (0..12).map(|i| i as f32 * 0.25 - 1.0).collect();
    let typed = ok(&one_node(
        13,
        node("Add", "a", &["x", "w"], &["y"], vec![]),
        vec![f32_tensor("w", &[3, 4], &v)],
    ))
    .graph;
    let raw = ok(&one_node(
        13,
        node("Add", "a", &["x", "w"], &["y"], vec![]),
        vec![f32_raw("w", &[3, 4], &v)],
    ))
    .graph;
    let get = |g: &Graph| {
        g.values
            .values()
            .find(|x| x.name == "w")
            .unwrap()
            .init
            .clone()
            .unwrap()
    };
    assert_eq!(get(&typed), get(&raw));
    assert_eq!(get(&raw).as_f32().unwrap(), &v[..]);

    // narrow types travel in int32_data; f16 as bit patterns
    let t = TensorProto {
        name: "h".into(),
        dims: vec![2],
        data_type: DataType::Float16 as i32,
        int32_data: vec![0x3c00, 0xc000],
        ..Default::default()
    };
    let i8t = TensorProto {
        name: "b".into(),
        dims: vec![3],
        data_type: DataType::Int8 as i32,
        int32_data: vec![-1, 127, -128],
        ..Default::default()
    };
    let i8raw = TensorProto {
        name: "c".into(),
        dims: vec![3],
        data_type: DataType::Int8 as i32,
        raw_data: vec![0xff, 0x7f, 0x80],
        ..Default::default()
    };
    let i64raw = TensorProto {
        name: "d".into(),
        dims: vec![2],
        data_type: DataType::Int64 as i32,
        raw_data: [-2i64, 3].iter().flat_map(|x| x.to_le_bytes()).collect(),
        ..Default::default()
    };
    let m = M::new(13)
        .init(t)
        .init(i8t)
        .init(i8raw)
        .init(i64raw)
        .input(fvi("x", &[1]))
        .node(node("Identity", "i", &["x"], &["y"], vec![]))
        .output("y")
        .output("h")
        .output("b")
        .output("c")
        .output("d");
    let g = ok(&m).graph;
    let get = |n: &str| {
        g.values
            .values()
            .find(|x| x.name == n)
            .unwrap()
            .init
            .clone()
            .unwrap()
    };
    assert_eq!(get("h").data().to_f64_vec(), vec![1.0, -2.0]);
    assert_eq!(get("b").data(), get("c").data());
    assert_eq!(get("b").data().to_i64_vec(), Some(vec![-1, 127, -128]));
    assert_eq!(get("d").as_i64(), Some(&[-2i64, 3][..]));
}

#[test]
fn external_data_is_read_relative_to_the_model_dir() {
    let dir = tempfile::tempdir().unwrap();
    let v: Vec<f32> = (0..6).map(|i| i as f32).collect();
    let mut bytes = vec![0u8; 16]; // data starts at offset 16
    bytes.extend(v.iter().flat_map(|x| x.to_le_bytes()));
    std::fs::write(dir.path().join("w.bin"), &bytes).unwrap();
    let ext = |loc: &str, offset: &str| TensorProto {
        name: "w".into(),
        dims: vec![2, 3],
        data_type: DataType::Float as i32,
        data_location: 1,
        external_data: vec![
            StringStringEntryProto {
                key: "location".into(),
                value: loc.into(),
            },
            StringStringEntryProto {
                key: "offset".into(),
                value: offset.into(),
            },
            StringStringEntryProto {
                key: "length".into(),
                value: "24".into(),
            },
        ],
        ..Default::default()
    };
    let m = |t| {
        M::new(13)
            .input(fvi("x", &[2, 3]))
            .init(t)
            .node(node("Add", "a", &["x", "w"], &["y"], vec![]))
            .output("y")
    };
    let src = DirExternalData::new(dir.path());
    let g = import(&m(ext("w.bin", "16")).bytes(), &src).unwrap().graph;
    let w = g
        .values
        .values()
        .find(|x| x.name == "w")
        .unwrap()
        .init
        .clone()
        .unwrap();
    assert_eq!(w.as_f32().unwrap(), &v[..]);

    let e = import(&m(ext("w.bin", "40")).bytes(), &src)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("initializer 'w': external data:") && e.contains("24 bytes at offset 40"),
        "{e}"
    );
    let e = import(&m(ext("../w.bin", "0")).bytes(), &src)
        .unwrap_err()
        .to_string();
    assert!(e.contains("leaves the model directory"), "{e}");
    let e = import(&m(ext("/etc/passwd", "0")).bytes(), &src)
        .unwrap_err()
        .to_string();
    assert!(e.contains("absolute path"), "{e}");
    let e = import(&m(ext("w.bin", "16")).bytes(), &NoExternalData)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("initializer 'w'") && e.contains("not available"),
        "{e}"
    );
}

#[test]
fn named_unknown_dims_metadata_and_initializer_inputs() {
    let mut m = M::new(17)
        .input(vi(
            "x",
            DataType::Float,
            &[D::P("batch"), D::V(3), D::U, D::P("")],
        ))
        .input(fvi("w", &[1]))
        .init(f32_tensor("w", &[1], &[2.0]))
        .node(node(
            "Mul",
            "m",
            &["x", "w"],
            &["y"],
            vec![attr_int("bogus", 1)],
        ))
        .output("y")
        .model();
    m.metadata_props = vec![
        StringStringEntryProto {
            key: "b".into(),
            value: "2".into(),
        },
        StringStringEntryProto {
            key: "a".into(),
            value: "1".into(),
        },
    ];
    let imp = import(&m.encode_to_vec(), &NoExternalData).unwrap();
    let g = &imp.graph;
    assert_eq!(g.name, "g");
    assert_eq!(g.opset, 17);
    assert_eq!(
        g.metadata,
        vec![("b".into(), "2".into()), ("a".into(), "1".into())]
    );
    // w is listed as an input but is an initializer: a constant
    assert_eq!(g.inputs.len(), 1);
    assert_eq!(
        g.value(g.inputs[0]).ty.shape,
        Shape::from_dims(vec![
            Dim::Named("batch".into()),
            Dim::Known(3),
            Dim::Unknown,
            Dim::Unknown
        ])
    );
    assert_eq!(
        imp.notices,
        vec![
            "node #0 'm' (Mul): attribute 'bogus' is not known to gapc and is ignored".to_string()
        ]
    );
}

#[test]
fn nodes_out_of_file_order_are_sorted() {
    let m = M::new(13)
        .input(fvi("x", &[2]))
        .node(node("Relu", "second", &["a"], &["y"], vec![]))
        .node(node("Relu", "first", &["x"], &["a"], vec![]))
        .output("y");
    let g = ok(&m).graph;
    assert_eq!(g.node(g.order()[0]).name, "first");
}

#[test]
fn error_messages() {
    let relu = |inp: &str, out: &str| node("Relu", "r", &[inp], &[out], vec![]);
    let base = || M::new(13).input(fvi("x", &[2]));

    assert_eq!(
        err(&base()
            .node(node("LSTM", "/lstm/LSTM", &["x"], &["y"], vec![]))
            .output("y"))
        .split("; supported ops:")
        .next()
        .unwrap(),
        "node #0 '/lstm/LSTM' (LSTM, domain ai.onnx, opset 13) is not supported by gapc"
    );
    assert!(err(&base()
        .node(node("LSTM", "", &["x"], &["y"], vec![]))
        .output("y"))
    .starts_with("node #0 '' (LSTM"));

    let mut custom = base()
        .node(node("PatchCorr", "pc", &["x"], &["y"], vec![]))
        .output("y");
    custom.nodes[0].domain = "ai.gapc".into();
    custom.extra_opsets.push(("ai.gapc".into(), 1));
    // PatchCorr takes five inputs; the message names the first one missing.
    let msg = err(&custom);
    assert!(
        msg.starts_with("node #0 'pc' (PatchCorr)") && msg.contains("fmap"),
        "{msg}"
    );
    let mut unknown_gapc = base()
        .node(node("Frobnicate", "fr", &["x"], &["y"], vec![]))
        .output("y");
    unknown_gapc.nodes[0].domain = "ai.gapc".into();
    unknown_gapc.extra_opsets.push(("ai.gapc".into(), 1));
    assert!(err(&unknown_gapc).contains("(Frobnicate, domain ai.gapc, opset"));
    let mut other = base()
        .node(node("Fancy", "f", &["x"], &["y"], vec![]))
        .output("y");
    other.nodes[0].domain = "com.example".into();
    assert_eq!(err(&other), "node #0 'f' (Fancy): op Fancy of domain 'com.example' (opset not imported) is not supported by gapc; gapc knows the domains ai.onnx and ai.gapc");

    assert_eq!(err(&M::new(10).output("y")), "the model uses ai.onnx opset 10; gapc supports opsets 11..=18 (convert the model, e.g. with onnx.version_converter)");
    assert!(err(&M::new(19).output("y")).contains("opset 19"));

    let e = err(&base()
        .node(node(
            "LeakyRelu",
            "l",
            &["x"],
            &["y"],
            vec![attr_ints("alpha", &[1])],
        ))
        .output("y"));
    assert_eq!(
        e,
        "node #0 'l' (LeakyRelu): attribute 'alpha' should be FLOAT but is INTS"
    );

    assert_eq!(err(&base().node(relu("nowhere", "y")).output("y")), "node #0 'r' (Relu): input 'nowhere' is not a graph input, an initializer or the output of any node");
    assert_eq!(
        err(&base()
            .node(relu("x", "y"))
            .node(node("Identity", "i", &["x"], &["y"], vec![]))
            .output("y")),
        "value 'y' is defined twice: by node #0 'r' (Relu) and by node #1 'i' (Identity)"
    );
    assert_eq!(
        err(&base().node(relu("x", "x")).output("x")),
        "value 'x' is defined twice: by graph input and by node #0 'r' (Relu)"
    );
    let cyc = base()
        .node(node("Add", "a", &["x", "b"], &["a"], vec![]))
        .node(relu("a", "b"))
        .output("b");
    assert_eq!(
        err(&cyc),
        "node #0 'a' (Add) is on a cycle: the graph is not a DAG"
    );
    assert_eq!(
        err(&base().node(relu("x", "y"))),
        "the graph has no outputs"
    );
    assert_eq!(
        err(&base().node(relu("x", "y")).output("ghost")),
        "graph output 'ghost' is not defined by any node, input or initializer"
    );
    assert_eq!(
        err(&base()
            .node(node("Add", "a", &["x"], &["y"], vec![]))
            .output("y")),
        "node #0 'a' (Add): required input #1 (B) is missing"
    );
    assert_eq!(
        err(&base()
            .node(node("Relu", "r", &["x", "x"], &["y"], vec![]))
            .output("y")),
        "node #0 'r' (Relu): has 2 inputs, the op takes at most 1"
    );

    let e = err(&base()
        .init(f32_tensor("w", &[2, 3], &[1.0; 5]))
        .node(relu("x", "y"))
        .output("y"));
    assert_eq!(
        e,
        "initializer 'w': float_data has 5 elements, the declared shape needs 6"
    );
    let e = err(&base()
        .init(f32_raw("w", &[1 << 32, 1 << 32, 4], &[1.0; 4]))
        .node(relu("x", "y"))
        .output("y"));
    assert!(
        e.starts_with("initializer 'w': dimension 4294967296"),
        "{e}"
    );
    let e = err(&base()
        .init(f32_raw("w", &[1 << 20, 1 << 20, 4], &[1.0; 4]))
        .node(relu("x", "y"))
        .output("y"));
    assert!(e.contains("more than gapc accepts (2^40)"), "{e}");
    let s = TensorProto {
        name: "s".into(),
        dims: vec![1],
        data_type: DataType::String as i32,
        string_data: vec![b"a".to_vec()],
        ..Default::default()
    };
    assert_eq!(
        err(&base().init(s).node(relu("x", "y")).output("y")),
        "initializer 's': string tensors are not supported by gapc"
    );
    let e = err(&M::new(13)
        .input(vi("x", DataType::Float, &[D::V(-1)]))
        .node(relu("x", "y"))
        .output("y"));
    assert_eq!(e, "graph input 'x': dimension #0 is negative (-1)");
    let e = err(&M::new(13)
        .input(vi("x", DataType::Float, &[D::V(1 << 32)]))
        .node(relu("x", "y"))
        .output("y"));
    assert_eq!(
        e,
        "graph input 'x': dimension #0 is 4294967296, more than 2^31"
    );

    assert!(import(b"\x0a\xff\xff", &NoExternalData)
        .unwrap_err()
        .to_string()
        .starts_with("not a valid ONNX model: "));
    assert_eq!(
        import(b"", &NoExternalData).unwrap_err(),
        ImportError::Decode("the file is empty".into())
    );
}
