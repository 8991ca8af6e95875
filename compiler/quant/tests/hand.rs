//! Small graphs whose int8 results are computed by hand.

use gapc_ir::{Activation, DType, Graph, Op, Shape, Tensor, TensorType};
use gapc_quant::calibrate::{Calibration, ValueStats};
use gapc_quant::{policy, quantize, run_reference, NodeQuant, QuantOptions};

fn stats(lo: f32, hi: f32) -> ValueStats {
    ValueStats {
        min: lo,
        max: hi,
        samples: vec![],
        seen: true,
        dims: vec![],
    }
}

/// FC 2→1, x range [0, 2.55] (s = 0.01, zp = −128), w = [0.5, −0.25]
/// (s_w = 0.5/127), y range [−1.275, 1.275] (s_y = 0.01, zp = 0 after rounding −0.5 → −1).
#[test]
fn fully_connected_by_hand() {
    let mut g = Graph::new("fc");
    let x = g.add_input("x", TensorType::new(DType::F32, Shape::known(&[1, 2])));
    let w = g.add_const("w", Tensor::from_f32(vec![1, 2], vec![0.5, -0.25]).unwrap());
    let b = g.add_const("b", Tensor::from_f32(vec![1], vec![0.1]).unwrap());
    let y = g.add_value("y", TensorType::new(DType::F32, Shape::known(&[1, 1])));
    g.add_node(
        "fc",
        Op::FullyConnected {
            activation: Activation::None,
        },
        vec![Some(x), Some(w), Some(b)],
        vec![y],
    );
    g.outputs.push(y);
    let mut cal = Calibration::default();
    cal.stats.insert(x, stats(0.0, 2.55));
    cal.stats.insert(y, stats(-1.275, 1.275));
    let opts = QuantOptions::default();
    let a = policy::assign(&g, &[]).unwrap();
    let qg = quantize(&g, &cal, &a, &opts).unwrap();
    let NodeQuant::Linear {
        zp_in,
        bias,
        requant,
        ..
    } = &qg.nodes[g.order()[0]]
    else {
        panic!()
    };
    assert_eq!(*zp_in, -128);
    // q_w = [127, -64] (−0.25·127/0.5 = −63.5 rounds half to even → −64)
    // bias = round(0.1 / (0.01·0.5/127)) − (−128)·(127 − 64) = 2540 + 8064
    assert_eq!(bias, &vec![2540 + 128 * 63]);
    // x = [1.0, 2.0] → q_x = [−28, 72]; acc = 10604 − 28·127 + 72·(−64) = 2432
    // y = 2432 · (0.01·0.5/127 / s_y) ≈ 0.4787·2432/… : real y = 0.5 − 0.5 + 0.1 = 0.1
    let out = run_reference(
        &qg,
        &[(
            "x".into(),
            Tensor::from_f32(vec![1, 2], vec![1.0, 2.0]).unwrap(),
        )],
        &mut |_, _| {},
    )
    .unwrap();
    let q = out[0].1.data().to_i64_vec().unwrap()[0];
    let r = &requant[0];
    let acc: i64 = 10604 - 28 * 127 + 72 * -64;
    let expect = ((acc * r.mult.scale as i64 + (1 << (r.mult.shift - 1))) >> r.mult.shift)
        + r.zero_point as i64;
    assert_eq!(q, expect);
    // and it is the real answer 0.1 within one step
    let s_y = 2.55f64 / 255.0;
    assert!((((q - r.zero_point as i64) as f64) * s_y - 0.1).abs() <= s_y);
}

// The graphs below use power-of-two scales, so every real input is exactly
// `c·s` for a centred integer `c = q − zp`, every multiplier is exact and the
// integer results follow from the contract by hand: `round_half_up(acc·M) + zp`.

fn f32_t(dims: &[usize], v: Vec<f32>) -> Tensor {
    Tensor::from_f32(dims.to_vec(), v).unwrap()
}

fn value(g: &mut Graph, name: &str, dims: &[usize]) -> gapc_ir::ValueId {
    g.add_value(name, TensorType::new(DType::F32, Shape::known(dims)))
}

