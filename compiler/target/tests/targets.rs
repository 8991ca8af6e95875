//! Builtin targets, validation errors, DMA arithmetic and the NE16 cycle model.

use gapc_target::{Level, Ne16Job, Ne16Mode, Target, TargetError, BUILTIN_TARGETS};
use std::collections::BTreeSet;

fn gap9() -> Target {
    Target::builtin("gap9").expect("gap9 builtin must validate")
}

fn gap8() -> Target {
    Target::builtin("gap8").expect("gap8 builtin must validate")
}

fn source(name: &str) -> &'static str {
    Target::builtin_source(name).expect("builtin source")
}

/// Replaces exactly one occurrence of `from` in `text`, so a test cannot silently edit nothing.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "'{from}' must occur once");
    text.replacen(from, to, 1)
}

fn invalid_field(result: Result<Target, TargetError>) -> &'static str {
    match result {
        Err(TargetError::Invalid { field, .. }) => field,
        other => panic!("expected TargetError::Invalid, got {other:?}"),
    }
}

#[test]
fn builtins_parse_and_validate() {
    for name in BUILTIN_TARGETS {
        let t = Target::builtin(name).unwrap();
        assert_eq!(t.name, name);
        assert!(t.l1_usable_bytes() < t.memory.l1.size_bytes);
        assert!(t.l2_usable_bytes() < t.memory.l2.size_bytes);
    }
    let t = gap9();
    assert_eq!(t.cluster_hz(), 370_000_000);
    assert_eq!(t.memory.l1.size_bytes, 128 * 1024);
    assert_eq!(t.memory.l2.size_bytes, 1536 * 1024);
    assert_eq!(t.l3_bytes(), 8 * 1024 * 1024);
    assert_eq!(t.fpu_count(), 4);
    assert!(t.has_ne16() && t.fp16_available());
    assert_eq!(t.ne16.as_ref().unwrap().job_slots, 2);
    assert_eq!(t.clocks.points.len(), 2);
    assert!(matches!(
        Target::builtin("gap10"),
        Err(TargetError::UnknownBuiltin(_))
    ));
}

#[test]
fn from_file_reads_the_committed_files_and_matches_builtin() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../targets");
    for name in BUILTIN_TARGETS {
        let from_file = Target::from_file(format!("{dir}/{name}.toml")).unwrap();
        assert_eq!(from_file, Target::builtin(name).unwrap());
    }
    match Target::from_file(format!("{dir}/does-not-exist.toml")) {
        Err(TargetError::Io { path, .. }) => assert!(path.ends_with("does-not-exist.toml")),
        other => panic!("expected Io error, got {other:?}"),
    }
}

#[test]
fn cycles_to_seconds_uses_default_point() {
    let t = gap9();
    assert!((t.cycles_to_seconds(370_000_000) - 1.0).abs() < 1e-12);
    let slow = Target::from_toml_str(&edit(
        source("gap9"),
        "default_point = \"370MHz@0.8V\"",
        "default_point = \"240MHz@0.65V\"",
    ))
    .unwrap();
    assert!((slow.cycles_to_seconds(120_000_000) - 0.5).abs() < 1e-12);
}

#[test]
fn malformed_toml_is_a_parse_error() {
    let err = Target::from_toml_str("name = \"x\"\n[clocks\n").unwrap_err();
    assert!(matches!(err, TargetError::Parse(_)), "{err:?}");
    // A misspelt field is rejected rather than ignored.
    let typo = edit(source("gap9"), "banks = 16", "bankz = 16");
    let err = Target::from_toml_str(&typo).unwrap_err();
    assert!(matches!(err, TargetError::Parse(_)), "{err:?}");
    assert!(err.to_string().contains("bankz"), "{err}");
}

