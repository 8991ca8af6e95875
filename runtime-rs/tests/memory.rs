//! The memory machine: DMA semantics and bounds, typed access, operand
//! borrows, and a small L2 → L1 → kernel → L2 pipeline like an emitted
//! schedule runs it.

use gapc_rt::le;
use gapc_rt::prelude::*; // what a generated schedule imports

#[test]
fn two_d_transfer_copies_rows_with_both_strides() {
    let (mut l1, mut l2, mut l3) = ([0u8; 64], [0u8; 256], [0u8; 16]);
    for (i, b) in l2.iter_mut().enumerate() {
        *b = i as u8;
    }
    let mut m = Memory::new(&mut l1, &mut l2, &mut l3);
    // 3 rows of 4 bytes from L2 @0x10 stride 32 into L1 @2 stride 8.
    let d = Dma {
        src: Level::L2,
        src_offset: 0x10,
        dst: Level::L1,
        dst_offset: 2,
        bytes: 12,
        rows: 3,
        src_stride: 32,
        dst_stride: 8,
    };
    m.dma(&d).unwrap();
    let l1 = m.level(Level::L1);
    assert_eq!(&l1[2..6], &[0x10, 0x11, 0x12, 0x13]);
    assert_eq!(&l1[10..14], &[0x30, 0x31, 0x32, 0x33]);
    assert_eq!(&l1[18..22], &[0x50, 0x51, 0x52, 0x53]);
    assert_eq!(l1.iter().filter(|&&b| b != 0).count(), 12);
    // Back out, 1-D, to L3.
    m.dma(&Dma::linear(Level::L1, 8, Level::L3, 0, 16)).unwrap();
    assert_eq!(&m.level(Level::L3)[2..6], &[0x30, 0x31, 0x32, 0x33]);
    // Same level moves like memmove.
    m.dma(&Dma::linear(Level::L2, 0, Level::L2, 1, 8)).unwrap();
    assert_eq!(&m.level(Level::L2)[..9], &[0, 0, 1, 2, 3, 4, 5, 6, 7]);
}

#[test]
fn transfers_out_of_bounds_or_malformed_fail_before_copying() {
    let (mut l1, mut l2, mut l3) = ([0u8; 64], [7u8; 256], [0u8; 16]);
    let mut m = Memory::new(&mut l1, &mut l2, &mut l3);
    let ok = Dma {
        src: Level::L2,
        src_offset: 0,
        dst: Level::L1,
        dst_offset: 0,
        bytes: 32,
        rows: 4,
        src_stride: 64,
        dst_stride: 16,
    };
    // The last row of the destination would end at 3·16 + 8 + 17 = 73 > 64.
    let e = m
        .dma(&Dma {
            dst_offset: 17,
            ..ok
        })
        .unwrap_err();
    assert!(
        matches!(
            e,
            Error::OutOfBounds {
                level: Some(Level::L1),
                offset: 65,
                bytes: 8,
                size: 64
            }
        ),
        "{e}"
    );
    assert!(m.level(Level::L1).iter().all(|&b| b == 0), "nothing copied");
    assert!(matches!(
        m.dma(&Dma {
            src_stride: 83,
            ..ok
        }),
        Err(Error::OutOfBounds {
            level: Some(Level::L2),
            ..
        })
    ));
    assert!(matches!(
        m.dma(&Dma { bytes: 33, ..ok }),
        Err(Error::BadTransfer { .. })
    ));
    assert!(matches!(
        m.dma(&Dma {
            dst_stride: 7,
            ..ok
        }),
        Err(Error::BadTransfer { .. })
    ));
    assert!(matches!(
        m.dma(&Dma { rows: 0, ..ok }),
        Err(Error::BadTransfer { .. })
    ));
    assert!(m
        .dma(&Dma {
            rows: 0,
            bytes: 0,
            ..ok
        })
        .is_ok());
    assert!(matches!(
        m.dma(&Dma {
            src_offset: u64::MAX - 3,
            ..ok
        }),
        Err(Error::OutOfBounds { .. })
    ));
    assert!(matches!(
        m.dma(&Dma {
            src_stride: u64::MAX,
            ..ok
        }),
        Err(Error::OutOfBounds { .. })
    ));
    m.dma(&ok).unwrap();
    assert_eq!(m.level(Level::L1).iter().filter(|&&b| b == 7).count(), 32);
    assert_eq!(
        e.to_string(),
        "L1: 8 bytes at 0x41 leave the 64 bytes available"
    );
}

