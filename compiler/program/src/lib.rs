//! The Program: what the planner produces and the simulator and the C/Rust
//! emitters consume. It depends only on gapc-ir and gapc-target.
//!
//! A [`Program`] is
//! - a table of [`Buffer`]s, each with a level (L1/L2/L3), a byte offset, a
//!   size, an alignment, a kind and a live range in jobs;
//! - an ordered list of [`Job`]s, issued one after another by the cluster
//!   controller;
//! - a table of [`Layer`]s (one per graph node or inserted conversion) that
//!   names the jobs implementing it, its engine, precision, MACs, the minimum
//!   L1/L2 it needs and why it was placed where it is;
//! - the graph inputs/outputs and the per-level memory summary.
//!
//! **Execution semantics** (what the simulator models and the emitter emits):
//! - `Dma` starts an asynchronous transfer on `engine` under `transfer`; the
//!   id is busy until a `DmaWait` on it. Reusing a busy id is invalid.
//! - `DmaWait` blocks the controller until the last transfer on that id is done.
//! - `Kernel` on the cluster forks `cores` workers, runs, joins: the
//!   controller continues only when it is done. `Kernel` on NE16 programs the
//!   job into `ne16_slot` and continues at once; the slot (and the job's
//!   outputs) become available at `Ne16Wait { slot }`.
//! - `Barrier` is a team barrier (emitted for kernels split over several jobs).
//!
//! **Invariants** ([`validate_program`] checks them): every buffer lies within
//! its level's usable bytes and is aligned; no two buffers of a level overlap
//! in address while both are live; every DMA and kernel access lies inside its
//! buffer and within the buffer's live range; DMA rows divide the bytes and
//! rows fit their strides; a transfer's destination is not read (and its
//! source not overwritten) before it is waited; NE16 outputs are not read
//! before `Ne16Wait`; transfer ids are below the engine's limit; nothing is
//! outstanding at the end.

mod glob;
pub mod kernel_cost;
mod precision;
mod text;
mod types;
mod validate;

pub use glob::glob_match;
pub use precision::{ExecPrecision, Precisions};
pub use text::{job_line, print_program};
pub use types::*;
pub use validate::{validate_program, ProgramError};

#[cfg(test)]
mod tests {
    use super::*;
    use cranelift_entity::{EntityRef, PrimaryMap};
    use gapc_ir::{DType, NodeId};
    use gapc_target::Target;

    fn buf(name: &str, level: Level, offset: u64, bytes: u64, live: (u32, u32)) -> Buffer {
        Buffer {
            name: name.into(),
            level,
            offset,
            bytes,
            kind: BufferKind::Tile,
            align: 4,
            live: (JobId::from_u32(live.0), JobId::from_u32(live.1)),
            value: None,
            dtype: DType::I8,
            packed_for: None,
        }
    }

    /// L2 source -> L1 tile -> kernel -> L1 out -> L2 destination.
    fn small_program() -> Program {
        let mut buffers = PrimaryMap::new();
        let src = buffers.push(buf("src", Level::L2, 0, 256, (0, 6)));
        let dst = buffers.push(buf("dst", Level::L2, 256, 256, (0, 6)));
        let tin = buffers.push(buf("tin", Level::L1, 0, 256, (0, 3)));
        let tout = buffers.push(buf("tout", Level::L1, 256, 256, (2, 5)));
        let mut jobs = PrimaryMap::new();
        let dma = |t, s, d, dir| {
            Job::Dma(Dma {
                transfer: TransferId(t),
                engine: DmaEngine::ClusterDma,
                src: Addr {
                    buffer: s,
                    offset: 0,
                },
                dst: Addr {
                    buffer: d,
                    offset: 0,
                },
                bytes: 256,
                rows: 4,
                src_stride: 64,
                dst_stride: 64,
                direction: dir,
            })
        };
        let operand = |role, access, b| Operand {
            role,
            access,
            addr: Addr {
                buffer: b,
                offset: 0,
            },
            dtype: DType::I8,
            shape: vec![4, 64],
            strides: vec![64, 1],
        };
        jobs.push(dma(0, src, tin, Direction::In));
        jobs.push(Job::DmaWait {
            engine: DmaEngine::ClusterDma,
            transfer: TransferId(0),
        });
        jobs.push(Job::Kernel(Box::new(Kernel {
            engine: Engine::Cluster { cores: 8 },
            kernel: KernelKind::ClusterElementwiseInt8,
            ne16_slot: None,
            node: NodeId::new(0),
            layer: LayerId::new(0),
            precision: ExecPrecision::Int8 { weight_bits: 8 },
            geometry: TileGeometry::default(),
            operands: vec![
                operand(OperandRole::Input(0), Access::Read, tin),
                operand(OperandRole::Output(0), Access::Write, tout),
            ],
            macs: 0,
            bytes_touched: 512,
            cycles: 100,
        })));
        jobs.push(Job::Barrier);
        jobs.push(dma(1, tout, dst, Direction::Out));
        jobs.push(Job::DmaWait {
            engine: DmaEngine::ClusterDma,
            transfer: TransferId(1),
        });
        jobs.push(Job::Barrier);
        Program {
            name: "t".into(),
            target: "gap9".into(),
            buffers,
            jobs,
            layers: PrimaryMap::new(),
            inputs: vec![],
            outputs: vec![],
            memory: vec![],
            modeled_cycles: 100,
        }
    }

