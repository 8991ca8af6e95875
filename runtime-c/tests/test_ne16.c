/* The NE16 register path (pack + driver + host register model) against the
 * functional oracle, on random jobs of every mode the planner emits, and
 * negative tests: a corrupted packed weight bit or a wrong CONFIG0 bit
 * makes the register model disagree. */
#include "gapc_kernels.h"
#include "gapc_test.h"
#include "pmsis_host.h"
#include <string.h>

static uint32_t rng = 0x9E3779B9u;
static uint32_t next(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 17;
    rng ^= rng << 5;
    return rng;
}
static int32_t range(int32_t lo, int32_t hi)
{
    return lo + (int32_t)(next() % (uint32_t)(hi - lo + 1));
}

#define MAX_IN (12 * 12 * 48)
#define MAX_OUT (12 * 12 * 72)
#define MAX_W (72 * 9 * 48 + 64)
#define MAX_OC 72
#define MAX_PACKED (72 * 1024)

static uint8_t in_u8[MAX_IN];
static int8_t w_i8[MAX_W];
static uint8_t w_packed[MAX_PACKED];
static uint8_t norm_packed[MAX_OC * 12];
static gapc_ne16_norm_t norm[MAX_OC];
static uint8_t out_ref[MAX_OUT], out_hw[MAX_OUT];

typedef struct {
    gapc_ne16_ref_job_t ref;
    gapc_ne16_job_t hw;
} pair_t;

/* Fills operands, packs them and builds the oracle job and the hardware
 * job of the same computation. */
static void make(pair_t *p, gapc_ne16_mode_t mode, uint32_t in_h, uint32_t in_w, uint32_t in_c, uint32_t out_c,
                 uint32_t stride, const uint32_t pad[4], uint8_t scale_bits, gapc_ne16_out_t out_type, uint32_t extra)
{
    uint32_t k = mode == GAPC_NE16_CONV3X3 || mode == GAPC_NE16_DW3X3 ? 3 : 1;
    int lin = mode == GAPC_NE16_LINEAR, dw = mode == GAPC_NE16_DW3X3;
    uint32_t out_h = lin ? 1 : (in_h + pad[0] + pad[2] - k) / stride + 1;
    uint32_t out_w = lin ? 1 : (in_w + pad[1] + pad[3] - k) / stride + 1;
    size_t n_in = lin ? in_c : (size_t)in_h * in_w * in_c;
    size_t per = (size_t)k * k * (dw ? 1 : in_c);
    for (size_t i = 0; i < n_in; i++) in_u8[i] = (uint8_t)range(0, 255);
    for (size_t i = 0; i < per * out_c; i++) w_i8[i] = (int8_t)range(-128, 127);
    uint32_t max = scale_bits == 8 ? 0xFFu : scale_bits == 16 ? 0xFFFFu : 0xFFFFFFFFu;
    for (uint32_t c = 0; c < out_c; c++) {
        norm[c].scale = scale_bits == 32 ? next() : next() % (max + 1u);
        norm[c].scale_bits = scale_bits;
        norm[c].shift = (uint8_t)range(0, 31);
        norm[c].has_bias = 1;
        norm[c].bias = (int32_t)next();
        norm[c].out = out_type;
    }
    uint32_t slot = gapc_ne16_weight_slot_bytes(mode, in_c) + extra;
    gapc_ne16_pack_weights(mode, w_i8, in_c, out_c, slot, w_packed);
    CHECK_EQ_INT(gapc_ne16_pack_norm(norm, out_c, scale_bits, norm_packed), GAPC_NE16_OK);
    gapc_ne16_ref_job_t r = {mode,   in_u8,  w_i8,   norm,   out_ref, lin ? 1 : in_h, lin ? 1 : in_w, in_c, out_h,
                             out_w,  out_c,  stride, pad[0], pad[1],  pad[2],         pad[3],         0,    0};
    r.pad_value = (uint8_t)range(0, 255);
    p->ref = r;
    gapc_ne16_job_t h = {mode,   in_u8,  w_packed, norm_packed, out_hw,      in_h,       in_w,      in_c,
                         out_h,  out_w,  out_c,    stride,      pad[0],      pad[1],     pad[2],    pad[3],
                         r.pad_value, slot, scale_bits, out_type};
    p->hw = h;
}

