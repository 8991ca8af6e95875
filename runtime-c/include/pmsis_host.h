/*
 * Host implementation of the PMSIS subset that gapc's emitted code calls,
 * for running that code on a PC: deterministic, bounds-checked, and able to
 * log every executed job so a test can compare it with the Program.
 *
 * The declarations follow the documented signatures of gap_sdk's
 * rtos/pmsis/pmsis_api/include (cluster DMA, cluster RAM access, team,
 * allocators), with one deliberate difference: DMA addresses are uintptr_t
 * instead of uint32_t, because host pointers are 64 bits (on GAP9 both are
 * 32-bit, so `(uintptr_t)ptr` in emitted code is correct on both).
 *
 * Host semantics:
 * - pi_cl_team_fork runs entry(arg) for core ids 0..n-1 one after the other
 *   (deterministic); outside a fork pi_core_id() is 0 and
 *   pi_cl_team_nb_cores() is 1. A barrier inside a fork is a counted no-op,
 *   so kernels must not rely on barriers between phases (gapc's do not);
 *   a barrier outside a fork is a Program Barrier job and is logged.
 * - DMA (pi_cl_dma_cmd*) and RAM (pi_cl_ram_*) transfers are checked when
 *   issued (every row inside one registered region, L1 on the local side,
 *   at most GAPC_DMA_MAX_BYTES, at most GAPC_DMA_MAX_PENDING in flight) and
 *   copied when waited for, so a missing wait shows up as stale data.
 *   A violation calls the abort hook (tests) or prints a message naming the
 *   transfer and aborts.
 * - L1, L2 and L3 are static arrays sized by GAPC_L1_SIZE, GAPC_L2_SIZE,
 *   GAPC_L3_SIZE (compile-time macros; defaults 128 kB, 1.5 MB, 8 MB) with
 *   bump allocators; L3 addresses are byte offsets into the L3 array.
 */
#ifndef PMSIS_HOST_H
#define PMSIS_HOST_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#ifndef GAPC_L1_SIZE
#define GAPC_L1_SIZE (128u * 1024u)
#endif
#ifndef GAPC_L2_SIZE
#define GAPC_L2_SIZE (1536u * 1024u)
#endif
#ifndef GAPC_L3_SIZE
#define GAPC_L3_SIZE (8u * 1024u * 1024u)
#endif
/* Worker cores of the GAP9 cluster (the controller is not a worker). */
#ifndef GAPC_NB_CORES
#define GAPC_NB_CORES 8
#endif
#define GAPC_DMA_MAX_BYTES (128u * 1024u)
#define GAPC_DMA_MAX_PENDING 16

/* ------------------------------------------------------- PMSIS subset ---- */

struct pi_device {
    void *config;
    void *data;
};

typedef enum {
    PI_CL_DMA_DIR_LOC2EXT = 0, /* cluster L1 -> external (L2) */
    PI_CL_DMA_DIR_EXT2LOC = 1  /* external (L2) -> cluster L1 */
} pi_cl_dma_dir_e;

typedef struct pi_cl_dma_cmd_s {
    uintptr_t ext;
    uintptr_t loc;
    uint32_t size;
    uint32_t stride; /* 2D: bytes between line starts on the external side */
    uint32_t length; /* 2D: bytes per line; 1D: size */
    pi_cl_dma_dir_e dir;
    uint32_t id;     /* host: sequence number of the transfer, from 1 */
    uint8_t is_2d;
    uint8_t pending;
} pi_cl_dma_cmd_t;
typedef pi_cl_dma_cmd_t pi_cl_dma_copy_t;

void pi_cl_dma_cmd(uintptr_t ext, uintptr_t loc, uint32_t size, pi_cl_dma_dir_e dir,
                   pi_cl_dma_cmd_t *cmd);
void pi_cl_dma_cmd_2d(uintptr_t ext, uintptr_t loc, uint32_t size, uint32_t stride, uint32_t length,
                      pi_cl_dma_dir_e dir, pi_cl_dma_cmd_t *cmd);
void pi_cl_dma_wait(void *copy);
void pi_cl_dma_cmd_wait(pi_cl_dma_cmd_t *cmd);

typedef struct pi_cl_ram_req_s {
    struct pi_device *device;
    uint32_t ram_addr;
    void *addr;
    uint32_t size;
    uint32_t stride; /* 2D: on the RAM side */
    uint32_t length;
    uint32_t id;
    uint8_t is_write;
    uint8_t is_2d;
    uint8_t pending;
} pi_cl_ram_req_t;

void pi_cl_ram_read(struct pi_device *device, uint32_t pi_ram_addr, void *addr, uint32_t size,
                    pi_cl_ram_req_t *req);
void pi_cl_ram_write(struct pi_device *device, uint32_t pi_ram_addr, void *addr, uint32_t size,
                     pi_cl_ram_req_t *req);
