/*
 * NE16 register driver, and on the host the register model that executes
 * what the driver programmed (docs/ne16.md has the register map and the
 * layouts with their public sources).
 *
 * gapc_ne16_enqueue splits a job into NE16 tasks the way the hardware and
 * pulp-nnx take them: one task per output-channel subtile (32 channels,
 * depthwise 16), and for stride 2 also one task per 2x2 (or 1x1) output
 * block in STRIDED_2X2 mode. Every task is written through NE16_TASK_WRITE
 * into the 24 task registers after an ACQUIRE, then committed and
 * triggered. On GAP9 these are MMIO accesses to the cluster's NE16; with
 * GAPC_HOST they land in a register file, and the commit runs host_execute,
 * which computes the task from the register file alone: pointers, strides,
 * subtile counters and remainders, padding, CONFIG0 bits, the bit-plane
 * weights with the weight offset, and the normquant arrays.
 */
#include "gapc_kernels.h"

#ifdef GAPC_HOST
#include "pmsis_host.h"
#elif defined(GAPC_HAVE_PMSIS)
#include <pmsis.h>
#endif

/* ------------------------------------------------------ register map ---- */

/* HWPE control registers (byte offsets from the NE16 base). */
#define NE16_TRIGGER 0x00u
#define NE16_ACQUIRE 0x04u
#define NE16_STATUS 0x0Cu
#define NE16_SOFT_CLEAR 0x14u
#define NE16_TASK_BASE 0x20u

/* Task registers (word index from NE16_TASK_BASE). */
enum {
    REG_WEIGHTS_PTR = 0,
    REG_INFEAT_PTR = 1,
    REG_OUTFEAT_PTR = 2,
    REG_SCALE_PTR = 3,
    REG_SCALE_SHIFT_PTR = 4,
    REG_SCALE_BIAS_PTR = 5,
    REG_INFEAT_D0 = 6,
    REG_INFEAT_D1 = 7,
    REG_INFEAT_D2 = 8,
    REG_OUTFEAT_D0 = 9,
    REG_OUTFEAT_D1 = 10,
    REG_OUTFEAT_D2 = 11,
    REG_WEIGHTS_D0 = 12,
    REG_WEIGHTS_D1 = 13,
    REG_WEIGHTS_D2 = 14,
    REG_SUBTILE_REM0 = 15, /* [31:16] Ko, [15:0] Ki */
    REG_SUBTILE_REM1 = 16, /* [31:16] Ho, [15:0] Wo */
    REG_SUBTILE_REM2 = 17, /* [31:16] Hi, [15:0] Wi */
    REG_SUBTILE_NB0 = 18,  /* [31:16] Ko, [15:0] Ki */
    REG_SUBTILE_NB1 = 19,  /* [31:16] Ho, [15:0] Wo */
    REG_PADDING = 20,      /* [31:28] top [27:24] right [23:20] bottom [19:16] left [15:0] value */
    REG_WEIGHT_OFFSET = 21,
    REG_FILTER_MASK = 22,
    REG_CONF0 = 23,
    NE16_NREGS = 24
};

/* CONFIG0 fields. */
#define CONF0_QWM1(bits) ((uint32_t)(bits)-1u)
#define CONF0_QWM1_MASK 0x7u
#define CONF0_MODE16 (1u << 3)
#define CONF0_STREAMOUT (1u << 4)
#define CONF0_FILTER_SHIFT 5
#define CONF0_FILTER_MASK (3u << 5)
#define CONF0_LINEAR (1u << 7)
#define CONF0_STRIDED (1u << 8)
#define CONF0_NORM_BITS_SHIFT 12
#define CONF0_NORM_BITS_MASK (3u << 12)
#define CONF0_STREAMIN (1u << 14)
#define CONF0_WEIGHT_OFFS_LAYER (1u << 15)
#define CONF0_RIGHT_SHIFT_SHIFT 16
#define CONF0_RIGHT_SHIFT_MASK (0x1Fu << 16)
#define CONF0_QUANT_BITS_MASK (3u << 21)
#define CONF0_QUANT_NORECT (1u << 23)
#define CONF0_NORM_SHIFT (1u << 24)
#define CONF0_NORM_BIAS (1u << 25)

