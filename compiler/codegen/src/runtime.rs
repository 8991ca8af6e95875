//! runtime-c, embedded: every emitted `OUT/c/` carries the runtime sources
//! it was generated against (`runtime/include`, `runtime/src`), so the
//! directory builds on its own and a GAP SDK project can take it as it is.

/// (path under `OUT/c/`, contents), in a fixed order.
pub const FILES: &[(&str, &str)] = &[
    (
        "runtime/include/gapc_numerics.h",
        include_str!("../../../runtime-c/include/gapc_numerics.h"),
    ),
    (
        "runtime/include/gapc_kernels.h",
        include_str!("../../../runtime-c/include/gapc_kernels.h"),
    ),
    (
        "runtime/include/pmsis_host.h",
        include_str!("../../../runtime-c/include/pmsis_host.h"),
    ),
    (
        "runtime/src/numerics.c",
        include_str!("../../../runtime-c/src/numerics.c"),
    ),
    (
        "runtime/src/kernels_int8.c",
        include_str!("../../../runtime-c/src/kernels_int8.c"),
    ),
    (
        "runtime/src/kernels_f16.c",
        include_str!("../../../runtime-c/src/kernels_f16.c"),
    ),
    (
        "runtime/src/ne16_host.c",
        include_str!("../../../runtime-c/src/ne16_host.c"),
    ),
    (
        "runtime/src/ne16_hal.c",
        include_str!("../../../runtime-c/src/ne16_hal.c"),
    ),
    (
        "runtime/src/pmsis_host.c",
        include_str!("../../../runtime-c/src/pmsis_host.c"),
    ),
    (
        "runtime/riscv/rv32.mk",
        include_str!("../../../runtime-c/riscv/rv32.mk"),
    ),
    (
        "runtime/riscv/semihost_argv.c",
        include_str!("../../../runtime-c/riscv/semihost_argv.c"),
    ),
    (
        "runtime/riscv/qemu-run",
        include_str!("../../../runtime-c/riscv/qemu-run"),
    ),
];
