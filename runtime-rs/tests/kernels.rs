//! Kernel tests: runtime-c's hand-computed cases, random shapes against
//! direct reference loops written here (accumulating in i64, requantizing
//! with gapc-numerics), NE16 against the cluster conv, and split
//! independence: 1, 2, 3 and 8 cores and a direct call give the same bytes.

use gapc_rt::convert::{convert, Convert, Cvt};
use gapc_rt::datamove::{copy_nd, remap_nd, Border, CopyNd, Remap};
use gapc_rt::kernels_f16::*;
use gapc_rt::kernels_i8::*;
use gapc_rt::ne16::*;
use gapc_rt::numerics::*;
use gapc_rt::{team, Error, Ne16Error, Split};

const CORE_COUNTS: [u32; 4] = [1, 2, 3, 8];

/// Runs `k` once per split of every core count (and once directly) on a
/// copy of `init`, checks that all give the same bytes, returns them.
fn all_splits(init: &[u8], mut k: impl FnMut(&mut [u8], Split)) -> Vec<u8> {
    let mut direct = init.to_vec();
    k(&mut direct, Split::ALL);
    for n in CORE_COUNTS {
        let mut y = init.to_vec();
        for s in team(n) {
            k(&mut y, s);
        }
        assert_eq!(y, direct, "{n} cores differ from a direct call");
    }
    direct
}

struct Lcg(u32);
impl Lcg {
    fn range(&mut self, lo: i32, hi: i32) -> i32 {
        self.0 = self.0.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        lo + ((self.0 >> 8) % (hi - lo + 1) as u32) as i32
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.range(0, 255) as u8).collect()
    }
}

fn i8s(v: &[i8]) -> Vec<u8> {
    v.iter().map(|&x| x as u8).collect()
}

fn h(v: f32) -> F16 {
    f16_from_f32(v)
}

fn f16_bytes(v: &[F16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.0.to_le_bytes()).collect()
}

fn u16s(b: &[u8]) -> Vec<u16> {
    b.chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect()
}

const RQ1: Requant = Requant::IDENTITY_I8;

fn conv<'a>(x: &'a [u8], w: &'a [u8], params: ChannelParams<'a>) -> ConvI8<'a> {
    ConvI8 {
        input: x,
        weights: w,
        params,
        in_h: 4,
        in_w: 4,
        in_c: 1,
        out_h: 4,
        out_w: 4,
        out_c: 1,
        k_h: 3,
        k_w: 3,
        stride_h: 1,
        stride_w: 1,
        dil_h: 1,
        dil_w: 1,
        pad_top: 1,
        pad_left: 1,
        groups: 1,
        pad_value: 0,
        in_type: I8Type::S8,
        out_type: I8Type::S8,
    }
}

#[test]
fn conv3x3_on_4x4_hand_computed() {
    let x: Vec<u8> = (1..=16).collect();
    let w = [1u8; 9];
    let rq = [Requant {
        scale: 1,
        shift: 1,
        ..RQ1
    }];
    let p = ChannelParams::Tables {
        bias: None,
        rq: &rq,
    };
    let a = conv(&x, &w, p);
    let y = all_splits(&[0x55; 16], |y, s| conv_i8(&a, y, s).unwrap());
    let want = [
        7, 12, 15, 11, 17, 27, 32, 23, 29, 45, 50, 35, 23, 36, 39, 27,
    ];
    assert_eq!(y, want);
    let s2 = ConvI8 {
        out_h: 2,
        out_w: 2,
        stride_h: 2,
        stride_w: 2,
        ..a
    };
    let y = all_splits(&[0; 4], |y, s| conv_i8(&s2, y, s).unwrap());
    assert_eq!(y, [7, 15, 29, 50]);
    let bias = [-10];
    let padded = ConvI8 {
        params: ChannelParams::Tables {
            bias: Some(&bias),
            rq: &[RQ1],
        },
        pad_value: -2,
        ..a
    };
    let y = all_splits(&[0; 16], |y, s| conv_i8(&padded, y, s).unwrap());
    assert_eq!(y[0] as i8, 14 + 5 * -2 - 10); // 5 padded taps read -2
    assert_eq!(y[5] as i8, 54 - 10);
}

#[test]
fn depthwise_hand_computed() {
    let mut x = [0u8; 18];
    for p in 0..9 {
        x[2 * p] = p as u8 + 1;
        x[2 * p + 1] = 10;
    }
    let w = i8s(&[1, 0, -1, 2, 0, -2, 1, 0, -1, 1, 1, 1, 1, 1, 1, 1, 1, 1]);
    let rq = [RQ1, RQ1];
    let a = ConvI8 {
        in_h: 3,
        in_w: 3,
        in_c: 2,
        out_h: 1,
        out_w: 1,
        out_c: 2,
        pad_top: 0,
        pad_left: 0,
        groups: 2,
        ..conv(
            &x,
            &w,
            ChannelParams::Tables {
                bias: None,
                rq: &rq,
            },
        )
    };
    let y = all_splits(&[0; 2], |y, s| conv_i8(&a, y, s).unwrap());
    assert_eq!(y[0] as i8, 1 - 3 + 8 - 12 + 7 - 9);
    assert_eq!(y[1], 90);
}

#[test]
fn fc_hand_computed_and_packed_params() {
    let x = i8s(&[1, 2, 3, -1, 0, 4]);
    let w = i8s(&[1, 1, 1, 2, -1, 0]);
    let bias = [10, -5];
    let rq = [
        RQ1,
        Requant {
            zero_point: 3,
            ..RQ1
        },
    ];
    let a = FcI8 {
        input: &x,
        weights: &w,
        params: ChannelParams::Tables {
            bias: Some(&bias),
            rq: &rq,
        },
        m: 2,
        k: 3,
        n: 2,
        in_type: I8Type::S8,
        out_type: I8Type::S8,
    };
    let y = all_splits(&[0; 4], |y, s| fc_i8(&a, y, s).unwrap());
    assert_eq!(y, i8s(&[16, -2, 13, -4]));
    // uint8 input, uint8 ReLU output.
    let xu = [200u8, 100];
    let wu = i8s(&[1, -1, -1, 0]);
    let rqu = [Requant {
        qmin: 0,
        qmax: 255,
        ..RQ1
    }; 2];
    let b = FcI8 {
        input: &xu,
        weights: &wu,
        params: ChannelParams::Tables {
            bias: None,
            rq: &rqu,
        },
        m: 1,
        k: 2,
        n: 2,
        in_type: I8Type::U8,
        out_type: I8Type::U8,
    };
    let y = all_splits(&[9; 2], |y, s| fc_i8(&b, y, s).unwrap());
    assert_eq!(y, [100, 0]);
    // The Program's packed (bias, scale, shift) triples give the same result.
    let mut packed = Vec::new();
    for (b, r) in bias.iter().zip(&rq) {
        packed.extend_from_slice(&b.to_le_bytes());
        packed.extend_from_slice(&r.scale.to_le_bytes());
        packed.extend_from_slice(&u32::from(r.shift).to_le_bytes());
    }
    let c = FcI8 {
        params: ChannelParams::Packed {
            bytes: &packed,
            zero_point: 0,
            qmin: -128,
            qmax: 127,
        },
        ..a
    };
    let y = all_splits(&[0; 4], |y, s| fc_i8(&c, y, s).unwrap());
    // Channel 1 had zero point 3 in the table; packed params share zp 0.
    assert_eq!(y, i8s(&[16, -5, 13, -7]));
}

