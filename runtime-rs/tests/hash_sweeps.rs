//! The 43 bit-exactness sweeps of runtime-c/tests/vectors/test_vectors.c,
//! run on gapc-rt's numerics and compared with the hashes the reference
//! crate gapc-numerics gives (runtime-c/tests/expected_hashes.txt). The
//! generator, the draws (one per statement, in the C source's order) and
//! the hash follow runtime-c/tests/vectors/README.md.

use gapc_rt::numerics::*;

const EXPECTED: &str = include_str!("../../runtime-c/tests/expected_hashes.txt");
const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;
const N_RANDOM: u32 = 1 << 18;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }
    fn u32(&mut self) -> u32 {
        self.next() as u32
    }
    fn i32(&mut self) -> i32 {
        self.u32() as i32
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn range(&mut self, lo: i32, hi: i32) -> i32 {
        (i64::from(lo) + self.below((i64::from(hi) - i64::from(lo) + 1) as u64) as i64) as i32
    }
    fn f32_exp(&mut self, e_lo: u32, e_hi: u32) -> f32 {
        let b = self.u32() & 0x807F_FFFF;
        let e = e_lo + self.below(u64::from(e_hi - e_lo + 1)) as u32;
        f32::from_bits(b | (e << 23))
    }
    fn i32_scaled(&mut self, shifts: u64) -> i32 {
        let v = self.i32();
        let s = self.below(shifts);
        v / (1i32 << s)
    }
    fn range_scaled(&mut self, lo: i32, hi: i32, shifts: u64) -> i32 {
        let v = self.range(lo, hi);
        let s = self.below(shifts);
        v / (1i32 << s)
    }
    fn scale(&mut self, widths: u64) -> u32 {
        let raw = self.u32();
        let sel = self.below(widths) as u32;
        raw & scale_mask(sel)
    }
    fn f16_val(&mut self, sigma: f32, offset: f32) -> F16 {
        let k = self.range(0, 20000) - 10000;
        f16_from_f32(((k as f32) * 0.0001f32) * sigma + offset)
    }
}

fn scale_mask(sel: u32) -> u32 {
    match sel {
        0 => 0xFF,
        1 => 0xFFFF,
        _ => 0xFFFF_FFFF,
    }
}

struct Hash {
    h: u64,
    n: u64,
}

impl Hash {
    fn bytes(&mut self, v: u64, bytes: u32) {
        for i in 0..bytes {
            self.h ^= (v >> (8 * i)) & 0xFF;
            self.h = self.h.wrapping_mul(FNV_PRIME);
        }
        self.n += 1;
    }
    fn u16(&mut self, v: u16) {
        self.bytes(u64::from(v), 2)
    }
    fn i32(&mut self, v: i32) {
        self.bytes(u64::from(v as u32), 4)
    }
    fn f32(&mut self, v: f32) {
        let b = if v.is_nan() { 0x7FC0_0000 } else { v.to_bits() };
        self.bytes(u64::from(b), 4)
    }
}

fn fnv_str(s: &str) -> u64 {
    s.bytes().fold(FNV_OFFSET, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(FNV_PRIME)
    })
}

type Sweep = fn(&mut Rng, &mut Hash);

fn all16(h: &mut Hash, f: impl Fn(u16) -> u16) {
    for b in 0..=u16::MAX {
        h.u16(f(b));
    }
}

fn f32fn(r: &mut Rng, h: &mut Hash, f: fn(f32) -> f32) {
    for b in 0..=u16::MAX {
        h.f32(f(f16_to_f32(F16(b))));
    }
    for _ in 0..N_RANDOM {
        h.f32(f(r.f32_exp(96, 160)));
    }
    for _ in 0..N_RANDOM / 4 {
        h.f32(f(f32::from_bits(r.u32())));
    }
}

fn ops(r: &mut Rng, h: &mut Hash, f: impl Fn(u16, u16) -> u16) {
    for _ in 0..N_RANDOM {
        let v = r.u32();
        h.u16(f(v as u16, (v >> 16) as u16));
    }
}

