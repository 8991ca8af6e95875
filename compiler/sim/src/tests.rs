//! Hand-computed timelines on small hand-built Programs (gap9 constants).

use super::*;
use gapc_ir::{DType, NodeId, PrimaryMap};
use gapc_program::*;
use gapc_target::{Ne16Mode, Target};

fn gap9() -> Target {
    Target::builtin("gap9").unwrap()
}

/// A tiny Program builder: buffers are live for the whole program unless set.
struct P {
    p: Program,
    whole: Vec<BufferId>,
}

impl P {
    fn new() -> P {
        P {
            p: Program {
                name: "t".into(),
                target: "gap9".into(),
                buffers: PrimaryMap::new(),
                jobs: PrimaryMap::new(),
                layers: PrimaryMap::new(),
                inputs: vec![],
                outputs: vec![],
                memory: vec![],
                modeled_cycles: 0,
            },
            whole: vec![],
        }
    }

    fn buf(
        &mut self,
        name: &str,
        level: Level,
        offset: u64,
        bytes: u64,
        kind: BufferKind,
    ) -> BufferId {
        let id = self.p.buffers.push(Buffer {
            name: name.into(),
            level,
            offset,
            bytes,
            kind,
            align: 4,
            live: (JobId::from_u32(0), JobId::from_u32(0)),
            value: None,
            dtype: DType::I8,
            packed_for: None,
        });
        self.whole.push(id);
        id
    }

    fn layer(&mut self, name: &str, engine: Engine) -> LayerId {
        let at = JobId::from_u32(self.p.jobs.len() as u32);
        self.p.layers.push(Layer {
            name: name.into(),
            op: "Add".into(),
            engine,
            kernel: None,
            precision: ExecPrecision::Int8 { weight_bits: 8 },
            block: String::new(),
            nodes: vec![],
            jobs: (at, at),
            macs: 0,
            l1_min: 0,
            l2_min: 0,
            l1_used: 0,
            tile: vec![],
            tiles: 1,
            modeled_cycles: 0,
            placement_reason: String::new(),
        })
    }

    fn close_layer(&mut self, l: LayerId) {
        self.p.layers[l].jobs.1 = JobId::from_u32(self.p.jobs.len() as u32);
    }

    fn dma(
        &mut self,
        engine: DmaEngine,
        t: u32,
        src: BufferId,
        dst: BufferId,
        bytes: u64,
        dir: Direction,
    ) {
        self.p.jobs.push(Job::Dma(Dma {
            transfer: TransferId(t),
            engine,
            src: Addr {
                buffer: src,
                offset: 0,
            },
            dst: Addr {
                buffer: dst,
                offset: 0,
            },
            bytes,
            rows: 1,
            src_stride: bytes,
            dst_stride: bytes,
            direction: dir,
        }));
    }

    fn wait(&mut self, engine: DmaEngine, t: u32) {
        self.p.jobs.push(Job::DmaWait {
            engine,
            transfer: TransferId(t),
        });
    }

    fn operand(role: OperandRole, access: Access, b: BufferId, elems: u64) -> Operand {
        Operand {
            role,
            access,
            addr: Addr {
                buffer: b,
                offset: 0,
            },
            dtype: DType::I8,
            shape: vec![elems],
            strides: vec![1],
        }
    }

    /// A requantizing int8 add over `elems` elements on 8 cores.
    fn add(&mut self, layer: LayerId, input: BufferId, out: BufferId, elems: u64) {
        self.p.jobs.push(Job::Kernel(Box::new(Kernel {
            engine: Engine::Cluster { cores: 8 },
            kernel: KernelKind::ClusterAddInt8,
            ne16_slot: None,
            node: NodeId::new(0),
            layer,
            precision: ExecPrecision::Int8 { weight_bits: 8 },
            geometry: TileGeometry::default(),
            operands: vec![
                P::operand(OperandRole::Input(0), Access::Read, input, elems),
                P::operand(OperandRole::Output(0), Access::Write, out, elems),
            ],
            macs: 0,
            bytes_touched: 2 * elems,
            cycles: 0,
        })));
    }

