//! End-to-end accuracy of small networks (seeded weights, no normalization):
//! calibrated on N random samples, measured on different ones. Bounds are
//! the measured SQNR minus 1 dB (docs/quantization.md).

use gapc_ir::{
    Activation, AutoPad, ConvAttrs, DType, Graph, Layout, Op, PoolAttrs, Shape, Tensor, TensorType,
    ValueId,
};
use gapc_quant::policy::{assign, parse_override};
use gapc_quant::{calibrate, evaluate, quantize, random_samples, Prec, QuantOptions, QuantReport};

/// xorshift64*: uniform in [−1, 1).
struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32 / (1u64 << 24) as f32;
        2.0 * u - 1.0
    }
    /// He-uniform weights (variance 2/fan_in) and small biases.
    fn weights(&mut self, n: usize, fan_in: usize) -> Vec<f32> {
        let a = (6.0 / fan_in as f32).sqrt();
        (0..n).map(|_| a * self.uniform()).collect()
    }
}

fn val(g: &mut Graph, name: &str, dims: &[usize]) -> ValueId {
    g.add_value(name, TensorType::new(DType::F32, Shape::known(dims)))
}

fn conv(
    g: &mut Graph,
    rng: &mut Rng,
    name: &str,
    x: ValueId,
    (cin, cout, stride): (usize, usize, usize),
    out: &[usize],
) -> ValueId {
    let w = rng.weights(cout * 9 * cin, 9 * cin);
    let w = g.add_const(
        format!("{name}.w"),
        Tensor::from_f32(vec![cout, 3, 3, cin], w).unwrap(),
    );
    let b: Vec<f32> = (0..cout).map(|_| 0.1 * rng.uniform()).collect();
    let b = g.add_const(
        format!("{name}.b"),
        Tensor::from_f32(vec![cout], b).unwrap(),
    );
    let y = val(g, &format!("{name}.y"), out);
    g.add_node(
        name,
        Op::Conv(ConvAttrs {
            kernel: [3, 3],
            strides: [stride, stride],
            pads: [1, 1, 1, 1],
            dilations: [1, 1],
            auto_pad: AutoPad::NotSet,
            group: 1,
            layout: Layout::Nhwc,
            activation: Activation::Relu,
        }),
        vec![Some(x), Some(w), Some(b)],
        vec![y],
    );
    y
}

fn pool(g: &mut Graph, name: &str, x: ValueId, avg: bool, out: &[usize]) -> ValueId {
    let y = val(g, &format!("{name}.y"), out);
    let p = PoolAttrs {
        kernel: [2, 2],
        strides: [2, 2],
        pads: [0; 4],
        dilations: [1, 1],
        auto_pad: AutoPad::NotSet,
        ceil_mode: false,
        count_include_pad: false,
        layout: Layout::Nhwc,
    };
    let op = if avg {
        Op::AveragePool(p)
    } else {
        Op::MaxPool(p)
    };
    g.add_node(name, op, vec![Some(x)], vec![y]);
    y
}

/// x [1,16,16,3] → conv 3→8 (ReLU) → max pool 2×2 → conv 3×3/2 8→16 (ReLU)
/// → avg pool 2×2 → flatten → FC 64→10, canonical NHWC/OHWI, seeded.
fn small_cnn() -> Graph {
    let mut rng = Rng(0x5eed_cafe);
    let mut g = Graph::new("small_cnn");
    let x = g.add_input(
        "x",
        TensorType::new(DType::F32, Shape::known(&[1, 16, 16, 3])),
    );
    let h = conv(&mut g, &mut rng, "/conv1", x, (3, 8, 1), &[1, 16, 16, 8]);
    let h = pool(&mut g, "/pool1", h, false, &[1, 8, 8, 8]);
    let h = conv(&mut g, &mut rng, "/conv2", h, (8, 16, 2), &[1, 4, 4, 16]);
    let h = pool(&mut g, "/pool2", h, true, &[1, 2, 2, 16]);
    let f = val(&mut g, "/flat.y", &[1, 64]);
    g.add_node("/flat", Op::Flatten { axis: 1 }, vec![Some(h)], vec![f]);
    let w = g.add_const(
        "/fc.w",
        Tensor::from_f32(vec![10, 64], rng.weights(640, 64)).unwrap(),
    );
    let b = g.add_const(
        "/fc.b",
        Tensor::from_f32(vec![10], (0..10).map(|_| 0.1 * rng.uniform()).collect()).unwrap(),
    );
    let y = val(&mut g, "logits", &[1, 10]);
    g.add_node(
        "/fc",
        Op::FullyConnected {
            activation: Activation::None,
        },
        vec![Some(f), Some(w), Some(b)],
        vec![y],
    );
    g.outputs.push(y);
    g
}