#[test]
fn impossible_descriptions_are_rejected_with_the_field() {
    let g9 = source("gap9");
    let usable = edit(g9, "usable_bytes = 94_208", "usable_bytes = 200_000");
    let err = Target::from_toml_str(&usable).unwrap_err();
    assert!(
        err.to_string()
            .contains("exceed the physical size of 131072"),
        "{err}"
    );
    assert_eq!(invalid_field(Err(err)), "memory.l1.usable_bytes");

    let zero_bw = edit(g9, "bytes_per_cycle = 8.0", "bytes_per_cycle = 0.0");
    assert_eq!(
        invalid_field(Target::from_toml_str(&zero_bw)),
        "dma.cluster.bytes_per_cycle"
    );

    let zero_l3 = edit(
        g9,
        "bandwidth_bytes_per_s = 370_000_000",
        "bandwidth_bytes_per_s = 0",
    );
    assert_eq!(
        invalid_field(Target::from_toml_str(&zero_l3)),
        "dma.l3.bandwidth_bytes_per_s"
    );

    let bad_point = edit(
        g9,
        "default_point = \"370MHz@0.8V\"",
        "default_point = \"1GHz\"",
    );
    assert_eq!(
        invalid_field(Target::from_toml_str(&bad_point)),
        "clocks.default_point"
    );

    let bad_scale = edit(g9, "default_scale_bits = 32", "default_scale_bits = 12");
    assert_eq!(
        invalid_field(Target::from_toml_str(&bad_scale)),
        "ne16.default_scale_bits"
    );

    let too_fast_fpu = edit(
        g9,
        "macs_per_cycle_per_core = 1.0",
        "macs_per_cycle_per_core = 2.0",
    );
    assert_eq!(
        invalid_field(Target::from_toml_str(&too_fast_fpu)),
        "cluster.fp16.macs_per_cycle_per_core"
    );

    // GAP8 without an NE16 section may not give NE16 a power draw.
    let g8 = source("gap8");
    let ghost_ne16 = edit(g8, "ne16_active_mw = 0.0", "ne16_active_mw = 5.0");
    let err = Target::from_toml_str(&ghost_ne16).unwrap_err();
    assert!(err.to_string().contains("no [ne16] section"), "{err}");
    // fp16 "unavailable" with FPUs present is contradictory.
    let fpu = edit(g8, "fpu_count = 0", "fpu_count = 4");
    assert_eq!(
        invalid_field(Target::from_toml_str(&fpu)),
        "cluster.fpu_count"
    );
}

#[test]
fn dma_cycles_by_hand() {
    let t = gap9();
    // 30 setup + ceil(1000 / 8) = 125.
    assert_eq!(t.dma_cycles(Level::L2, Level::L1, 1000, 1).unwrap(), 155);
    assert_eq!(t.dma_cycles(Level::L1, Level::L2, 1000, 0).unwrap(), 155);
    // 2D with 10 rows adds 10 x 1 cycle.
    assert_eq!(t.dma_cycles(Level::L2, Level::L1, 1000, 10).unwrap(), 165);
    // 200 000 B needs 2 commands of at most 131 072 B: 2 x 30 + 25 000.
    assert_eq!(
        t.dma_cycles(Level::L2, Level::L1, 200_000, 1).unwrap(),
        25_060
    );
    // L3 at 370 MB/s and 370 MHz is 1 B/cycle: 740 setup + 3700.
    assert_eq!(t.dma_cycles(Level::L3, Level::L2, 3700, 1).unwrap(), 4440);
    // 4 rows x 30 cycles.
    assert_eq!(t.dma_cycles(Level::L2, Level::L3, 3700, 4).unwrap(), 4560);
    assert_eq!(t.dma_cycles(Level::L3, Level::L2, 0, 1).unwrap(), 0);
    assert!(matches!(
        t.dma_cycles(Level::L3, Level::L1, 64, 1),
        Err(TargetError::NoDmaPath {
            from: Level::L3,
            to: Level::L1,
            ..
        })
    ));
    // GAP8: 100 MB/s at 175 MHz = 1.75 cycles/B: 350 + 1750.
    assert_eq!(
        gap8().dma_cycles(Level::L3, Level::L2, 1000, 1).unwrap(),
        2100
    );
}