    fn finish(mut self) -> Program {
        let last = self.p.last_job();
        for id in self.whole {
            let b = &mut self.p.buffers[id];
            if b.live == (JobId::from_u32(0), JobId::from_u32(0)) {
                b.live = (JobId::from_u32(0), last);
            }
        }
        self.p
    }
}

/// Cycles of an 8-core int8 add of `n` elements: fork + ⌈6n/8⌉ + join.
fn add_cycles(t: &Target, n: u64) -> u64 {
    let c = &t.cluster;
    u64::from(c.fork_cycles)
        + ((n as f64 * c.int8.add_cycles_per_elem) / 8.0).ceil() as u64
        + u64::from(c.barrier_cycles)
}

fn dma_l2l1(t: &Target, bytes: u64) -> u64 {
    u64::from(t.dma.cluster.setup_cycles)
        + (bytes as f64 / t.dma.cluster.bytes_per_cycle).ceil() as u64
}

/// L2 -> L1, add, L1 -> L2, all synchronous.
fn serial_program(elems: u64) -> Program {
    let mut b = P::new();
    let src = b.buf("src", Level::L2, 0, elems, BufferKind::Io);
    let dst = b.buf("dst", Level::L2, elems, elems, BufferKind::Io);
    let tin = b.buf("tin", Level::L1, 0, elems, BufferKind::Tile);
    let tout = b.buf("tout", Level::L1, elems, elems, BufferKind::Tile);
    let l = b.layer("/blk/add", Engine::Cluster { cores: 8 });
    b.dma(DmaEngine::ClusterDma, 0, src, tin, elems, Direction::In);
    b.wait(DmaEngine::ClusterDma, 0);
    b.add(l, tin, tout, elems);
    b.dma(DmaEngine::ClusterDma, 1, tout, dst, elems, Direction::Out);
    b.wait(DmaEngine::ClusterDma, 1);
    b.close_layer(l);
    b.finish()
}

#[test]
fn serial_dma_then_compute() {
    let t = gap9();
    let p = serial_program(1024);
    let r = simulate(&p, &t, &SimOptions::default()).unwrap();
    // 30 + 1024/8 = 158 each way; 150 + 768 + 20 = 938 for the add.
    assert_eq!(dma_l2l1(&t, 1024), 158);
    assert_eq!(add_cycles(&t, 1024), 938);
    assert_eq!(r.total_cycles, 158 + 938 + 158);
    assert_eq!(r.layers.len(), 1);
    assert_eq!(r.layers[0].cycles, r.total_cycles);
    assert_eq!(r.layers[0].l2l1_bytes, 2048);
    assert_eq!(r.layers[0].roofline_cycles, 938);
    assert_eq!(r.layers[0].bound, "compute");
    assert_eq!(r.overlap.overlapped_cycles, 0);
    assert_eq!(r.overlap.compute_cycles, 938);
    assert_eq!(r.overlap.dma_cycles, 316);
    assert!((r.latency_ms - 1254.0 / 370e3).abs() < 1e-12);
    assert_eq!(r.blocks.len(), 1);
    assert_eq!(r.blocks[0].name, "/blk");
}

