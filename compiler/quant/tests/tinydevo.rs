//! TinyDEVO 240×180 patchifier accuracy thresholds (SQNR vs the f32
//! interpreter on the held-out test frame; calibration on the 4 calib frames).
//! Each bound is the measured value minus 1 dB (docs/quantization.md).
mod common;
use gapc_quant::policy::parse_override;
use gapc_quant::QuantOptions;

fn sqnr(r: &gapc_quant::QuantReport, name: &str) -> f64 {
    let o = r.outputs.iter().find(|o| o.name == name).unwrap();
    o.sqnr_db.unwrap_or(f64::INFINITY)
}

#[test]
fn tinydevo_patchifier_sqnr() {
    let g = common::load("onnx/tinydevo_240x180_patchifier.onnx", &[]);
    let calib = common::samples(&g, "data/evg_240x180/calib.npz");
    let test = common::samples(&g, "data/evg_240x180/test.npz");
    let cal = gapc_quant::calibrate(&g, &calib, &mut |_, _| {}).unwrap();
    let report = |opts: &QuantOptions| {
        let a = gapc_quant::policy::assign(&g, &opts.overrides).unwrap();
        let qg = gapc_quant::quantize(&g, &cal, &a, opts).unwrap();
        gapc_quant::evaluate(&g, &qg, &test, &mut |_, _| {}).unwrap()
    };
    // Default policy, minmax: measured fmap 16.40, imap 38.32, score 53.76 dB.
    let mut r = report(&QuantOptions::default());
    r.observer = QuantOptions::default().observer.to_string();
    r.calib_samples = calib.len();
    // The whole report (per output and per layer, 0.01 dB) is reviewed like
    // code: a change in any layer's accuracy shows up in the diff.
    insta::assert_snapshot!("tinydevo_240x180_patchifier_report", r.to_markdown());
    let got = [sqnr(&r, "fmap"), sqnr(&r, "imap"), sqnr(&r, "score")];
    assert!(
        got[0] >= 15.4 && got[1] >= 37.3 && got[2] >= 52.7,
        "{got:?}"
    );
    // fnet in fp16 (the override that meets fmap ≥ 30): measured 51.16 dB;
    // the int8 paths are untouched.
    let r = report(&QuantOptions {
        overrides: vec![parse_override("/fnet/*=fp16").unwrap()],
        ..QuantOptions::default()
    });
    let got = [sqnr(&r, "fmap"), sqnr(&r, "imap")];
    assert!(got[0] >= 50.1 && got[1] >= 37.3, "{got:?}");
}