static size_t out_bytes(const pair_t *p)
{
    return (size_t)p->ref.out_h * p->ref.out_w * p->ref.out_c;
}

/* Runs both; returns 1 if the register path equals the oracle. */
static int run_both(const pair_t *p, int *hw_status)
{
    size_t n = out_bytes(p);
    memset(out_ref, 0xA5, n);
    memset(out_hw, 0x5A, n);
    CHECK_EQ_INT(gapc_ne16_ref_run(&p->ref), GAPC_NE16_OK);
    int rc = gapc_ne16_enqueue(1, &p->hw);
    int rw = gapc_ne16_wait(1);
    *hw_status = rc != GAPC_NE16_OK ? rc : rw;
    return memcmp(out_ref, out_hw, n) == 0;
}

TEST(ne16_register_path_equals_oracle_on_random_jobs)
{
    static const gapc_ne16_mode_t modes[] = {GAPC_NE16_CONV3X3, GAPC_NE16_CONV3X3, GAPC_NE16_DW3X3,
                                             GAPC_NE16_CONV1X1, GAPC_NE16_LINEAR};
    static const uint8_t bits[] = {8, 16, 32};
    int per_mode[4] = {0}, strided = 0, bad = 0;
    for (int t = 0; t < 240; t++) {
        gapc_ne16_mode_t mode = modes[next() % 5u];
        uint32_t k = mode == GAPC_NE16_CONV3X3 || mode == GAPC_NE16_DW3X3 ? 3 : 1;
        uint32_t stride = k == 3 && next() % 2u ? 2 : 1;
        uint32_t pad[4] = {0, 0, 0, 0};
        if (k == 3) {
            for (int i = 0; i < 4; i++) pad[i] = next() % 2u;
        }
        uint32_t in_h = (uint32_t)range(k == 3 ? 3 : 1, 11), in_w = (uint32_t)range(k == 3 ? 3 : 1, 11);
        uint32_t in_c = (uint32_t)range(1, mode == GAPC_NE16_LINEAR ? 48 : 40);
        uint32_t out_c = mode == GAPC_NE16_DW3X3 ? in_c : (uint32_t)range(1, 70);
        if (mode == GAPC_NE16_DW3X3) {
            in_c = out_c = (uint32_t)range(1, 47);
        }
        pair_t p;
        make(&p, mode, in_h, in_w, in_c, out_c, stride, pad, bits[next() % 3u],
             next() % 2u ? GAPC_NE16_OUT_U8 : GAPC_NE16_OUT_S8, next() % 3u == 0 ? 8u : 0u);
        int st;
        if (!run_both(&p, &st) || st != GAPC_NE16_OK) {
            if (bad++ < 5) {
                printf("  case %d: mode %d %ux%ux%u -> %ux%ux%u stride %u pad %u%u%u%u status %d differs\n", t,
                       (int)mode, (unsigned)in_h, (unsigned)in_w, (unsigned)in_c, (unsigned)p.ref.out_h,
                       (unsigned)p.ref.out_w, (unsigned)out_c, (unsigned)stride, (unsigned)pad[0], (unsigned)pad[1],
                       (unsigned)pad[2], (unsigned)pad[3], st);
            }
        }
        per_mode[mode]++;
        strided += stride == 2;
    }
    CHECK_EQ_INT(bad, 0);
    /* Every mode and stride 2 were drawn. */
    for (int m = 0; m < 4; m++) CHECK(per_mode[m] > 10);
    CHECK(strided > 20);
}

/* Tasks are one per output-channel subtile (32, depthwise 16), and for
 * stride 2 one per 2x2 output block. */
