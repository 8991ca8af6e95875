//! Storage round trips through the reference executor: f32 → int8 → f32/f16
//! (Quantize then Dequantize nodes) and f32 → f16/bf16 → f32 (Cast nodes).
//!
//! The graphs are `x → /q (Identity) → /dq (Identity) → y`; the precision of
//! each Identity decides which conversion nodes the quantizer inserts.

use gapc_ir::{DType, Graph, NodeId, Op, Shape, Tensor, TensorType, ValueId};
use gapc_quant::calibrate::{int8_params, Calibration, ValueStats};
use gapc_quant::policy::{assign, parse_override};
use gapc_quant::{quantize, run_reference, NodeQuant, QuantOptions, QuantizedGraph};

fn chain(n: usize) -> (Graph, ValueId) {
    let mut g = Graph::new("roundtrip");
    let ty = TensorType::new(DType::F32, Shape::known(&[1, n]));
    let x = g.add_input("x", ty.clone());
    let h = g.add_value("h", ty.clone());
    let y = g.add_value("y", ty);
    g.add_node("/q", Op::Identity, vec![Some(x)], vec![h]);
    g.add_node("/dq", Op::Identity, vec![Some(h)], vec![y]);
    g.outputs.push(y);
    (g, x)
}

/// Quantizes the chain with `overrides` and calibration range `[lo, hi]` on x.
fn build(g: &Graph, x: ValueId, lo: f32, hi: f32, overrides: &[&str]) -> QuantizedGraph {
    let mut cal = Calibration::default();
    cal.stats.insert(
        x,
        ValueStats {
            min: lo,
            max: hi,
            samples: vec![],
            seen: true,
            dims: vec![],
        },
    );
    let opts = QuantOptions {
        overrides: overrides
            .iter()
            .map(|s| parse_override(s).unwrap())
            .collect(),
        ..QuantOptions::default()
    };
    let a = assign(g, &opts.overrides).unwrap();
    quantize(g, &cal, &a, &opts).unwrap()
}

/// Runs it; returns the int8 tensor after the Quantize node (if any) and y as f32.
fn run(qg: &QuantizedGraph, xs: &[f32]) -> (Option<Vec<i8>>, Vec<f32>) {
    let x = Tensor::from_f32(vec![1, xs.len()], xs.to_vec()).unwrap();
    let mut q8 = None;
    let mut observe = |n: NodeId, outs: &[Tensor]| {
        if matches!(qg.nodes[n], NodeQuant::Quantize { .. }) {
            if let gapc_ir::Data::I8(v) = outs[0].data() {
                q8 = Some(v.clone());
            }
        }
    };
    let out = run_reference(qg, &[("x".into(), x)], &mut observe).unwrap();
    let y = gapc_quant::reference::to_f32(&out[0].1, &qg.values[qg.graph.outputs[0]]).unwrap();
    (q8, y)
}

/// In-range values land within s/2 of themselves, values outside clip to
/// the grid's ends, real 0 is the zero point exactly (also for ranges that
/// do not contain 0: the range is widened to contain it).
#[test]
fn int8_quantize_dequantize_round_trip() {
    let ranges = [
        (-1.0f32, 1.0f32),
        (-0.37, 1.93),
        (0.0, 6.0),
        (0.5, 2.0),
        (-3.3, -0.2),
        (-1e-3, 250.0),
    ];
    for (lo, hi) in ranges {
        let (s, zp) = int8_params(lo, hi);
        let (lo_eff, hi_eff) = (lo.min(0.0), hi.max(0.0));
        let mut xs: Vec<f32> = (0..=1000)
            .map(|i| lo_eff + (hi_eff - lo_eff) * i as f32 / 1000.0)
            .collect();
        xs.extend([0.0, -0.0]);
        let n_in = xs.len();
        let far = (hi_eff - lo_eff) * 3.0;
        xs.extend([
            lo_eff - far,
            hi_eff + far,
            -1e30,
            1e30,
            f32::NEG_INFINITY,
            f32::INFINITY,
        ]);
        let (g, x) = chain(xs.len());
        // /q int8 (default policy for Identity on a float graph input), /dq f32.
        let qg = build(&g, x, lo, hi, &["/dq=f32"]);
        let (q, y) = run(&qg, &xs);
        let q = q.expect("a Quantize node");
        let (grid_lo, grid_hi) = ((-128 - zp) as f32 * s, (127 - zp) as f32 * s);
        // The grid ends are within s/2 of the calibrated range ends (zp rounding).
        assert!(
            (grid_lo - lo_eff).abs() <= s / 2.0 + 1e-6
                && (grid_hi - hi_eff).abs() <= s / 2.0 + 1e-6,
            "[{lo}, {hi}]: grid [{grid_lo}, {grid_hi}]"
        );
        for i in 0..n_in {
            // s/2 from rounding, plus the f32 products x·(1/s) and (q − zp)·s.
            let tol = s / 2.0 + 4.0 * f32::EPSILON * xs[i].abs().max(s);
            assert!(
                (y[i] - xs[i]).abs() <= tol,
                "[{lo}, {hi}] x = {} → q {} → {} (s = {s}, zp = {zp})",
                xs[i],
                q[i],
                y[i]
            );
        }
        for i in [n_in - 2, n_in - 1] {
            assert_eq!(
                i32::from(q[i]),
                zp,
                "[{lo}, {hi}]: real 0 is the zero point"
            );
            assert_eq!(y[i], 0.0, "[{lo}, {hi}]: the zero point is real 0");
        }
        for i in [n_in, n_in + 2, n_in + 4] {
            assert_eq!((q[i], y[i]), (-128, grid_lo), "[{lo}, {hi}] x = {}", xs[i]);
        }
        for i in [n_in + 1, n_in + 3, n_in + 5] {
            assert_eq!((q[i], y[i]), (127, grid_hi), "[{lo}, {hi}] x = {}", xs[i]);
        }
        // NaN quantizes to the zero point (round_half_even_f32(NaN) = 0).
        let (g1, x1) = chain(1);
        let (q, y) = run(&build(&g1, x1, lo, hi, &["/dq=f32"]), &[f32::NAN]);
        assert_eq!((q.map(|v| i32::from(v[0])), y[0]), (Some(zp), 0.0));
    }
}

