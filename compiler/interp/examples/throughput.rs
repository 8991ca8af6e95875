//! Rough throughput of the f32 kernels (not a test; no assertions):
//! `cargo run --release -p gapc-interp --example throughput`.

use gapc_ir::{Activation, AutoPad, ConvAttrs, Layout, Op, Tensor};
use std::time::Instant;

fn data(n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| ((i * 7919 % 1009) as f32 - 504.0) / 504.0)
        .collect()
}

fn time(label: &str, macs: f64, op: &Op, inputs: &[Option<&Tensor>]) {
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = Instant::now();
        let out = gapc_interp::eval_op(op, inputs);
        let dt = t.elapsed().as_secs_f64();
        assert!(out.is_ok(), "{label}: {out:?}");
        best = best.min(dt);
    }
    println!(
        "{label}: {:.2} ms, {:.2} GMAC/s",
        best * 1e3,
        macs / best / 1e9
    );
}

fn conv_case(layout: Layout, k: usize, group: usize, cin: usize, cout: usize, hw: usize) {
    let cig = cin / group;
    let (x, w) = match layout {
        Layout::Nchw => (vec![1, cin, hw, hw], vec![cout, cig, k, k]),
        Layout::Nhwc => (vec![1, hw, hw, cin], vec![cout, k, k, cig]),
    };
    let xt = Tensor::from_f32(x.clone(), data(x.iter().product())).expect("x");
    let wt = Tensor::from_f32(w.clone(), data(w.iter().product())).expect("w");
    let bt = Tensor::from_f32(vec![cout], data(cout)).expect("b");
    let p = k / 2;
    let op = Op::Conv(ConvAttrs {
        kernel: [k, k],
        strides: [1, 1],
        pads: [p; 4],
        dilations: [1, 1],
        auto_pad: AutoPad::NotSet,
        group,
        layout,
        activation: Activation::Relu,
    });
    let macs = (hw * hw * cout * cig * k * k) as f64;
    time(
        &format!("conv {layout} {hw}x{hw}x{cin}->{cout} {k}x{k} g{group}"),
        macs,
        &op,
        &[Some(&xt), Some(&wt), Some(&bt)],
    );
}

fn main() {
    conv_case(Layout::Nchw, 3, 1, 32, 32, 64);
    conv_case(Layout::Nhwc, 3, 1, 32, 32, 64);
    conv_case(Layout::Nchw, 1, 1, 32, 32, 64);
    conv_case(Layout::Nchw, 3, 32, 32, 32, 64);
    let x = Tensor::from_f32(vec![4848, 96], data(4848 * 96)).expect("x");
    let w = Tensor::from_f32(vec![96, 96], data(96 * 96)).expect("w");
    let b = Tensor::from_f32(vec![96], data(96)).expect("b");
    let fc = Op::FullyConnected {
        activation: Activation::None,
    };
    time(
        "fc [4848,96]x[96,96]",
        (4848 * 96 * 96) as f64,
        &fc,
        &[Some(&x), Some(&w), Some(&b)],
    );
}