#define FILTER_3X3 0u
#define FILTER_3X3_DW 1u
#define FILTER_1X1 2u

#define SUB_KIN 16u
#define SUB_KOUT 32u
#define SUB_HW 3u
#define OUT_BANDWIDTH 32u
#define WEIGHT_OFFSET (-128)

/* ------------------------------------------------- register access ---- */

#ifdef GAPC_HOST

static uint32_t host_regs[NE16_NREGS];
static uint32_t host_next_id;
static uint32_t host_tasks;
static int host_error;
static void (*host_tamper)(uint32_t *task_regs);
static void host_execute(void);

#define NE16_TASK_WRITE(reg, v) (host_regs[(reg)] = (v))
#define NE16_ADDR(p) gapc_host_bus_addr(p)

static void ne16_open(void)
{
    for (int i = 0; i < NE16_NREGS; i++) {
        host_regs[i] = 0; /* SOFT_CLEAR 0: clear everything */
    }
}

/* The host model runs every task at its commit: the queue is never full. */
static uint32_t ne16_acquire(void)
{
    return host_next_id++ & 0xFFu;
}

static void ne16_commit_and_trigger(void)
{
    if (host_tamper) {
        host_tamper(host_regs);
    }
    host_execute();
}

static uint32_t ne16_status(void)
{
    return 0;
}

void gapc_ne16_host_set_tamper(void (*hook)(uint32_t *task_regs))
{
    host_tamper = hook;
}

uint32_t gapc_ne16_host_tasks(void)
{
    return host_tasks;
}

#else /* GAP9 */

/* Cluster-local alias of the NE16 registers and the cluster controller's
 * HWPE register (pulp-nnx ne16/bsp/ne16_pulp_bsp.c). */
#ifndef GAPC_NE16_BASE
#define GAPC_NE16_BASE 0x00201000u
#endif
#define NE16_CLUSTER_CTRL_HWPE 0x00200018u
#define HWPE_CG_EN 0x800u
#define HWPE_HCI_PRIO 0x100u
#define HWPE_MAX_STALL 8u
#define NE16_EVENT (1u << 12)

#define NE16_MMIO(off) (*(volatile uint32_t *)(uintptr_t)(GAPC_NE16_BASE + (off)))
#define NE16_TASK_WRITE(reg, v) (NE16_MMIO(NE16_TASK_BASE + 4u * (uint32_t)(reg)) = (v))
#define NE16_ADDR(p) ((uint32_t)(uintptr_t)(p))

/* Sleeps until NE16's event when the PMSIS event unit is there, else polls. */
static void ne16_event_wait(void)
{
#ifdef GAPC_HAVE_PMSIS
    eu_evt_maskWaitAndClr(NE16_EVENT);
#endif
}

static void ne16_open(void)
{
    volatile uint32_t *hwpe = (volatile uint32_t *)(uintptr_t)NE16_CLUSTER_CTRL_HWPE;
    *hwpe |= HWPE_CG_EN;
    *hwpe |= HWPE_HCI_PRIO;
    *hwpe = (*hwpe & ~0xFFu) | HWPE_MAX_STALL;
    NE16_MMIO(NE16_SOFT_CLEAR) = 0;
    for (volatile int i = 0; i < 10; i++) {
    }
}

/* ACQUIRE returns a job id, or >= 256 while both queue entries are taken. */
static uint32_t ne16_acquire(void)
{
    for (;;) {
        uint32_t id = NE16_MMIO(NE16_ACQUIRE);
        if (id < 256u) {
            return id;
        }
        ne16_event_wait();
    }
}