/// Quantizes `g` with the given ranges (default policy) and runs it; returns
/// the int8 outputs and the quantized graph.
fn run_int8(
    g: &Graph,
    ranges: &[(gapc_ir::ValueId, f32, f32)],
    inputs: Vec<(&str, Tensor)>,
) -> (Vec<Vec<i64>>, gapc_quant::QuantizedGraph) {
    let mut cal = Calibration::default();
    for &(v, lo, hi) in ranges {
        cal.stats.insert(v, stats(lo, hi));
    }
    let a = policy::assign(g, &[]).unwrap();
    let qg = quantize(g, &cal, &a, &QuantOptions::default()).unwrap();
    let inputs: Vec<(String, Tensor)> = inputs
        .into_iter()
        .map(|(n, t)| (n.to_string(), t))
        .collect();
    let out = run_reference(&qg, &inputs, &mut |_, _| {}).unwrap();
    for (_, t) in &out {
        assert_eq!(t.dtype(), DType::I8, "outputs stay int8");
    }
    let q = out
        .iter()
        .map(|(_, t)| t.data().to_i64_vec().unwrap())
        .collect();
    (q, qg)
}

/// Conv NHWC 1×3×3×1 → 2×2×2 (kernel 2×2, stride 2, pads top/left 1), so
/// three of the four output positions read padding, which must be the input
/// zero point (real 0), not integer 0.
///
/// Scales: x ∈ [−1, 2.984375] → s_x = 1/64, zp_x = −128 + 64 = −64;
/// y ∈ [−4, 3.96875] → s_y = 1/32, zp_y = 0.
/// Weights OHWI, channel 0 max |w| = 127/64 → s_w0 = 1/64, q_w0 = [127, −64, 32, 16];
/// channel 1 max |w| = 127/32 → s_w1 = 1/32, q_w1 = [−32, 64, −127, 8].
/// Requant M_c = s_x·s_w/s_y: M0 = 1/128, M1 = 1/64.
/// Bias b = [0.25, −0.5] → round(b/(s_x s_w)) = [0.25·4096, −0.5·2048] = [1024, −1024];
/// folded with zp_x: bias' = bias − zp_x·Σq_w = [1024 + 64·111, −1024 + 64·(−87)] = [8128, −6592].
/// Centred input c = q − zp_x (x = c/64), padding c = 0:
///   [ 64, −32,  16]
///   [  0,  32, −64]
///   [ 48, −16,   8]
/// Σ c·q_w (+ unfolded bias), taps (ky,kx) = (0,0),(0,1),(1,0),(1,1):
///   (0,0) taps pad,pad,pad,64:      ch0 16·64 + 1024 = 2048 → /128 = 16
///                                    ch1 8·64 − 1024 = −512 → /64 = −8
///   (0,1) taps pad,pad,−32,16:      ch0 32·(−32) + 16·16 + 1024 = 256 → 2
///                                    ch1 −127·(−32) + 8·16 − 1024 = 3168 → 49.5 → 50 (half up)
///   (1,0) taps pad,0,pad,48:        ch0 16·48 + 1024 = 1792 → 14
///                                    ch1 8·48 − 1024 = −640 → −10
///   (1,1) taps 32,−64,−16,8:        ch0 127·32 + 64·64 − 32·16 + 16·8 + 1024 = 8800 → 68.75 → 69
///                                    ch1 −32·32 − 64·64 + 127·16 + 8·8 − 1024 = −4048 → −63.25 → −63
/// (Reading integer 0 for padding instead would add −zp_x·Σ(padded q_w) = 64·(127−64+32) = 6080
/// to ch0 at (0,0): 8128/128 = 63.5 → 64 instead of 16.)
#[test]
fn conv_with_zero_point_padding_by_hand() {
    use gapc_ir::{AutoPad, ConvAttrs, Layout};
    let mut g = Graph::new("conv");
    let x = g.add_input(
        "x",
        TensorType::new(DType::F32, Shape::known(&[1, 3, 3, 1])),
    );
    let w = g.add_const(
        "w",
        f32_t(
            &[2, 2, 2, 1],
            [127.0, -64.0, 32.0, 16.0]
                .iter()
                .map(|q| q / 64.0)
                .chain([-32.0f32, 64.0, -127.0, 8.0].iter().map(|q| q / 32.0))
                .collect(),
        ),
    );
    let b = g.add_const("b", f32_t(&[2], vec![0.25, -0.5]));
    let y = value(&mut g, "y", &[1, 2, 2, 2]);
    g.add_node(
        "conv",
        Op::Conv(ConvAttrs {
            kernel: [2, 2],
            strides: [2, 2],
            pads: [1, 1, 0, 0],
            dilations: [1, 1],
            auto_pad: AutoPad::NotSet,
            group: 1,
            layout: Layout::Nhwc,
            activation: Activation::None,
        }),
        vec![Some(x), Some(w), Some(b)],
        vec![y],
    );
    g.outputs.push(y);
    let c = [64.0f32, -32.0, 16.0, 0.0, 32.0, -64.0, 48.0, -16.0, 8.0];
    let (out, qg) = run_int8(
        &g,
        &[(x, -1.0, 2.984375), (y, -4.0, 3.96875)],
        vec![(
            "x",
            f32_t(&[1, 3, 3, 1], c.iter().map(|c| c / 64.0).collect()),
        )],
    );
    let conv = *g.order().last().unwrap();
    let NodeQuant::Linear {
        zp_in,
        bias,
        requant,
        ..
    } = &qg.nodes[conv]
    else {
        panic!("{:?}", qg.nodes[conv])
    };
    assert_eq!(*zp_in, -64);
    assert_eq!(bias, &vec![8128, -6592]);
    let m: Vec<f64> = requant.iter().map(|r| r.mult.as_f64()).collect();
    assert_eq!(m, vec![1.0 / 128.0, 1.0 / 64.0]);
    assert!(requant.iter().all(|r| r.zero_point == 0));
    assert_eq!(out[0], vec![16, -8, 2, 50, 14, -10, 69, -63]);
}