fn sw_f32_to_f16_ties(_: &mut Rng, h: &mut Hash) {
    for p in 0..(1u32 << 19) {
        for low in [0x0FFF, 0x1000, 0x1001] {
            h.u16(f16_from_f32(f32::from_bits((p << 13) | low)).0);
        }
    }
}

fn sw_f32_to_bf16_ties(_: &mut Rng, h: &mut Hash) {
    for p in 0..=0xFFFFu32 {
        for low in [0x7FFF, 0x8000, 0x8001] {
            h.u16(bf16_from_f32(f32::from_bits((p << 16) | low)).0);
        }
    }
}

fn sw_round_half_even(r: &mut Rng, h: &mut Hash) {
    for _ in 0..N_RANDOM {
        h.i32(round_half_even_f32(r.f32_exp(120, 155)));
    }
    for _ in 0..N_RANDOM / 4 {
        h.i32(round_half_even_f32(f32::from_bits(r.u32())));
    }
    let mut k = -(1i32 << 20);
    while k < (1 << 20) {
        h.i32(round_half_even_f32(k as f32 + 0.5));
        k += 7;
    }
}

fn sw_quantize(r: &mut Rng, h: &mut Hash) {
    for _ in 0..N_RANDOM {
        let x = r.u32() as u16;
        let inv = r.f32_exp(117, 137);
        let zp = r.range(-128, 127);
        let a = r.range(-200, 300);
        let b = r.range(-200, 300);
        let (lo, hi) = (a.min(b), a.max(b));
        h.i32(quantize_f16(F16(x), inv, zp, lo, hi));
        h.i32(quantize_bf16(Bf16(x), inv, zp, lo, hi));
    }
}

fn sw_dequantize(r: &mut Rng, h: &mut Hash) {
    for _ in 0..N_RANDOM {
        let q = r.range(-128, 255);
        let zp = r.range(-128, 255);
        let s = r.f32_exp(100, 140);
        h.u16(dequantize_f16(q, zp, s).0);
        h.u16(dequantize_bf16(q, zp, s).0);
    }
}

fn sw_requantize_any(r: &mut Rng, h: &mut Hash) {
    for _ in 0..N_RANDOM {
        let acc = r.i32();
        let scale = r.scale(3);
        let shift = r.below(32) as u8;
        let zero_point = r.i32();
        let a = r.i32();
        let b = r.i32();
        let p = Requant {
            scale,
            shift,
            zero_point,
            qmin: a.min(b),
            qmax: a.max(b),
        };
        h.i32(requantize(acc, &p));
    }
}

fn sw_requantize_i8(r: &mut Rng, h: &mut Hash) {
    for _ in 0..N_RANDOM {
        let acc = r.range_scaled(-(1 << 24), (1 << 24) - 1, 20);
        let scale = r.scale(2);
        let shift = r.below(32) as u8;
        let zero_point = r.range(-128, 127);
        let qmin = if r.below(2) != 0 { zero_point } else { -128 };
        let p = Requant {
            scale,
            shift,
            zero_point,
            qmin,
            qmax: 127,
        };
        h.i32(requantize(acc, &p));
        let zp_in = r.range(-128, 127);
        h.i32(rescale(acc % 256, zp_in, &p));
    }
}

fn bits_of(sel: u32) -> ScaleBits {
    match sel {
        0 => ScaleBits::B8,
        1 => ScaleBits::B16,
        _ => ScaleBits::B32,
    }
}

fn sw_ne16_normquant(r: &mut Rng, h: &mut Hash) {
    for _ in 0..N_RANDOM {
        let sel = r.below(3) as u32;
        let acc = r.i32_scaled(31);
        let scale = r.u32() & scale_mask(sel);
        let shift = r.below(32) as u8;
        let has_bias = r.below(2) != 0;
        let bias = r.i32();
        let out = if r.below(2) != 0 {
            Ne16Out::U8
        } else {
            Ne16Out::S8
        };
        let p = Ne16Norm {
            scale,
            scale_bits: bits_of(sel),
            shift,
            bias: has_bias.then_some(bias),
            out,
        };
        h.i32(ne16_normquant(acc, &p));
    }
}