static void ne16_commit_and_trigger(void)
{
    NE16_MMIO(NE16_TRIGGER) = 0;
}

static uint32_t ne16_status(void)
{
    return NE16_MMIO(NE16_STATUS);
}

#endif

/* ------------------------------------------------------------ check ---- */

static uint32_t ksize(gapc_ne16_mode_t m)
{
    return m == GAPC_NE16_CONV3X3 || m == GAPC_NE16_DW3X3 ? 3u : 1u;
}

int gapc_ne16_check(const gapc_ne16_job_t *j)
{
    if (j->mode > GAPC_NE16_LINEAR) {
        return GAPC_NE16_BAD_MODE;
    }
    if (j->in_c == 0 || j->out_c == 0 || j->in_c > 0xFFFFu * SUB_KIN || j->out_c > 0xFFFFu * SUB_KIN) {
        return GAPC_NE16_BAD_SHAPE;
    }
    if ((j->scale_bits != 8 && j->scale_bits != 16 && j->scale_bits != 32) ||
        (j->out_type != GAPC_NE16_OUT_S8 && j->out_type != GAPC_NE16_OUT_U8)) {
        return GAPC_NE16_BAD_NORM;
    }
    if (j->w_stride < gapc_ne16_weight_slot_bytes(j->mode, j->in_c)) {
        return GAPC_NE16_BAD_SHAPE;
    }
    if (j->mode == GAPC_NE16_LINEAR) {
        return j->stride == 1 ? GAPC_NE16_OK : GAPC_NE16_BAD_STRIDE;
    }
    uint32_t k = ksize(j->mode);
    if (j->stride != 1 && !(j->stride == 2 && k == 3)) {
        return GAPC_NE16_BAD_STRIDE;
    }
    if (j->pad_top > k / 2 || j->pad_left > k / 2 || j->pad_bottom > k / 2 || j->pad_right > k / 2) {
        return GAPC_NE16_BAD_PADDING;
    }
    if (j->mode == GAPC_NE16_DW3X3 && j->in_c != j->out_c) {
        return GAPC_NE16_BAD_SHAPE;
    }
    uint64_t ph = (uint64_t)j->in_h + j->pad_top + j->pad_bottom;
    uint64_t pw = (uint64_t)j->in_w + j->pad_left + j->pad_right;
    if (ph < k || pw < k || j->out_h != (ph - k) / j->stride + 1 || j->out_w != (pw - k) / j->stride + 1 ||
        j->out_h > 0xFFFFu || j->out_w > 0xFFFFu) {
        return GAPC_NE16_BAD_SHAPE;
    }
    return GAPC_NE16_OK;
}

/* ----------------------------------------------------------- driver ---- */

static uint32_t tiles(uint32_t n, uint32_t t)
{
    return (n - 1u) / t + 1u;
}

static uint32_t last(uint32_t n, uint32_t t)
{
    return (n - 1u) % t + 1u;
}

static uint32_t half(uint32_t hi, uint32_t lo)
{
    return (hi << 16) | (lo & 0xFFFFu);
}

static void program(const uint32_t *r)
{
    (void)ne16_acquire();
    for (int i = 0; i < NE16_NREGS; i++) {
        NE16_TASK_WRITE(i, r[i]);
    }
    ne16_commit_and_trigger();
}

static int opened;
static int slot_busy[2];
#ifdef GAPC_HOST
static int slot_error[2];
#endif