    fn gap9() -> Target {
        Target::builtin("gap9").unwrap()
    }

    #[test]
    fn valid_program_passes_and_prints_deterministically() {
        let p = small_program();
        validate_program(&p, &gap9()).unwrap();
        let a = print_program(&p);
        assert_eq!(a, print_program(&p.clone()));
        assert!(a.contains("j0 dma cldma t0 in b0:L2@0x0 -> b2:L1@0x0 bytes=0x100 rows=4"));
        assert!(a.contains("kernel ClusterElementwiseInt8 cluster(8)"));
    }

    #[test]
    fn planted_overlap_is_caught() {
        let mut p = small_program();
        // tout moved onto tin while both are live (jobs 2..3).
        p.buffers[BufferId::new(3)].offset = 128;
        let errs = validate_program(&p, &gap9()).unwrap_err();
        assert!(
            errs.iter()
                .any(|e| matches!(e, ProgramError::Overlap { a, b, .. }
                if a.index() == 2 && b.index() == 3)),
            "{errs:?}"
        );
    }

    #[test]
    fn disjoint_lifetimes_may_share_addresses() {
        let mut p = small_program();
        // tin (live 0..3) and a buffer live 4..6 at the same address: fine.
        p.buffers.push(buf("later", Level::L1, 0, 256, (4, 6)));
        validate_program(&p, &gap9()).unwrap();
    }

    #[test]
    fn missing_wait_and_bad_ids_are_caught() {
        let mut p = small_program();
        p.jobs[JobId::new(1)] = Job::Barrier; // drop the wait before the kernel
        let errs = validate_program(&p, &gap9()).unwrap_err();
        assert!(errs
            .iter()
            .any(|e| matches!(e, ProgramError::ReadBeforeWait { .. })));

        let mut p = small_program();
        if let Job::Dma(d) = &mut p.jobs[JobId::new(0)] {
            d.transfer = TransferId(16);
        }
        if let Job::DmaWait { transfer, .. } = &mut p.jobs[JobId::new(1)] {
            *transfer = TransferId(16);
        }
        let errs = validate_program(&p, &gap9()).unwrap_err();
        assert!(errs
            .iter()
            .any(|e| matches!(e, ProgramError::TransferIdOutOfRange { id: 16, .. })));
    }

    #[test]
    fn out_of_buffer_and_level_are_caught() {
        let mut p = small_program();
        if let Job::Dma(d) = &mut p.jobs[JobId::new(0)] {
            d.src_stride = 128; // 3*128+64 > 256
        }
        let errs = validate_program(&p, &gap9()).unwrap_err();
        assert!(errs
            .iter()
            .any(|e| matches!(e, ProgramError::OutOfBuffer { .. })));

        let mut p = small_program();
        p.buffers[BufferId::new(3)].offset = gap9().l1_usable_bytes();
        let errs = validate_program(&p, &gap9()).unwrap_err();
        assert!(errs
            .iter()
            .any(|e| matches!(e, ProgramError::OutOfLevel { .. })));
    }

    #[test]
    fn default_policy_assigns_int8_and_fp16() {
        use gapc_ir::{Graph, Op, Shape, TensorType, UnaryOp};
        let mut g = Graph::new("g");
        let ty = TensorType::new(DType::F32, Shape::known(&[4, 8]));
        let x = g.add_input("x", ty.clone());
        let w = g.add_const(
            "w",
            gapc_ir::Tensor::from_f32(vec![8, 8], vec![0.0; 64]).unwrap(),
        );
        let a = g.add_value("a", ty.clone());
        let b = g.add_value("b", ty.clone());
        let c = g.add_value("c", ty.clone());
        let fc = g.add_node(
            "fc",
            Op::FullyConnected {
                activation: gapc_ir::Activation::None,
            },
            vec![Some(x), Some(w), None],
            vec![a],
        );
        let sg = g.add_node("sg", Op::Unary(UnaryOp::Sigmoid), vec![Some(a)], vec![b]);
        let rl = g.add_node("rl", Op::Unary(UnaryOp::Relu), vec![Some(b)], vec![c]);
        let p = Precisions::default_policy(&g);
        assert_eq!(p.exec(fc), ExecPrecision::Int8 { weight_bits: 8 });
        assert_eq!(p.exec(sg), ExecPrecision::Fp16);
        assert_eq!(
            p.exec(rl),
            ExecPrecision::Fp16,
            "relu after fp16 stays fp16"
        );
        assert_eq!(p.storage(&g, x), DType::I8);
        assert_eq!(p.storage(&g, b), DType::F16);
        let p8 = Precisions::default_policy_for(&g, &Target::builtin("gap8").unwrap());
        assert_eq!(p8.exec(sg), ExecPrecision::Int8 { weight_bits: 8 });
    }
}