fn sw_ne16_fold(r: &mut Rng, h: &mut Hash) {
    for _ in 0..N_RANDOM {
        let bias = r.i32_scaled(31);
        let sel = r.below(3) as u32;
        let scale = r.scale(3);
        let shift = r.below(32) as u8;
        let zero_point = r.range(-128, 127);
        let clip = r.below(3);
        let p = Requant {
            scale,
            shift,
            zero_point,
            qmin: match clip {
                0 => -128,
                1 => 0,
                _ => zero_point,
            },
            qmax: if clip == 1 { 255 } else { 127 },
        };
        match ne16_fold(bias, &p, bits_of(sel)) {
            Ok(n) => {
                h.i32(0);
                h.i32(n.bias.unwrap_or(0));
                h.i32(match n.out {
                    Ne16Out::S8 => 0,
                    Ne16Out::U8 => 1,
                });
                let acc = r.range(-(1 << 20), 1 << 20);
                h.i32(i32::from(ne16_fits_without_wrap(acc, acc, &n)));
                h.i32(ne16_normquant(acc, &n));
            }
            Err(e) => {
                h.i32(e.code());
                h.i32(0);
                h.i32(0);
            }
        }
        let sb = r.i32();
        let ws = r.i32();
        h.i32(ne16_signed_input_bias(sb, ws));
    }
}

fn sw_add(r: &mut Rng, h: &mut Hash) {
    for _ in 0..N_RANDOM {
        let a = r.range(-128, 127) as i8;
        let b = r.range(-128, 127) as i8;
        let scale_a = r.u32() & 0xFFFF;
        let scale_b = r.u32() & 0xFFFF;
        let shift = r.below(32) as u8;
        let zero_a = r.range(-128, 127);
        let zero_b = r.range(-128, 127);
        let zero_out = r.range(-128, 127);
        let qmin = if r.below(2) != 0 { zero_out } else { -128 };
        let p = AddParams {
            scale_a,
            scale_b,
            shift,
            zero_a,
            zero_b,
            zero_out,
            qmin,
            qmax: 127,
        };
        h.i32(i32::from(add_i8(a, b, &p)));
    }
}

fn sw_pool_dot(r: &mut Rng, h: &mut Hash) {
    let (mut x, mut w, mut xu) = ([0i8; 256], [0i8; 256], [0u8; 256]);
    for _ in 0..4096 {
        let n = 1 + r.below(256) as usize;
        for j in 0..n {
            x[j] = r.range(-128, 127) as i8;
            w[j] = r.range(-128, 127) as i8;
            xu[j] = r.range(0, 255) as u8;
        }
        let scale = r.u32() & 0xFFFF;
        let shift = r.below(32) as u8;
        let zero_point = r.range(-128, 127);
        let p = Requant {
            scale,
            shift,
            zero_point,
            qmin: -128,
            qmax: 127,
        };
        let zp_in = r.range(-128, 127);
        h.i32(avgpool_i8(&x[..n], zp_in, &p));
        let m = maxpool_i8(&x[..n]);
        h.i32(if m.is_some() { 0 } else { -1 });
        h.i32(i32::from(m.unwrap_or(0)));
        h.i32(dot_i8(&x[..n], &w[..n]));
        h.i32(dot_u8_i8(&xu[..n], &w[..n]));
    }
}