#[test]
fn pools_hand_computed() {
    let x: Vec<u8> = (1..=16).collect();
    let mut a = PoolI8 {
        input: &x,
        in_h: 4,
        in_w: 4,
        c: 1,
        out_h: 2,
        out_w: 2,
        k_h: 2,
        k_w: 2,
        stride_h: 2,
        stride_w: 2,
        pad_top: 0,
        pad_left: 0,
        kind: PoolKind::Max,
    };
    assert_eq!(
        all_splits(&[0; 4], |y, s| pool_i8(&a, y, s).unwrap()),
        [6, 8, 14, 16]
    );
    let quarter = Requant { shift: 2, ..RQ1 };
    a.kind = PoolKind::Avg {
        zp_in: 0,
        rq: quarter,
    };
    // 3.5 -> 4, 5.5 -> 6, 11.5 -> 12, 13.5 -> 14 (half up).
    assert_eq!(
        all_splits(&[0; 4], |y, s| pool_i8(&a, y, s).unwrap()),
        [4, 6, 12, 14]
    );
    let x2 = [4u8, 8, 12, 16];
    let mut by_count = [RQ1; 10];
    by_count[4] = quarter;
    let b = PoolI8 {
        input: &x2,
        in_h: 2,
        in_w: 2,
        k_h: 3,
        k_w: 3,
        stride_h: 1,
        stride_w: 1,
        pad_top: 1,
        pad_left: 1,
        kind: PoolKind::AvgByCount {
            zp_in: 0,
            rq_by_count: &by_count,
        },
        ..a
    };
    assert_eq!(
        all_splits(&[0; 4], |y, s| pool_i8(&b, y, s).unwrap()),
        [10; 4]
    );
    let short = PoolI8 {
        kind: PoolKind::AvgByCount {
            zp_in: 0,
            rq_by_count: &by_count[..9],
        },
        ..b
    };
    assert!(matches!(
        pool_i8(&short, &mut [0; 4], Split::ALL),
        Err(Error::Operand {
            operand: "rq_by_count",
            need: 10,
            got: 9,
            ..
        })
    ));
    // An all-padding max window gives -128.
    let far = PoolI8 {
        out_h: 1,
        out_w: 1,
        k_h: 1,
        k_w: 1,
        pad_top: 1,
        pad_left: 1,
        kind: PoolKind::Max,
        ..b
    };
    let mut y = [0u8];
    pool_i8(&far, &mut y, Split::ALL).unwrap();
    assert_eq!(y[0] as i8, -128);
}

#[test]
fn residual_add_with_two_scales() {
    let (a, b) = (i8s(&[10, -20, 100]), i8s(&[5, 5, -100]));
    let mut args = AddI8 {
        a: &a,
        b: &b,
        n: 3,
        p: AddParams {
            scale_a: 3,
            scale_b: 1,
            shift: 1,
            zero_a: 0,
            zero_b: 0,
            zero_out: 0,
            qmin: -128,
            qmax: 127,
        },
    };
    assert_eq!(
        all_splits(&[0; 3], |y, s| add_i8_kernel(&args, y, s).unwrap()),
        i8s(&[18, -27, 100])
    );
    args.p.zero_out = -1;
    args.p.zero_a = 2;
    assert_eq!(
        all_splits(&[0; 3], |y, s| add_i8_kernel(&args, y, s).unwrap()),
        i8s(&[14, -31, 96])
    );
    args.p.qmin = -1;
    assert_eq!(
        all_splits(&[0; 3], |y, s| add_i8_kernel(&args, y, s).unwrap())[1] as i8,
        -1
    );
}

#[test]
fn concat_requant_into_channel_slice() {
    let x = i8s(&[4, 6, -2, 10]);
    let a = ConcatI8 {
        input: &x,
        pixels: 2,
        in_c: 2,
        out_c: 3,
        c_offset: 1,
        zp_in: 2,
        rq: Requant { shift: 1, ..RQ1 },
    };
    let y = all_splits(&i8s(&[77, 0, 0, 77, 0, 0]), |y, s| {
        concat_i8(&a, y, s).unwrap()
    });
    assert_eq!(y, i8s(&[77, 1, 2, 77, -2, 4]));
    let bad = ConcatI8 { c_offset: 2, ..a };
    assert!(matches!(
        concat_i8(&bad, &mut [0; 6], Split::ALL),
        Err(Error::Shape { .. })
    ));
}

/// The definition of a grouped, strided, dilated, padded conv, written
/// directly: i64 sums (wrapped to i32), gapc-numerics' requantize.
fn conv_reference(a: &ConvI8<'_>, bias: &[i32], rq: &[Requant]) -> Vec<u8> {
    let g = a.groups.max(1) as i64;
    let (icg, ocg) = (a.in_c as i64 / g, a.out_c as i64 / g);
    let mut y = Vec::new();
    for oy in 0..a.out_h as i64 {
        for ox in 0..a.out_w as i64 {
            for oc in 0..a.out_c as i64 {
                let grp = oc / ocg;
                let mut acc = i64::from(bias[oc as usize]);
                for ky in 0..a.k_h as i64 {
                    for kx in 0..a.k_w as i64 {
                        for ic in 0..icg {
                            let iy =
                                oy * a.stride_h as i64 + ky * a.dil_h as i64 - a.pad_top as i64;
                            let ix =
                                ox * a.stride_w as i64 + kx * a.dil_w as i64 - a.pad_left as i64;
                            let x =
                                if iy < 0 || ix < 0 || iy >= a.in_h as i64 || ix >= a.in_w as i64 {
                                    i64::from(a.pad_value)
                                } else {
                                    let i = ((iy * a.in_w as i64 + ix) * a.in_c as i64
                                        + grp * icg
                                        + ic) as usize;
                                    i64::from(a.in_type.value(a.input[i]))
                                };
                            let wi = (((oc * a.k_h as i64 + ky) * a.k_w as i64 + kx) * icg + ic)
                                as usize;
                            acc += x * i64::from(a.weights[wi] as i8);
                        }
                    }
                }
                let p = &rq[oc as usize];
                let rp = gapc_numerics::int8::Requant {
                    mult: gapc_numerics::int8::Multiplier {
                        scale: p.scale,
                        shift: p.shift,
                    },
                    zero_point: p.zero_point,
                    qmin: p.qmin,
                    qmax: p.qmax,
                };
                y.push(gapc_numerics::int8::requantize(acc as i32, &rp) as u8);
            }
        }
    }
    y
}