/// Residual add of a ∈ [−2, 1.984375] (s_a = 1/64, zp_a = 0) and
/// b ∈ [−1, 14.9375] (s_b = 1/16, zp_b = −128 + 16 = −112) into
/// out ∈ [−2, 5.96875] (s_o = 1/32, zp_o = −64): out = zp_o + round_half_up(0.5·c_a + 2·c_b).
///   a = [0.5, −0.015625, 0.984375, −2]   → c_a = [32, −1, 63, −128]
///   b = [0.25, −1, 3, 14.9375]           → c_b = [4, −16, 48, 239]
///   0.5·c_a + 2·c_b = [24, −32.5, 127.5, 414] → [24, −32, 128, 414]
///   + zp_o = [−40, −96, 64, 350 → 127 (clip)]
///
/// (Swapping the two multipliers would give 2·32 + 0.5·4 = 66 → 2 for the first element.)
#[test]
fn residual_add_with_two_scales_by_hand() {
    let mut g = Graph::new("add");
    let a = g.add_input("a", TensorType::new(DType::F32, Shape::known(&[1, 4])));
    let b = g.add_input("b", TensorType::new(DType::F32, Shape::known(&[1, 4])));
    let y = value(&mut g, "y", &[1, 4]);
    g.add_node(
        "add",
        Op::Binary(gapc_ir::BinaryOp::Add),
        vec![Some(a), Some(b)],
        vec![y],
    );
    g.outputs.push(y);
    let (out, qg) = run_int8(
        &g,
        &[(a, -2.0, 1.984375), (b, -1.0, 14.9375), (y, -2.0, 5.96875)],
        vec![
            ("a", f32_t(&[1, 4], vec![0.5, -0.015625, 0.984375, -2.0])),
            ("b", f32_t(&[1, 4], vec![0.25, -1.0, 3.0, 14.9375])),
        ],
    );
    let NodeQuant::Add(p) = &qg.nodes[*g.order().last().unwrap()] else {
        panic!()
    };
    assert_eq!((p.zero_a, p.zero_b, p.zero_out), (0, -112, -64));
    assert_eq!(
        (
            p.scale_a as f64 / (1u64 << p.shift) as f64,
            p.scale_b as f64 / (1u64 << p.shift) as f64
        ),
        (0.5, 2.0)
    );
    assert_eq!(out[0], vec![-40, -96, 64, 127]);
}