fn sw_dot_linear(r: &mut Rng, h: &mut Hash) {
    let (mut x, mut w) = ([F16(0); 512], [F16(0); 512]);
    for _ in 0..2048 {
        let n = 1 + r.below(512) as usize;
        let sigma = r.range(1, 100) as f32;
        for j in 0..n {
            x[j] = r.f16_val(sigma, 0.0);
            w[j] = r.f16_val(1.0, 0.0);
        }
        let bias = r.f16_val(sigma, 0.0);
        h.f32(dot_f16(&x[..n], &w[..n]));
        h.f32(dot_bf16(&x[..n], &w[..n])); // the same bits read as bf16
        h.u16(linear_f16(&x[..n], &w[..n], bias).0);
    }
}

fn sw_layernorm(r: &mut Rng, h: &mut Hash) {
    let mut x = [F16(0); 1024];
    let (mut g, mut b, mut y) = (x, x, x);
    for _ in 0..512 {
        let n = 1 + r.below(1024) as usize;
        let sigma = r.range(1, 3000) as f32 * 0.01f32;
        let offset = r.range(-100, 100) as f32;
        for j in 0..n {
            x[j] = r.f16_val(sigma, offset);
            g[j] = r.f16_val(1.0, 1.0);
            b[j] = r.f16_val(0.5, 0.0);
        }
        let eps = f32::from_bits(0x3727_C5AC);
        let st = layernorm_f16(&x[..n], &g[..n], &b[..n], eps, &mut y[..n]);
        h.i32(if st.is_ok() { 0 } else { -1 });
        for v in &y[..n] {
            h.u16(v.0);
        }
    }
}

fn sw_softmax(r: &mut Rng, h: &mut Hash) {
    let (mut x, mut y) = ([F16(0); 2048], [F16(0); 2048]);
    for _ in 0..512 {
        let n = 1 + r.below(2048) as usize;
        let sigma = r.range(1, 10) as f32;
        let offset = r.range(-20, 20) as f32;
        for v in &mut x[..n] {
            *v = r.f16_val(sigma, offset);
        }
        let st = softmax_f16(&x[..n], &mut y[..n]);
        h.i32(if st.is_ok() { 0 } else { -1 });
        for v in &y[..n] {
            h.u16(v.0);
        }
    }
}