/// Calibrates on samples `0..ncal`, measures on `ncal..ncal + ntest`.
fn measure(g: &Graph, ncal: usize, ntest: usize, overrides: &[&str]) -> QuantReport {
    let mut all = random_samples(g, ncal + ntest).unwrap();
    let test = all.split_off(ncal);
    let cal = calibrate(g, &all, &mut |_, _| {}).unwrap();
    let opts = QuantOptions {
        overrides: overrides
            .iter()
            .map(|s| parse_override(s).unwrap())
            .collect(),
        ..QuantOptions::default()
    };
    let a = assign(g, &opts.overrides).unwrap();
    let qg = quantize(g, &cal, &a, &opts).unwrap();
    evaluate(g, &qg, &test, &mut |_, _| {}).unwrap()
}

fn sqnr(r: &QuantReport, name: &str) -> f64 {
    let o = r.outputs.iter().find(|o| o.name == name).unwrap();
    o.sqnr_db.unwrap()
}

/// ≥ 35 dB at the logits with the default policy. Measured: 38.89 dB with 256
/// calibration samples (64: 36.17, 16: 32.05). With 16 samples the loss is
/// clipping, not arithmetic: conv2's output (16 values per channel and sample)
/// reaches 8.56 on the test samples but only 6.67 in calibration, and its
/// SQNR drops to 29.5 dB; with 256 samples every layer is 38–41 dB.
#[test]
fn small_cnn_int8_sqnr() {
    let g = small_cnn();
    // Everything is int8 under the default policy.
    let a = assign(&g, &[]).unwrap();
    assert!(a.node.values().all(|&p| p == Prec::Int8), "{:?}", a.node);
    let r = measure(&g, 256, 8, &[]);
    let db = sqnr(&r, "logits");
    assert!(db >= 37.8, "logits {db:.2} dB\n{}", r.to_markdown());
    // Every layer on its own output, cumulative error included.
    for e in &r.layers {
        let l = e.sqnr_db.unwrap_or(f64::INFINITY);
        assert!(l >= 37.0, "{} {l:.2} dB", e.name);
    }
}

fn fc(g: &mut Graph, rng: &mut Rng, name: &str, x: ValueId, rows: usize, k: usize) -> ValueId {
    let w = g.add_const(
        format!("{name}.w"),
        Tensor::from_f32(vec![k, k], rng.weights(k * k, k)).unwrap(),
    );
    let b = g.add_const(
        format!("{name}.b"),
        Tensor::from_f32(vec![k], (0..k).map(|_| 0.1 * rng.uniform()).collect()).unwrap(),
    );
    let y = val(g, &format!("{name}.y"), &[rows, k]);
    g.add_node(
        name,
        Op::FullyConnected {
            activation: Activation::None,
        },
        vec![Some(x), Some(w), Some(b)],
        vec![y],
    );
    y
}

/// Correlation of two feature sets, `corr = fa·fbᵀ` with fa = FC(a) [64, 32]
/// and fb = FC(b) [48, 32]: a MatMul of two activations.
fn correlation() -> Graph {
    let mut rng = Rng(0xc0 << 8 | 0x7e);
    let mut g = Graph::new("corr");
    let a = g.add_input("a", TensorType::new(DType::F32, Shape::known(&[64, 32])));
    let b = g.add_input("b", TensorType::new(DType::F32, Shape::known(&[48, 32])));
    let fa = fc(&mut g, &mut rng, "/fa", a, 64, 32);
    let fb = fc(&mut g, &mut rng, "/fb", b, 48, 32);
    let t = val(&mut g, "/fbT.y", &[32, 48]);
    g.add_node(
        "/fbT",
        Op::Transpose {
            perm: Some(vec![1, 0]),
        },
        vec![Some(fb)],
        vec![t],
    );
    let y = val(&mut g, "corr", &[64, 48]);
    g.add_node("/corr", Op::MatMul, vec![Some(fa), Some(t)], vec![y]);
    g.outputs.push(y);
    g
}