/// `n` tiles double-buffered the way the planner emits them: prologue load,
/// then per tile: wait own slot, prefetch the next tile into the other slot,
/// compute on the own slot.
fn double_buffered(n: usize, tile_bytes: u64, elems: u64) -> Program {
    let mut b = P::new();
    let src = b.buf("src", Level::L2, 0, tile_bytes * n as u64, BufferKind::Io);
    let slot = [
        b.buf("in.0", Level::L1, 0, tile_bytes, BufferKind::Tile),
        b.buf("in.1", Level::L1, tile_bytes, tile_bytes, BufferKind::Tile),
    ];
    let out = [
        b.buf("out.0", Level::L1, 2 * tile_bytes, elems, BufferKind::Tile),
        b.buf(
            "out.1",
            Level::L1,
            2 * tile_bytes + elems.next_multiple_of(4),
            elems,
            BufferKind::Tile,
        ),
    ];
    let l = b.layer("/db/add", Engine::Cluster { cores: 8 });
    let load = |b: &mut P, k: usize| {
        b.p.jobs.push(Job::Dma(Dma {
            transfer: TransferId((k % 2) as u32),
            engine: DmaEngine::ClusterDma,
            src: Addr {
                buffer: src,
                offset: k as u64 * tile_bytes,
            },
            dst: Addr {
                buffer: slot[k % 2],
                offset: 0,
            },
            bytes: tile_bytes,
            rows: 1,
            src_stride: tile_bytes,
            dst_stride: tile_bytes,
            direction: Direction::In,
        }));
    };
    load(&mut b, 0);
    b.wait(DmaEngine::ClusterDma, 0);
    for k in 0..n {
        if k > 0 {
            b.wait(DmaEngine::ClusterDma, (k % 2) as u32);
        }
        if k + 1 < n {
            load(&mut b, k + 1);
        }
        b.add(l, slot[k % 2], out[k % 2], elems);
    }
    b.close_layer(l);
    b.finish()
}

#[test]
fn double_buffering_overlaps_compute_and_dma() {
    let t = gap9();
    let n = 5u64;
    // Compute-bound: d = 158 < c = 938.
    let (d, c) = (dma_l2l1(&t, 1024), add_cycles(&t, 1024));
    let r = simulate(
        &double_buffered(n as usize, 1024, 1024),
        &t,
        &SimOptions::default(),
    )
    .unwrap();
    assert_eq!(r.total_cycles, d + (n - 1) * c.max(d) + c);
    assert_eq!(
        r.overlap.overlapped_cycles,
        (n - 1) * d,
        "every prefetch hides under a kernel"
    );
    assert_eq!(r.layers[0].roofline_cycles, n * c);
    // Memory-bound: d = 30 + 1024 = 1054 > c = 170 + 48 = 218.
    let (d, c) = (dma_l2l1(&t, 8192), add_cycles(&t, 64));
    assert!(d > c);
    let r = simulate(
        &double_buffered(n as usize, 8192, 64),
        &t,
        &SimOptions::default(),
    )
    .unwrap();
    assert_eq!(r.total_cycles, d + (n - 1) * d.max(c) + c);
    assert_eq!(r.layers[0].bound, "memory");
    assert_eq!(r.layers[0].roofline_cycles, n * d);
    assert_eq!(r.overlap.overlapped_cycles, (n - 1) * c);
}

fn ne16_kernel(
    layer: LayerId,
    slot: u32,
    input: BufferId,
    w: BufferId,
    par: BufferId,
    out: BufferId,
) -> Job {
    let op = |role, access, b, shape: Vec<u64>| {
        let strides = {
            let mut s = vec![1u64; shape.len()];
            for i in (0..shape.len().saturating_sub(1)).rev() {
                s[i] = s[i + 1] * shape[i + 1];
            }
            s
        };
        Operand {
            role,
            access,
            addr: Addr {
                buffer: b,
                offset: 0,
            },
            dtype: DType::I8,
            shape,
            strides,
        }
    };
    Job::Kernel(Box::new(Kernel {
        engine: Engine::Ne16,
        kernel: KernelKind::Ne16Conv1x1,
        ne16_slot: Some(slot),
        node: NodeId::new(0),
        layer,
        precision: ExecPrecision::Int8 { weight_bits: 8 },
        geometry: TileGeometry {
            index: slot,
            count: 2,
            out_origin: vec![0, 0, 0, 0],
            out_shape: vec![1, 3, 3, 32],
            in_origin: vec![0, 0, 0, 0],
            in_shape: vec![1, 3, 3, 16],
            pad: [0; 4],
            out_channels: (0, 32),
        },
        operands: vec![
            op(
                OperandRole::Input(0),
                Access::Read,
                input,
                vec![1, 3, 3, 16],
            ),
            op(OperandRole::Weights, Access::Read, w, vec![32, 16]),
            op(OperandRole::Params, Access::Read, par, vec![32, 12]),
            op(
                OperandRole::Output(0),
                Access::Write,
                out,
                vec![1, 3, 3, 32],
            ),
        ],
        macs: 9 * 16 * 32,
        bytes_touched: 0,
        cycles: 0,
    }))
}