int gapc_ne16_enqueue(uint32_t slot, const gapc_ne16_job_t *j)
{
    if (slot > 1) {
        return GAPC_NE16_BAD_SLOT;
    }
    if (slot_busy[slot]) {
        return GAPC_NE16_SLOT_BUSY;
    }
    int rc = gapc_ne16_check(j);
    if (rc != GAPC_NE16_OK) {
        return rc;
    }
    uint32_t in_a = NE16_ADDR(j->in), w_a = NE16_ADDR(j->w), n_a = NE16_ADDR(j->norm), out_a = NE16_ADDR(j->out);
    if (!in_a || !w_a || !n_a || !out_a) {
        return GAPC_NE16_BAD_ADDR;
    }
    if (!opened) {
        ne16_open();
        opened = 1;
    }
#ifdef GAPC_HOST
    host_error = GAPC_NE16_OK;
#endif
    /* Linear is a 1x1 job on a 1x1 image (the 1x1 weight layout). */
    int linear = j->mode == GAPC_NE16_LINEAR;
    int dw = j->mode == GAPC_NE16_DW3X3;
    uint32_t k = ksize(j->mode);
    uint32_t in_h = linear ? 1u : j->in_h, in_w = linear ? 1u : j->in_w;
    uint32_t out_h = linear ? 1u : j->out_h, out_w = linear ? 1u : j->out_w;
    uint32_t sb = j->scale_bits / 8u;
    uint32_t filter = j->mode == GAPC_NE16_CONV3X3 ? FILTER_3X3 : dw ? FILTER_3X3_DW : FILTER_1X1;
    uint32_t conf0 = CONF0_QWM1(8) | CONF0_STREAMOUT | (filter << CONF0_FILTER_SHIFT) |
                     ((sb == 1 ? 0u : sb == 2 ? 1u : 2u) << CONF0_NORM_BITS_SHIFT) | CONF0_WEIGHT_OFFS_LAYER |
                     (j->out_type == GAPC_NE16_OUT_U8 ? 0u : CONF0_QUANT_NORECT) | CONF0_NORM_SHIFT | CONF0_NORM_BIAS |
                     (j->stride == 2 ? CONF0_STRIDED : 0u);
    uint32_t pix_in = j->in_c, row_in = in_w * j->in_c;
    uint32_t pix_out = j->out_c, row_out = out_w * j->out_c;
    uint32_t ksub = dw ? SUB_KIN : SUB_KOUT;
    for (uint32_t ko0 = 0; ko0 < j->out_c; ko0 += ksub) {
        uint32_t kn = j->out_c - ko0 < ksub ? j->out_c - ko0 : ksub;
        uint32_t ki = dw ? kn : j->in_c;
        uint32_t blk = ko0 / 32u * 32u;
        uint32_t nb = j->out_c - blk < 32u ? j->out_c - blk : 32u;
        uint32_t q = ko0 - blk;
        uint32_t r[NE16_NREGS] = {0};
        r[REG_WEIGHTS_PTR] = w_a + ko0 * j->w_stride;
        r[REG_SCALE_PTR] = n_a + blk * 12u + q * sb;
        r[REG_SCALE_BIAS_PTR] = n_a + blk * 12u + 4u * nb + 4u * q;
        r[REG_SCALE_SHIFT_PTR] = n_a + blk * 12u + 8u * nb + q;
        r[REG_INFEAT_D0] = pix_in;
        r[REG_INFEAT_D1] = row_in;
        r[REG_OUTFEAT_D0] = OUT_BANDWIDTH;
        r[REG_WEIGHTS_D0] = k == 3 ? 9u * 2u : 8u * 2u;
        r[REG_WEIGHTS_D1] = dw ? 0u : j->w_stride;
        r[REG_WEIGHT_OFFSET] = (uint32_t)WEIGHT_OFFSET;
        r[REG_CONF0] = conf0;
        uint32_t ch_in = dw ? ko0 : 0u;
        if (j->stride == 1) {
            uint32_t rem_ho = last(out_h, SUB_HW), rem_wo = last(out_w, SUB_HW);
            uint32_t pt = linear ? 0u : j->pad_top, pl = linear ? 0u : j->pad_left;
            uint32_t pb = linear ? 0u : j->pad_bottom, pr = linear ? 0u : j->pad_right;
            r[REG_INFEAT_PTR] = in_a + ch_in - (pt * in_w + pl) * pix_in;
            r[REG_OUTFEAT_PTR] = out_a + ko0;
            r[REG_OUTFEAT_D1] = pix_out;
            r[REG_OUTFEAT_D2] = row_out;
            r[REG_SUBTILE_NB0] = half(1u, tiles(ki, SUB_KIN));
            r[REG_SUBTILE_REM0] = half(kn, last(ki, SUB_KIN));
            r[REG_SUBTILE_NB1] = half(tiles(out_h, SUB_HW), tiles(out_w, SUB_HW));
            r[REG_SUBTILE_REM1] = half(rem_ho, rem_wo);
            r[REG_SUBTILE_REM2] = half(rem_ho + (k - 1u) - pb, rem_wo + (k - 1u) - pr);
            r[REG_PADDING] = (pt << 28) | (pr << 24) | (pb << 20) | (pl << 16) | j->pad_value;
            program(r);
            continue;
        }
        /* Stride 2: STRIDED_2X2 computes the corners of a 3x3 output
         * subtile from a 5x5 window and stores them at half strides, so a
         * task covers 2x2 outputs; a pair needs an even byte stride. */
        uint32_t bw = pix_out % 2u == 0 ? 2u : 1u, bh = row_out % 2u == 0 ? 2u : 1u;
        for (uint32_t oy0 = 0; oy0 < out_h; oy0 += bh) {
            for (uint32_t ox0 = 0; ox0 < out_w; ox0 += bw) {
                uint32_t nh = out_h - oy0 < bh ? out_h - oy0 : bh;
                uint32_t nw = out_w - ox0 < bw ? out_w - ox0 : bw;
                uint32_t sh = 2u * nh - 1u, sw = 2u * nw - 1u; /* dense subtile */
                int64_t iy0 = 2 * (int64_t)oy0 - j->pad_top, ix0 = 2 * (int64_t)ox0 - j->pad_left;
                uint32_t pt = iy0 < 0 ? (uint32_t)-iy0 : 0u, pl = ix0 < 0 ? (uint32_t)-ix0 : 0u;
                int64_t avail_h = (int64_t)in_h - iy0, avail_w = (int64_t)in_w - ix0;
                uint32_t hi = avail_h < sh + 2 ? (uint32_t)avail_h : sh + 2u;
                uint32_t wi = avail_w < sw + 2 ? (uint32_t)avail_w : sw + 2u;
                uint32_t pb = sh + 2u - hi, pr = sw + 2u - wi;
                r[REG_INFEAT_PTR] = in_a + ch_in + (uint32_t)(iy0 * (int64_t)row_in + ix0 * (int64_t)pix_in);
                r[REG_OUTFEAT_PTR] = out_a + ko0 + oy0 * row_out + ox0 * pix_out;
                r[REG_OUTFEAT_D1] = nw == 2u ? pix_out / 2u : pix_out;
                r[REG_OUTFEAT_D2] = nh == 2u ? row_out / 2u : row_out;
                r[REG_SUBTILE_NB0] = half(1u, tiles(ki, SUB_KIN));
                r[REG_SUBTILE_REM0] = half(kn, last(ki, SUB_KIN));
                r[REG_SUBTILE_NB1] = half(1u, 1u);
                r[REG_SUBTILE_REM1] = half(sh, sw);
                r[REG_SUBTILE_REM2] = half(hi, wi);
                r[REG_PADDING] = (pt << 28) | (pr << 24) | (pb << 20) | (pl << 16) | j->pad_value;
                program(r);
            }
        }
    }
    slot_busy[slot] = 1;
#ifdef GAPC_HOST
    slot_error[slot] = host_error;
#endif
    return GAPC_NE16_OK;
}

