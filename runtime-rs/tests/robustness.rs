//! Kernels given arbitrary arguments (tiny, huge and mismatched shapes,
//! slices of random length) return Ok or Err and never panic; tests run
//! with overflow checks on, so an unchecked size computation fails here.
//! An Err leaves the output untouched.

use gapc_rt::convert::{convert, Convert, Cvt};
use gapc_rt::datamove::{copy_nd, CopyNd};
use gapc_rt::kernels_f16::*;
use gapc_rt::kernels_i8::*;
use gapc_rt::memory::{split_io, Dma, Memory};
use gapc_rt::ne16::{ne16_run, Ne16Job, Ne16Mode, Ne16Params, Ne16Weights};
use gapc_rt::numerics::{Ne16Norm, Ne16Out, Requant, ScaleBits};
use gapc_rt::{Level, Split};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    /// Mostly small, sometimes extreme.
    fn dim(&mut self) -> u32 {
        match self.below(16) {
            0 => u32::MAX,
            1 => u32::MAX / 2 + 1,
            2 => 1 << 16,
            3 => 0,
            _ => self.below(5) as u32,
        }
    }
    fn bytes(&mut self) -> Vec<u8> {
        let n = match self.below(4) {
            0 => 0,
            1 => self.below(8) as usize,
            _ => self.below(300) as usize,
        };
        (0..n).map(|_| self.next() as u8).collect()
    }
    fn split(&mut self) -> Split {
        Split::new(self.dim(), self.dim())
    }
    fn i32(&mut self) -> i32 {
        self.next() as i32
    }
}

/// Runs `k` on a random output buffer; on Err the buffer must be unchanged.
fn run<T>(r: &mut Rng, k: impl FnOnce(&mut [u8]) -> Result<T, gapc_rt::Error>) -> bool {
    let mut y = r.bytes();
    let before = y.clone();
    match k(&mut y) {
        Ok(_) => true,
        Err(e) => {
            assert_eq!(y, before, "error {e} but the output changed");
            assert!(!e.to_string().is_empty());
            false
        }
    }
}

const CASES: usize = 10000;

#[test]
fn int8_kernels_never_panic() {
    let mut r = Rng(1);
    let mut oks = 0;
    for _ in 0..CASES {
        let (x, w, bias_b) = (r.bytes(), r.bytes(), r.bytes());
        let bias: Vec<i32> = bias_b
            .iter()
            .map(|&b| i32::from(b) * 1000 - 128_000)
            .collect();
        let rq: Vec<Requant> = (0..r.below(20))
            .map(|_| Requant {
                scale: r.next() as u32,
                shift: r.next() as u8,
                zero_point: r.i32(),
                qmin: r.i32(),
                qmax: r.i32(),
            })
            .collect();
        let params = if r.below(2) == 0 {
            ChannelParams::Tables {
                bias: (r.below(2) == 0).then_some(&bias[..]),
                rq: &rq,
            }
        } else {
            ChannelParams::Packed {
                bytes: &bias_b,
                zero_point: r.i32(),
                qmin: -128,
                qmax: 127,
            }
        };
        let ty = |v: u64| if v == 0 { I8Type::S8 } else { I8Type::U8 };
        let c = ConvI8 {
            input: &x,
            weights: &w,
            params,
            in_h: r.dim(),
            in_w: r.dim(),
            in_c: r.dim(),
            out_h: r.dim(),
            out_w: r.dim(),
            out_c: r.dim(),
            k_h: r.dim(),
            k_w: r.dim(),
            stride_h: r.dim(),
            stride_w: r.dim(),
            dil_h: r.dim(),
            dil_w: r.dim(),
            pad_top: r.dim(),
            pad_left: r.dim(),
            groups: r.dim(),
            pad_value: r.i32(),
            in_type: ty(r.below(2)),
            out_type: ty(r.below(2)),
        };
        let s = r.split();
        oks += usize::from(run(&mut r, |y| conv_i8(&c, y, s)));
        let f = FcI8 {
            input: &x,
            weights: &w,
            params,
            m: r.dim(),
            k: r.dim(),
            n: r.dim(),
            in_type: I8Type::S8,
            out_type: I8Type::U8,
        };
        oks += usize::from(run(&mut r, |y| fc_i8(&f, y, s)));
        let kind = match r.below(3) {
            0 => PoolKind::Max,
            1 => PoolKind::Avg {
                zp_in: r.i32(),
                rq: Requant::IDENTITY_I8,
            },
            _ => PoolKind::AvgByCount {
                zp_in: r.i32(),
                rq_by_count: &rq,
            },
        };
        let p = PoolI8 {
            input: &x,
            in_h: r.dim(),
            in_w: r.dim(),
            c: r.dim(),
            out_h: r.dim(),
            out_w: r.dim(),
            k_h: r.dim(),
            k_w: r.dim(),
            stride_h: r.dim(),
            stride_w: r.dim(),
            pad_top: r.dim(),
            pad_left: r.dim(),
            kind,
        };
        oks += usize::from(run(&mut r, |y| pool_i8(&p, y, s)));
        let ca = ConcatI8 {
            input: &x,
            pixels: r.dim(),
            in_c: r.dim(),
            out_c: r.dim(),
            c_offset: r.dim(),
            zp_in: r.i32(),
            rq: Requant::IDENTITY_I8,
        };
        oks += usize::from(run(&mut r, |y| concat_i8(&ca, y, s)));
        let ad = AddI8 {
            a: &x,
            b: &w,
            n: r.dim(),
            p: gapc_rt::numerics::AddParams {
                scale_a: r.next() as u32,
                scale_b: r.next() as u32,
                shift: r.next() as u8,
                zero_a: r.i32(),
                zero_b: r.i32(),
                zero_out: r.i32(),
                qmin: r.i32(),
                qmax: r.i32(),
            },
        };
        oks += usize::from(run(&mut r, |y| add_i8_kernel(&ad, y, s)));
    }
    println!("int8: {oks} of {} calls ran", 5 * CASES);
    assert!(oks > CASES / 4, "only {oks} calls got past the checks");
}

