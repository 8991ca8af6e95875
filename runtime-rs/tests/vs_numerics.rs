//! gapc-rt's numerics against the reference crate gapc-numerics, function by
//! function: exhaustive over every 16-bit input where the input is 16 bits,
//! millions of random cases elsewhere. NaN results compare as "both NaN"
//! for f32 (docs/numerics.md: only stored values must agree; stored f16 and
//! bf16 NaNs are canonical and compare by bits).

use gapc_numerics as refn;
use gapc_rt::numerics as rt;
use gapc_rt::numerics::{Bf16, F16};
use half::{bf16, f16};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn u32(&mut self) -> u32 {
        self.next() as u32
    }
    fn range(&mut self, lo: i32, hi: i32) -> i32 {
        (i64::from(lo) + (self.next() % (i64::from(hi) - i64::from(lo) + 1) as u64) as i64) as i32
    }
}

fn same_f32(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

fn rf(b: u16) -> f16 {
    f16::from_bits(b)
}
fn rb(b: u16) -> bf16 {
    bf16::from_bits(b)
}

#[test]
fn conversions_exhaustive_over_16_bits() {
    for b in 0..=u16::MAX {
        assert!(
            same_f32(rt::f16_to_f32(F16(b)), refn::float::f16_to_f32(rf(b))),
            "{b:#x}"
        );
        assert!(same_f32(
            rt::bf16_to_f32(Bf16(b)),
            refn::float::bf16_to_f32(rb(b))
        ));
        assert_eq!(
            rt::f16_to_f32(F16(b)).to_bits(),
            refn::float::f16_to_f32(rf(b)).to_bits()
        );
        assert_eq!(
            rt::f16_to_bf16(F16(b)).0,
            refn::float::f16_to_bf16(rf(b)).to_bits()
        );
        assert_eq!(
            rt::bf16_to_f16(Bf16(b)).0,
            refn::float::bf16_to_f16(rb(b)).to_bits()
        );
    }
}

#[test]
fn f32_to_storage_on_every_4099th_pattern_and_all_ties() {
    let check = |b: u32| {
        let x = f32::from_bits(b);
        assert_eq!(
            rt::f16_from_f32(x).0,
            refn::float::f16_from_f32(x).to_bits(),
            "{b:#x}"
        );
        assert_eq!(
            rt::bf16_from_f32(x).0,
            refn::float::bf16_from_f32(x).to_bits(),
            "{b:#x}"
        );
    };
    let mut b = 0u64;
    while b <= u64::from(u32::MAX) {
        check(b as u32);
        b += 4099;
    }
    for p in 0..(1u32 << 19) {
        for low in [0x0FFF, 0x1000, 0x1001] {
            check((p << 13) | low);
        }
    }
    for p in 0..=0xFFFFu32 {
        for low in [0x7FFF, 0x8000, 0x8001] {
            check((p << 16) | low);
        }
    }
}

#[test]
fn approximations_exhaustive_over_16_bits() {
    use refn::approx as ra;
    type Pair = (fn(F16) -> F16, fn(f16) -> f16);
    let f16s: [Pair; 5] = [
        (rt::exp_f16, ra::exp_f16),
        (rt::sigmoid_f16, ra::sigmoid_f16),
        (rt::tanh_f16, ra::tanh_f16),
        (rt::rsqrt_f16, ra::rsqrt_f16),
        (rt::recip_f16, ra::recip_f16),
    ];
    type PairB = (fn(Bf16) -> Bf16, fn(bf16) -> bf16);
    let bf16s: [PairB; 5] = [
        (rt::exp_bf16, ra::exp_bf16),
        (rt::sigmoid_bf16, ra::sigmoid_bf16),
        (rt::tanh_bf16, ra::tanh_bf16),
        (rt::rsqrt_bf16, ra::rsqrt_bf16),
        (rt::recip_bf16, ra::recip_bf16),
    ];
    for b in 0..=u16::MAX {
        for (i, (ours, theirs)) in f16s.iter().enumerate() {
            assert_eq!(
                ours(F16(b)).0,
                theirs(rf(b)).to_bits(),
                "f16 fn #{i} at {b:#x}"
            );
        }
        for (i, (ours, theirs)) in bf16s.iter().enumerate() {
            assert_eq!(
                ours(Bf16(b)).0,
                theirs(rb(b)).to_bits(),
                "bf16 fn #{i} at {b:#x}"
            );
        }
    }
}

#[test]
fn f32_approximations_on_widened_f16_and_random_patterns() {
    use refn::approx as ra;
    type Pair = (fn(f32) -> f32, fn(f32) -> f32);
    let fns: [Pair; 5] = [
        (rt::exp_f32, ra::exp_f32),
        (rt::recip_f32, ra::recip_f32),
        (rt::rsqrt_f32, ra::rsqrt_f32),
        (rt::sigmoid_f32, ra::sigmoid_f32),
        (rt::tanh_f32, ra::tanh_f32),
    ];
    let mut r = Rng(0x9e37_79b9_7f4a_7c15);
    let inputs = (0..=u16::MAX)
        .map(|b| rt::f16_to_f32(F16(b)))
        .chain((0..1 << 20).map(|_| f32::from_bits(r.u32())));
    for x in inputs {
        for (i, (ours, theirs)) in fns.iter().enumerate() {
            assert!(
                same_f32(ours(x), theirs(x)),
                "f32 fn #{i} at {:#x}",
                x.to_bits()
            );
        }
    }
}

#[test]
fn storage_ops_on_a_million_random_pairs() {
    use refn::float as rfl;
    let mut r = Rng(7);
    for _ in 0..1 << 20 {
        let v = r.u32();
        let (a, b) = (v as u16, (v >> 16) as u16);
        assert_eq!(
            rt::add_f16(F16(a), F16(b)).0,
            rfl::add_f16(rf(a), rf(b)).to_bits()
        );
        assert_eq!(
            rt::sub_f16(F16(a), F16(b)).0,
            rfl::sub_f16(rf(a), rf(b)).to_bits()
        );
        assert_eq!(
            rt::mul_f16(F16(a), F16(b)).0,
            rfl::mul_f16(rf(a), rf(b)).to_bits()
        );
        assert_eq!(
            rt::div_f16(F16(a), F16(b)).0,
            rfl::div_f16(rf(a), rf(b)).to_bits()
        );
        assert_eq!(
            rt::add_bf16(Bf16(a), Bf16(b)).0,
            rfl::add_bf16(rb(a), rb(b)).to_bits()
        );
        assert_eq!(
            rt::sub_bf16(Bf16(a), Bf16(b)).0,
            rfl::sub_bf16(rb(a), rb(b)).to_bits()
        );
        assert_eq!(
            rt::mul_bf16(Bf16(a), Bf16(b)).0,
            rfl::mul_bf16(rb(a), rb(b)).to_bits()
        );
        assert_eq!(
            rt::div_bf16(Bf16(a), Bf16(b)).0,
            rfl::div_bf16(rb(a), rb(b)).to_bits()
        );
    }
}

#[test]
fn quantize_dequantize_and_rounding() {
    use refn::float as rfl;
    let mut r = Rng(11);
    for _ in 0..1 << 20 {
        let bits = r.u32();
        let x = f32::from_bits(bits);
        assert_eq!(
            rt::round_half_even_f32(x),
            rfl::round_half_even_f32(x),
            "{bits:#x}"
        );
        let h = r.u32() as u16;
        let inv = f32::from_bits((r.u32() & 0x807F_FFFF) | ((117 + r.u32() % 21) << 23));
        let zp = r.range(-128, 127);
        let (a, b) = (r.range(-200, 300), r.range(-200, 300));
        let (lo, hi) = (a.min(b), a.max(b));
        assert_eq!(
            rt::quantize_f16(F16(h), inv, zp, lo, hi),
            rfl::quantize_f16(rf(h), inv, zp, lo, hi)
        );
        assert_eq!(
            rt::quantize_bf16(Bf16(h), inv, zp, lo, hi),
            rfl::quantize_bf16(rb(h), inv, zp, lo, hi)
        );
        let q = r.range(-128, 255);
        let s = f32::from_bits((r.u32() & 0x807F_FFFF) | ((100 + r.u32() % 41) << 23));
        assert_eq!(
            rt::dequantize_f16(q, zp, s).0,
            rfl::dequantize_f16(q, zp, s).to_bits()
        );
        assert_eq!(
            rt::dequantize_bf16(q, zp, s).0,
            rfl::dequantize_bf16(q, zp, s).to_bits()
        );
        // The f32 quantizer of compiler/quant (ptq.rs quantize_f32) and the
        // f32 dequantization of its reference, written out here.
        let want_q =
            (i64::from(rfl::round_half_even_f32(x * inv)) + i64::from(zp)).clamp(-128, 127);
        assert_eq!(i64::from(rt::quantize_f32(x, inv, zp, -128, 127)), want_q);
        let want_d = (q - zp) as f32 * s;
        assert_eq!(rt::dequantize_f32(q, zp, s).to_bits(), want_d.to_bits());
    }
}

fn ref_requant(p: &rt::Requant) -> refn::int8::Requant {
    refn::int8::Requant {
        mult: refn::int8::Multiplier {
            scale: p.scale,
            shift: p.shift,
        },
        zero_point: p.zero_point,
        qmin: p.qmin,
        qmax: p.qmax,
    }
}

fn ref_bits(b: rt::ScaleBits) -> refn::int8::ScaleBits {
    match b {
        rt::ScaleBits::B8 => refn::int8::ScaleBits::B8,
        rt::ScaleBits::B16 => refn::int8::ScaleBits::B16,
        rt::ScaleBits::B32 => refn::int8::ScaleBits::B32,
    }
}

fn ref_norm(n: &rt::Ne16Norm) -> refn::int8::Ne16Norm {
    refn::int8::Ne16Norm {
        scale: n.scale,
        scale_bits: ref_bits(n.scale_bits),
        shift: n.shift,
        bias: n.bias,
        out: match n.out {
            rt::Ne16Out::S8 => refn::int8::Ne16Out::Signed8,
            rt::Ne16Out::U8 => refn::int8::Ne16Out::Unsigned8,
        },
    }
}

#[test]
fn integer_requantization_normquant_fold_add_and_pools() {
    let mut r = Rng(12345);
    let widths = [rt::ScaleBits::B8, rt::ScaleBits::B16, rt::ScaleBits::B32];
    let mut fold_outcomes = [0u32; 4]; // Ok, clip, scale, overflow
    for _ in 0..1 << 19 {
        let acc = r.u32() as i32 >> (r.u32() % 31);
        let bits = widths[(r.u32() % 3) as usize];
        let (a, b) = (r.u32() as i32, r.u32() as i32);
        let p = rt::Requant {
            scale: r.u32() & bits.max_scale(),
            shift: (r.u32() % 32) as u8,
            zero_point: if r.u32() % 2 == 0 {
                r.u32() as i32
            } else {
                r.range(-128, 127)
            },
            qmin: a.min(b),
            qmax: a.max(b),
        };
        let rp = ref_requant(&p);
        assert_eq!(rt::requantize(acc, &p), refn::int8::requantize(acc, &rp));
        let zp_in = r.range(-128, 127);
        assert_eq!(
            rt::rescale(acc, zp_in, &p),
            refn::elementwise::rescale(acc, zp_in, &rp)
        );

        let n = rt::Ne16Norm {
            scale: p.scale,
            scale_bits: bits,
            shift: p.shift,
            bias: (r.u32() % 2 == 0).then_some(r.u32() as i32),
            out: if r.u32() % 2 == 0 {
                rt::Ne16Out::S8
            } else {
                rt::Ne16Out::U8
            },
        };
        assert_eq!(
            rt::ne16_normquant(acc, &n),
            refn::int8::ne16_normquant(acc, &ref_norm(&n))
        );
        assert_eq!(
            rt::ne16_fits_without_wrap(acc, acc / 3, &n),
            refn::int8::ne16_fits_without_wrap(acc, acc / 3, &ref_norm(&n))
        );

        // Fold: int8, uint8 and the (rejected) int8-ReLU clips.
        let zp = r.range(-128, 127);
        let clip = r.u32() % 3;
        let fp = rt::Requant {
            zero_point: zp,
            qmin: [-128, 0, zp][clip as usize],
            qmax: if clip == 1 { 255 } else { 127 },
            ..p
        };
        let bias = r.u32() as i32 >> (r.u32() % 31);
        let fold_bits = widths[(r.u32() % 3) as usize];
        let ours = rt::ne16_fold(bias, &fp, fold_bits);
        let theirs = refn::int8::ne16_fold(bias, &ref_requant(&fp), ref_bits(fold_bits));
        match (ours, theirs) {
            (Ok(o), Ok(t)) => {
                fold_outcomes[0] += 1;
                assert_eq!(ref_norm(&o), t)
            }
            (Err(o), Err(t)) => {
                use refn::NumericsError as E;
                let t_code = match t {
                    E::Ne16UnsupportedClip { .. } => -1,
                    E::ScaleTooWide { .. } => -2,
                    E::BiasOverflow { .. } => -3,
                    other => panic!("unexpected reference error {other:?}"),
                };
                assert_eq!(o.code(), t_code);
                fold_outcomes[(-t_code) as usize] += 1;
            }
            (o, t) => panic!("fold differs: {o:?} vs {t:?}"),
        }
        let (sb, ws) = (r.u32() as i32, r.u32() as i32);
        assert_eq!(
            rt::ne16_signed_input_bias(sb, ws),
            refn::int8::ne16_signed_input_bias(sb, ws)
        );

        let ap = rt::AddParams {
            scale_a: r.u32() & 0xFFFF,
            scale_b: r.u32() & 0xFFFF,
            shift: (r.u32() % 32) as u8,
            zero_a: r.range(-128, 127),
            zero_b: r.range(-128, 127),
            zero_out: r.range(-128, 127),
            qmin: r.range(-128, 0),
            qmax: 127,
        };
        let rap = refn::elementwise::AddParams {
            scale_a: ap.scale_a,
            scale_b: ap.scale_b,
            shift: ap.shift,
            zero_a: ap.zero_a,
            zero_b: ap.zero_b,
            zero_out: ap.zero_out,
            qmin: ap.qmin,
            qmax: ap.qmax,
        };
        let (x, y) = (r.u32() as i8, r.u32() as i8);
        assert_eq!(rt::add_i8(x, y, &ap), refn::elementwise::add_i8(x, y, &rap));
        assert_eq!(
            rt::add_requant(i32::from(x), i32::from(y), &ap),
            refn::elementwise::add_requant(i32::from(x), i32::from(y), &rap)
        );
    }
    assert!(
        fold_outcomes.iter().all(|&c| c > 0),
        "fold outcomes {fold_outcomes:?}"
    );
    let mut w = [0i8; 300];
    let mut wu = [0u8; 300];
    for _ in 0..4096 {
        let n = (r.u32() % 301) as usize;
        for j in 0..n {
            w[j] = r.u32() as i8;
            wu[j] = r.u32() as u8;
        }
        let p = rt::Requant {
            scale: r.u32() & 0xFFFF,
            shift: (r.u32() % 32) as u8,
            zero_point: r.range(-128, 127),
            qmin: -128,
            qmax: 127,
        };
        let zp_in = r.range(-128, 127);
        let (xs, us) = (&w[..n], &wu[..n]);
        assert_eq!(
            rt::avgpool_i8(xs, zp_in, &p),
            refn::elementwise::avgpool_i8(xs, zp_in, &ref_requant(&p))
        );
        assert_eq!(rt::maxpool_i8(xs), refn::elementwise::maxpool_i8(xs));
        assert_eq!(rt::dot_i8(xs, xs), refn::int8::dot_i8(xs, xs));
        assert_eq!(rt::dot_u8_i8(us, xs), refn::int8::dot_u8_i8(us, xs));
    }
}

#[test]
fn rows_match_reference_on_typed_and_byte_rows() {
    let mut r = Rng(99);
    for _ in 0..300 {
        let n = 1 + (r.u32() % 700) as usize;
        let sigma = (1 + r.u32() % 3000) as f32 * 0.01;
        let offset = r.range(-50, 50) as f32;
        let mut val =
            |s: f32, o: f32| rt::f16_from_f32(r.range(-10000, 10000) as f32 * 0.0001 * s + o);
        let x: Vec<F16> = (0..n).map(|_| val(sigma, offset)).collect();
        let g: Vec<F16> = (0..n).map(|_| val(1.0, 1.0)).collect();
        let b: Vec<F16> = (0..n).map(|_| val(0.5, 0.0)).collect();
        let h = |v: &[F16]| v.iter().map(|x| rf(x.0)).collect::<Vec<_>>();
        let (xh, gh, bh) = (h(&x), h(&g), h(&b));
        let bytes: Vec<u8> = x.iter().flat_map(|v| v.0.to_le_bytes()).collect();

        let d = rt::dot_f16(&x[..], &g[..]);
        assert!(same_f32(d, refn::kernels::dot_f16(&xh, &gh)));
        assert!(
            same_f32(rt::dot_f16(&bytes[..], &g[..]), d),
            "byte rows read like typed rows"
        );
        let xb: Vec<bf16> = x.iter().map(|v| rb(v.0)).collect();
        let gb: Vec<bf16> = g.iter().map(|v| rb(v.0)).collect();
        assert!(same_f32(
            rt::dot_bf16(&x[..], &g[..]),
            refn::kernels::dot_bf16(&xb, &gb)
        ));
        assert_eq!(
            rt::linear_f16(&x[..], &g[..], b[0]).0,
            refn::kernels::linear_f16(&xh, &gh, bh[0]).to_bits()
        );

        let eps = f32::from_bits(0x3727_C5AC);
        let mut y = vec![F16(0); n];
        rt::layernorm_f16(&x, &g, &b, eps, &mut y).expect("layernorm");
        let want = refn::kernels::layernorm_f16(&xh, &gh, &bh, eps).expect("reference layernorm");
        assert!(
            y.iter().zip(&want).all(|(a, b)| a.0 == b.to_bits()),
            "layernorm n={n}"
        );
        rt::softmax_f16(&x, &mut y).expect("softmax");
        let want = refn::kernels::softmax_f16(&xh).expect("reference softmax");
        assert!(
            y.iter().zip(&want).all(|(a, b)| a.0 == b.to_bits()),
            "softmax n={n}"
        );
    }
    assert!(rt::softmax_f16(&[], &mut []).is_err());
    assert!(rt::layernorm_f16(&[F16(0)], &[], &[F16(0)], 0.0, &mut [F16(0)]).is_err());
}

#[test]
fn requantize_hwc_matches_reference_and_checks_ranges() {
    let mut r = Rng(5);
    let acc: Vec<i32> = (0..4 * 37).map(|_| r.u32() as i32 >> 12).collect();
    let params: Vec<rt::Requant> = (0..4)
        .map(|c| rt::Requant {
            scale: 1 + r.u32() % 255,
            shift: 8 + c as u8,
            zero_point: c,
            qmin: if c == 2 { c } else { -128 },
            qmax: 127,
        })
        .collect();
    let rp: Vec<refn::int8::Requant> = params.iter().map(ref_requant).collect();
    let mut out = vec![0i8; acc.len()];
    rt::requantize_hwc_i8(&acc, &params, &mut out).unwrap();
    assert_eq!(out, refn::int8::requantize_hwc_i8(&acc, &rp).unwrap());
    let u8p: Vec<rt::Requant> = params
        .iter()
        .map(|p| rt::Requant {
            qmin: 0,
            qmax: 255,
            zero_point: 100,
            ..*p
        })
        .collect();
    let u8r: Vec<refn::int8::Requant> = u8p.iter().map(ref_requant).collect();
    let mut outu = vec![0u8; acc.len()];
    rt::requantize_hwc_u8(&acc, &u8p, &mut outu).unwrap();
    assert_eq!(outu, refn::int8::requantize_hwc_u8(&acc, &u8r).unwrap());
    assert!(
        rt::requantize_hwc_i8(&acc[..5], &params, &mut out).is_err(),
        "not a multiple of C"
    );
    assert!(
        rt::requantize_hwc_i8(&acc, &u8p, &mut out).is_err(),
        "uint8 range into int8"
    );
    assert!(
        rt::requantize_hwc_i8(&acc, &params, &mut out[..7]).is_err(),
        "short output"
    );
    assert!(
        rt::requantize_hwc_u8(&acc, &[], &mut outu).is_err(),
        "no channels"
    );
}

/// PatchCorr: gapc-rt's kernel, on 1, 3 and 8 cores, equals
/// gapc-numerics' `patch_corr_f16` bit for bit on random maps and
/// coordinates that reach outside the map (and NaN / huge ones).
#[test]
fn patchcorr_equals_numerics() {
    use gapc_numerics::patchcorr::{patch_corr_f16, PatchCorrDims};
    use gapc_rt::kernels_f16::{patchcorr_f16, PatchCorrF16};
    use gapc_rt::split::Split;
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for (radius, ch, h, w) in [
        (3usize, 16usize, 9usize, 11usize),
        (1, 3, 4, 5),
        (7, 2, 20, 3),
    ] {
        let d = PatchCorrDims {
            edges: 13,
            patches: 4,
            frames: 3,
            channels: ch,
            height: h,
            width: w,
            radius,
        };
        let val = |rng: &mut Rng| f16::from_f32(rng.range(-3000, 3000) as f32 / 997.0);
        let g: Vec<f16> = (0..d.patches * ch * 9).map(|_| val(&mut rng)).collect();
        let f: Vec<f16> = (0..d.frames * ch * h * w).map(|_| val(&mut rng)).collect();
        let mut c: Vec<f32> = (0..d.edges * 18)
            .map(|_| rng.range(-400, 1600) as f32 / 113.0)
            .collect();
        c[5] = f32::NAN;
        c[30] = 3.0e9;
        c[31] = -0.0;
        let kk: Vec<i64> = (0..d.edges).map(|_| i64::from(rng.range(0, 3))).collect();
        let jj: Vec<i64> = (0..d.edges).map(|_| i64::from(rng.range(0, 2))).collect();
        let want = patch_corr_f16(&d, &g, &f, &c, &kk, &jj).unwrap();
        let b16 = |v: &[f16]| {
            v.iter()
                .flat_map(|x| x.to_bits().to_le_bytes())
                .collect::<Vec<u8>>()
        };
        let b32 = |v: &[i64]| {
            v.iter()
                .flat_map(|&x| (x as i32).to_le_bytes())
                .collect::<Vec<u8>>()
        };
        let (gb, fb, kb, jb) = (b16(&g), b16(&f), b32(&kk), b32(&jj));
        let cb: Vec<u8> = c.iter().flat_map(|x| x.to_le_bytes()).collect();
        let args = PatchCorrF16 {
            gmap: &gb,
            fmap: &fb,
            coords: &cb,
            kk: &kb,
            jj: &jb,
            edges: d.edges as u32,
            patches: d.patches as u32,
            frames: d.frames as u32,
            channels: ch as u32,
            height: h as u32,
            width: w as u32,
            radius: radius as u32,
        };
        for cores in [1u32, 3, 8] {
            let mut y = vec![0x55u8; 2 * d.out_len()];
            for core in 0..cores {
                let bad = patchcorr_f16(
                    &args,
                    &mut y,
                    Split {
                        core,
                        n_cores: cores,
                    },
                )
                .unwrap();
                assert!(!bad);
            }
            assert_eq!(y, b16(&want), "radius {radius}, {cores} cores");
        }
    }
}

/// BundleAdjust: gapc-rt's kernel (results at the end of its scratch) equals
/// gapc-numerics' `bundle_adjust_f32` bit for bit on a synthetic window:
/// 5 poses (t0 = 1), 12 patches, 60 edges, targets = projections + noise.
#[test]
fn bundle_adjust_equals_numerics() {
    use gapc_numerics::bundle::{bundle_adjust_f32, BundleDims};
    use gapc_rt::bundle::{
        bundle_adjust_f32 as rt_ba, bundle_adjust_scratch_words, BundleAdjustF32,
    };
    use gapc_rt::split::Split;
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let mut u = |lo: f32, hi: f32| lo + (hi - lo) * (rng.u32() as f32 / u32::MAX as f32);
    let (n, p, e) = (5usize, 12usize, 60usize);
    let mut poses = Vec::new();
    for _ in 0..n {
        let q = [u(-0.02, 0.02), u(-0.02, 0.02), u(-0.02, 0.02), 1.0];
        poses.extend([u(-0.1, 0.1), u(-0.1, 0.1), u(-0.1, 0.1)]);
        poses.extend(q);
    }
    let mut patches = Vec::new();
    for _ in 0..p {
        patches.extend([u(5.0, 80.0), u(5.0, 60.0), u(0.2, 1.0)]);
    }
    let intr = [64.875f32, 64.875, 43.125, 32.375];
    let (mut ii, mut jj, mut kk, mut target, mut weight) = (vec![], vec![], vec![], vec![], vec![]);
    for x in 0..e {
        ii.push(x % n);
        jj.push((x * 7 + 1) % n);
        let k = (x * 5) % p;
        kk.push(k);
        target.extend([
            patches[3 * k] + u(-1.0, 1.0),
            patches[3 * k + 1] + u(-1.0, 1.0),
        ]);
        weight.extend([u(0.1, 1.0), u(0.1, 1.0)]);
    }
    let d = BundleDims {
        poses: n,
        patches: p,
        edges: e,
        t0: 1,
        iterations: 2,
        lmbda: 1e-4,
        ep: 1e-4,
    };
    let (tp, xp) =
        bundle_adjust_f32(&d, &poses, &patches, &intr, &target, &weight, &ii, &jj, &kk).unwrap();
    let f = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let i = |v: &[usize]| {
        v.iter()
            .flat_map(|&x| (x as i32).to_le_bytes())
            .collect::<Vec<u8>>()
    };
    let (pb, xb, ib, tb, wb) = (f(&poses), f(&patches), f(&intr), f(&target), f(&weight));
    let (iib, jjb, kkb) = (i(&ii), i(&jj), i(&kk));
    let a = BundleAdjustF32 {
        poses: &pb,
        patches: &xb,
        intrinsics: &ib,
        target: &tb,
        weight: &wb,
        ii: &iib,
        jj: &jjb,
        kk: &kkb,
        n_poses: n as u32,
        n_patches: p as u32,
        edges: e as u32,
        t0: 1,
        iterations: 2,
        lmbda: 1e-4,
        ep: 1e-4,
    };
    let words = bundle_adjust_scratch_words(n as u32, p as u32, 1);
    for cores in [1u32, 8] {
        let mut scratch = vec![0xAAu8; 4 * words];
        for core in 0..cores {
            assert_eq!(
                rt_ba(
                    &a,
                    &mut scratch,
                    Split {
                        core,
                        n_cores: cores
                    }
                )
                .unwrap(),
                0
            );
        }
        let res = &scratch[4 * (words - 7 * n - 3 * p)..];
        assert_eq!(&res[..28 * n], f(&tp).as_slice(), "poses, {cores} cores");
        assert_eq!(&res[28 * n..], f(&xp).as_slice(), "patches, {cores} cores");
    }
    // The solve moved the free poses and the depths.
    assert_ne!(tp[7..], poses[7..]);
    assert_eq!(tp[..7], poses[..7], "pose 0 is fixed");
}