#[test]
fn random_convs_match_the_definition_on_every_split() {
    let mut r = Lcg(2024);
    let mut ran = 0;
    for case in 0..400 {
        let groups = [1, 1, 2, 3, 0][case % 5] as u32; // 0: depthwise
        let cpg = r.range(1, 4) as u32;
        let (in_c, out_c, groups) = if groups == 0 {
            let c = r.range(1, 9) as u32;
            (c, c, c)
        } else {
            (groups * cpg, groups * r.range(1, 4) as u32, groups)
        };
        let (k_h, k_w) = (r.range(1, 4) as u32, r.range(1, 4) as u32);
        let (stride_h, stride_w) = (r.range(1, 3) as u32, r.range(1, 3) as u32);
        let (dil_h, dil_w) = (r.range(1, 2) as u32, r.range(1, 2) as u32);
        let (in_h, in_w) = (r.range(1, 9) as u32, r.range(1, 9) as u32);
        let (pad_top, pad_left) = (r.range(0, 2) as u32, r.range(0, 2) as u32);
        let (pb, pr) = (r.range(0, 2) as u32, r.range(0, 2) as u32);
        let (eh, ew) = ((k_h - 1) * dil_h + 1, (k_w - 1) * dil_w + 1);
        if in_h + pad_top + pb < eh || in_w + pad_left + pr < ew {
            continue;
        }
        let out_h = (in_h + pad_top + pb - eh) / stride_h + 1;
        let out_w = (in_w + pad_left + pr - ew) / stride_w + 1;
        let in_type = if r.range(0, 1) == 0 {
            I8Type::S8
        } else {
            I8Type::U8
        };
        let out_type = if r.range(0, 1) == 0 {
            I8Type::S8
        } else {
            I8Type::U8
        };
        let x = r.bytes((in_h * in_w * in_c) as usize);
        let w = r.bytes((out_c * k_h * k_w * (in_c / groups)) as usize);
        let bias: Vec<i32> = (0..out_c).map(|_| r.range(-20000, 20000)).collect();
        let rq: Vec<Requant> = (0..out_c)
            .map(|_| {
                let (lo, hi) = if out_type == I8Type::U8 {
                    (0, 255)
                } else {
                    (-128, 127)
                };
                Requant {
                    scale: r.range(1, 60000) as u32,
                    shift: r.range(8, 20) as u8,
                    zero_point: r.range(lo / 2, hi / 2),
                    qmin: lo,
                    qmax: hi,
                }
            })
            .collect();
        let a = ConvI8 {
            input: &x,
            weights: &w,
            params: ChannelParams::Tables {
                bias: Some(&bias),
                rq: &rq,
            },
            in_h,
            in_w,
            in_c,
            out_h,
            out_w,
            out_c,
            k_h,
            k_w,
            stride_h,
            stride_w,
            dil_h,
            dil_w,
            pad_top,
            pad_left,
            groups,
            pad_value: r.range(-5, 5),
            in_type,
            out_type,
        };
        let n = (out_h * out_w * out_c) as usize;
        let got = all_splits(&vec![0xAA; n], |y, s| conv_i8(&a, y, s).unwrap());
        assert_eq!(got, conv_reference(&a, &bias, &rq), "case {case}: {a:?}");
        ran += 1;
    }
    assert!(ran >= 300, "only {ran} of 400 random shapes were valid");
}

#[test]
fn fc_matches_dot_products_on_every_split() {
    let mut r = Lcg(5);
    for _ in 0..50 {
        let (m, k, n) = (
            r.range(1, 4) as u32,
            r.range(1, 40) as u32,
            r.range(1, 20) as u32,
        );
        let x = r.bytes((m * k) as usize);
        let w = r.bytes((n * k) as usize);
        let bias: Vec<i32> = (0..n).map(|_| r.range(-1000, 1000)).collect();
        let rq: Vec<Requant> = (0..n)
            .map(|_| Requant {
                scale: r.range(1, 255) as u32,
                shift: r.range(4, 10) as u8,
                zero_point: r.range(-10, 10),
                qmin: -128,
                qmax: 127,
            })
            .collect();
        let a = FcI8 {
            input: &x,
            weights: &w,
            params: ChannelParams::Tables {
                bias: Some(&bias),
                rq: &rq,
            },
            m,
            k,
            n,
            in_type: I8Type::S8,
            out_type: I8Type::S8,
        };
        let got = all_splits(&vec![0; (m * n) as usize], |y, s| fc_i8(&a, y, s).unwrap());
        for row in 0..m as usize {
            for o in 0..n as usize {
                let xs: Vec<i8> = x[row * k as usize..][..k as usize]
                    .iter()
                    .map(|&v| v as i8)
                    .collect();
                let ws: Vec<i8> = w[o * k as usize..][..k as usize]
                    .iter()
                    .map(|&v| v as i8)
                    .collect();
                let want = requantize(dot_i8(&xs, &ws).wrapping_add(bias[o]), &rq[o]);
                assert_eq!(got[row * n as usize + o] as i8 as i32, want);
            }
        }
    }
}

const H: u32 = 6;
const W: u32 = 5;
const CI: u32 = 16;
const CO: u32 = 8;