/// AveragePool 2×2, stride 2, pads top/left 1, count_include_pad = 0 over a
/// 3×3 input: the four windows hold 1, 2, 2 and 4 real elements, so
/// `by_count[1]`, `by_count[2]` and `by_count[4]` are all used.
/// x ∈ [−4, 27.875] → s = 1/8, zp = −128 + 32 = −96; out ∈ [−8, 55.75] → s = 1/4, zp = −96.
/// out = −96 + round_half_up(Σc · (1/8)/(1/4) / count):
///   c = [ 3, 5, −7 / 9, −2, 4 / 1, 6, 11 ]
///   (0,0) {3}            1 elt: 3·0.5   = 1.5    → 2  → −94
///   (0,1) {5, −7}        2 elts: −2·0.25 = −0.5  → 0  → −96
///   (1,0) {9, 1}         2 elts: 10·0.25 = 2.5   → 3  → −93
///   (1,1) {−2, 4, 6, 11} 4 elts: 19·0.125 = 2.375 → 2 → −94
/// (Dividing by 4 everywhere, count_include_pad = 1, gives [−96, −96, −95, −94].)
#[test]
fn average_pool_excluding_padding_by_hand() {
    use gapc_ir::{AutoPad, Layout, PoolAttrs};
    let mut g = Graph::new("avg");
    let x = g.add_input(
        "x",
        TensorType::new(DType::F32, Shape::known(&[1, 3, 3, 1])),
    );
    let y = value(&mut g, "y", &[1, 2, 2, 1]);
    g.add_node(
        "pool",
        Op::AveragePool(PoolAttrs {
            kernel: [2, 2],
            strides: [2, 2],
            pads: [1, 1, 0, 0],
            dilations: [1, 1],
            auto_pad: AutoPad::NotSet,
            ceil_mode: false,
            count_include_pad: false,
            layout: Layout::Nhwc,
        }),
        vec![Some(x)],
        vec![y],
    );
    g.outputs.push(y);
    let c = [3.0f32, 5.0, -7.0, 9.0, -2.0, 4.0, 1.0, 6.0, 11.0];
    let (out, qg) = run_int8(
        &g,
        &[(x, -4.0, 27.875), (y, -8.0, 55.75)],
        vec![(
            "x",
            f32_t(&[1, 3, 3, 1], c.iter().map(|c| c / 8.0).collect()),
        )],
    );
    let NodeQuant::AvgPool { zp_in, by_count } = &qg.nodes[*g.order().last().unwrap()] else {
        panic!()
    };
    assert_eq!(*zp_in, -96);
    assert_eq!(by_count[&4].mult.as_f64(), 0.125);
    assert_eq!(out[0], vec![-94, -96, -93, -94]);
    // The f32 interpreter agrees on the real values: [0.375, −0.125, 0.625, 0.59375]
    // quantized to s = 1/4 (1.5, −0.5, 2.5, 2.375 steps; ties round up here).
}

/// GlobalAveragePool over 3×3 (count 9, a multiplier that is not a power of
/// two): x s = 1/8, zp = −96; out ∈ [−2, 13.9375] → s = 1/16, zp = −96.
/// M = (1/8)/(1/16)/9 = 2/9; choose_multiplier(2/9, 16 bit): the largest shift
/// with round(2^shift·2/9) ≤ 65535 is 18 → scale = round(58254.2) = 58254.
///   ch0 c = [1, 2, 3, 4, 5, 6, −1, 0, 0], Σ = 20:
///       (20·58254 + 2^17) >> 18 = 1296152 >> 18 = 4   (real 40/9 = 4.44) → −92
///   ch1 c = [−5, −4, −3, −2, −1, −6, −7, −2, −1], Σ = −31:
///       (−31·58254 + 2^17) >> 18 = −1674802 >> 18 = −7 (floor; real −6.89) → −103
#[test]
fn global_average_pool_by_hand() {
    use gapc_ir::Layout;
    let mut g = Graph::new("gap");
    let x = g.add_input(
        "x",
        TensorType::new(DType::F32, Shape::known(&[1, 3, 3, 2])),
    );
    let y = value(&mut g, "y", &[1, 1, 1, 2]);
    g.add_node(
        "gap",
        Op::GlobalAveragePool {
            layout: Layout::Nhwc,
        },
        vec![Some(x)],
        vec![y],
    );
    g.outputs.push(y);
    let c0 = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0, -1.0, 0.0, 0.0];
    let c1 = [-5.0f32, -4.0, -3.0, -2.0, -1.0, -6.0, -7.0, -2.0, -1.0];
    let xs: Vec<f32> = c0
        .iter()
        .zip(&c1)
        .flat_map(|(a, b)| [a / 8.0, b / 8.0])
        .collect();
    let (out, qg) = run_int8(
        &g,
        &[(x, -4.0, 27.875), (y, -2.0, 13.9375)],
        vec![("x", f32_t(&[1, 3, 3, 2], xs))],
    );
    let NodeQuant::AvgPool { by_count, .. } = &qg.nodes[*g.order().last().unwrap()] else {
        panic!()
    };
    let r = by_count[&9];
    assert_eq!((r.mult.scale, r.mult.shift, r.zero_point), (58254, 18, -96));
    assert_eq!(out[0], vec![-92, -103]);
}