void pi_cl_ram_read_2d(struct pi_device *device, uint32_t pi_ram_addr, void *addr, uint32_t size,
                       uint32_t stride, uint32_t length, pi_cl_ram_req_t *req);
void pi_cl_ram_write_2d(struct pi_device *device, uint32_t pi_ram_addr, void *addr, uint32_t size,
                        uint32_t stride, uint32_t length, pi_cl_ram_req_t *req);
void pi_cl_ram_read_wait(pi_cl_ram_req_t *req);
void pi_cl_ram_write_wait(pi_cl_ram_req_t *req);
/* L3 allocation (host: bump allocator, 8-byte aligned). Returns 0 or -1. */
int32_t pi_ram_alloc(struct pi_device *device, uint32_t *addr, uint32_t size);

void *pi_l2_malloc(int size);
void pi_l2_free(void *chunk, int size);
void *pi_cl_l1_malloc(struct pi_device *device, uint32_t size);
void pi_cl_l1_free(struct pi_device *device, void *chunk, int size);

uint32_t pi_core_id(void);
uint32_t pi_cluster_id(void);
int pi_cl_team_nb_cores(void);
/* nb_cores 0 means all GAPC_NB_CORES workers. */
void pi_cl_team_fork(int nb_cores, void (*entry)(void *), void *arg);
void pi_cl_team_barrier(void);

/* --------------------------------------------------------- host only ---- */

typedef enum { GAPC_LEVEL_L1 = 1, GAPC_LEVEL_L2 = 2, GAPC_LEVEL_L3 = 3 } gapc_level_t;

/* Forget all allocations, pending transfers, counters and the captured log
 * (the memory contents stay). */
void gapc_host_reset(void);
/* Declare memory outside the static arrays (e.g. const weight tables that
 * emitted code keeps in L2) as a valid DMA region of `level` (L1 or L2). */
void gapc_host_register_region(const char *name, gapc_level_t level, const void *base, size_t size);
/* A 32-bit bus address for a host pointer, as an NE16 register holds it
 * (the host register model translates it back): L1 at 0x10000000, L2 at
 * 0x1C000000, registered region i at 0x40000000 + i * 0x04000000 (first
 * 60 MiB of it). 0 for a pointer outside all of them. */
uint32_t gapc_host_bus_addr(const void *p);
/* Host pointer to bus bytes [addr, addr+len), or NULL unless they lie
 * inside one region. */
uint8_t *gapc_host_bus_ptr(uint32_t addr, size_t len);
/* The window holding bus address `addr`: writes its bus bounds [*lo, *hi)
 * and returns the host pointer of *lo, or NULL if no window holds it. */
uint8_t *gapc_host_bus_window(uint32_t addr, uint32_t *lo, uint32_t *hi);
/* Host pointer to L3 bytes [addr, addr+size) (must be allocated), to load
 * or inspect L3 contents; aborts on out-of-range. */
uint8_t *gapc_host_l3(uint32_t addr, uint32_t size);
/* Called with the message instead of abort() when set (tests longjmp out). */
void gapc_host_set_abort_hook(void (*hook)(const char *msg));

typedef struct {
    uint32_t forks;
    uint32_t barriers_in_fork;
    uint32_t barriers;
    uint32_t dma_cmds;
    uint32_t dma_waits;
    uint32_t ram_cmds;
    uint32_t ram_waits;
    uint64_t dma_bytes;
    uint64_t ram_bytes;
    uint32_t pending; /* transfers issued and not yet waited for */
    size_t l1_used, l2_used, l3_used;
} gapc_host_stats_t;
gapc_host_stats_t gapc_host_stats(void);

/* Job log. Each call appends one line "<kind> <fields>\n" (fields printf
 * style) to the captured buffer when capture is on, and to the file named
 * by the environment variable GAPC_JOB_LOG ("-" = stdout) when it is set.
 * DMA and RAM transfers, their waits and barriers outside a fork are logged
 * by this library in the Program's text form:
 *   dma cldma in L2@0x40 -> L1@0x0 bytes=0x100 rows=4 sstride=0x80 dstride=0x40
 *   wait cldma #3
 *   dma l3dma in L3@0x0 -> L2@0x40 bytes=...         (ram reads; writes are "out")
 *   barrier
 * Kernels and NE16 jobs are logged by the code that launches them. */
void gapc_log_job(const char *kind, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void gapc_host_log_capture(int on);
/* The captured log (NUL-terminated; empty when capture is off). */
const char *gapc_host_log_text(void);
/* "L1@0x..", "L2@0x..", "<region>@0x.." or "host@0x.." for a host pointer. */
void gapc_host_describe(uintptr_t p, char *buf, size_t len);

#ifdef __cplusplus
}
#endif

#endif /* PMSIS_HOST_H */