/// NE16 on x + 128 with the folded, signed-input-corrected bias equals the
/// cluster conv on x (3x3 stride 1/2, depthwise stride 1/2, 1x1, linear;
/// int8 and uint8-ReLU outputs), with dense and padded (w_stride) filters.
#[test]
fn ne16_model_equals_cluster_conv() {
    let mut r = Lcg(12345);
    let x = r.bytes((H * W * CI) as usize);
    let w = r.bytes((CO * 9 * CI) as usize);
    let wdw = r.bytes((CI * 9) as usize);
    let bias: Vec<i32> = (0..CI).map(|_| r.range(-20000, 20000)).collect();
    let mut xu = vec![0u8; x.len()];
    ne16_shift_input(&x, &mut xu).unwrap();
    let mut xu2 = x.clone();
    ne16_shift_input_in_place(&mut xu2);
    assert_eq!(xu, xu2);
    assert_eq!(xu[0], (i32::from(x[0] as i8) + 128) as u8);
    let cases = [
        (Ne16Mode::Conv3x3, 3, 1, 1, CO, false),
        (Ne16Mode::Conv3x3, 3, 2, 1, CO, true),
        (Ne16Mode::Conv3x3, 3, 1, 0, CO, false),
        (Ne16Mode::Dw3x3, 3, 1, 1, CI, false),
        (Ne16Mode::Dw3x3, 3, 2, 1, CI, true),
        (Ne16Mode::Conv1x1, 1, 1, 0, CO, true),
        (Ne16Mode::Linear, 1, 1, 0, CO, false),
    ];
    let mut slots = Ne16Slots::new();
    for (t, &(mode, k, s, pad, oc, unsigned_out)) in cases.iter().enumerate() {
        let dw = mode == Ne16Mode::Dw3x3;
        let lin = mode == Ne16Mode::Linear;
        let (in_h, in_w) = if lin { (1, 1) } else { (H, W) };
        let out_h = (in_h + 2 * pad - k) / s + 1;
        let out_w = (in_w + 2 * pad - k) / s + 1;
        let icw = if dw { 1 } else { CI };
        let filter = (k * k * icw) as usize;
        let wt: &[u8] = if dw { &wdw } else { &w[..oc as usize * filter] };
        let (mut rq, mut norm) = (Vec::new(), Vec::new());
        for o in 0..oc as usize {
            let sum: i32 = wt[o * filter..][..filter]
                .iter()
                .map(|&v| i32::from(v as i8))
                .sum();
            let nbias = ne16_signed_input_bias(bias[o], sum);
            let zp = if unsigned_out { 0 } else { o as i32 - 4 };
            let q = Requant {
                scale: 100 + 9 * o as u32,
                shift: 13 + (o % 3) as u8,
                zero_point: zp,
                qmin: if unsigned_out { 0 } else { -128 },
                qmax: if unsigned_out { 255 } else { 127 },
            };
            let n = ne16_fold(nbias, &q, ScaleBits::B8).unwrap();
            assert!(ne16_fits_without_wrap(-4_700_160, 4_700_160, &n));
            rq.push(q);
            norm.push(n);
        }
        let c = ConvI8 {
            input: &x,
            weights: wt,
            params: ChannelParams::Tables {
                bias: Some(&bias),
                rq: &rq,
            },
            in_h,
            in_w,
            in_c: CI,
            out_h,
            out_w,
            out_c: oc,
            k_h: k,
            k_w: k,
            stride_h: s,
            stride_w: s,
            dil_h: 1,
            dil_w: 1,
            pad_top: pad,
            pad_left: pad,
            groups: if dw { CI } else { 1 },
            pad_value: 0,
            in_type: I8Type::S8,
            out_type: if unsigned_out { I8Type::U8 } else { I8Type::S8 },
        };
        let n_out = (out_h * out_w * oc) as usize;
        let yc = all_splits(&vec![0; n_out], |y, s| conv_i8(&c, y, s).unwrap());
        let job = Ne16Job {
            mode,
            input: &xu,
            weights: Ne16Weights::Unpacked(wt),
            norm: Ne16Params::Table(&norm),
            in_h,
            in_w,
            in_c: CI,
            out_h,
            out_w,
            out_c: oc,
            stride: s,
            pad_top: pad,
            pad_left: pad,
            pad_bottom: (out_h - 1) * s + k - in_h - pad,
            pad_right: (out_w - 1) * s + k - in_w - pad,
            pad_value: 128,
            w_stride: 0,
        };
        let slot = (t % 2) as u32;
        let mut yn = vec![0u8; n_out];
        slots.enqueue(slot, &job, &mut yn).unwrap();
        assert!(slots.is_busy(slot));
        assert_eq!(
            slots.enqueue(slot, &job, &mut yn),
            Err(Error::Ne16(Ne16Error::SlotBusy))
        );
        slots.wait(slot).unwrap();
        assert_eq!(yn, yc, "NE16 case {t} differs from the cluster conv");

        // Filters padded to a stride of filter + 5 bytes give the same output.
        let ws = filter + 5;
        let mut wp = vec![0x77u8; oc as usize * ws];
        for o in 0..oc as usize {
            wp[o * ws..][..filter].copy_from_slice(&wt[o * filter..][..filter]);
        }
        let padded = Ne16Job {
            weights: Ne16Weights::Unpacked(&wp[..wp.len() - 5]),
            w_stride: ws as u32,
            ..job
        };
        let mut yp = vec![0u8; n_out];
        ne16_run(&padded, &mut yp).unwrap();
        assert_eq!(yp, yc, "NE16 case {t} with w_stride {ws}");
        let too_small = Ne16Job {
            w_stride: filter as u32 - 1,
            ..padded
        };
        assert_eq!(
            ne16_check(&too_small),
            Err(Error::Ne16(Ne16Error::BadShape))
        );

        // NE16's bit-plane layout (slots 3 bytes wider than needed) gives
        // the same output; one flipped weight bit does not.
        let slot = ne16_weight_slot_bytes(mode, CI) + 3;
        let mut packed = vec![0u8; oc as usize * slot];
        let dense: Vec<u8> = (0..oc as usize)
            .flat_map(|o| wt[o * filter..][..filter].iter().copied())
            .collect();
        ne16_pack_weights(mode, &dense, CI, oc, slot as u32, &mut packed).unwrap();
        let pj = Ne16Job {
            weights: Ne16Weights::Packed(&packed),
            w_stride: slot as u32,
            ..job
        };
        let mut yk = vec![0u8; n_out];
        ne16_run(&pj, &mut yk).unwrap();
        assert_eq!(yk, yc, "NE16 case {t} from packed weights");
        let mut bad = packed.clone();
        bad[6] ^= 0x10; // plane 3 (3x3: tap 3 of plane 0), one lane of channel 0's slot
        let pj = Ne16Job {
            weights: Ne16Weights::Packed(&bad),
            ..pj
        };
        ne16_run(&pj, &mut yk).unwrap();
        assert_ne!(yk, yc, "NE16 case {t}: a corrupted packed bit must show");
    }
}