/// Concat (axis 1) of a (s = 1/64, zp = 0), b (s = 1/16, zp = −112) and
/// c (the output's own quantization) into out ∈ [−2, 5.96875] (s = 1/32, zp = −64):
/// each input is `rescale`d: out = −64 + round_half_up(c_in · s_in/s_out).
///   a = [0.984375, −0.015625] → c = [63, −1]   · 0.5 = [31.5, −0.5] → [32, 0]  → [−32, −64]
///   b = [2, −1, 14.9375]      → c = [32, −16, 239] · 2 = [64, −32, 478]    → [0, −96, 127 (clip)]
///   c = [1]                   → q = 32 − 64 = −32, multiplier 1 (identity)  → [−32]
#[test]
fn concat_of_different_scales_by_hand() {
    let mut g = Graph::new("concat");
    let a = g.add_input("a", TensorType::new(DType::F32, Shape::known(&[1, 2])));
    let b = g.add_input("b", TensorType::new(DType::F32, Shape::known(&[1, 3])));
    let c = g.add_input("c", TensorType::new(DType::F32, Shape::known(&[1, 1])));
    let y = value(&mut g, "y", &[1, 6]);
    g.add_node(
        "concat",
        Op::Concat { axis: 1 },
        vec![Some(a), Some(b), Some(c)],
        vec![y],
    );
    g.outputs.push(y);
    let (out, qg) = run_int8(
        &g,
        &[
            (a, -2.0, 1.984375),
            (b, -1.0, 14.9375),
            (c, -2.0, 5.96875),
            (y, -2.0, 5.96875),
        ],
        vec![
            ("a", f32_t(&[1, 2], vec![0.984375, -0.015625])),
            ("b", f32_t(&[1, 3], vec![2.0, -1.0, 14.9375])),
            ("c", f32_t(&[1, 1], vec![1.0])),
        ],
    );
    let NodeQuant::Concat { zp_in, requant } = &qg.nodes[*g.order().last().unwrap()] else {
        panic!()
    };
    assert_eq!(zp_in, &vec![0, -112, -64]);
    let m: Vec<f64> = requant.iter().map(|r| r.mult.as_f64()).collect();
    assert_eq!(m, vec![0.5, 2.0, 1.0]);
    assert_eq!(out[0], vec![-32, -64, 0, -96, 127, -32]);
}

/// Runs `g` with precision overrides (else as [`run_int8`]).
fn run_int8_with(
    g: &Graph,
    overrides: &[&str],
    ranges: &[(gapc_ir::ValueId, f32, f32)],
    inputs: Vec<(&str, Tensor)>,
) -> (Vec<Vec<i64>>, gapc_quant::QuantizedGraph) {
    let mut cal = Calibration::default();
    for &(v, lo, hi) in ranges {
        cal.stats.insert(v, stats(lo, hi));
    }
    let opts = QuantOptions {
        overrides: overrides
            .iter()
            .map(|s| policy::parse_override(s).unwrap())
            .collect(),
        ..QuantOptions::default()
    };
    let a = policy::assign(g, &opts.overrides).unwrap();
    let qg = quantize(g, &cal, &a, &opts).unwrap();
    let inputs: Vec<(String, Tensor)> = inputs
        .into_iter()
        .map(|(n, t)| (n.to_string(), t))
        .collect();
    let out = run_reference(&qg, &inputs, &mut |_, _| {}).unwrap();
    let q = out
        .iter()
        .map(|(_, t)| {
            assert_eq!(t.dtype(), DType::I8);
            t.data().to_i64_vec().unwrap()
        })
        .collect();
    (q, qg)
}

