/*
 * Host implementation of the PMSIS subset (see pmsis_host.h for the
 * semantics). Single-threaded and deterministic by construction.
 */
#define _POSIX_C_SOURCE 200809L
#include "pmsis_host.h"

#include <inttypes.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* 64-byte alignment so host loads of any element type are aligned. */
static _Alignas(64) uint8_t host_l1[GAPC_L1_SIZE];
static _Alignas(64) uint8_t host_l2[GAPC_L2_SIZE];
static _Alignas(64) uint8_t host_l3[GAPC_L3_SIZE];
static size_t l1_top, l2_top, l3_top;

#define MAX_REGIONS 32
typedef struct {
    const char *name;
    gapc_level_t level;
    uintptr_t base;
    size_t size;
} region_t;
static region_t extra_regions[MAX_REGIONS];
static int n_extra_regions;

static gapc_host_stats_t stats;
static uint32_t next_transfer_id;
static void *pending[GAPC_DMA_MAX_PENDING];

static int in_fork;
static uint32_t current_core;
static int current_nb_cores = 1;

static void (*abort_hook)(const char *msg);

/* ------------------------------------------------------------ errors ---- */

static void host_fail(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void host_fail(const char *fmt, ...)
{
    char msg[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (abort_hook) {
        abort_hook(msg);
    }
    fprintf(stderr, "gapc-host: %s\n", msg);
    abort();
}

void gapc_host_set_abort_hook(void (*hook)(const char *msg))
{
    abort_hook = hook;
}

/* ----------------------------------------------------------- regions ---- */

static int in_range(uintptr_t p, size_t len, uintptr_t base, size_t size)
{
    return p >= base && len <= size && p - base <= size - len;
}

/* The region (static array or registered) holding [p, p+len) entirely, of
 * the wanted level (0 = any of L1/L2). Writes its name and base. */
static int find_region(uintptr_t p, size_t len, gapc_level_t want, const char **name, uintptr_t *base)
{
    if ((want == 0 || want == GAPC_LEVEL_L1) && in_range(p, len, (uintptr_t)host_l1, sizeof host_l1)) {
        *name = "L1";
        *base = (uintptr_t)host_l1;
        return 1;
    }
    if ((want == 0 || want == GAPC_LEVEL_L2) && in_range(p, len, (uintptr_t)host_l2, sizeof host_l2)) {
        *name = "L2";
        *base = (uintptr_t)host_l2;
        return 1;
    }
    for (int i = 0; i < n_extra_regions; i++) {
        const region_t *r = &extra_regions[i];
        if ((want == 0 || want == r->level) && in_range(p, len, r->base, r->size)) {
            *name = r->name;
            *base = r->base;
            return 1;
        }
    }
    return 0;
}

void gapc_host_register_region(const char *name, gapc_level_t level, const void *base, size_t size)
{
    if (n_extra_regions == MAX_REGIONS) {
        host_fail("gapc_host_register_region('%s'): more than %d regions", name, MAX_REGIONS);
        return;
    }
    if (level != GAPC_LEVEL_L1 && level != GAPC_LEVEL_L2) {
        host_fail("gapc_host_register_region('%s'): level must be L1 or L2", name);
        return;
    }
    region_t r = {name, level, (uintptr_t)base, size};
    extra_regions[n_extra_regions++] = r;
}

#define BUS_L1 0x10000000u
#define BUS_L2 0x1C000000u
#define BUS_EXTRA 0x40000000u
#define BUS_WINDOW 0x04000000u
#define BUS_EXTRA_MAX 0x03C00000u

/* Bus base and size of window i (0 = L1, 1 = L2, 2.. = registered). */
static int bus_window(int i, uint32_t *bus, uintptr_t *base, size_t *size)
{
    if (i == 0) {
        *bus = BUS_L1;
        *base = (uintptr_t)host_l1;
        *size = sizeof host_l1;
        return 1;
    }
    if (i == 1) {
        *bus = BUS_L2;
        *base = (uintptr_t)host_l2;
        *size = sizeof host_l2;
        return 1;
    }
    if (i - 2 >= n_extra_regions) {
        return 0;
    }
    const region_t *r = &extra_regions[i - 2];
    *bus = BUS_EXTRA + (uint32_t)(i - 2) * BUS_WINDOW;
    *base = r->base;
    *size = r->size < BUS_EXTRA_MAX ? r->size : BUS_EXTRA_MAX;
    return 1;
}

uint32_t gapc_host_bus_addr(const void *p)
{
    uint32_t bus;
    uintptr_t base;
    size_t size;
    for (int i = 0; bus_window(i, &bus, &base, &size); i++) {
        if (in_range((uintptr_t)p, 1, base, size)) {
            return bus + (uint32_t)((uintptr_t)p - base);
        }
    }
    return 0;
}

uint8_t *gapc_host_bus_ptr(uint32_t addr, size_t len)
{
    uint32_t bus;
    uintptr_t base;
    size_t size;
    for (int i = 0; bus_window(i, &bus, &base, &size); i++) {
        if (addr >= bus && in_range(addr - bus, len, 0, size)) {
            return (uint8_t *)(base + (addr - bus));
        }
    }
    return NULL;
}

uint8_t *gapc_host_bus_window(uint32_t addr, uint32_t *lo, uint32_t *hi)
{
    uint32_t bus;
    uintptr_t base;
    size_t size;
    for (int i = 0; bus_window(i, &bus, &base, &size); i++) {
        if (addr >= bus && addr - bus < size) {
            *lo = bus;
            *hi = bus + (uint32_t)size;
            return (uint8_t *)base;
        }
    }
    return NULL;
}

void gapc_host_describe(uintptr_t p, char *buf, size_t len)
{
    const char *name;
    uintptr_t base;
    if (find_region(p, 1, 0, &name, &base)) {
        snprintf(buf, len, "%s@0x%" PRIxPTR, name, p - base);
    } else {
        snprintf(buf, len, "host@0x%" PRIxPTR, p);
    }
}

/* ------------------------------------------------------------ reset ---- */

void gapc_host_reset(void)
{
    l1_top = l2_top = l3_top = 0;
    n_extra_regions = 0;
    memset(&stats, 0, sizeof stats);
    next_transfer_id = 0;
    memset(pending, 0, sizeof pending);
    in_fork = 0;
    current_core = 0;
    current_nb_cores = 1;
    gapc_host_log_capture(0);
}

gapc_host_stats_t gapc_host_stats(void)
{
    gapc_host_stats_t s = stats;
    s.pending = 0;
    for (int i = 0; i < GAPC_DMA_MAX_PENDING; i++) {
        s.pending += pending[i] != NULL;
    }
    s.l1_used = l1_top;
    s.l2_used = l2_top;
    s.l3_used = l3_top;
    return s;
}

/* -------------------------------------------------------- allocators ---- */

static void *bump(uint8_t *arena, size_t cap, size_t *top, size_t size, size_t align)
{
    size_t start = (*top + align - 1) / align * align;
    if (start > cap || size > cap - start) {
        return NULL;
    }
    *top = start + size;
    return arena + start;
}

void *pi_l2_malloc(int size)
{
    return size < 0 ? NULL : bump(host_l2, sizeof host_l2, &l2_top, (size_t)size, 8);
}

/* Bump allocators free nothing; emitted code allocates its arenas once. */
void pi_l2_free(void *chunk, int size)
{
    (void)chunk;
    (void)size;
}

void *pi_cl_l1_malloc(struct pi_device *device, uint32_t size)
{
    (void)device;
    return bump(host_l1, sizeof host_l1, &l1_top, size, 8);
}

void pi_cl_l1_free(struct pi_device *device, void *chunk, int size)
{
    (void)device;
    (void)chunk;
    (void)size;
}

int32_t pi_ram_alloc(struct pi_device *device, uint32_t *addr, uint32_t size)
{
    (void)device;
    uint8_t *p = bump(host_l3, sizeof host_l3, &l3_top, size, 8);
    if (!p) {
        return -1;
    }
    *addr = (uint32_t)(p - host_l3);
    return 0;
}

uint8_t *gapc_host_l3(uint32_t addr, uint32_t size)
{
    if (!in_range(addr, size, 0, l3_top)) {
        host_fail("gapc_host_l3: L3 bytes [0x%" PRIx32 ", +0x%" PRIx32 ") outside the 0x%zx allocated bytes", addr,
                  size, l3_top);
        return NULL;
    }
    return host_l3 + addr;
}

/* -------------------------------------------------------------- team ---- */

uint32_t pi_core_id(void)
{
    return current_core;
}

uint32_t pi_cluster_id(void)
{
    return 0;
}

int pi_cl_team_nb_cores(void)
{
    return current_nb_cores;
}

void pi_cl_team_fork(int nb_cores, void (*entry)(void *), void *arg)
{
    if (in_fork) {
        host_fail("pi_cl_team_fork: nested fork");
        return;
    }
    int n = nb_cores == 0 ? GAPC_NB_CORES : nb_cores;
    if (n < 0 || n > GAPC_NB_CORES) {
        host_fail("pi_cl_team_fork: %d cores requested, the cluster has %d workers", nb_cores, GAPC_NB_CORES);
        return;
    }
    stats.forks++;
    in_fork = 1;
    current_nb_cores = n;
    for (int c = 0; c < n; c++) {
        current_core = (uint32_t)c;
        entry(arg);
    }
    in_fork = 0;
    current_core = 0;
    current_nb_cores = 1;
}

void pi_cl_team_barrier(void)
{
    if (in_fork) {
        stats.barriers_in_fork++;
        return;
    }
    stats.barriers++;
    gapc_log_job("barrier", "%s", "");
}

/* ----------------------------------------------------- pending table ---- */

static void pending_add(void *t, uint32_t id)
{
    for (int i = 0; i < GAPC_DMA_MAX_PENDING; i++) {
        if (pending[i] == t) {
            host_fail("transfer #%" PRIu32 ": its command structure is still in use by a transfer not waited for", id);
            return;
        }
    }
    for (int i = 0; i < GAPC_DMA_MAX_PENDING; i++) {
        if (!pending[i]) {
            pending[i] = t;
            return;
        }
    }
    host_fail("transfer #%" PRIu32 ": more than %d transfers in flight", id, GAPC_DMA_MAX_PENDING);
}

static int pending_remove(void *t)
{
    for (int i = 0; i < GAPC_DMA_MAX_PENDING; i++) {
        if (pending[i] == t) {
            pending[i] = NULL;
            return 1;
        }
    }
    return 0;
}

/* ------------------------------------------------------- cluster DMA ---- */

static uint32_t lines_of(uint32_t size, uint32_t length)
{
    return length == 0 ? 0 : (size + length - 1) / length;
}

static void dma_describe(const pi_cl_dma_cmd_t *c, char *buf, size_t len)
{
    char e[64], l[64];
    gapc_host_describe(c->ext, e, sizeof e);
    gapc_host_describe(c->loc, l, sizeof l);
    if (c->is_2d) {
        snprintf(buf, len, "transfer #%" PRIu32 " (pi_cl_dma_cmd_2d %s ext=%s loc=%s size=%" PRIu32 " stride=%" PRIu32
                 " length=%" PRIu32 ")", c->id, c->dir == PI_CL_DMA_DIR_EXT2LOC ? "ext2loc" : "loc2ext", e, l,
                 c->size, c->stride, c->length);
    } else {
        snprintf(buf, len, "transfer #%" PRIu32 " (pi_cl_dma_cmd %s ext=%s loc=%s size=%" PRIu32 ")", c->id,
                 c->dir == PI_CL_DMA_DIR_EXT2LOC ? "ext2loc" : "loc2ext", e, l, c->size);
    }
}

static void dma_issue(pi_cl_dma_cmd_t *c)
{
    char what[256];
    c->id = ++next_transfer_id;
    dma_describe(c, what, sizeof what);
    if (c->dir != PI_CL_DMA_DIR_EXT2LOC && c->dir != PI_CL_DMA_DIR_LOC2EXT) {
        host_fail("%s: bad direction %d", what, (int)c->dir);
        return;
    }
    if (c->size == 0 || c->size > GAPC_DMA_MAX_BYTES) {
        host_fail("%s: size must be in [1, %u] bytes", what, GAPC_DMA_MAX_BYTES);
        return;
    }
    if (c->is_2d && (c->length == 0 || c->stride < c->length)) {
        host_fail("%s: 2D length must be > 0 and stride >= length", what);
        return;
    }
    const char *name;
    uintptr_t base;
    if (!find_region(c->loc, c->size, GAPC_LEVEL_L1, &name, &base)) {
        host_fail("%s: local bytes [+0, +%" PRIu32 ") are not inside L1", what, c->size);
        return;
    }
    uint32_t n = lines_of(c->size, c->length);
    for (uint32_t r = 0; r < n; r++) {
        uint32_t len = r + 1 < n ? c->length : c->size - r * c->length;
        /* Named uintptr_t: where uint32_t is unsigned long (RV32 newlib/picolibc), the product
         * of a uintptr_t and a uint32_t is an unsigned long, not a uintptr_t. */
        uintptr_t off = (uintptr_t)r * c->stride;
        uintptr_t p = c->ext + off;
        if (p < c->ext || !find_region(p, len, GAPC_LEVEL_L2, &name, &base)) {
            host_fail("%s: line %" PRIu32 " (external bytes +0x%" PRIxPTR ", %" PRIu32 " bytes) is not inside L2 "
                      "or a registered L2 region", what, r, off, len);
            return;
        }
    }
    pending_add(c, c->id);
    c->pending = 1;
    stats.dma_cmds++;
    stats.dma_bytes += c->size;
    char e[64], l[64];
    gapc_host_describe(c->ext, e, sizeof e);
    gapc_host_describe(c->loc, l, sizeof l);
    uint32_t sstride = c->dir == PI_CL_DMA_DIR_EXT2LOC ? c->stride : c->length;
    uint32_t dstride = c->dir == PI_CL_DMA_DIR_EXT2LOC ? c->length : c->stride;
    gapc_log_job("dma", "cldma %s %s -> %s bytes=0x%" PRIx32 " rows=%" PRIu32 " sstride=0x%" PRIx32
                 " dstride=0x%" PRIx32 " #%" PRIu32, c->dir == PI_CL_DMA_DIR_EXT2LOC ? "in" : "out",
                 c->dir == PI_CL_DMA_DIR_EXT2LOC ? e : l, c->dir == PI_CL_DMA_DIR_EXT2LOC ? l : e, c->size, n,
                 sstride, dstride, c->id);
}

void pi_cl_dma_cmd(uintptr_t ext, uintptr_t loc, uint32_t size, pi_cl_dma_dir_e dir, pi_cl_dma_cmd_t *cmd)
{
    cmd->ext = ext;
    cmd->loc = loc;
    cmd->size = size;
    cmd->stride = size;
    cmd->length = size;
    cmd->dir = dir;
    cmd->is_2d = 0;
    dma_issue(cmd);
}

void pi_cl_dma_cmd_2d(uintptr_t ext, uintptr_t loc, uint32_t size, uint32_t stride, uint32_t length,
                      pi_cl_dma_dir_e dir, pi_cl_dma_cmd_t *cmd)
{
    cmd->ext = ext;
    cmd->loc = loc;
    cmd->size = size;
    cmd->stride = stride;
    cmd->length = length;
    cmd->dir = dir;
    cmd->is_2d = 1;
    dma_issue(cmd);
}

void pi_cl_dma_cmd_wait(pi_cl_dma_cmd_t *c)
{
    if (!c->pending || !pending_remove(c)) {
        host_fail("pi_cl_dma_wait: transfer #%" PRIu32 " is not in flight (never issued or already waited for)",
                  c->id);
        return;
    }
    c->pending = 0;
    uint32_t n = lines_of(c->size, c->length);
    uint8_t *loc = (uint8_t *)c->loc;
    for (uint32_t r = 0; r < n; r++) {
        uint32_t len = r + 1 < n ? c->length : c->size - r * c->length;
        uint8_t *ext = (uint8_t *)(c->ext + (uintptr_t)r * c->stride);
        if (c->dir == PI_CL_DMA_DIR_EXT2LOC) {
            memmove(loc + (size_t)r * c->length, ext, len);
        } else {
            memmove(ext, loc + (size_t)r * c->length, len);
        }
    }
    stats.dma_waits++;
    gapc_log_job("wait", "cldma #%" PRIu32, c->id);
}

void pi_cl_dma_wait(void *copy)
{
    pi_cl_dma_cmd_wait((pi_cl_dma_cmd_t *)copy);
}

/* ----------------------------------------------------------- L3 RAM ---- */

static void ram_describe(const pi_cl_ram_req_t *q, char *buf, size_t len)
{
    char a[64];
    gapc_host_describe((uintptr_t)q->addr, a, sizeof a);
    snprintf(buf, len, "transfer #%" PRIu32 " (pi_cl_ram_%s%s ram=L3@0x%" PRIx32 " addr=%s size=%" PRIu32
             " stride=%" PRIu32 " length=%" PRIu32 ")", q->id, q->is_write ? "write" : "read", q->is_2d ? "_2d" : "",
             q->ram_addr, a, q->size, q->stride, q->length);
}

static void ram_issue(struct pi_device *device, uint32_t ram_addr, void *addr, uint32_t size, uint32_t stride,
                      uint32_t length, int is_write, int is_2d, pi_cl_ram_req_t *q)
{
    char what[256];
    q->device = device;
    q->ram_addr = ram_addr;
    q->addr = addr;
    q->size = size;
    q->stride = is_2d ? stride : size;
    q->length = is_2d ? length : size;
    q->is_write = (uint8_t)is_write;
    q->is_2d = (uint8_t)is_2d;
    q->id = ++next_transfer_id;
    ram_describe(q, what, sizeof what);
    if (size == 0) {
        host_fail("%s: empty transfer", what);
        return;
    }
    if (is_2d && (length == 0 || stride < length)) {
        host_fail("%s: 2D length must be > 0 and stride >= length", what);
        return;
    }
    const char *name;
    uintptr_t base;
    if (!find_region((uintptr_t)addr, size, GAPC_LEVEL_L2, &name, &base)) {
        host_fail("%s: L2 bytes [+0, +%" PRIu32 ") are not inside L2 or a registered L2 region", what, size);
        return;
    }
    uint32_t n = lines_of(q->size, q->length);
    for (uint32_t r = 0; r < n; r++) {
        uint32_t len = r + 1 < n ? q->length : q->size - r * q->length;
        uint64_t p = (uint64_t)ram_addr + (uint64_t)r * q->stride;
        if (p + len > l3_top) {
            host_fail("%s: line %" PRIu32 " (L3 bytes [0x%" PRIx64 ", +%" PRIu32 ")) is outside the 0x%zx allocated "
                      "L3 bytes", what, r, p, len, l3_top);
            return;
        }
    }
    pending_add(q, q->id);
    q->pending = 1;
    stats.ram_cmds++;
    stats.ram_bytes += size;
    char a[64], l3[32];
    gapc_host_describe((uintptr_t)addr, a, sizeof a);
    snprintf(l3, sizeof l3, "L3@0x%" PRIx32, ram_addr);
    gapc_log_job("dma", "l3dma %s %s -> %s bytes=0x%" PRIx32 " rows=%" PRIu32 " sstride=0x%" PRIx32
                 " dstride=0x%" PRIx32 " #%" PRIu32, is_write ? "out" : "in", is_write ? a : l3, is_write ? l3 : a,
                 size, n, is_write ? q->length : q->stride, is_write ? q->stride : q->length, q->id);
}

void pi_cl_ram_read(struct pi_device *device, uint32_t pi_ram_addr, void *addr, uint32_t size, pi_cl_ram_req_t *req)
{
    ram_issue(device, pi_ram_addr, addr, size, 0, 0, 0, 0, req);
}

void pi_cl_ram_write(struct pi_device *device, uint32_t pi_ram_addr, void *addr, uint32_t size, pi_cl_ram_req_t *req)
{
    ram_issue(device, pi_ram_addr, addr, size, 0, 0, 1, 0, req);
}

void pi_cl_ram_read_2d(struct pi_device *device, uint32_t pi_ram_addr, void *addr, uint32_t size, uint32_t stride,
                       uint32_t length, pi_cl_ram_req_t *req)
{
    ram_issue(device, pi_ram_addr, addr, size, stride, length, 0, 1, req);
}

void pi_cl_ram_write_2d(struct pi_device *device, uint32_t pi_ram_addr, void *addr, uint32_t size, uint32_t stride,
                        uint32_t length, pi_cl_ram_req_t *req)
{
    ram_issue(device, pi_ram_addr, addr, size, stride, length, 1, 1, req);
}

static void ram_wait(pi_cl_ram_req_t *q, int is_write)
{
    if (!q->pending || q->is_write != is_write || !pending_remove(q)) {
        host_fail("pi_cl_ram_%s_wait: transfer #%" PRIu32 " is not an in-flight %s", is_write ? "write" : "read",
                  q->id, is_write ? "write" : "read");
        return;
    }
    q->pending = 0;
    uint32_t n = lines_of(q->size, q->length);
    uint8_t *l2 = (uint8_t *)q->addr;
    for (uint32_t r = 0; r < n; r++) {
        uint32_t len = r + 1 < n ? q->length : q->size - r * q->length;
        uint8_t *l3 = host_l3 + q->ram_addr + (size_t)r * q->stride;
        if (is_write) {
            memmove(l3, l2 + (size_t)r * q->length, len);
        } else {
            memmove(l2 + (size_t)r * q->length, l3, len);
        }
    }
    stats.ram_waits++;
    gapc_log_job("wait", "l3dma #%" PRIu32, q->id);
}

void pi_cl_ram_read_wait(pi_cl_ram_req_t *req)
{
    ram_wait(req, 0);
}

void pi_cl_ram_write_wait(pi_cl_ram_req_t *req)
{
    ram_wait(req, 1);
}

/* ----------------------------------------------------------- job log ---- */

static char *log_buf;
static size_t log_len, log_cap;
static int log_capture;
static FILE *log_file;
static int log_file_checked;

void gapc_host_log_capture(int on)
{
    log_capture = on;
    log_len = 0;
    if (log_buf) {
        log_buf[0] = '\0';
    }
}

const char *gapc_host_log_text(void)
{
    return log_buf ? log_buf : "";
}

static void log_append(const char *s, size_t n)
{
    if (log_len + n + 1 > log_cap) {
        size_t cap = log_cap ? log_cap : 4096;
        while (log_len + n + 1 > cap) cap *= 2;
        char *nb = realloc(log_buf, cap);
        if (!nb) {
            host_fail("job log: out of memory");
            return;
        }
        log_buf = nb;
        log_cap = cap;
    }
    memcpy(log_buf + log_len, s, n);
    log_len += n;
    log_buf[log_len] = '\0';
}

static void log_cleanup(void)
{
    if (log_file && log_file != stdout) {
        fclose(log_file);
    }
    log_file = NULL;
    free(log_buf);
    log_buf = NULL;
    log_len = log_cap = 0;
}

void gapc_log_job(const char *kind, const char *fmt, ...)
{
    if (!log_file_checked) {
        log_file_checked = 1;
        const char *path = getenv("GAPC_JOB_LOG");
        if (path && *path) {
            log_file = strcmp(path, "-") == 0 ? stdout : fopen(path, "w");
            if (!log_file) {
                host_fail("GAPC_JOB_LOG: cannot open '%s' for writing", path);
            }
        }
        atexit(log_cleanup);
    }
    if (!log_capture && !log_file) {
        return;
    }
    char line[1024];
    int k = snprintf(line, sizeof line, "%s", kind);
    va_list ap;
    va_start(ap, fmt);
    char fields[960];
    int f = vsnprintf(fields, sizeof fields, fmt, ap);
    va_end(ap);
    if (f > 0) {
        k += snprintf(line + k, sizeof line - (size_t)k, " %s", fields);
    }
    if (k < 0 || (size_t)k >= sizeof line - 1) {
        k = (int)sizeof line - 2;
    }
    line[k++] = '\n';
    line[k] = '\0';
    if (log_capture) {
        log_append(line, (size_t)k);
    }
    if (log_file) {
        fputs(line, log_file);
        fflush(log_file);
    }
}