int gapc_ne16_wait(uint32_t slot)
{
    if (slot > 1) {
        return GAPC_NE16_BAD_SLOT;
    }
    /* Conservative, as pulp-nnx on GVSoC: wait for an empty queue (both
     * job slots' tasks done). */
    while (ne16_status() != 0u) {
#ifndef GAPC_HOST
        ne16_event_wait();
#endif
    }
    slot_busy[slot] = 0;
#ifdef GAPC_HOST
    gapc_log_job("ne16-wait", "s%u", (unsigned)slot);
    int rc = slot_error[slot];
    slot_error[slot] = GAPC_NE16_OK;
    return rc;
#else
    return GAPC_NE16_OK;
#endif
}

/* ------------------------------------------------ host register model ---- */

#ifdef GAPC_HOST

/* A bus window an operand lives in, found from one address of it. */
typedef struct {
    uint32_t lo, hi;
    uint8_t *host;
} view_t;

static uint8_t *at(view_t *v, uint32_t addr, uint32_t len)
{
    if (!(v->host && addr >= v->lo && len <= v->hi - addr && addr <= v->hi)) {
        v->host = gapc_host_bus_window(addr, &v->lo, &v->hi);
        if (!v->host || len > v->hi - addr) {
            v->host = NULL;
            if (host_error == GAPC_NE16_OK) {
                host_error = GAPC_NE16_BAD_ADDR;
            }
            return NULL;
        }
    }
    return v->host + (addr - v->lo);
}

