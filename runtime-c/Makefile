# gapc runtime-c: host build and unit tests.
#   make -C runtime-c test    plain -O2 build + tests, then ASan/UBSan build + tests
#   make -C runtime-c riscv-test  the same tests cross-built for rv32imafc, run under qemu,
#                                 plus a compile-only build of the GAP9 NE16 driver
# Needs only gcc (or any C11 compiler with -fsanitize) and make; riscv-test
# also needs the RISC-V packages named in riscv/rv32.mk.

CC      ?= gcc
CSTD    := -std=c11
WARN    := -Wall -Wextra -Werror
# The numerics contract: f32 evaluated in f32, no contraction, no fast-math.
FPFLAGS := -ffp-contract=off -fno-fast-math
CFLAGS_COMMON := $(CSTD) $(WARN) -O2 $(FPFLAGS) -DGAPC_HOST -Iinclude
SANFLAGS := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g

SRCS  := src/numerics.c src/pmsis_host.c src/kernels_int8.c src/kernels_f16.c src/ne16_host.c src/ne16_hal.c
TESTS := test_vectors test_pmsis test_kernels test_ne16
HDRS  := $(wildcard include/*.h) tests/gapc_test.h

BUILD := build

include riscv/rv32.mk

.PHONY: all test test-plain test-sanitize riscv-test clean
all: $(addprefix $(BUILD)/plain/,$(TESTS))

$(BUILD)/plain/test_vectors: tests/vectors/test_vectors.c $(SRCS) $(HDRS)
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_COMMON) -o $@ $< $(SRCS)
$(BUILD)/plain/%: tests/%.c $(SRCS) $(HDRS)
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_COMMON) -o $@ $< $(SRCS)
$(BUILD)/sanitize/test_vectors: tests/vectors/test_vectors.c $(SRCS) $(HDRS)
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_COMMON) $(SANFLAGS) -o $@ $< $(SRCS)
$(BUILD)/sanitize/%: tests/%.c $(SRCS) $(HDRS)
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_COMMON) $(SANFLAGS) -o $@ $< $(SRCS)
RV_DEPS := $(SRCS) $(HDRS) $(RV_GLUE) riscv/rv32.mk
$(BUILD)/riscv/test_vectors: tests/vectors/test_vectors.c $(RV_DEPS)
	@mkdir -p $(@D)
	$(RV_CC) $(CFLAGS_COMMON) $(RV_CFLAGS) -o $@ $< $(SRCS) $(RV_GLUE) $(RV_LDFLAGS)
$(BUILD)/riscv/%: tests/%.c $(RV_DEPS)
	@mkdir -p $(@D)
	$(RV_CC) $(CFLAGS_COMMON) $(RV_CFLAGS) -o $@ $< $(SRCS) $(RV_GLUE) $(RV_LDFLAGS)

# Runs every test binary of a variant (through $(RUN_<variant>) if set, e.g.
# qemu), keeps each one's output in $(BUILD)/<variant>/<test>.out and sums
# their "RESULT passed failed" lines.
RUN_riscv := $(RV_RUN)
define run_variant
	@set -e; p=0; f=0; \
	for t in $(TESTS); do \
	  args=""; [ $$t = test_vectors ] && args=tests/expected_hashes.txt; \
	  if $(RUN_$(1)) $(BUILD)/$(1)/$$t $$args > $(BUILD)/$(1)/$$t.out 2>&1; then rc=0; else rc=$$?; fi; \
	  grep -v '^RESULT' $(BUILD)/$(1)/$$t.out | grep -E '^(FAIL|  )' || true; \
	  r=$$(grep '^RESULT' $(BUILD)/$(1)/$$t.out | tail -1); \
	  if [ -z "$$r" ]; then echo "$(1)/$$t: crashed (exit $$rc)"; tail -20 $(BUILD)/$(1)/$$t.out; f=$$((f+1)); continue; fi; \
	  tp=$$(echo $$r | cut -d' ' -f2); tf=$$(echo $$r | cut -d' ' -f3); \
	  if [ $$rc -ne 0 ] && [ $$tf -eq 0 ]; then tf=1; fi; \
	  echo "$(1)/$$t: $$tp passed, $$tf failed"; p=$$((p+tp)); f=$$((f+tf)); \
	done; \
	echo "$$p $$f" > $(BUILD)/$(1)/summary
endef

test-plain: $(addprefix $(BUILD)/plain/,$(TESTS))
	$(call run_variant,plain)

test-sanitize: $(addprefix $(BUILD)/sanitize/,$(TESTS))
	$(call run_variant,sanitize)

test: test-plain test-sanitize
	@set -- $$(cat $(BUILD)/plain/summary) $$(cat $(BUILD)/sanitize/summary); \
	p=$$(($$1+$$3)); f=$$(($$2+$$4)); \
	echo "$$p passed, $$f failed"; [ $$f -eq 0 ]

# The GAP9 side of the NE16 driver (MMIO, no GAPC_HOST, no SDK headers):
# compile-only for rv32imafc.
$(BUILD)/riscv/ne16_hal_gap9.o: src/ne16_hal.c $(HDRS) riscv/rv32.mk
	@mkdir -p $(@D)
	$(RV_CC) $(CSTD) $(WARN) -O2 $(FPFLAGS) -Iinclude $(RV_CFLAGS) -c -o $@ $<

# Same sources, same tests, same expected hashes as the host build: passing
# means the numerics are bit-identical on RV32 with its FPU.
riscv-test: $(BUILD)/riscv/ne16_hal_gap9.o $(addprefix $(BUILD)/riscv/,$(TESTS))
	$(call run_variant,riscv)
	@set -- $$(cat $(BUILD)/riscv/summary); \
	echo "$$1 passed, $$2 failed"; [ $$2 -eq 0 ]

clean:
	rm -rf $(BUILD)
