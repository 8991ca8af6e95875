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