#[test]
fn ne16_never_panics() {
    let mut r = Rng(2);
    let mut oks = 0;
    for _ in 0..CASES {
        let (x, w, packed) = (r.bytes(), r.bytes(), r.bytes());
        let norm: Vec<Ne16Norm> = (0..r.below(20))
            .map(|_| Ne16Norm {
                scale: r.below(260) as u32,
                scale_bits: ScaleBits::B8,
                shift: r.below(33) as u8,
                bias: (r.below(2) == 0).then_some(r.i32()),
                out: Ne16Out::S8,
            })
            .collect();
        let modes = [
            Ne16Mode::Conv3x3,
            Ne16Mode::Dw3x3,
            Ne16Mode::Conv1x1,
            Ne16Mode::Linear,
        ];
        let small = |r: &mut Rng| r.below(3) as u32;
        let mut j = Ne16Job {
            mode: modes[r.below(4) as usize],
            input: &x,
            weights: if r.below(2) == 0 {
                Ne16Weights::Unpacked(&w)
            } else {
                Ne16Weights::Packed(&w)
            },
            norm: if r.below(2) == 0 {
                Ne16Params::Table(&norm)
            } else {
                Ne16Params::Packed {
                    bytes: &packed,
                    out: Ne16Out::U8,
                    scale_bits: ScaleBits::B16,
                }
            },
            in_h: r.dim(),
            in_w: r.dim(),
            in_c: r.dim(),
            out_h: r.dim(),
            out_w: r.dim(),
            out_c: r.dim(),
            stride: small(&mut r),
            pad_top: small(&mut r),
            pad_left: small(&mut r),
            pad_bottom: small(&mut r),
            pad_right: small(&mut r),
            pad_value: r.next() as u8,
            w_stride: if r.below(2) == 0 { 0 } else { r.dim() },
        };
        if r.below(2) == 0 {
            // Half the jobs get a consistent geometry, so the run loops are reached.
            let k = if matches!(j.mode, Ne16Mode::Conv3x3 | Ne16Mode::Dw3x3) {
                3
            } else {
                1
            };
            j.stride = if k == 3 { 1 + r.below(2) as u32 } else { 1 };
            for p in [
                &mut j.pad_top,
                &mut j.pad_left,
                &mut j.pad_bottom,
                &mut j.pad_right,
            ] {
                *p = if k == 3 { r.below(2) as u32 } else { 0 };
            }
            j.in_h = 1 + r.below(4) as u32;
            j.in_w = 1 + r.below(4) as u32;
            j.in_c = 1 + r.below(4) as u32;
            j.out_c = if j.mode == Ne16Mode::Dw3x3 {
                j.in_c
            } else {
                1 + r.below(4) as u32
            };
            let (ph, pw) = (
                j.in_h + j.pad_top + j.pad_bottom,
                j.in_w + j.pad_left + j.pad_right,
            );
            j.out_h = (ph.max(k) - k) / j.stride + 1;
            j.out_w = (pw.max(k) - k) / j.stride + 1;
            j.w_stride = 0;
        }
        oks += usize::from(run(&mut r, |y| ne16_run(&j, y)));
    }
    println!("ne16: {oks} of {CASES} jobs ran");
    assert!(oks > 0);
}