/// int8 MatMul of two activations, correlation-like `A·Bᵀ` (B through an
/// int8 Transpose): a ∈ [−2, 1.984375] (s = 1/64, zp = 0), b ∈ [−1, 14.9375]
/// (s = 1/16, zp = −112), out ∈ [−8, 55.75] (s = 1/4, zp = −96):
/// M = (1/64)(1/16)/(1/4) = 1/256, out = −96 + round_half_up(Σ_k c_a·c_b / 256).
///   c_A = [[64, −32, 16], [8, 0, −128]]     (A = c/64)
///   c_B = [[16, 32, −16], [48, 8, 239]]     (B = c/16)
///   (0,0)  64·16 − 32·32 − 16·16     = −256   → −1      → −97
///   (0,1)  64·48 − 32·8 + 16·239     = 6640   → 25.94   → −70
///   (1,0)  8·16 + 0·32 + 128·16      = 2176   → 8.5 → 9 → −87
///   (1,1)  8·48 + 0·8 − 128·239      = −30208 → −118    → −214 → −128 (clip)
/// Integer zero points matter: with zp_b taken as 0, (0,0) would lose
/// 112·Σ_k c_A = 112·48 = 5376, i.e. 21 steps.
#[test]
fn matmul_of_two_activations_by_hand() {
    let mut g = Graph::new("mm");
    let a = g.add_input("a", TensorType::new(DType::F32, Shape::known(&[2, 3])));
    let b = g.add_input("b", TensorType::new(DType::F32, Shape::known(&[2, 3])));
    let bt = value(&mut g, "bt", &[3, 2]);
    let y = value(&mut g, "y", &[2, 2]);
    g.add_node(
        "bt",
        Op::Transpose {
            perm: Some(vec![1, 0]),
        },
        vec![Some(b)],
        vec![bt],
    );
    g.add_node("mm", Op::MatMul, vec![Some(a), Some(bt)], vec![y]);
    g.outputs.push(y);
    // The default policy runs it in fp16; int8 on request.
    let assigned = policy::assign(&g, &[]).unwrap();
    assert_eq!(
        assigned.node[g.order().last().unwrap()],
        gapc_quant::Prec::Fp16
    );
    let ca = [64.0f32, -32.0, 16.0, 8.0, 0.0, -128.0];
    let cb = [16.0f32, 32.0, -16.0, 48.0, 8.0, 239.0];
    let (out, qg) = run_int8_with(
        &g,
        &["mm=int8"],
        &[(a, -2.0, 1.984375), (b, -1.0, 14.9375), (y, -8.0, 55.75)],
        vec![
            ("a", f32_t(&[2, 3], ca.iter().map(|c| c / 64.0).collect())),
            ("b", f32_t(&[2, 3], cb.iter().map(|c| c / 16.0).collect())),
        ],
    );
    let NodeQuant::MatMulInt8 {
        zp_a,
        zp_b,
        requant,
    } = &qg.nodes[*g.order().last().unwrap()]
    else {
        panic!()
    };
    assert_eq!((*zp_a, *zp_b, requant.zero_point), (0, -112, -96));
    assert_eq!(requant.mult.as_f64(), 1.0 / 256.0);
    assert_eq!(out[0], vec![-97, -70, -87, -128]);
}

/// Batched int8 MatMul with a broadcast operand: A [2, 1, 2] · B [1, 2, 2]
/// (scales as above, M = 1/256).
///   c_A = [[16, 32]], [[−64, 8]];  c_B = [[16, −16], [64, 4]]
///   batch 0: 16·16 + 32·64 = 2304 → 9 → −87;   16·(−16) + 32·4 = −128 → −0.5 → 0 → −96
///   batch 1: −64·16 + 8·64 = −512 → −2 → −98;  −64·(−16) + 8·4 = 1056 → 4.125 → 4 → −92
#[test]
fn batched_matmul_broadcast_by_hand() {
    let mut g = Graph::new("bmm");
    let a = g.add_input("a", TensorType::new(DType::F32, Shape::known(&[2, 1, 2])));
    let b = g.add_input("b", TensorType::new(DType::F32, Shape::known(&[1, 2, 2])));
    let y = value(&mut g, "y", &[2, 1, 2]);
    g.add_node("mm", Op::MatMul, vec![Some(a), Some(b)], vec![y]);
    g.outputs.push(y);
    let ca = [16.0f32, 32.0, -64.0, 8.0];
    let cb = [16.0f32, -16.0, 64.0, 4.0];
    let (out, _) = run_int8_with(
        &g,
        &["mm=int8"],
        &[(a, -2.0, 1.984375), (b, -1.0, 14.9375), (y, -8.0, 55.75)],
        vec![
            (
                "a",
                f32_t(&[2, 1, 2], ca.iter().map(|c| c / 64.0).collect()),
            ),
            (
                "b",
                f32_t(&[1, 2, 2], cb.iter().map(|c| c / 16.0).collect()),
            ),
        ],
    );
    assert_eq!(out[0], vec![-87, -96, -98, -92]);
}