#[test]
fn ne16_single_subtile_by_hand() {
    // One 3x3 subtile, 16 -> 32 channels, 8-bit weights, 32-bit scale, no bias/shift:
    // load 6+25, weight offset 6, matvec 6+32*8, index 2, normquant 9+32, streamout 3+9+1.
    let t = gap9();
    let c = t
        .ne16_conv_cycles(Ne16Mode::Conv3x3, 3, 3, 16, 32, 8, 1, false, false)
        .unwrap();
    assert_eq!(c, 31 + 6 + 262 + 2 + 41 + 13);
    // 1x1: load 10+9, matvec 6+32 (weight bits spread over rows).
    let c = t
        .ne16_conv_cycles(Ne16Mode::Conv1x1, 3, 3, 16, 32, 8, 1, false, false)
        .unwrap();
    assert_eq!(c, 19 + 6 + 38 + 2 + 41 + 13);
    // Depthwise over 16 channels: weight offset 6+16, matvec 6+16*8; normquant 9+16.
    let c = t
        .ne16_conv_cycles(Ne16Mode::Conv3x3Dw, 3, 3, 16, 16, 8, 1, false, false)
        .unwrap();
    assert_eq!(c, 31 + 22 + 134 + 2 + 25 + 13);
}

/// REFERENCE.md §2: "≈130 MAC/cycle for 8-bit 3×3 and ≈56 for 1×1 on a 30×30×64→64 layer".
/// The reference states two significant figures, i.e. ±0.4 % (130) and ±0.9 % (56) of
/// rounding; we allow 3 % so that "≈" is honoured without letting a wrong term pass
/// (dropping bias, shift or normquant moves 1x1 by > 5 %, a wrong load term by > 10 %).
#[test]
fn ne16_mac_per_cycle_matches_reference() {
    let t = gap9();
    let (h, w, k) = (30u64, 30u64, 64u64);
    let cases = [
        (Ne16Mode::Conv3x3, 9u64, 130.0),
        (Ne16Mode::Conv1x1, 1, 56.0),
    ];
    for (mode, taps, expected) in cases {
        let cycles = t
            .ne16_conv_cycles(mode, h, w, k, k, 8, 1, true, true)
            .unwrap();
        let macs = h * w * k * k * taps;
        let rate = macs as f64 / cycles as f64;
        let err = (rate - expected).abs() / expected;
        assert!(
            err < 0.03,
            "{mode:?}: {rate:.2} MAC/cycle vs {expected} (err {err:.3})"
        );
    }
}

#[test]
fn ne16_scales_with_bits_channels_and_stride() {
    let t = gap9();
    let job = Ne16Job {
        mode: Ne16Mode::Conv3x3,
        h_out: 30,
        w_out: 30,
        k_in: 64,
        k_out: 64,
        weight_bits: 8,
        stride: 1,
        with_bias: true,
        with_shift: true,
        input_bits: 8,
        output_bits: 8,
        scale_bits: 32,
    };
    let base = t.ne16_job_cycles(&job).unwrap();
    // The convenience API uses 8-bit I/O and default_scale_bits = 32.
    assert_eq!(
        base,
        t.ne16_conv_cycles(Ne16Mode::Conv3x3, 30, 30, 64, 64, 8, 1, true, true)
            .unwrap()
    );
    // Bit-serial weights: 4-bit weights are faster in 3x3 mode, equal in 1x1 mode.
    let w4 = t
        .ne16_job_cycles(&Ne16Job {
            weight_bits: 4,
            ..job
        })
        .unwrap();
    assert!(w4 < base);
    let one = Ne16Job {
        mode: Ne16Mode::Conv1x1,
        ..job
    };
    assert_eq!(
        t.ne16_job_cycles(&one).unwrap(),
        t.ne16_job_cycles(&Ne16Job {
            weight_bits: 2,
            ..one
        })
        .unwrap()
    );
    // 8-bit scales shorten normquant.
    assert!(
        t.ne16_job_cycles(&Ne16Job {
            scale_bits: 8,
            ..job
        })
        .unwrap()
            < base
    );
    // 33 output channels cost a second (partial) output-channel block.
    let k33 = t
        .ne16_job_cycles(&Ne16Job {
            k_out: 33,
            h_out: 3,
            w_out: 3,
            ..job
        })
        .unwrap();
    let k32 = t
        .ne16_job_cycles(&Ne16Job {
            k_out: 32,
            h_out: 3,
            w_out: 3,
            ..job
        })
        .unwrap();
    assert!(k33 > k32);
    // Stride 2: one subtile (and one job) per 2x2 output block.
    let s2 = t
        .ne16_job_cycles(&Ne16Job {
            stride: 2,
            h_out: 4,
            w_out: 4,
            ..job
        })
        .unwrap();
    let s1 = t
        .ne16_job_cycles(&Ne16Job {
            h_out: 3,
            w_out: 3,
            ..job
        })
        .unwrap();
    assert_eq!(s2, 4 * s1);
    assert_eq!(t.ne16_job_count(Ne16Mode::Conv3x3, 4, 5, 2).unwrap(), 6);
    assert_eq!(t.ne16_job_count(Ne16Mode::Conv3x3, 30, 30, 1).unwrap(), 1);
}