#[test]
fn ne16_packed_params_equal_the_table() {
    let mut r = Lcg(77);
    let x = r.bytes(4 * 4 * 8);
    let w = r.bytes(8 * 8);
    let norm: Vec<Ne16Norm> = (0..8)
        .map(|c| Ne16Norm {
            scale: r.range(1, 1 << 20) as u32,
            scale_bits: ScaleBits::B32,
            shift: 10 + c as u8,
            bias: Some(r.range(-100_000, 100_000)),
            out: Ne16Out::U8,
        })
        .collect();
    let mut packed = vec![0u8; 8 * NE16_NORM_SLOT];
    ne16_pack_norm(&norm, ScaleBits::B32, &mut packed).unwrap();
    // Block of 8 channels: scale[8] u32 at 0, bias[8] at 32, shift[8] at 64.
    assert_eq!(packed[..4], norm[0].scale.to_le_bytes());
    assert_eq!(packed[32 + 4..32 + 8], norm[1].bias.unwrap().to_le_bytes());
    assert_eq!(packed[64 + 7], norm[7].shift);
    let job = Ne16Job {
        mode: Ne16Mode::Conv1x1,
        input: &x,
        weights: Ne16Weights::Unpacked(&w),
        norm: Ne16Params::Table(&norm),
        in_h: 4,
        in_w: 4,
        in_c: 8,
        out_h: 4,
        out_w: 4,
        out_c: 8,
        stride: 1,
        pad_top: 0,
        pad_left: 0,
        pad_bottom: 0,
        pad_right: 0,
        pad_value: 0,
        w_stride: 0,
    };
    let (mut a, mut b) = (vec![0u8; 128], vec![1u8; 128]);
    ne16_run(&job, &mut a).unwrap();
    let pj = Ne16Job {
        norm: Ne16Params::Packed {
            bytes: &packed,
            out: Ne16Out::U8,
            scale_bits: ScaleBits::B32,
        },
        ..job
    };
    ne16_run(&pj, &mut b).unwrap();
    assert_eq!(a, b);
    // Every output is the normquant of its dot product.
    for p in 0..16 {
        for o in 0..8 {
            let xs = &x[p * 8..][..8];
            let ws: Vec<i8> = w[o * 8..][..8].iter().map(|&v| v as i8).collect();
            assert_eq!(
                i32::from(a[p * 8 + o]),
                ne16_normquant(dot_u8_i8(xs, &ws), &norm[o])
            );
        }
    }
}

#[test]
fn ne16_refuses_what_it_cannot_do() {
    let xu = [0u8; 4 * 4 * 16];
    let w = [0u8; 16 * 16 * 9];
    let norm = [Ne16Norm {
        scale: 1,
        scale_bits: ScaleBits::B8,
        shift: 0,
        bias: None,
        out: Ne16Out::S8,
    }; 16];
    let j = Ne16Job {
        mode: Ne16Mode::Conv3x3,
        input: &xu,
        weights: Ne16Weights::Unpacked(&w),
        norm: Ne16Params::Table(&norm),
        in_h: 4,
        in_w: 4,
        in_c: 16,
        out_h: 4,
        out_w: 4,
        out_c: 16,
        stride: 1,
        pad_top: 1,
        pad_left: 1,
        pad_bottom: 1,
        pad_right: 1,
        pad_value: 0,
        w_stride: 0,
    };
    let code = |j: &Ne16Job<'_>| match ne16_check(j) {
        Ok(()) => 0,
        Err(Error::Ne16(e)) => e.code(),
        Err(e) => panic!("{e}"),
    };
    assert_eq!(code(&j), 0);
    let mut y = [0u8; 256];
    assert_eq!(
        ne16_run(&Ne16Job { stride: 3, ..j }, &mut y),
        Err(Error::Ne16(Ne16Error::BadStride))
    );
    assert_eq!(code(&Ne16Job { pad_top: 2, ..j }), -3);
    assert_eq!(code(&Ne16Job { out_h: 5, ..j }), -4);
    assert_eq!(
        code(&Ne16Job {
            mode: Ne16Mode::Conv1x1,
            stride: 2,
            ..j
        }),
        -2
    );
    assert_eq!(
        code(&Ne16Job {
            mode: Ne16Mode::Dw3x3,
            out_c: 8,
            ..j
        }),
        -4
    );
    assert_eq!(code(&Ne16Job { in_c: 0, ..j }), -4);
    let mut wide = norm;
    wide[3].scale = 256; // does not fit 8 bits
    let mut mixed = norm;
    mixed[5].out = Ne16Out::U8;
    let mut shifted = norm;
    shifted[0].shift = 32;
    for bad in [&wide, &mixed, &shifted] {
        let job = Ne16Job {
            norm: Ne16Params::Table(bad),
            ..j
        };
        assert_eq!(code(&job), -5);
    }
    assert!(matches!(
        ne16_check(&Ne16Job {
            norm: Ne16Params::Table(&norm[..15]),
            ..j
        }),
        Err(Error::Operand {
            operand: "norm",
            ..
        })
    ));
    assert!(matches!(
        ne16_run(&j, &mut y[..255]),
        Err(Error::Operand { operand: "out", .. })
    ));
    let mut slots = Ne16Slots::new();
    assert_eq!(
        slots.enqueue(2, &j, &mut y),
        Err(Error::Ne16(Ne16Error::BadSlot))
    );
    assert_eq!(slots.wait(2), Err(Error::Ne16(Ne16Error::BadSlot)));
}