/// Measured (16 calibration / 8 test samples): fp16 MatMul 33.17 dB, int8
/// MatMul 32.14 dB at `corr`; the int8 MatMul alone (f32 FCs) 33.83 dB. The
/// loss is the per-tensor rounding of the two operands and the output, not
/// the MatMul arithmetic (exact, `hand.rs`).
#[test]
fn correlation_matmul_int8_sqnr() {
    let g = correlation();
    let mm = *g.order().last().unwrap();
    // Default: the MatMul of two activations runs in fp16 on dequantized inputs.
    let a = assign(&g, &[]).unwrap();
    assert_eq!(a.node[&mm], Prec::Fp16);
    let fp16 = sqnr(&measure(&g, 16, 8, &[]), "corr");
    let r = measure(&g, 16, 8, &["/corr=int8"]);
    let int8 = sqnr(&r, "corr");
    assert_eq!(r.layers.last().map(|e| e.precision.as_str()), Some("int8"));
    assert!(
        fp16 >= 32.1 && int8 >= 31.1 && fp16 - int8 < 2.0,
        "fp16 {fp16:.2}, int8 {int8:.2}"
    );
    let alone = sqnr(
        &measure(&g, 16, 8, &["/fa=f32", "/fb=f32", "/fbT=f32", "/corr=int8"]),
        "corr",
    );
    assert!(alone >= 32.8, "int8 MatMul alone {alone:.2}");
}

#[test]
#[ignore]
fn explore_small_cnn() {
    let g = small_cnn();
    for ncal in [16, 64, 256] {
        let r = measure(&g, ncal, 8, &[]);
        let l: Vec<String> = r
            .layers
            .iter()
            .map(|e| format!("{} {:.2}", e.name, e.sqnr_db.unwrap_or(f64::INFINITY)))
            .collect();
        println!(
            "ncal {ncal}: logits {:.2} | {}",
            sqnr(&r, "logits"),
            l.join(", ")
        );
    }
    // ranges of conv2.y on calib vs test
    let mut all = random_samples(&g, 16 + 8).unwrap();
    let test = all.split_off(16);
    let c1 = calibrate(&g, &all, &mut |_, _| {}).unwrap();
    let c2 = calibrate(&g, &test, &mut |_, _| {}).unwrap();
    for (v, st) in &c1.stats {
        let t = c2.stats.get(v).unwrap();
        println!(
            "{:12} calib [{:.3}, {:.3}]  test [{:.3}, {:.3}]",
            g.value(*v).name,
            st.min,
            st.max,
            t.min,
            t.max
        );
    }
}
#[test]
#[ignore]
fn explore_corr() {
    let g = correlation();
    for ncal in [16, 64, 256] {
        let f = measure(&g, ncal, 8, &[]);
        let i = measure(&g, ncal, 8, &["/corr=int8"]);
        let l = |r: &QuantReport| {
            r.layers
                .iter()
                .map(|e| format!("{} {:.2}", e.name, e.sqnr_db.unwrap_or(f64::INFINITY)))
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!(
            "ncal {ncal}: fp16 {:.2} int8 {:.2} | fp16 [{}] | int8 [{}]",
            sqnr(&f, "corr"),
            sqnr(&i, "corr"),
            l(&f),
            l(&i)
        );
        let fa = measure(
            &g,
            ncal,
            8,
            &["/fa=f32", "/fb=f32", "/fbT=f32", "/corr=int8"],
        );
        println!("   int8 MatMul alone (f32 FCs): {:.2}", sqnr(&fa, "corr"));
    }
}