#[test]
fn f16_kernels_convert_and_copy_never_panic() {
    let mut r = Rng(3);
    let mut oks = 0;
    for _ in 0..CASES {
        let (x, g, b) = (r.bytes(), r.bytes(), r.bytes());
        let s = r.split();
        let input = if r.below(2) == 0 {
            Input::Bytes(&x)
        } else {
            Input::InPlace
        };
        let ln = LayerNormF16 {
            x: input,
            gamma: &g,
            beta: &b,
            rows: r.dim(),
            n: r.dim(),
            eps: 1e-5,
        };
        oks += usize::from(run(&mut r, |y| layernorm_f16_kernel(&ln, y, s)));
        let sm = SoftmaxF16 {
            x: input,
            rows: r.dim(),
            n: r.dim(),
        };
        oks += usize::from(run(&mut r, |y| softmax_f16_kernel(&sm, y, s)));
        let fc = FcF16 {
            x: &x,
            w: &g,
            bias: (r.below(2) == 0).then_some(&b[..]),
            m: r.dim(),
            k: r.dim(),
            n: r.dim(),
        };
        oks += usize::from(run(&mut r, |y| fc_f16_kernel(&fc, y, s)));
        let ga = Gather {
            table: &x,
            idx: &g,
            n_idx: r.dim(),
            n_rows: r.dim(),
            row_len: r.dim(),
            elem_bytes: r.dim(),
        };
        oks += usize::from(run(&mut r, |y| gather_rows(&ga, y, s)));
        let sc = ScatterF16 {
            src: &x,
            idx: &g,
            n_src: r.dim(),
            n_rows: r.dim(),
            row_len: r.dim(),
            kind: if r.below(2) == 0 {
                ScatterKind::Add
            } else {
                ScatterKind::Max
            },
        };
        oks += usize::from(run(&mut r, |y| scatter_f16(&sc, y, s)));
        let ops = [EwOp::Add, EwOp::Div, EwOp::Exp, EwOp::Recip];
        let ew = Elementwise {
            a: input,
            b: (r.below(3) != 0).then_some(&g[..]),
            n: r.dim(),
            b_len: r.dim(),
            op: ops[r.below(4) as usize],
            ty: if r.below(2) == 0 {
                FloatType::F16
            } else {
                FloatType::Bf16
            },
        };
        oks += usize::from(run(&mut r, |y| elementwise_f16(&ew, y, s)));
        let kinds = [
            Cvt::I8ToF16,
            Cvt::F16ToU8,
            Cvt::F32ToF16,
            Cvt::Bf16ToF32,
            Cvt::F32ToI8,
            Cvt::I8ToF32,
        ];
        let cv = Convert {
            x: &x,
            n: r.dim(),
            kind: kinds[r.below(6) as usize],
            scale: 0.1,
            inv_scale: 10.0,
            zero_point: r.i32(),
        };
        oks += usize::from(run(&mut r, |y| convert(&cv, y, s)));
        // Shapes stay small: a zero stride legitimately repeats an element
        // over a huge dimension, which is slow, not wrong.
        let rank = r.below(10) as usize;
        let dims: Vec<u32> = (0..3 * rank)
            .map(|i| if i < rank { r.below(5) as u32 } else { r.dim() })
            .collect();
        let cp = CopyNd {
            src: &x,
            elem_bytes: r.dim(),
            shape: &dims[..rank],
            dst_strides: &dims[rank..2 * rank],
            src_strides: &dims[2 * rank..],
        };
        oks += usize::from(run(&mut r, |y| copy_nd(&cp, y, s)));
    }
    println!("f16/convert/copy: {oks} of {} calls ran", 8 * CASES);
    assert!(oks > CASES, "only {oks} calls got past the checks");
}

#[test]
fn memory_operations_never_panic() {
    let mut r = Rng(4);
    let (mut l1, mut l2, mut l3) = (vec![0u8; 64], vec![0u8; 256], vec![0u8; 1024]);
    let mut m = Memory::new(&mut l1, &mut l2, &mut l3);
    let levels = [Level::L1, Level::L2, Level::L3];
    let mut oks = 0;
    let v = |r: &mut Rng| -> u64 {
        match r.below(8) {
            0 => u64::MAX,
            1 => u64::MAX / 2,
            2 => 0,
            _ => r.below(300),
        }
    };
    for _ in 0..20000 {
        let d = Dma {
            src: levels[r.below(3) as usize],
            src_offset: v(&mut r),
            dst: levels[r.below(3) as usize],
            dst_offset: v(&mut r),
            bytes: v(&mut r),
            rows: r.below(5),
            src_stride: v(&mut r),
            dst_stride: v(&mut r),
        };
        oks += usize::from(m.dma(&d).is_ok());
        let lv = levels[r.below(3) as usize];
        let _ = m.get::<u32>(lv, v(&mut r), r.below(100) as usize);
        let _ = m.set::<u16>(lv, v(&mut r), r.below(100) as usize, 7);
        let arena = m.level_mut(lv);
        let _ = split_io(
            arena,
            [(v(&mut r), v(&mut r)), (v(&mut r), v(&mut r))],
            (v(&mut r), v(&mut r)),
        );
    }
    assert!(oks > 100, "only {oks} transfers were valid");
}