#[test]
fn layernorm_and_softmax_kernels_match_numerics_and_run_in_place() {
    const R: usize = 5;
    const N: usize = 37;
    let mut r = Lcg(9);
    let x: Vec<F16> = (0..R * N)
        .map(|_| h(r.range(-3000, 3000) as f32 * 0.01))
        .collect();
    let g: Vec<F16> = (0..N).map(|_| h(r.range(50, 150) as f32 * 0.01)).collect();
    let b: Vec<F16> = (0..N)
        .map(|_| h(r.range(-100, 100) as f32 * 0.01))
        .collect();
    let (xb, gb, bb) = (f16_bytes(&x), f16_bytes(&g), f16_bytes(&b));
    let eps = f32::from_bits(0x3727_C5AC);
    let ln = LayerNormF16 {
        x: Input::Bytes(&xb),
        gamma: &gb,
        beta: &bb,
        rows: R as u32,
        n: N as u32,
        eps,
    };
    let y = all_splits(&vec![0; 2 * R * N], |y, s| {
        layernorm_f16_kernel(&ln, y, s).unwrap()
    });
    let in_place = all_splits(&xb, |y, s| {
        layernorm_f16_kernel(
            &LayerNormF16 {
                x: Input::InPlace,
                ..ln
            },
            y,
            s,
        )
        .unwrap()
    });
    assert_eq!(in_place, y);
    let mut want = vec![F16(0); N];
    for row in 0..R {
        gapc_rt::numerics::layernorm_f16(&x[row * N..][..N], &g, &b, eps, &mut want).unwrap();
        assert_eq!(
            u16s(&y[2 * row * N..][..2 * N]),
            want.iter().map(|v| v.0).collect::<Vec<_>>()
        );
    }
    let sm = SoftmaxF16 {
        x: Input::Bytes(&xb),
        rows: R as u32,
        n: N as u32,
    };
    let y = all_splits(&vec![0; 2 * R * N], |y, s| {
        softmax_f16_kernel(&sm, y, s).unwrap()
    });
    let in_place = all_splits(&xb, |y, s| {
        softmax_f16_kernel(
            &SoftmaxF16 {
                x: Input::InPlace,
                ..sm
            },
            y,
            s,
        )
        .unwrap()
    });
    assert_eq!(in_place, y);
    for row in 0..R {
        gapc_rt::numerics::softmax_f16(&x[row * N..][..N], &mut want).unwrap();
        assert_eq!(
            u16s(&y[2 * row * N..][..2 * N]),
            want.iter().map(|v| v.0).collect::<Vec<_>>()
        );
    }
    // Hand values: layernorm of [1, 3] (eps 0) is [-1, 1]; softmax of [0, 0] is [0.5, 0.5].
    let two = f16_bytes(&[h(1.0), h(3.0)]);
    let ones = f16_bytes(&[h(1.0), h(1.0)]);
    let zeros = [0u8; 4];
    let mut out = [0u8; 4];
    let ln2 = LayerNormF16 {
        x: Input::Bytes(&two),
        gamma: &ones,
        beta: &zeros,
        rows: 1,
        n: 2,
        eps: 0.0,
    };
    layernorm_f16_kernel(&ln2, &mut out, Split::ALL).unwrap();
    assert_eq!(u16s(&out), [0xBC00, 0x3C00]);
    let sm2 = SoftmaxF16 {
        x: Input::Bytes(&zeros),
        rows: 1,
        n: 2,
    };
    softmax_f16_kernel(&sm2, &mut out, Split::ALL).unwrap();
    assert_eq!(u16s(&out), [0x3800, 0x3800]);
    assert!(matches!(
        layernorm_f16_kernel(
            &LayerNormF16 {
                gamma: &ones[..2],
                ..ln2
            },
            &mut out,
            Split::ALL
        ),
        Err(Error::Operand {
            operand: "gamma",
            need: 4,
            got: 2,
            ..
        })
    ));
}

#[test]
fn fc_f16_matches_linear() {
    let x = f16_bytes(&[h(1.0), h(2.0), h(3.0), h(-1.0), h(0.5), h(4.0)]);
    let w = f16_bytes(&[h(1.0), h(1.0), h(1.0), h(2.0), h(-1.0), h(0.25)]);
    let b = f16_bytes(&[h(10.0), h(-5.0)]);
    let a = FcF16 {
        x: &x,
        w: &w,
        bias: Some(&b),
        m: 2,
        k: 3,
        n: 2,
    };
    let y = all_splits(&[0; 8], |y, s| fc_f16_kernel(&a, y, s).unwrap());
    assert_eq!(u16s(&y), [h(16.0).0, h(-4.25).0, h(13.5).0, h(-6.5).0]);
    let nb = FcF16 { bias: None, ..a };
    let y = all_splits(&[0; 8], |y, s| fc_f16_kernel(&nb, y, s).unwrap());
    assert_eq!(u16s(&y), [h(6.0).0, h(0.75).0, h(3.5).0, h(-1.5).0]);
}

#[test]
fn gather_and_scatter_rows() {
    let table = f16_bytes(&[h(1.0), h(2.0), h(3.0), h(4.0), h(5.0), h(6.0)]);
    let idx: Vec<u8> = [2i32, -1, 0, 5]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let g = Gather {
        table: &table,
        idx: &idx,
        n_idx: 4,
        n_rows: 3,
        row_len: 2,
        elem_bytes: 2,
    };
    let mut bad = false;
    let y = all_splits(&[0xEE; 16], |y, s| bad |= gather_rows(&g, y, s).unwrap());
    assert!(bad);
    assert_eq!(
        u16s(&y),
        [
            h(5.0).0,
            h(6.0).0,
            h(5.0).0,
            h(6.0).0,
            h(1.0).0,
            h(2.0).0,
            0,
            0
        ]
    );
    // Scatter-add with duplicates in index order, f16-rounded after each
    // add: 2048 + 1 rounds to 2048 twice (adding the sources first: 2050).
    let sidx: Vec<u8> = [1i32, 0, 1, 7]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let src = f16_bytes(&[h(1.0), h(3.0), h(1.0), h(9.0)]);
    let s = ScatterF16 {
        src: &src,
        idx: &sidx,
        n_src: 4,
        n_rows: 2,
        row_len: 1,
        kind: ScatterKind::Add,
    };
    let mut bad = false;
    let y = all_splits(&f16_bytes(&[h(10.0), h(2048.0)]), |y, sp| {
        bad |= scatter_f16(&s, y, sp).unwrap()
    });
    assert!(bad);
    assert_eq!(u16s(&y), [h(13.0).0, h(2048.0).0]);
    let m = ScatterF16 {
        n_src: 3,
        kind: ScatterKind::Max,
        ..s
    };
    let mut bad = false;
    let y = all_splits(&f16_bytes(&[h(2.0), h(0.5)]), |y, sp| {
        bad |= scatter_f16(&m, y, sp).unwrap()
    });
    assert!(!bad);
    assert_eq!(u16s(&y), [h(3.0).0, h(1.0).0]);
}

