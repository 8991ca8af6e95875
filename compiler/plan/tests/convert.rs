//! Storage conversions: conv (int8) -> InstanceNorm (fp16) -> ReLU (inherits
//! fp16) -> conv (int8) must get a Convert before the second conv, and every
//! kernel of the Program reads its operands in its own precision's storage.

use gapc_ir::{
    Activation, AutoPad, ConvAttrs, DType, EntityRef, Graph, Layout, Op, Shape, Tensor, TensorType,
    UnaryOp,
};
use gapc_plan::{plan, PlanOptions};
use gapc_program::{
    validate_program, Engine, ExecPrecision, Job, KernelKind, OperandRole, Precisions, ProgramError,
};
use gapc_sim::{simulate, SimOptions};
use gapc_target::Target;

fn conv(g: &mut Graph, name: &str, x: gapc_ir::ValueId, c: usize) -> gapc_ir::ValueId {
    let w = g.add_const(
        format!("{name}.w"),
        Tensor::from_f32(vec![c, 3, 3, c], vec![0.25; c * 9 * c]).unwrap(),
    );
    let b = g.add_const(
        format!("{name}.b"),
        Tensor::from_f32(vec![c], vec![0.0; c]).unwrap(),
    );
    let y = g.add_value(
        format!("{name}.y"),
        TensorType::new(DType::F32, Shape::known(&[1, 16, 16, c])),
    );
    let attrs = ConvAttrs {
        kernel: [3, 3],
        strides: [1, 1],
        pads: [1, 1, 1, 1],
        dilations: [1, 1],
        auto_pad: AutoPad::NotSet,
        group: 1,
        layout: Layout::Nhwc,
        activation: Activation::None,
    };
    g.add_node(
        name,
        Op::Conv(attrs),
        vec![Some(x), Some(w), Some(b)],
        vec![y],
    );
    y
}

fn conv_norm_relu_conv() -> Graph {
    let c = 32;
    let ty = TensorType::new(DType::F32, Shape::known(&[1, 16, 16, c]));
    let mut g = Graph::new("cnrc");
    let x = g.add_input("x", ty.clone());
    let a = conv(&mut g, "/enc/conv1", x, c);
    let s = g.add_const("s", Tensor::from_f32(vec![c], vec![1.0; c]).unwrap());
    let b = g.add_const("b", Tensor::from_f32(vec![c], vec![0.0; c]).unwrap());
    let n = g.add_value("n", ty.clone());
    g.add_node(
        "/enc/norm",
        Op::InstanceNorm {
            epsilon: 1e-5,
            layout: Layout::Nhwc,
        },
        vec![Some(a), Some(s), Some(b)],
        vec![n],
    );
    let r = g.add_value("r", ty);
    g.add_node(
        "/enc/relu",
        Op::Unary(UnaryOp::Relu),
        vec![Some(n)],
        vec![r],
    );
    let y = conv(&mut g, "/enc/conv2", r, c);
    g.outputs.push(y);
    g
}

#[test]
fn fp16_relu_feeding_an_int8_conv_gets_a_convert() {
    let g = conv_norm_relu_conv();
    let t = Target::builtin("gap9").unwrap();
    let precs = Precisions::default_policy_for(&g, &t);
    let relu = g.order()[2];
    assert_eq!(
        precs.exec(relu),
        ExecPrecision::Fp16,
        "the policy keeps the ReLU fp16"
    );
    let p = plan(&g, &precs, &t, &PlanOptions::default()).unwrap();
    let names: Vec<(&str, &str)> = p
        .layers
        .values()
        .map(|l| (l.name.as_str(), l.op.as_str()))
        .collect();
    let conv2 = names.iter().position(|n| n.0 == "/enc/conv2").unwrap();
    let before = &p.layers.values().nth(conv2 - 1).unwrap();
    assert_eq!(before.op, "Convert", "{names:?}");
    assert_eq!(before.kernel, Some(KernelKind::Convert));
    assert!(matches!(before.engine, Engine::Cluster { .. }));
    assert!(
        before.nodes.len() == 1 && before.nodes[0].index() >= g.nodes.len(),
        "an inserted conversion names its own Cast node, appended after the caller's: {:?}",
        before.nodes
    );
    assert!(before.modeled_cycles > 0, "a conversion is not free");
    assert!(
        before.placement_reason.contains("F16 -> I8"),
        "{}",
        before.placement_reason
    );
    // The norm reads the first conv's int8 output through an I8 -> F16 conversion.
    let norm = names.iter().position(|n| n.0 == "/enc/norm").unwrap();
    assert_eq!(
        p.layers.values().nth(norm - 1).unwrap().op,
        "Convert",
        "{names:?}"
    );
    // The second conv's input operand is int8, and the whole Program checks out.
    for job in p.jobs.values() {
        if let Job::Kernel(k) = job {
            if p.layers[k.layer].name == "/enc/conv2" {
                let x = k
                    .operands
                    .iter()
                    .find(|o| o.role == OperandRole::Input(0))
                    .unwrap();
                assert_eq!(x.dtype, DType::I8);
            }
        }
    }
    validate_program(&p, &t).unwrap();
    simulate(&p, &t, &SimOptions::default()).unwrap();
}

#[test]
fn validate_program_catches_a_planted_dtype_mismatch() {
    let g = conv_norm_relu_conv();
    let t = Target::builtin("gap9").unwrap();
    let precs = Precisions::default_policy_for(&g, &t);
    let good = plan(&g, &precs, &t, &PlanOptions::default()).unwrap();
    validate_program(&good, &t).unwrap();

    // The second conv's input tile declared fp16 in an int8 buffer: both checks fire.
    let mut p = good.clone();
    for job in p.jobs.values_mut() {
        if let Job::Kernel(k) = job {
            if good.layers[k.layer].name == "/enc/conv2" {
                for o in k
                    .operands
                    .iter_mut()
                    .filter(|o| o.role == OperandRole::Input(0))
                {
                    o.dtype = DType::F16;
                }
            }
        }
    }
    let errs = validate_program(&p, &t).unwrap_err();
    assert!(
        errs.iter().any(|e| matches!(
            e,
            ProgramError::OperandDType {
                operand: DType::F16,
                stored: DType::I8,
                ..
            }
        )),
        "{errs:?}"
    );
    assert!(
        errs.iter().any(|e| matches!(
            e,
            ProgramError::PrecisionDType {
                operand: DType::F16,
                needed: DType::I8,
                ..
            }
        )),
        "{errs:?}"
    );

    // The old bug: an fp16 buffer fed straight to the int8 conv (buffer and operand agree).
    let mut p = good.clone();
    let mut bufs = Vec::new();
    for job in p.jobs.values_mut() {
        if let Job::Kernel(k) = job {
            if good.layers[k.layer].name == "/enc/conv2" {
                for o in k
                    .operands
                    .iter_mut()
                    .filter(|o| o.role == OperandRole::Input(0))
                {
                    o.dtype = DType::F16;
                    bufs.push(o.addr.buffer);
                }
            }
        }
    }
    for b in bufs {
        p.buffers[b].dtype = DType::F16;
    }
    let errs = validate_program(&p, &t).unwrap_err();
    assert!(
        errs.iter().any(|e| matches!(
            e,
            ProgramError::PrecisionDType {
                kernel: "Ne16Conv3x3",
                ..
            }
        )),
        "{errs:?}"
    );
}
