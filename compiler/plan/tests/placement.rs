//! Placement decisions, tiling fits over an L1 sweep, and a text snapshot on
//! small synthetic graphs.

use gapc_ir::{
    Activation, AutoPad, ConvAttrs, DType, Graph, Layout, Op, Shape, Tensor, TensorType,
};
use gapc_plan::{placements, plan, EngineChoice, PlanOptions};
use gapc_program::{print_program, validate_program, Engine, KernelKind, Precisions};
use gapc_target::Target;

fn conv_graph(k: usize, stride: usize, h: usize, cin: usize, cout: usize) -> Graph {
    let mut g = Graph::new("conv");
    let x = g.add_input(
        "x",
        TensorType::new(DType::F32, Shape::known(&[1, h, h, cin])),
    );
    let w = g.add_const(
        "w",
        Tensor::from_f32(vec![cout, k, k, cin], vec![0.5; cout * k * k * cin]).unwrap(),
    );
    let b = g.add_const("b", Tensor::from_f32(vec![cout], vec![0.0; cout]).unwrap());
    let p = k / 2;
    let ho = (h + 2 * p - k) / stride + 1;
    let y = g.add_value(
        "y",
        TensorType::new(DType::F32, Shape::known(&[1, ho, ho, cout])),
    );
    let attrs = ConvAttrs {
        kernel: [k, k],
        strides: [stride, stride],
        pads: [p, p, p, p],
        dilations: [1, 1],
        auto_pad: AutoPad::NotSet,
        group: 1,
        layout: Layout::Nhwc,
        activation: Activation::Relu,
    };
    g.add_node(
        "/enc/conv",
        Op::Conv(attrs),
        vec![Some(x), Some(w), Some(b)],
        vec![y],
    );
    g.outputs.push(y);
    g
}

fn layernorm_graph() -> Graph {
    let mut g = Graph::new("ln");
    let ty = TensorType::new(DType::F32, Shape::known(&[1, 64, 96]));
    let x = g.add_input("x", ty.clone());
    let s = g.add_const("s", Tensor::from_f32(vec![96], vec![1.0; 96]).unwrap());
    let b = g.add_const("b", Tensor::from_f32(vec![96], vec![0.0; 96]).unwrap());
    let y = g.add_value("y", ty);
    g.add_node(
        "/norm/ln",
        Op::LayerNorm {
            axis: -1,
            epsilon: 1e-3,
        },
        vec![Some(x), Some(s), Some(b)],
        vec![y],
    );
    g.outputs.push(y);
    g
}

fn engine_of(g: &Graph, t: &Target, opts: &PlanOptions) -> (Engine, Option<KernelKind>, String) {
    let p = Precisions::default_policy_for(g, t);
    let (_, pl) = placements(g, &p, t, opts).into_iter().next().unwrap();
    (pl.engine, pl.kernel, pl.reason)
}

#[test]
fn conv3x3_int8_goes_to_ne16_on_gap9_and_cluster_on_gap8() {
    let g = conv_graph(3, 1, 32, 32, 64);
    let (e, k, why) = engine_of(
        &g,
        &Target::builtin("gap9").unwrap(),
        &PlanOptions::default(),
    );
    assert_eq!(
        (e, k),
        (Engine::Ne16, Some(KernelKind::Ne16Conv3x3)),
        "{why}"
    );
    assert!(why.contains("NE16") && why.contains("cluster"), "{why}");
    let (e, k, why) = engine_of(
        &g,
        &Target::builtin("gap8").unwrap(),
        &PlanOptions::default(),
    );
    assert!(matches!(e, Engine::Cluster { cores: 8 }), "{why}");
    assert_eq!(k, Some(KernelKind::ClusterConvInt8));
    assert!(why.contains("no NE16"), "{why}");
}

#[test]
fn conv7x7_goes_to_the_cluster_with_a_reason() {
    let g = conv_graph(7, 2, 64, 5, 32);
    let (e, _, why) = engine_of(
        &g,
        &Target::builtin("gap9").unwrap(),
        &PlanOptions::default(),
    );
    assert!(matches!(e, Engine::Cluster { .. }));
    assert!(why.contains("7x7 kernel"), "{why}");
}

#[test]
fn layernorm_runs_fp16_on_the_cluster() {
    let g = layernorm_graph();
    let (e, k, why) = engine_of(
        &g,
        &Target::builtin("gap9").unwrap(),
        &PlanOptions::default(),
    );
    assert!(matches!(e, Engine::Cluster { .. }));
    assert_eq!(k, Some(KernelKind::ClusterLayerNormF16));
    assert!(why.contains("fp16"), "{why}");
}

#[test]
fn overrides_force_the_engine() {
    let g = conv_graph(3, 1, 32, 32, 64);
    let opts = PlanOptions {
        engine_overrides: vec![("/enc/*".into(), EngineChoice::Cluster)],
        ..PlanOptions::default()
    };
    let (e, _, why) = engine_of(&g, &Target::builtin("gap9").unwrap(), &opts);
    assert!(matches!(e, Engine::Cluster { .. }));
    assert_eq!(why, "override: cluster");
}

#[test]
fn small_convs_tile_for_every_l1_from_16k_to_128k() {
    for t in ["gap9", "gap8"] {
        let t = Target::builtin(t).unwrap();
        for (k, s, h, cin, cout) in [
            (3, 1, 64, 32, 64),
            (3, 2, 65, 32, 64),
            (1, 1, 40, 64, 96),
            (7, 2, 128, 5, 32),
        ] {
            let g = conv_graph(k, s, h, cin, cout);
            let p = Precisions::default_policy_for(&g, &t);
            for kb in (16..=128).step_by(16) {
                let l1 = (kb * 1024u64).min(t.l1_usable_bytes());
                let opts = PlanOptions {
                    l1_usable: Some(l1),
                    ..PlanOptions::default()
                };
                let prog =
                    plan(&g, &p, &t, &opts).unwrap_or_else(|e| panic!("{k}x{k} at {kb} kB: {e}"));
                validate_program(&prog, &t)
                    .unwrap_or_else(|e| panic!("{k}x{k} at {kb} kB: {}", e[0]));
                let l = prog.layers.values().next().unwrap();
                assert!(
                    l.l1_used <= l1 && l.l1_min <= l.l1_used,
                    "{k}x{k} {kb} kB: {l:?}"
                );
            }
        }
    }
}

#[test]
fn text_program_snapshot() {
    let t = Target::builtin("gap9").unwrap();
    let g = conv_graph(3, 1, 12, 16, 32);
    let prog = plan(
        &g,
        &Precisions::default_policy(&g),
        &t,
        &PlanOptions {
            l1_usable: Some(4096),
            ..PlanOptions::default()
        },
    );
    let text = match prog {
        Ok(p) => {
            validate_program(&p, &t).unwrap();
            print_program(&p)
        }
        Err(e) => format!("error: {e}"),
    };
    insta::assert_snapshot!(text);
}