#[test]
fn elementwise_ops_broadcast_and_run_in_place() {
    let a = f16_bytes(&[h(1.0), h(2.0), h(0.0), h(-3.0)]);
    let b = f16_bytes(&[h(2.0), h(0.5)]);
    let mut e = Elementwise {
        a: Input::Bytes(&a),
        b: Some(&b),
        n: 4,
        b_len: 2,
        op: EwOp::Mul,
        ty: FloatType::F16,
    };
    let y = all_splits(&[0; 8], |y, s| elementwise_f16(&e, y, s).unwrap());
    assert_eq!(u16s(&y), [h(2.0).0, h(1.0).0, 0, h(-1.5).0]);
    let in_place = all_splits(&a, |y, s| {
        elementwise_f16(
            &Elementwise {
                a: Input::InPlace,
                ..e
            },
            y,
            s,
        )
        .unwrap()
    });
    assert_eq!(in_place, y);
    e.op = EwOp::Sigmoid;
    e.b = None;
    let y = all_splits(&[0; 8], |y, s| elementwise_f16(&e, y, s).unwrap());
    let av = u16s(&a);
    assert_eq!(
        u16s(&y),
        av.iter()
            .map(|&v| sigmoid_f16(F16(v)).0)
            .collect::<Vec<_>>()
    );
    assert_eq!(u16s(&y)[2], 0x3800);
    e.op = EwOp::Div;
    assert!(matches!(
        elementwise_f16(&e, &mut [0; 8], Split::ALL),
        Err(Error::Shape { .. })
    ));
    let d = f16_bytes(&[h(2.0), h(0.0), h(0.0), h(2.0)]);
    e.b = Some(&d);
    e.b_len = 0;
    let y = all_splits(&[0; 8], |y, s| elementwise_f16(&e, y, s).unwrap());
    assert_eq!(u16s(&y)[1], 0x7C00); // 2/0
    assert_eq!(u16s(&y)[2], 0x7E00); // 0/0
    let ba = f16_bytes(&[F16(0x3F80), F16(0x4040)]); // bf16 1, 3
    let bb = f16_bytes(&[F16(0x3F80), F16(0x3F80)]);
    let eb = Elementwise {
        a: Input::Bytes(&ba),
        b: Some(&bb),
        n: 2,
        b_len: 2,
        op: EwOp::Add,
        ty: FloatType::Bf16,
    };
    let y = all_splits(&[0; 4], |y, s| elementwise_f16(&eb, y, s).unwrap());
    assert_eq!(u16s(&y), [0x4000, 0x4080]);
    // Every op and type, element for element against the numerics.
    let mut r = Lcg(3);
    let xs = r.bytes(2 * 97);
    let ys = r.bytes(2 * 97);
    let ops = [
        EwOp::Add,
        EwOp::Sub,
        EwOp::Mul,
        EwOp::Div,
        EwOp::Exp,
        EwOp::Sigmoid,
        EwOp::Tanh,
        EwOp::Rsqrt,
        EwOp::Recip,
    ];
    for op in ops {
        for ty in [FloatType::F16, FloatType::Bf16] {
            let e = Elementwise {
                a: Input::Bytes(&xs),
                b: Some(&ys),
                n: 97,
                b_len: 0,
                op,
                ty,
            };
            let got = all_splits(&[0; 2 * 97], |y, s| elementwise_f16(&e, y, s).unwrap());
            for (i, (&g, (&x, &yv))) in u16s(&got)
                .iter()
                .zip(u16s(&xs).iter().zip(&u16s(&ys)))
                .enumerate()
            {
                let want = match ty {
                    FloatType::F16 => op.apply_f16(F16(x), F16(yv)).0,
                    FloatType::Bf16 => op.apply_bf16(Bf16(x), Bf16(yv)).0,
                };
                assert_eq!(g, want, "{op:?} {ty:?} element {i}");
            }
        }
    }
}

#[test]
fn conversions() {
    let q = i8s(&[-3, 127, -128]);
    let c = Convert {
        x: &q,
        n: 3,
        kind: Cvt::I8ToF16,
        scale: 0.5,
        inv_scale: 2.0,
        zero_point: -1,
    };
    let f = all_splits(&[0; 6], |y, s| convert(&c, y, s).unwrap());
    assert_eq!(u16s(&f)[0], 0xBC00); // (-3 + 1) / 2
    assert_eq!(u16s(&f)[1], h(64.0).0);
    let back = Convert {
        x: &f,
        kind: Cvt::F16ToI8,
        ..c
    };
    assert_eq!(all_splits(&[0; 3], |y, s| convert(&back, y, s).unwrap()), q);
    let halves = f16_bytes(&[h(2.5), h(-0.5)]);
    let r = Convert {
        x: &halves,
        n: 2,
        kind: Cvt::F16ToI8,
        scale: 1.0,
        inv_scale: 1.0,
        zero_point: 0,
    };
    assert_eq!(
        all_splits(&[9; 2], |y, s| convert(&r, y, s).unwrap()),
        [2, 0]
    ); // ties to even
    let fs: Vec<u8> = [1.0f32, 65520.0, f32::from_bits(0x7FA0_0000)]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let c4 = Convert {
        x: &fs,
        n: 3,
        kind: Cvt::F32ToF16,
        scale: 0.0,
        inv_scale: 0.0,
        zero_point: 0,
    };
    assert_eq!(
        u16s(&all_splits(&[0; 6], |y, s| convert(&c4, y, s).unwrap())),
        [0x3C00, 0x7C00, 0x7E00]
    );
    let c5 = Convert {
        kind: Cvt::F32ToBf16,
        ..c4
    };
    let o = all_splits(&[0; 6], |y, s| convert(&c5, y, s).unwrap());
    assert_eq!(u16s(&o), [0x3F80, 0x4780, 0x7FC0]);
    let c6 = Convert {
        x: &o,
        kind: Cvt::Bf16ToF32,
        ..c4
    };
    let wide = all_splits(&[0; 12], |y, s| convert(&c6, y, s).unwrap());
    assert_eq!(&wide[..4], &1.0f32.to_le_bytes());
    assert_eq!(&wide[8..], &0x7FC0_0000u32.to_le_bytes());
    // The f32 quantization pair, against their definitions, over a sweep.
    let vals: Vec<f32> = (-3000..3000)
        .map(|i| i as f32 * 0.0625 + 0.03125)
        .chain([f32::NAN, 1e30, -1e30])
        .collect();
    let xb: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
    let qz = Convert {
        x: &xb,
        n: vals.len() as u32,
        kind: Cvt::F32ToI8,
        scale: 0.25,
        inv_scale: 4.0,
        zero_point: 3,
    };
    let qs = all_splits(&vec![0; vals.len()], |y, s| convert(&qz, y, s).unwrap());
    for (&v, &q) in vals.iter().zip(&qs) {
        let want = (i64::from(round_half_even_f32(v * 4.0)) + 3).clamp(-128, 127);
        assert_eq!(i64::from(q as i8), want, "quantize {v}");
    }
    let dz = Convert {
        x: &qs,
        kind: Cvt::I8ToF32,
        ..qz
    };
    let ds = all_splits(&vec![0; 4 * vals.len()], |y, s| convert(&dz, y, s).unwrap());
    for (d, &q) in ds.chunks_exact(4).zip(&qs) {
        let want = (i32::from(q as i8) - 3) as f32 * 0.25;
        assert_eq!(d, want.to_le_bytes());
    }
    // Every kind checks its element sizes.
    let short = Convert {
        x: &xb[..7],
        n: 2,
        ..qz
    };
    assert!(matches!(
        convert(&short, &mut [0; 2], Split::ALL),
        Err(Error::Operand {
            operand: "x",
            need: 8,
            got: 7,
            ..
        })
    ));
}