/// The lookup table of LeakyRelu(0.1) with s_in = 0.01, zp_in = 0,
/// s_out = 0.02 = 2·s_in (exact in f32), zp_out = −5, entry by entry by hand.
#[test]
fn lut_table_by_hand() {
    let f = gapc_quant::ptq::lut_fn(&Op::LeakyRelu { alpha: 0.1 }).unwrap();
    let t = gapc_quant::ptq::lut_table(&*f, 0.01, 0, 0.02, -5);
    assert_eq!(t.len(), 256);
    let at = |q: i32| t[(q + 128) as usize];
    assert_eq!(at(0), -5); // 0 → zp_out
    assert_eq!(at(10), 0); // 0.1 / 0.02 = 5 → 5 − 5
    assert_eq!(at(127), 59); // 1.27 / 0.02 = 63.5 → 64 (half away from zero) − 5
    assert_eq!(at(-100), -10); // −0.1 / 0.02 = −5 → −5 − 5
    assert_eq!(at(-128), -11); // −0.0128·… = −6.4 → −6 − 5
    assert_eq!(at(-125), -11); // −6.25 → −6 − 5
                               // Clamped on the output grid: 2.5 / s_out = 125 + 6 > 127 with zp_out 6.
    let t = gapc_quant::ptq::lut_table(&*f, 0.02, 0, 0.02, 6);
    assert_eq!(t[(125 + 128) as usize], 127);
}

/// x [1, 256] over the whole int8 grid → op → y: the quantizer picks the
/// table path, and the reference is within half an output step (plus the
/// input's own rounding through f') of the f32 function.
#[test]
fn lut_unaries_follow_f32_within_half_a_step() {
    for (op, lo, hi, slope) in [
        (Op::LeakyRelu { alpha: 0.1 }, -0.128f32, 1.27f32, 1.0f64),
        (Op::Unary(gapc_ir::UnaryOp::Sigmoid), 0.0, 1.0, 0.25),
    ] {
        let mut g = Graph::new("lut");
        let ty = TensorType::new(DType::F32, Shape::known(&[1, 256]));
        let x = g.add_input("x", ty.clone());
        let y = g.add_value("y", ty);
        g.add_node("u", op.clone(), vec![Some(x)], vec![y]);
        g.outputs.push(y);
        let mut cal = Calibration::default();
        cal.stats.insert(x, stats(-1.28, 1.27));
        cal.stats.insert(y, stats(lo, hi));
        let over = policy::parse_override("u=int8").unwrap();
        let a = policy::assign(&g, std::slice::from_ref(&over)).unwrap();
        let opts = QuantOptions {
            overrides: vec![over],
            ..QuantOptions::default()
        };
        let qg = quantize(&g, &cal, &a, &opts).unwrap();
        assert!(
            matches!(&qg.nodes[g.order()[0]], NodeQuant::Lut { table } if table.len() == 256),
            "{op:?}"
        );
        let xs: Vec<f32> = (-128..128).map(|q| q as f32 * 0.01).collect();
        let out = run_reference(
            &qg,
            &[("x".into(), f32_t(&[1, 256], xs.clone()))],
            &mut |_, _| {},
        )
        .unwrap();
        let gapc_quant::Storage::Int8 { scale, zero_point } = qg.values[qg.graph.outputs[0]] else {
            panic!("output not int8")
        };
        let got = out[0].1.data().to_i64_vec().unwrap();
        let f = gapc_quant::ptq::lut_fn(&op).unwrap();
        let s_out = f64::from(scale);
        for (xv, q) in xs.iter().zip(&got) {
            let yv = (*q - i64::from(zero_point)) as f64 * s_out;
            let want = f(*xv as f64);
            let err = (yv - want).abs();
            assert!(
                err <= 0.5 * s_out + slope * 0.005 + 1e-6,
                "{op:?}: x {xv}: got {yv}, want {want}"
            );
        }
    }
}