/// Dequantize straight to f16 (`/dq` in fp16): `f16((q − zp)·s)`, so the
/// error is s/2 plus one f16 rounding; the zero point is exactly 0.
#[test]
fn int8_dequantize_to_f16_round_trip() {
    let (lo, hi) = (-0.37f32, 1.93f32);
    let (s, zp) = int8_params(lo, hi);
    let mut xs: Vec<f32> = (0..=500)
        .map(|i| lo + (hi - lo) * i as f32 / 500.0)
        .collect();
    xs.push(0.0);
    let (g, x) = chain(xs.len());
    let qg = build(&g, x, lo, hi, &["/dq=fp16"]);
    assert_eq!(qg.values[qg.graph.outputs[0]], gapc_quant::Storage::F16);
    let (q, y) = run(&qg, &xs);
    for (i, (&a, &b)) in xs.iter().zip(&y).enumerate() {
        let tol = s / 2.0 + a.abs() * 2f32.powi(-11) + 4.0 * f32::EPSILON;
        assert!((a - b).abs() <= tol, "x = {a} → {b}");
        if a == 0.0 {
            assert_eq!((q.as_ref().map(|q| i32::from(q[i])), b), (Some(zp), 0.0));
        }
    }
}

/// xorshift32 bit patterns plus the f16/bf16 edge cases.
fn test_floats() -> Vec<f32> {
    let mut v = vec![
        0.0,
        -0.0,
        1.0,
        -1.0,
        65504.0,                    // f16 max
        65519.996,                  // rounds down to 65504
        65520.0,                    // tie above f16 max → inf
        2f32.powi(-14),             // smallest normal f16
        2f32.powi(-24),             // smallest subnormal f16
        2f32.powi(-25),             // tie between 0 and 2^-24 → 0 (even)
        3.0 * 2f32.powi(-25),       // tie → 2·2^-24 (even)
        1.0 + 2f32.powi(-11),       // tie → 1.0 (even)
        1.0 + 3.0 * 2f32.powi(-11), // tie → 1 + 2^-9 (even)
        1.0 + 2f32.powi(-8),        // bf16 tie → 1.0
        f32::MAX,
        f32::MIN_POSITIVE,
        1e-45,
        f32::INFINITY,
        f32::NEG_INFINITY,
    ];
    let mut s = 0x1234_5678u32;
    for _ in 0..20_000 {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        let x = f32::from_bits(s);
        if !x.is_nan() {
            v.push(x);
        }
    }
    v
}

/// f32 → f16 → f32 through Cast nodes equals the `half` crate's
/// round-to-nearest-even conversion bit for bit (an independent
/// implementation of the numerics crate's bit-level one); same for bf16.
#[test]
fn f16_and_bf16_cast_round_trips() {
    let mut xs = test_floats();
    xs.push(f32::NAN);
    let (g, x) = chain(xs.len());
    for (prec, expect) in [
        (
            "fp16",
            (|x: f32| half::f16::from_f32(x).to_f32()) as fn(f32) -> f32,
        ),
        ("bf16", |x: f32| half::bf16::from_f32(x).to_f32()),
    ] {
        let qg = build(&g, x, -1.0, 1.0, &[&format!("/q={prec}"), "/dq=f32"]);
        let casts = qg
            .graph
            .order()
            .iter()
            .filter(|&&n| matches!(qg.graph.node(n).op, Op::Cast { .. }))
            .count();
        assert_eq!(casts, 2, "{prec}: one Cast in, one Cast out");
        let (q, y) = run(&qg, &xs);
        assert!(q.is_none());
        for (&a, &b) in xs.iter().zip(&y) {
            if a.is_nan() {
                assert!(b.is_nan(), "{prec}: NaN stays NaN");
                continue;
            }
            let e = expect(a);
            assert_eq!(
                b.to_bits(),
                e.to_bits(),
                "{prec}: {a:e} → {b:e}, expected {e:e}"
            );
        }
    }
}