#[test]
fn ne16_rejects_unsupported_jobs() {
    let t = gap9();
    let err = |r: Result<u64, TargetError>| match r {
        Err(TargetError::Ne16Unsupported { what, .. }) => what,
        other => panic!("expected Ne16Unsupported, got {other:?}"),
    };
    assert!(
        err(t.ne16_conv_cycles(Ne16Mode::Conv3x3, 8, 8, 16, 16, 1, 1, false, false))
            .contains("1-bit")
    );
    assert!(
        err(t.ne16_conv_cycles(Ne16Mode::Conv1x1, 8, 8, 16, 16, 8, 2, false, false))
            .contains("stride 2")
    );
    assert!(
        err(t.ne16_conv_cycles(Ne16Mode::Conv3x3, 8, 8, 16, 16, 8, 3, false, false))
            .contains("stride 3")
    );
    assert!(
        err(t.ne16_conv_cycles(Ne16Mode::Conv3x3Dw, 8, 8, 16, 32, 8, 1, false, false))
            .contains("depthwise")
    );
    assert!(
        err(t.ne16_conv_cycles(Ne16Mode::Conv3x3, 0, 8, 16, 16, 8, 1, false, false))
            .contains("empty")
    );
}

#[test]
fn gap8_has_no_ne16_and_no_fp16() {
    let t = gap8();
    assert!(!t.has_ne16());
    assert_eq!(t.fpu_count(), 0);
    assert!(!t.fp16_available());
    assert_eq!(t.memory.l1.size_bytes, 64 * 1024);
    assert_eq!(t.memory.l2.size_bytes, 512 * 1024);
    assert_eq!(t.cluster_hz(), 175_000_000);
    assert!(matches!(
        t.ne16_conv_cycles(Ne16Mode::Conv3x3, 3, 3, 16, 32, 8, 1, false, false),
        Err(TargetError::NoNe16(_))
    ));
}

/// Dotted key paths of a TOML document (array-of-table elements share their table's path).
fn key_paths(value: &toml::Value, prefix: &str, out: &mut BTreeSet<String>) {
    match value {
        toml::Value::Table(table) => {
            for (k, v) in table {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                out.insert(path.clone());
                key_paths(v, &path, out);
            }
        }
        toml::Value::Array(items) => {
            for item in items.iter().filter(|i| i.is_table()) {
                key_paths(item, prefix, out);
            }
        }
        _ => {}
    }
}

#[test]
fn gap8_gives_every_field_except_the_optional_ne16() {
    let keys = |name| {
        let value: toml::Value = toml::from_str(source(name)).unwrap();
        let mut out = BTreeSet::new();
        key_paths(&value, "", &mut out);
        out
    };
    let g9 = keys("gap9");
    let g8 = keys("gap8");
    let only_g9: Vec<_> = g9
        .difference(&g8)
        .filter(|k| *k != "ne16" && !k.starts_with("ne16."))
        .collect();
    let only_g8: Vec<_> = g8.difference(&g9).collect();
    assert!(
        only_g9.is_empty(),
        "fields without a gap8 value: {only_g9:?}"
    );
    assert!(only_g8.is_empty(), "fields only in gap8: {only_g8:?}");
    assert!(g9.contains("ne16.cycles.fifo_latency") && !g8.contains("ne16"));
}