fn ne16_program(two_slots: bool) -> Program {
    let mut b = P::new();
    let input = b.buf("x", Level::L1, 0, 144, BufferKind::Io);
    let w = b.buf("w", Level::L1, 256, 512, BufferKind::Weights);
    let par = b.buf("par", Level::L1, 1024, 384, BufferKind::Weights);
    let o0 = b.buf("y0", Level::L1, 2048, 288, BufferKind::Tile);
    let o1 = b.buf("y1", Level::L1, 4096, 288, BufferKind::Tile);
    let l = b.layer("/n/conv", Engine::Ne16);
    if two_slots {
        b.p.jobs.push(ne16_kernel(l, 0, input, w, par, o0));
        b.p.jobs.push(ne16_kernel(l, 1, input, w, par, o1));
        b.p.jobs.push(Job::Ne16Wait { slot: 0 });
        b.p.jobs.push(Job::Ne16Wait { slot: 1 });
    } else {
        b.p.jobs.push(ne16_kernel(l, 0, input, w, par, o0));
        b.p.jobs.push(Job::Ne16Wait { slot: 0 });
        b.p.jobs.push(ne16_kernel(l, 0, input, w, par, o1));
        b.p.jobs.push(Job::Ne16Wait { slot: 0 });
    }
    b.close_layer(l);
    b.finish()
}

#[test]
fn ne16_second_slot_hides_programming() {
    let t = gap9();
    let busy = t
        .ne16_conv_cycles(Ne16Mode::Conv1x1, 3, 3, 16, 32, 8, 1, true, true)
        .unwrap();
    let prog = u64::from(t.ne16.as_ref().unwrap().job_program_cycles);
    assert!(
        busy > prog,
        "the test needs jobs longer than their programming"
    );
    let r2 = simulate(&ne16_program(true), &t, &SimOptions::default()).unwrap();
    assert_eq!(r2.total_cycles, prog + 2 * busy);
    let r1 = simulate(&ne16_program(false), &t, &SimOptions::default()).unwrap();
    assert_eq!(r1.total_cycles, 2 * (prog + busy));
    let ne = r2.engines.iter().find(|e| e.engine == "ne16").unwrap();
    assert_eq!(ne.busy_cycles, 2 * busy);
    let ctl = r2
        .engines
        .iter()
        .find(|e| e.engine == "controller")
        .unwrap();
    assert_eq!(ctl.busy_cycles, 2 * prog);
}

#[test]
fn barriers_cost_their_cycles() {
    let t = gap9();
    let mut b = P::new();
    b.buf("x", Level::L1, 0, 4, BufferKind::Io);
    for _ in 0..3 {
        b.p.jobs.push(Job::Barrier);
    }
    let r = simulate(&b.finish(), &t, &SimOptions::default()).unwrap();
    assert_eq!(r.total_cycles, 3 * u64::from(t.cluster.barrier_cycles));
    assert_eq!(r.total_cycles, 60);
}

#[test]
fn energy_integrates_busy_time_per_engine() {
    let t = gap9();
    let r = simulate(&serial_program(1024), &t, &SimOptions::default()).unwrap();
    let hz = 370e6;
    let want = t.power.idle_mw * 1254.0 / hz + t.power.cluster_active_mw * 938.0 / hz;
    assert!(
        (r.energy_mj - want).abs() < 1e-12,
        "{} vs {want}",
        r.energy_mj
    );
    // L3 -> L2: 740 setup + 3700 bytes at 370 MB/s (= 1 B/cycle at 370 MHz).
    let mut b = P::new();
    let src = b.buf("ext", Level::L3, 0, 3700, BufferKind::Io);
    let dst = b.buf("stage", Level::L2, 0, 3700, BufferKind::Tile);
    b.dma(DmaEngine::L3Dma, 0, src, dst, 3700, Direction::In);
    b.wait(DmaEngine::L3Dma, 0);
    let r = simulate(&b.finish(), &t, &SimOptions::default()).unwrap();
    assert_eq!(r.total_cycles, 740 + 3700);
    let want = (t.power.idle_mw + t.power.l3_active_mw) * 4440.0 / hz;
    assert!((r.energy_mj - want).abs() < 1e-12);
    assert!((r.avg_power_mw - (15.0 + 55.0)).abs() < 1e-9);
}