TEST(ne16_driver_splits_jobs_into_hardware_tasks)
{
    uint32_t pad1[4] = {1, 1, 1, 1}, pad0[4] = {0, 0, 0, 0};
    pair_t p;
    int st;
    make(&p, GAPC_NE16_CONV3X3, 7, 5, 20, 70, 1, pad1, 16, GAPC_NE16_OUT_S8, 0);
    uint32_t before = gapc_ne16_host_tasks();
    CHECK(run_both(&p, &st));
    CHECK_EQ_INT(gapc_ne16_host_tasks() - before, 3); /* 70 = 32 + 32 + 6 */
    make(&p, GAPC_NE16_DW3X3, 6, 6, 40, 40, 2, pad1, 8, GAPC_NE16_OUT_U8, 0);
    before = gapc_ne16_host_tasks();
    CHECK(run_both(&p, &st));
    /* 3 channel subtiles x (3x3 outputs in 2x2 blocks: 2 x 2 blocks) */
    CHECK_EQ_INT(gapc_ne16_host_tasks() - before, 3 * 4);
    make(&p, GAPC_NE16_CONV1X1, 4, 4, 16, 32, 1, pad0, 32, GAPC_NE16_OUT_S8, 0);
    before = gapc_ne16_host_tasks();
    CHECK(run_both(&p, &st));
    CHECK_EQ_INT(gapc_ne16_host_tasks() - before, 1);
}

/* The packed layout is the documented one: channel o, input channel i,
 * tap t, bit b of w+128 is bit (i%8) of byte
 * o*slot + (i/16)*8*taps*2 + (b*taps + t)*2 + (i%16)/8. */
TEST(ne16_weight_layout_is_bit_planes)
{
    int8_t w[2 * 9 * 20];
    for (size_t i = 0; i < sizeof w; i++) w[i] = (int8_t)range(-128, 127);
    uint32_t slot = gapc_ne16_weight_slot_bytes(GAPC_NE16_CONV3X3, 20);
    CHECK_EQ_INT(slot, 2 * 8 * 9 * 2);
    gapc_ne16_pack_weights(GAPC_NE16_CONV3X3, w, 20, 2, slot, w_packed);
    int wrong = 0;
    for (uint32_t o = 0; o < 2; o++)
        for (uint32_t t = 0; t < 9; t++)
            for (uint32_t i = 0; i < 20; i++) {
                uint32_t u = (uint32_t)(w[(o * 9 + t) * 20 + i] + 128), got = 0;
                for (uint32_t b = 0; b < 8; b++) {
                    uint8_t byte = w_packed[o * slot + (i / 16) * 144 + (b * 9 + t) * 2 + (i % 16) / 8];
                    got |= (uint32_t)((byte >> (i % 8)) & 1u) << b;
                }
                wrong += got != u;
            }
    CHECK_EQ_INT(wrong, 0);
    /* Padding lanes (input channels 20..31) are zero. */
    CHECK_EQ_INT(w_packed[144 + 1] >> 4, 0);
}

/* A job whose outputs are all exactly 0 (inputs 1, weights 0, scale 1,
 * shift 0, bias 0): one flipped weight bit must show. */
TEST(ne16_corrupted_weight_bit_disagrees)
{
    uint32_t pad0[4] = {0, 0, 0, 0};
    pair_t p;
    int st;
    make(&p, GAPC_NE16_CONV1X1, 2, 2, 20, 5, 1, pad0, 8, GAPC_NE16_OUT_S8, 0);
    memset(in_u8, 1, 2 * 2 * 20);
    memset(w_i8, 0, 5 * 20);
    for (int c = 0; c < 5; c++) norm[c] = (gapc_ne16_norm_t){1, 8, 0, 1, 0, GAPC_NE16_OUT_S8};
    gapc_ne16_pack_weights(GAPC_NE16_CONV1X1, w_i8, 20, 5, p.hw.w_stride, w_packed);
    CHECK_EQ_INT(gapc_ne16_pack_norm(norm, 5, 8, norm_packed), 0);
    CHECK(run_both(&p, &st));
    CHECK_EQ_INT(st, GAPC_NE16_OK);
    /* Bit 0 of w+128 for output channel 2, input channel 17. */
    w_packed[2 * p.hw.w_stride + 1 * 16 + 0 * 2 + (17 % 16) / 8] ^= 1u << (17 % 8);
    CHECK(!run_both(&p, &st));
    CHECK_EQ_INT((int8_t)out_hw[2], 1);
    CHECK_EQ_INT((int8_t)out_ref[2], 0);
}

static uint32_t flip_mask;
static void flip_conf0(uint32_t *regs)
{
    regs[23] ^= flip_mask;
}

/* A wrong CONFIG0 bit between programming and execution shows: QUANT_RECT
 * (ReLU instead of int8), STRIDED_2X2 cleared, and an unmodeled STREAMIN
 * is refused. */
