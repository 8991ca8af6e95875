# Cross build for rv32imafc with picolibc's semihosting crt0, run under
# qemu-system-riscv32's `virt` machine. Included by runtime-c/Makefile
# (riscv-test) and by the emitted Makefile.riscv, so both build with the same
# flags. Debian packages: gcc-riscv64-unknown-elf picolibc-riscv64-unknown-elf
# qemu-system-misc. See DEVELOPERS.md "Cross-building for RISC-V".

GAPC_RISCV_DIR := $(patsubst %/,%,$(dir $(lastword $(MAKEFILE_LIST))))

RV_CC ?= riscv64-unknown-elf-gcc

# GAP9's cores are rv32imfc (plus Xpulp); rv32imafc/ilp32f is the closest
# multilib Debian ships: hardware single-precision float, so the f32 numerics
# are checked on a real RV32 FPU. -ffp-contract=off is essential here: under
# -std=gnu11 gcc fuses a*b+c into fmadd.s and 9 of the 43 bit-exactness sweeps
# fail (the callers' -std=c11 also implies it; both keep it explicit).
RV_ARCH := -march=rv32imafc -mabi=ilp32f
RV_LIBC := --specs=picolibc.specs --oslib=semihost --crt0=semihost

# Memory layout for picolibc.ld inside the 128 MiB of RAM that qemu's virt
# machine has at 0x80000000 (-bios none starts at the ELF entry there):
# "flash" (text, rodata, data load image) = first 32 MiB, "ram" (data, bss,
# heap, stack) = the other 96 MiB, stack 1 MiB at its top (picolibc's default
# is 2 KiB). The host PMSIS's static L1/L2/L3 arrays need about 10 MiB of bss.
RV_FLASH      ?= 0x80000000
RV_FLASH_SIZE ?= 0x02000000
RV_RAM        ?= 0x82000000
RV_RAM_SIZE   ?= 0x06000000
RV_STACK_SIZE ?= 0x00100000
RV_LAYOUT := -Wl,--defsym=__flash=$(RV_FLASH) -Wl,--defsym=__flash_size=$(RV_FLASH_SIZE) \
             -Wl,--defsym=__ram=$(RV_RAM) -Wl,--defsym=__ram_size=$(RV_RAM_SIZE) \
             -Wl,--defsym=__stack_size=$(RV_STACK_SIZE)

# semihost_argv.c gives main a host-like argv (see that file); it is linked
# into every program together with --wrap=main.
RV_GLUE    := $(GAPC_RISCV_DIR)/semihost_argv.c
RV_CFLAGS  := $(RV_ARCH) $(RV_LIBC) -ffp-contract=off -fno-fast-math
RV_LDFLAGS := $(RV_LAYOUT) -Wl,--wrap=main

# `$(RV_RUN) prog.elf ARGS...` runs it under qemu and exits with its status.
RV_RUN := sh $(GAPC_RISCV_DIR)/qemu-run