#[test]
fn peak_bytes_follow_live_ranges() {
    let t = gap9();
    let mut b = P::new();
    let a = b.buf("a", Level::L1, 0, 100, BufferKind::Scratch);
    let c = b.buf("c", Level::L1, 0, 200, BufferKind::Scratch);
    let d = b.buf("d", Level::L1, 512, 50, BufferKind::Scratch);
    b.buf("home", Level::L2, 0, 4000, BufferKind::Io);
    for _ in 0..4 {
        b.p.jobs.push(Job::Barrier);
    }
    let mut p = b.finish();
    p.buffers[a].live = (JobId::from_u32(0), JobId::from_u32(0));
    p.buffers[c].live = (JobId::from_u32(1), JobId::from_u32(2));
    p.buffers[d].live = (JobId::from_u32(2), JobId::from_u32(3));
    let r = simulate(&p, &t, &SimOptions::default()).unwrap();
    assert_eq!(r.peak_bytes.l1, 250);
    assert_eq!(r.peak_bytes.l2, 4000);
    assert_eq!(r.peak_bytes.l3, 0);
    let l1 = &r.peaks[0];
    assert_eq!(
        (l1.job, l1.cycle),
        (2, 40),
        "after two barriers of 20 cycles"
    );
    assert_eq!(
        l1.live.iter().map(|b| b.name.as_str()).collect::<Vec<_>>(),
        ["c", "d"]
    );
}

#[test]
fn budgets_report_limit_achieved_shortfall_and_offenders() {
    let t = gap9();
    let r = simulate(&serial_program(1024), &t, &SimOptions::default()).unwrap();
    assert!(check_budgets(
        &r,
        &Budgets {
            max_latency_ms: Some(1.0),
            max_l1: Some(1 << 20),
            ..Budgets::default()
        }
    )
    .is_empty());
    let misses = check_budgets(
        &r,
        &Budgets {
            max_latency_ms: Some(0.001),
            max_l1: Some(1000),
            max_l2: None,
            max_l3: Some(0),
        },
    );
    assert_eq!(
        misses.len(),
        2,
        "L3 holds nothing, so only latency and L1 miss"
    );
    assert_eq!(misses[0].budget, "latency_ms");
    assert!((misses[0].shortfall - (r.latency_ms - 0.001)).abs() < 1e-15);
    assert_eq!(misses[0].offenders[0].layer, "/blk/add");
    assert!((misses[0].offenders[0].share - 1.0).abs() < 1e-12);
    assert_eq!(misses[1].budget, "L1");
    assert_eq!((misses[1].achieved, misses[1].shortfall), (2048.0, 1048.0));
    assert_eq!(misses[1].offenders[0].value, 2048.0);
}