TEST(ne16_wrong_config_bit_disagrees)
{
    uint32_t pad1[4] = {1, 1, 1, 1};
    pair_t p;
    int st;
    make(&p, GAPC_NE16_CONV3X3, 5, 5, 8, 8, 1, pad1, 16, GAPC_NE16_OUT_S8, 0);
    /* Make most outputs negative: a large negative bias. */
    for (int c = 0; c < 8; c++) norm[c] = (gapc_ne16_norm_t){3, 16, 4, 1, -4000000, GAPC_NE16_OUT_S8};
    CHECK_EQ_INT(gapc_ne16_pack_norm(norm, 8, 16, norm_packed), 0);
    CHECK(run_both(&p, &st));
    gapc_ne16_host_set_tamper(flip_conf0);
    flip_mask = 1u << 23; /* QUANT_RECT */
    CHECK(!run_both(&p, &st));
    CHECK_EQ_INT(st, GAPC_NE16_OK);
    flip_mask = 1u << 14; /* STREAMIN: not modeled */
    CHECK(!run_both(&p, &st));
    CHECK_EQ_INT(st, GAPC_NE16_BAD_REGS);
    gapc_ne16_host_set_tamper(NULL);
    make(&p, GAPC_NE16_CONV3X3, 8, 8, 8, 8, 2, pad1, 8, GAPC_NE16_OUT_U8, 0);
    CHECK(run_both(&p, &st));
    gapc_ne16_host_set_tamper(flip_conf0);
    flip_mask = 1u << 8; /* STRIDED_2X2 */
    CHECK(!run_both(&p, &st));
    gapc_ne16_host_set_tamper(NULL);
    CHECK(run_both(&p, &st));
}

TEST(ne16_driver_refuses)
{
    uint32_t pad1[4] = {1, 1, 1, 1};
    pair_t p;
    make(&p, GAPC_NE16_CONV3X3, 4, 4, 16, 16, 1, pad1, 8, GAPC_NE16_OUT_S8, 0);
    CHECK_EQ_INT(gapc_ne16_check(&p.hw), GAPC_NE16_OK);
    CHECK_EQ_INT(gapc_ne16_enqueue(2, &p.hw), GAPC_NE16_BAD_SLOT);
    CHECK_EQ_INT(gapc_ne16_enqueue(0, &p.hw), GAPC_NE16_OK);
    CHECK_EQ_INT(gapc_ne16_enqueue(0, &p.hw), GAPC_NE16_SLOT_BUSY);
    CHECK_EQ_INT(gapc_ne16_wait(0), GAPC_NE16_OK);
    gapc_ne16_job_t j = p.hw;
    j.w_stride -= 1;
    CHECK_EQ_INT(gapc_ne16_enqueue(0, &j), GAPC_NE16_BAD_SHAPE);
    j = p.hw;
    j.scale_bits = 12;
    CHECK_EQ_INT(gapc_ne16_enqueue(0, &j), GAPC_NE16_BAD_NORM);
    j = p.hw;
    j.stride = 2;
    CHECK_EQ_INT(gapc_ne16_enqueue(0, &j), GAPC_NE16_BAD_SHAPE);
    static uint8_t unknown[16 * 16];
    j = p.hw;
    j.out = unknown; /* not a region the NE16 bus reaches */
    CHECK_EQ_INT(gapc_ne16_enqueue(0, &j), GAPC_NE16_BAD_ADDR);
}

int main(void)
{
    gapc_host_register_region("ne16-in", GAPC_LEVEL_L1, in_u8, sizeof in_u8);
    gapc_host_register_region("ne16-w", GAPC_LEVEL_L1, w_packed, sizeof w_packed);
    gapc_host_register_region("ne16-norm", GAPC_LEVEL_L1, norm_packed, sizeof norm_packed);
    gapc_host_register_region("ne16-out", GAPC_LEVEL_L1, out_hw, sizeof out_hw);
    RUN(ne16_register_path_equals_oracle_on_random_jobs);
    RUN(ne16_driver_splits_jobs_into_hardware_tasks);
    RUN(ne16_weight_layout_is_bit_planes);
    RUN(ne16_corrupted_weight_bit_disagrees);
    RUN(ne16_wrong_config_bit_disagrees);
    RUN(ne16_driver_refuses);
    return gapc_test_summary("test_ne16");
}