fn sweeps() -> Vec<(&'static str, Sweep)> {
    vec![
        ("f16_to_f32", |_, h| {
            (0..=u16::MAX).for_each(|b| h.f32(f16_to_f32(F16(b))))
        }),
        ("bf16_to_f32", |_, h| {
            (0..=u16::MAX).for_each(|b| h.f32(bf16_to_f32(Bf16(b))))
        }),
        ("f16_to_bf16", |_, h| all16(h, |b| f16_to_bf16(F16(b)).0)),
        ("bf16_to_f16", |_, h| all16(h, |b| bf16_to_f16(Bf16(b)).0)),
        ("f32_to_f16_random", |r, h| {
            (0..N_RANDOM).for_each(|_| h.u16(f16_from_f32(f32::from_bits(r.u32())).0))
        }),
        ("f32_to_bf16_random", |r, h| {
            (0..N_RANDOM).for_each(|_| h.u16(bf16_from_f32(f32::from_bits(r.u32())).0))
        }),
        ("f32_to_f16_ties", sw_f32_to_f16_ties),
        ("f32_to_bf16_ties", sw_f32_to_bf16_ties),
        ("exp_f16", |_, h| all16(h, |b| exp_f16(F16(b)).0)),
        ("sigmoid_f16", |_, h| all16(h, |b| sigmoid_f16(F16(b)).0)),
        ("tanh_f16", |_, h| all16(h, |b| tanh_f16(F16(b)).0)),
        ("rsqrt_f16", |_, h| all16(h, |b| rsqrt_f16(F16(b)).0)),
        ("recip_f16", |_, h| all16(h, |b| recip_f16(F16(b)).0)),
        ("exp_bf16", |_, h| all16(h, |b| exp_bf16(Bf16(b)).0)),
        ("sigmoid_bf16", |_, h| all16(h, |b| sigmoid_bf16(Bf16(b)).0)),
        ("tanh_bf16", |_, h| all16(h, |b| tanh_bf16(Bf16(b)).0)),
        ("rsqrt_bf16", |_, h| all16(h, |b| rsqrt_bf16(Bf16(b)).0)),
        ("recip_bf16", |_, h| all16(h, |b| recip_bf16(Bf16(b)).0)),
        ("exp_f32", |r, h| f32fn(r, h, exp_f32)),
        ("recip_f32", |r, h| f32fn(r, h, recip_f32)),
        ("rsqrt_f32", |r, h| f32fn(r, h, rsqrt_f32)),
        ("sigmoid_f32", |r, h| f32fn(r, h, sigmoid_f32)),
        ("tanh_f32", |r, h| f32fn(r, h, tanh_f32)),
        ("add_f16", |r, h| {
            ops(r, h, |a, b| add_f16(F16(a), F16(b)).0)
        }),
        ("sub_f16", |r, h| {
            ops(r, h, |a, b| sub_f16(F16(a), F16(b)).0)
        }),
        ("mul_f16", |r, h| {
            ops(r, h, |a, b| mul_f16(F16(a), F16(b)).0)
        }),
        ("div_f16", |r, h| {
            ops(r, h, |a, b| div_f16(F16(a), F16(b)).0)
        }),
        ("add_bf16", |r, h| {
            ops(r, h, |a, b| add_bf16(Bf16(a), Bf16(b)).0)
        }),
        ("sub_bf16", |r, h| {
            ops(r, h, |a, b| sub_bf16(Bf16(a), Bf16(b)).0)
        }),
        ("mul_bf16", |r, h| {
            ops(r, h, |a, b| mul_bf16(Bf16(a), Bf16(b)).0)
        }),
        ("div_bf16", |r, h| {
            ops(r, h, |a, b| div_bf16(Bf16(a), Bf16(b)).0)
        }),
        ("round_half_even_f32", sw_round_half_even),
        ("quantize_f16_bf16", sw_quantize),
        ("dequantize_f16_bf16", sw_dequantize),
        ("requantize_any", sw_requantize_any),
        ("requantize_i8_rescale", sw_requantize_i8),
        ("ne16_normquant", sw_ne16_normquant),
        ("ne16_fold_fits_signed_bias", sw_ne16_fold),
        ("add_i8", sw_add),
        ("avgpool_maxpool_dot_i8", sw_pool_dot),
        ("dot_linear_f16", sw_dot_linear),
        ("layernorm_f16", sw_layernorm),
        ("softmax_f16", sw_softmax),
    ]
}

fn expected() -> Vec<(String, u64, u64)> {
    EXPECTED
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(f.len(), 3, "bad line in expected_hashes.txt: {l}");
            let count = f[1].parse().expect("count");
            let hash = u64::from_str_radix(f[2], 16).expect("hash");
            (f[0].to_string(), count, hash)
        })
        .collect()
}

#[test]
fn every_sweep_hashes_like_the_reference_crate() {
    let want = expected();
    let sweeps = sweeps();
    assert_eq!(
        want.len(),
        sweeps.len(),
        "expected_hashes.txt and this test list different sweeps"
    );
    let mut failures = Vec::new();
    for (name, run) in &sweeps {
        let seed = fnv_str(name);
        let mut r = Rng(if seed != 0 { seed } else { 1 });
        let mut h = Hash {
            h: FNV_OFFSET,
            n: 0,
        };
        run(&mut r, &mut h);
        match want.iter().find(|(n, _, _)| n == name) {
            Some(&(_, n, hash)) if n == h.n && hash == h.h => {}
            Some(&(_, n, hash)) => failures.push(format!(
                "{name}: {} outputs hash {:016x}, reference: {n} outputs {hash:016x}",
                h.n, h.h
            )),
            None => failures.push(format!("{name}: no expected hash")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} sweeps differ:\n{}",
        failures.len(),
        sweeps.len(),
        failures.join("\n")
    );
    println!("{} sweeps match expected_hashes.txt", sweeps.len());
}