static void fail(int rc)
{
    if (host_error == GAPC_NE16_OK) {
        host_error = rc;
    }
}

/* Decoded effective weights (w_u + offset) of one output channel:
 * [Ki group][tap][16 lanes]; 4096 input channels at most. */
#define MAX_KI_GROUPS 256u
static int32_t wdec[MAX_KI_GROUPS * 9u * 16u];

static void host_execute(void)
{
    const uint32_t *r = host_regs;
    uint32_t c0 = r[REG_CONF0];
    host_tasks++;
    uint32_t filter = (c0 & CONF0_FILTER_MASK) >> CONF0_FILTER_SHIFT;
    uint32_t norm_bits = (c0 & CONF0_NORM_BITS_MASK) >> CONF0_NORM_BITS_SHIFT;
    int strided = (c0 & CONF0_STRIDED) != 0;
    /* What this model covers: 8-bit weights, inputs and outputs,
     * normquant on, layer-wise weight offset, no streamin/linear mode,
     * no filter masking. Anything else is refused, not guessed. */
    if ((c0 & CONF0_QWM1_MASK) != 7u || (c0 & CONF0_MODE16) || !(c0 & CONF0_STREAMOUT) || filter == 3u ||
        (c0 & CONF0_LINEAR) || norm_bits == 3u || (c0 & CONF0_STREAMIN) || !(c0 & CONF0_WEIGHT_OFFS_LAYER) ||
        (c0 & CONF0_QUANT_BITS_MASK) || r[REG_FILTER_MASK] != 0u || (strided && filter == FILTER_1X1)) {
        fail(GAPC_NE16_BAD_REGS);
        return;
    }
    int dw = filter == FILTER_3X3_DW;
    uint32_t k = filter == FILTER_1X1 ? 1u : 3u, taps = k * k;
    uint32_t ksub = dw ? SUB_KIN : SUB_KOUT;
    uint32_t nb_ko = r[REG_SUBTILE_NB0] >> 16, nb_ki = r[REG_SUBTILE_NB0] & 0xFFFFu;
    uint32_t nb_ho = r[REG_SUBTILE_NB1] >> 16, nb_wo = r[REG_SUBTILE_NB1] & 0xFFFFu;
    uint32_t rem_ko = r[REG_SUBTILE_REM0] >> 16, rem_ki = r[REG_SUBTILE_REM0] & 0xFFFFu;
    uint32_t rem_ho = r[REG_SUBTILE_REM1] >> 16, rem_wo = r[REG_SUBTILE_REM1] & 0xFFFFu;
    uint32_t rem_hi = r[REG_SUBTILE_REM2] >> 16, rem_wi = r[REG_SUBTILE_REM2] & 0xFFFFu;
    if (nb_ko == 0 || nb_ki == 0 || nb_ho == 0 || nb_wo == 0 || (!dw && nb_ki > MAX_KI_GROUPS)) {
        fail(GAPC_NE16_BAD_REGS);
        return;
    }
    uint32_t pad = r[REG_PADDING];
    uint32_t p_top = pad >> 28, p_right = (pad >> 24) & 0xFu, p_bottom = (pad >> 20) & 0xFu, p_left = (pad >> 16) & 0xFu;
    int32_t pad_value = (int32_t)(pad & 0xFFu);
    int32_t woff = (int32_t)(int8_t)(uint8_t)(r[REG_WEIGHT_OFFSET] & 0xFFu);
    uint32_t sb = norm_bits == 0 ? 1u : norm_bits == 1 ? 2u : 4u;
    int relu = !(c0 & CONF0_QUANT_NORECT);
    uint32_t in_d0 = r[REG_INFEAT_D0], in_d1 = r[REG_INFEAT_D1];
    uint32_t out_d1 = r[REG_OUTFEAT_D1], out_d2 = r[REG_OUTFEAT_D2];
    uint32_t w_d0 = r[REG_WEIGHTS_D0], w_d1 = r[REG_WEIGHTS_D1];
    view_t vin = {0, 0, NULL}, vw = {0, 0, NULL}, vs = {0, 0, NULL}, vout = {0, 0, NULL};
    for (uint32_t kom = 0; kom < nb_ko; kom++) {
        uint32_t klim = kom == nb_ko - 1u && rem_ko != 0 && rem_ko != ksub ? rem_ko : ksub;
        for (uint32_t kk = 0; kk < klim; kk++) {
            uint32_t co = kom * ksub + kk; /* output channel of the task */
            /* Decode this channel's weights from the bit planes. */
            uint32_t groups = dw ? 1u : nb_ki;
            for (uint32_t g = 0; g < groups; g++) {
                for (uint32_t t = 0; t < taps; t++) {
                    for (uint32_t lane = 0; lane < 16u; lane++) {
                        uint32_t u = 0;
                        for (uint32_t b = 0; b < 8u; b++) {
                            uint32_t a;
                            if (dw) {
                                a = r[REG_WEIGHTS_PTR] + kom * 8u * w_d0 + b * w_d0 + t * 2u;
                            } else if (k == 3) {
                                a = r[REG_WEIGHTS_PTR] + co * w_d1 + g * 8u * w_d0 + b * w_d0 + t * 2u;
                            } else {
                                a = r[REG_WEIGHTS_PTR] + co * w_d1 + g * w_d0 + b * 2u;
                            }
                            uint32_t ln = dw ? kk : lane;
                            const uint8_t *p = at(&vw, a + ln / 8u, 1);
                            if (!p) {
                                return;
                            }
                            u |= (uint32_t)((*p >> (ln % 8u)) & 1u) << b;
                        }
                        wdec[(g * 9u + t) * 16u + lane] = (int32_t)u + woff;
                        if (dw) {
                            break; /* one lane per depthwise channel */
                        }
                    }
                }
            }
            /* Normquant parameters of the channel. */
            const uint8_t *ps = at(&vs, r[REG_SCALE_PTR] + co * sb, sb);
            if (!ps) {
                return;
            }
            gapc_ne16_norm_t n;
            n.scale = 0;
            for (uint32_t i = 0; i < sb; i++) {
                n.scale |= (uint32_t)ps[i] << (8u * i);
            }
            n.scale_bits = (uint8_t)(8u * sb);
            n.has_bias = (c0 & CONF0_NORM_BIAS) != 0;
            n.bias = 0;
            if (n.has_bias) {
                const uint8_t *pb = at(&vs, r[REG_SCALE_BIAS_PTR] + co * 4u, 4);
                if (!pb) {
                    return;
                }
                n.bias = (int32_t)((uint32_t)pb[0] | (uint32_t)pb[1] << 8 | (uint32_t)pb[2] << 16 |
                                   (uint32_t)pb[3] << 24);
            }
            if (c0 & CONF0_NORM_SHIFT) {
                const uint8_t *psh = at(&vs, r[REG_SCALE_SHIFT_PTR] + co, 1);
                if (!psh) {
                    return;
                }
                n.shift = *psh;
            } else {
                n.shift = (uint8_t)((c0 & CONF0_RIGHT_SHIFT_MASK) >> CONF0_RIGHT_SHIFT_SHIFT);
            }
            n.out = relu ? GAPC_NE16_OUT_U8 : GAPC_NE16_OUT_S8;
            for (uint32_t i = 0; i < nb_ho; i++) {
                int last_i = i == nb_ho - 1u;
                uint32_t hs_out = !last_i || rem_ho == 0 ? SUB_HW : rem_ho;
                uint32_t hs_in = !last_i || rem_hi == 0 ? SUB_HW + k - 1u : rem_hi;
                for (uint32_t jj = 0; jj < nb_wo; jj++) {
                    int last_j = jj == nb_wo - 1u;
                    uint32_t ws_out = !last_j || rem_wo == 0 ? SUB_HW : rem_wo;
                    uint32_t ws_in = !last_j || rem_wi == 0 ? SUB_HW + k - 1u : rem_wi;
                    for (uint32_t oy = 0; oy < hs_out; oy++) {
                        for (uint32_t ox = 0; ox < ws_out; ox++) {
                            if (strided && (oy % 2u || ox % 2u)) {
                                continue; /* strobed out */
                            }
                            /* The layer-wise offset is folded into wdec: Σx·(w_u+offset)
                             * is NE16's Σx·w_u + offset·Σx modulo 2^32. */
                            uint32_t accw = 0;
                            for (uint32_t t = 0; t < taps; t++) {
                                uint32_t y = oy + t / k, x = ox + t % k;
                                int padded = (i == 0 && y < p_top) || (jj == 0 && x < p_left) ||
                                             (last_i && y >= hs_in && p_bottom) ||
                                             (last_j && x >= ws_in && p_right);
                                int loaded = !padded && y < hs_in && x < ws_in;
                                uint32_t pix = r[REG_INFEAT_PTR] + (SUB_HW * i + y) * in_d1 + (SUB_HW * jj + x) * in_d0;
                                for (uint32_t g = 0; g < groups; g++) {
                                    uint32_t kilim = dw ? 1u : g < nb_ki - 1u || rem_ki == 0 ? SUB_KIN : rem_ki;
                                    const uint8_t *px = NULL;
                                    if (loaded) {
                                        px = at(&vin, pix + (dw ? kom * SUB_KIN + kk : g * SUB_KIN), kilim);
                                        if (!px) {
                                            return;
                                        }
                                    }
                                    for (uint32_t c = 0; c < kilim; c++) {
                                        /* Positions neither loaded nor padding read 0. */
                                        uint32_t xv = padded ? (uint32_t)pad_value : loaded ? px[c] : 0u;
                                        accw += xv * (uint32_t)wdec[(g * 9u + t) * 16u + c];
                                    }
                                }
                            }
                            int32_t y = gapc_ne16_normquant(gapc_i32_from_u32(accw), &n);
                            uint32_t oa = r[REG_OUTFEAT_PTR] + kom * (dw ? SUB_KIN : OUT_BANDWIDTH) +
                                          (SUB_HW * i + oy) * out_d2 + (SUB_HW * jj + ox) * out_d1 + kk;
                            uint8_t *po = at(&vout, oa, 1);
                            if (!po) {
                                return;
                            }
                            *po = (uint8_t)y;
                        }
                    }
                }
            }
        }
    }
}

#endif