#[test]
fn typed_access_is_little_endian_and_checked() {
    let (mut l1, mut l2, mut l3) = ([0u8; 16], [0u8; 16], [0u8; 16]);
    let mut m = Memory::new(&mut l1, &mut l2, &mut l3);
    m.set::<i32>(Level::L2, 4, 1, -2).unwrap();
    assert_eq!(&m.level(Level::L2)[8..12], &[0xFE, 0xFF, 0xFF, 0xFF]);
    assert_eq!(m.get::<i32>(Level::L2, 4, 1).unwrap(), -2);
    assert_eq!(m.get::<u16>(Level::L2, 8, 0).unwrap(), 0xFFFE);
    m.write(Level::L1, 2, &[F16(0x3C00), F16(0xBC00)]).unwrap();
    let mut back = [F16(0); 2];
    m.read(Level::L1, 2, &mut back).unwrap();
    assert_eq!(back, [F16(0x3C00), F16(0xBC00)]);
    m.write(Level::L3, 0, &[1.5f32, f32::from_bits(0x7FA0_0001)])
        .unwrap();
    assert_eq!(
        m.get::<f32>(Level::L3, 0, 1).unwrap().to_bits(),
        0x7FA0_0001,
        "NaN payloads kept"
    );
    assert!(matches!(
        m.get::<u32>(Level::L1, 13, 0),
        Err(Error::OutOfBounds {
            level: Some(Level::L1),
            ..
        })
    ));
    assert!(m.set::<u8>(Level::L1, 0, 16, 1).is_err());
    assert!(m.write(Level::L1, 10, &[0u32; 2]).is_err());
    assert!(m.region(Level::L3, 16, 0).is_ok());
    assert!(m.region(Level::L3, 17, 0).is_err());
    assert!(le::get::<i16>(&[1], 0).is_err());
    assert_eq!(le::count::<u32>(&[0; 9]), 2);
}

#[test]
fn split_io_lends_disjoint_operands_and_refuses_overlap() {
    let mut arena: Vec<u8> = (0..32).collect();
    {
        let ([a, b], out) = split_io(&mut arena, [(0, 4), (24, 8)], (8, 8)).unwrap();
        assert_eq!(a, &[0, 1, 2, 3]);
        assert_eq!(b, &[24, 25, 26, 27, 28, 29, 30, 31]);
        out.fill(0xFF);
    }
    assert_eq!(&arena[8..16], &[0xFF; 8]);
    assert_eq!(arena[16], 16);
    assert_eq!(
        split_io(&mut arena, [(0, 4), (12, 8)], (8, 8)).unwrap_err(),
        Error::Overlap { input: 1 }
    );
    assert_eq!(
        split_io(&mut arena, [(0, 9)], (8, 8)).unwrap_err(),
        Error::Overlap { input: 0 }
    );
    // Touching is not overlapping; empty regions overlap nothing.
    assert!(split_io(&mut arena, [(4, 4), (16, 4), (10, 0)], (8, 8)).is_ok());
    let ([a], out) = split_io(&mut arena, [(4, 8)], (6, 0)).unwrap();
    assert_eq!((a.len(), out.len()), (8, 0));
    assert!(matches!(
        split_io(&mut arena, [(30, 4)], (0, 1)),
        Err(Error::OutOfBounds { .. })
    ));
    assert!(matches!(
        split_io(&mut arena, [(0, 1)], (31, 2)),
        Err(Error::OutOfBounds { .. })
    ));
}

/// A schedule's tile: DMA the input L2 → L1, max-pool it on 8 cores from L1
/// into L1, DMA the result back to L2.
#[test]
fn tile_pipeline_through_the_machine() {
    let (mut l1, mut l2, mut l3) = ([0u8; 64], [0u8; 64], [0u8; 0]);
    for (i, b) in l2[..16].iter_mut().enumerate() {
        *b = i as u8 + 1;
    }
    let mut m = Memory::new(&mut l1, &mut l2, &mut l3);
    m.dma(&Dma::linear(Level::L2, 0, Level::L1, 0, 16)).unwrap();
    let ([x], y) = split_io(m.l1, [(0, 16)], (16, 4)).unwrap();
    let a = PoolI8 {
        input: x,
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
    for s in team(8) {
        pool_i8(&a, y, s).unwrap();
    }
    m.dma(&Dma::linear(Level::L1, 16, Level::L2, 16, 4))
        .unwrap();
    assert_eq!(&m.level(Level::L2)[16..20], &[6, 8, 14, 16]);
}