#[test]
fn strided_copy_transposes_on_every_split() {
    // [2][3][4] int16 transposed to [4][2][3] (perm 2, 0, 1).
    let src: Vec<u8> = (0..24u16).flat_map(|v| v.to_le_bytes()).collect();
    let (d0, d1, d2) = (2u32, 3u32, 4u32);
    let src_strides = [2, 2 * d2 * d1, 2 * d2]; // strides of src dims (2, 0, 1)
    let shape = [d2, d0, d1];
    let dst_strides = [2 * d0 * d1, 2 * d1, 2];
    let a = CopyNd {
        src: &src,
        elem_bytes: 2,
        shape: &shape,
        dst_strides: &dst_strides,
        src_strides: &src_strides,
    };
    let y = all_splits(&[0; 48], |y, s| copy_nd(&a, y, s).unwrap());
    let got = u16s(&y);
    for k in 0..d2 {
        for i in 0..d0 {
            for j in 0..d1 {
                assert_eq!(
                    got[((k * d0 + i) * d1 + j) as usize],
                    ((i * d1 + j) * d2 + k) as u16
                );
            }
        }
    }
    let flat = CopyNd {
        shape: &[24],
        dst_strides: &[2],
        src_strides: &[2],
        ..a
    };
    assert_eq!(
        all_splits(&[0; 48], |y, s| copy_nd(&flat, y, s).unwrap()),
        src
    );
    assert!(matches!(
        copy_nd(&a, &mut [0; 47], Split::ALL),
        Err(Error::Operand {
            operand: "dst",
            need: 48,
            ..
        })
    ));
    assert!(matches!(
        copy_nd(
            &CopyNd {
                shape: &[],
                dst_strides: &[],
                src_strides: &[],
                ..a
            },
            &mut [0; 4],
            Split::ALL
        ),
        Err(Error::Shape { .. })
    ));
    let empty = CopyNd {
        shape: &[3, 0],
        dst_strides: &[2, 2],
        src_strides: &[2, 2],
        ..a
    };
    assert!(copy_nd(&empty, &mut [], Split::ALL).is_ok());
}

#[test]
fn splits_cover_rows_exactly_once() {
    for rows in 0..40usize {
        for n in [1u32, 2, 3, 7, 8, 50] {
            let mut seen = vec![0u32; rows];
            for s in team(n) {
                for r in s.range(rows) {
                    seen[r] += 1;
                }
            }
            assert!(seen.iter().all(|&c| c == 1), "rows {rows}, {n} cores");
        }
    }
    assert_eq!(Split::new(9, 8).range(100), 100..100);
    assert_eq!(Split::new(0, 0).range(5), 0..5);
    assert_eq!(team(0).count(), 1);
}

#[test]
fn lut_i8_indexes_by_value_plus_128_in_place_too() {
    use gapc_rt::kernels_f16::Input;
    let mut table = [0i8; 256];
    for (i, t) in table.iter_mut().enumerate() {
        *t = (127 - i as i32) as i8; // y = -1 - x
    }
    let x: Vec<u8> = (-128i32..128).map(|v| v as i8 as u8).collect();
    let mut y = vec![0u8; 256];
    for s in gapc_rt::team(3) {
        let a = gapc_rt::prelude::LutI8 {
            x: Input::Bytes(&x),
            n: 256,
            table: &table,
        };
        gapc_rt::prelude::lut_i8(&a, &mut y, s).unwrap();
    }
    for (xi, yi) in x.iter().zip(&y) {
        assert_eq!(*yi as i8, -1 - (*xi as i8));
    }
    let mut z = x.clone();
    for s in gapc_rt::team(8) {
        let a = gapc_rt::prelude::LutI8 {
            x: Input::InPlace,
            n: 256,
            table: &table,
        };
        gapc_rt::prelude::lut_i8(&a, &mut z, s).unwrap();
    }
    assert_eq!(z, y);
    let a = gapc_rt::prelude::LutI8 {
        x: Input::Bytes(&x[..10]),
        n: 256,
        table: &table,
    };
    assert!(gapc_rt::prelude::lut_i8(&a, &mut y, gapc_rt::team(1).next().unwrap()).is_err());
}

#[test]
fn remap_pads_and_slices_like_runtime_c() {
    // The runtime-c test `remap_pads_and_slices`: [[1 2 3] [4 5 6]] padded by
    // one row before and two columns on both sides.
    let x: [u8; 6] = [1, 2, 3, 4, 5, 6];
    let want: [[u8; 21]; 3] = [
        [
            9, 9, 9, 9, 9, 9, 9, 9, 9, 1, 2, 3, 9, 9, 9, 9, 4, 5, 6, 9, 9,
        ],
        [
            1, 1, 1, 2, 3, 3, 3, 1, 1, 1, 2, 3, 3, 3, 4, 4, 4, 5, 6, 6, 6,
        ],
        [
            6, 5, 4, 5, 6, 5, 4, 3, 2, 1, 2, 3, 2, 1, 6, 5, 4, 5, 6, 5, 4,
        ],
    ];
    for (b, w) in [Border::Constant, Border::Edge, Border::Reflect]
        .into_iter()
        .zip(want)
    {
        let a = Remap {
            src: &x,
            elem_bytes: 1,
            shape: &[3, 7],
            dst_strides: &[7, 1],
            src_strides: &[3, 1],
            first: &[-1, -2],
            step: &[1, 1],
            extent: &[2, 3],
            origin: &[0, 0],
            border: b,
            value: 9,
        };
        assert_eq!(
            all_splits(&[0x55; 21], |y, s| remap_nd(&a, y, s).unwrap()),
            w
        );
    }
    // A 16-bit slice with negative and positive steps, then a source tile
    // that starts at row 1.
    let m: Vec<u8> = [0u16, 1, 2, 3, 10, 11, 12, 13, 20, 21, 22, 23]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let s = Remap {
        src: &m,
        elem_bytes: 2,
        shape: &[2, 2],
        dst_strides: &[4, 2],
        src_strides: &[8, 2],
        first: &[2, 1],
        step: &[-2, 2],
        extent: &[3, 4],
        origin: &[0, 0],
        border: Border::Constant,
        value: 0,
    };
    let y = all_splits(&[0; 8], |y, sp| remap_nd(&s, y, sp).unwrap());
    assert_eq!(u16s(&y), vec![21, 23, 1, 3]);
    let tile = Remap {
        src: &m[8..],
        first: &[2, 1],
        step: &[-1, 2],
        origin: &[1, 0],
        ..s
    };
    let y = all_splits(&[0; 8], |y, sp| remap_nd(&tile, y, sp).unwrap());
    assert_eq!(u16s(&y), vec![21, 23, 11, 13]);
    // Reading before the source tile, a short destination, a bad rank.
    let before = Remap {
        origin: &[2, 0],
        ..tile
    };
    assert!(matches!(
        remap_nd(&before, &mut [0; 8], Split::ALL),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        remap_nd(&s, &mut [0; 7], Split::ALL),
        Err(Error::Operand { operand: "dst", .. })
    ));
    let no_rank = Remap { shape: &[], ..s };
    assert!(matches!(
        remap_nd(&no_rank, &mut [0; 8], Split::ALL),
        Err(Error::Shape { .. })
    ));
}