#[test]
fn trace_is_valid_json_and_deterministic() {
    let t = gap9();
    let p = double_buffered(3, 1024, 1024);
    let a = simulate(&p, &t, &SimOptions::default()).unwrap();
    let b = simulate(&p.clone(), &t, &SimOptions::default()).unwrap();
    assert_eq!(a.to_json(), b.to_json());
    assert_eq!(chrome_trace(&a), chrome_trace(&b));
    let v: serde_json::Value = serde_json::from_str(&chrome_trace(&a)).unwrap();
    let ev = v["traceEvents"].as_array().unwrap();
    let xs: Vec<&serde_json::Value> = ev.iter().filter(|e| e["ph"] == "X").collect();
    assert_eq!(
        xs.iter().filter(|e| e["tid"] == 1).count(),
        3,
        "three kernels on the workers"
    );
    assert_eq!(
        xs.iter().filter(|e| e["tid"] == 3).count(),
        3,
        "three loads on the cluster DMA"
    );
    let first = xs[0];
    assert!(
        (first["dur"].as_f64().unwrap() - 158.0 / 370.0).abs() < 1e-9,
        "µs at 370 MHz"
    );
    let report: serde_json::Value = serde_json::from_str(&a.to_json()).unwrap();
    for k in [
        "target",
        "frequency_hz",
        "total_cycles",
        "latency_ms",
        "energy_mj",
        "peak_bytes",
        "layers",
    ] {
        assert!(report.get(k).is_some(), "report.json lacks {k}");
    }
    for k in ["L1", "L2", "L3"] {
        assert!(report["peak_bytes"].get(k).is_some());
    }
    for k in ["name", "op", "engine", "cycles", "macs", "l3_bytes"] {
        assert!(report["layers"][0].get(k).is_some(), "layer lacks {k}");
    }
    let md = render_markdown(&a);
    assert!(md.contains("## Top 10 layers by cycles") && md.contains("`/db/add`"));
}

#[test]
fn planted_overlap_is_an_error_naming_buffers_and_layer() {
    let t = gap9();
    let mut p = serial_program(1024);
    // tout moved onto tin while both are live.
    p.buffers[BufferId::from_u32(3)].offset = 512;
    match simulate(&p, &t, &SimOptions::default()) {
        Err(SimError::Invalid { first, .. }) => match *first {
            ProgramError::Overlap { a, b, .. } => assert_eq!((a.index(), b.index()), (2, 3)),
            other => panic!("{other:?}"),
        },
        other => panic!("{other:?}"),
    }
}

#[test]
fn reading_a_tile_nothing_wrote_is_caught() {
    let t = gap9();
    let mut p = serial_program(1024);
    // Load only the first half of the tile the kernel reads.
    if let Job::Dma(d) = &mut p.jobs[JobId::from_u32(0)] {
        d.bytes = 512;
        d.src_stride = 512;
        d.dst_stride = 512;
    }
    let e = simulate(&p, &t, &SimOptions::default()).unwrap_err();
    match &e {
        SimError::ReadUninitialized {
            job,
            name,
            start,
            layer,
            ..
        } => {
            assert_eq!(
                (job.index(), name.as_str(), *start, layer.as_str()),
                (2, "tin", 512, "/blk/add")
            );
        }
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("'tin'") && e.to_string().contains("/blk/add"));
}

#[test]
fn lenient_mode_records_violations_and_still_times() {
    let t = gap9();
    let mut p = serial_program(1024);
    if let Job::Dma(d) = &mut p.jobs[JobId::from_u32(0)] {
        d.bytes = 512;
        d.src_stride = 512;
        d.dst_stride = 512;
    }
    let o = SimOptions {
        strict: false,
        ..SimOptions::default()
    };
    let r = simulate(&p, &t, &o).unwrap();
    assert_eq!(r.violations.len(), 1);
    assert!(r.violations[0].contains("'tin'"));
    assert_eq!(r.total_cycles, dma_l2l1(&t, 512) + 938 + 158);
    assert!(render_markdown(&r).contains("## Violations (1)"));
}

#[test]
fn wrong_target_is_refused() {
    let p = serial_program(64);
    let g8 = Target::builtin("gap8").unwrap();
    assert!(matches!(
        simulate(&p, &g8, &SimOptions::default()),
        Err(SimError::TargetMismatch { .. })
    ));
}

#[test]
fn blocks_by_glob_prefix_and_default() {
    let mut o = SimOptions::default();
    o.blocks.push(("enc".into(), "/fnet/*".into()));
    o.blocks.push(("ctx".into(), "/inet".into()));
    assert_eq!(super::engine::default_block("/scorer/conv/Conv"), "/scorer");
    assert_eq!(super::engine::default_block("Conv_3"), "(top)");
    assert!(glob_match("/fnet/*", "/fnet/conv1/Conv"));
    assert!(!glob_match("/fnet/*", "/inet/conv1/Conv"));
    assert!(glob_match("*Conv?", "/a/Conv1"));
}
