/* Kernel tests: hand-computed int8 cases, NE16 host model against the
 * cluster conv, f16 kernels against the numerics functions, and core-count
 * independence (1, 2, 3 and 8 cores give the same bytes). */
#include "gapc_kernels.h"
#include "gapc_test.h"
#include "pmsis_host.h"

#include <string.h>

static const gapc_requant_t RQ1 = {1, 0, 0, -128, 127}; /* identity, int8 */

static void run_on(int cores, void (*k)(void *), void *args)
{
    if (cores == 0) {
        k(args); /* outside a fork: all rows on "core 0 of 1" */
    } else {
        pi_cl_team_fork(cores, k, args);
    }
}

static const int CORE_COUNTS[] = {0, 1, 2, 3, 8};
#define N_COUNTS 5

/* 4x4 input 1..16, 3x3 ones, pad 1: sums of each 3x3 neighbourhood. */
TEST(conv3x3_on_4x4_hand_computed)
{
    int8_t x[16], w[9], y[16];
    for (int i = 0; i < 16; i++) x[i] = (int8_t)(i + 1);
    for (int i = 0; i < 9; i++) w[i] = 1;
    /* scale 1, shift 1: round half up of sum/2. */
    gapc_requant_t rq = {1, 1, 0, -128, 127};
    static const int8_t want[16] = {7, 12, 15, 11, 17, 27, 32, 23, 29, 45, 50, 35, 23, 36, 39, 27};
    for (int c = 0; c < N_COUNTS; c++) {
        memset(y, 0x55, sizeof y);
        gapc_conv_i8_args_t a = {x, w, NULL, &rq, y, 4, 4, 1, 4, 4, 1, 3, 3, 1, 1, 1, 1, 1, 1, 1, 0, GAPC_S8, GAPC_S8};
        run_on(CORE_COUNTS[c], gapc_conv_i8, &a);
        CHECK(memcmp(y, want, 16) == 0);
    }
    /* Stride 2: outputs at (0,0), (0,2), (2,0), (2,2). */
    gapc_conv_i8_args_t a = {x, w, NULL, &rq, y, 4, 4, 1, 2, 2, 1, 3, 3, 2, 2, 1, 1, 1, 1, 1, 0, GAPC_S8, GAPC_S8};
    pi_cl_team_fork(8, gapc_conv_i8, &a);
    static const int8_t want2[4] = {7, 15, 29, 50};
    CHECK(memcmp(y, want2, 4) == 0);
    /* Padding with a non-zero value and a bias. */
    int32_t bias = -10;
    gapc_conv_i8_args_t b = {x, w, &bias, &RQ1, y, 4, 4, 1, 4, 4, 1, 3, 3, 1, 1, 1, 1, 1, 1, 1, -2, GAPC_S8, GAPC_S8};
    pi_cl_team_fork(2, gapc_conv_i8, &b);
    CHECK_EQ_INT(y[0], 14 + 5 * (-2) - 10); /* 5 padded taps read -2 */
    CHECK_EQ_INT(y[5], 54 - 10);
}

TEST(depthwise_hand_computed)
{
    /* 3x3x2 input: channel 0 = 1..9, channel 1 = 10 everywhere. */
    int8_t x[18], y[2];
    for (int p = 0; p < 9; p++) {
        x[2 * p] = (int8_t)(p + 1);
        x[2 * p + 1] = 10;
    }
    int8_t w[18] = {1, 0, -1, 2, 0, -2, 1, 0, -1, 1, 1, 1, 1, 1, 1, 1, 1, 1};
    gapc_requant_t rq[2] = {RQ1, RQ1};
    gapc_conv_i8_args_t a = {x, w, NULL, rq, y, 3, 3, 2, 1, 1, 2, 3, 3, 1, 1, 1, 1, 0, 0, 2, 0, GAPC_S8, GAPC_S8};
    pi_cl_team_fork(8, gapc_conv_i8, &a);
    CHECK_EQ_INT(y[0], 1 - 3 + 8 - 12 + 7 - 9); /* -8 */
    CHECK_EQ_INT(y[1], 90);
}

TEST(fc_hand_computed)
{
    int8_t x[6] = {1, 2, 3, -1, 0, 4};
    int8_t w[6] = {1, 1, 1, 2, -1, 0};
    int32_t bias[2] = {10, -5};
    gapc_requant_t rq[2] = {RQ1, {1, 0, 3, -128, 127}};
    int8_t y[4];
    for (int c = 0; c < N_COUNTS; c++) {
        gapc_fc_i8_args_t a = {x, w, bias, rq, y, 2, 3, 2, GAPC_S8, GAPC_S8};
        run_on(CORE_COUNTS[c], gapc_fc_i8, &a);
        CHECK_EQ_INT(y[0], 16);
        CHECK_EQ_INT(y[1], -2);
        CHECK_EQ_INT(y[2], 13);
        CHECK_EQ_INT(y[3], -4);
    }
    /* uint8 input, uint8 ReLU output: 200·1 + 100·(-1) = 100; 0·... */
    uint8_t xu[2] = {200, 100};
    int8_t wu[4] = {1, -1, -1, 0};
    gapc_requant_t rqu[2] = {{1, 0, 0, 0, 255}, {1, 0, 0, 0, 255}};
    uint8_t yu[2];
    gapc_fc_i8_args_t b = {xu, wu, NULL, rqu, yu, 1, 2, 2, GAPC_U8, GAPC_U8};
    pi_cl_team_fork(2, gapc_fc_i8, &b);
    CHECK_EQ_INT(yu[0], 100);
    CHECK_EQ_INT(yu[1], 0);
}

TEST(pools_hand_computed)
{
    int8_t x[16], y[4];
    for (int i = 0; i < 16; i++) x[i] = (int8_t)(i + 1);
    gapc_pool_i8_args_t a = {x, y, 4, 4, 1, 2, 2, 2, 2, 2, 2, 0, 0, GAPC_POOL_MAX, 0, NULL, NULL};
    pi_cl_team_fork(3, gapc_pool_i8, &a);
    static const int8_t want_max[4] = {6, 8, 14, 16};
    CHECK(memcmp(y, want_max, 4) == 0);
    gapc_requant_t quarter = {1, 2, 0, -128, 127};
    a.kind = GAPC_POOL_AVG;
    a.rq = &quarter;
    pi_cl_team_fork(3, gapc_pool_i8, &a);
    /* Sums 14, 22, 46, 54 over 4: 3.5 -> 4, 5.5 -> 6, 11.5 -> 12, 13.5 -> 14 (half up). */
    static const int8_t want_avg[4] = {4, 6, 12, 14};
    CHECK(memcmp(y, want_avg, 4) == 0);
    /* count_include_pad = 0: 3x3 window, pad 1 on a 2x2 input covers the
     * 4 elements everywhere; multiplier chosen per count. */
    int8_t x2[4] = {4, 8, 12, 16}, y2[4];
    gapc_requant_t by_count[10];
    for (int i = 0; i < 10; i++) by_count[i] = RQ1;
    by_count[4] = quarter;
    gapc_pool_i8_args_t b = {x2, y2, 2, 2, 1, 2, 2, 3, 3, 1, 1, 1, 1, GAPC_POOL_AVG, 0, NULL, by_count};
    pi_cl_team_fork(8, gapc_pool_i8, &b);
    for (int i = 0; i < 4; i++) CHECK_EQ_INT(y2[i], 10);
}

TEST(residual_add_with_two_scales)
{
    int8_t a[3] = {10, -20, 100}, b[3] = {5, 5, -100}, y[3];
    /* (3a + b) / 2, half up. */
    gapc_add_i8_args_t args = {a, b, y, 3, {3, 1, 1, 0, 0, 0, -128, 127}};
    pi_cl_team_fork(2, gapc_add_i8_kernel, &args);
    CHECK_EQ_INT(y[0], 18);
    CHECK_EQ_INT(y[1], -27);
    CHECK_EQ_INT(y[2], 100);
    args.p.zero_out = -1;
    args.p.zero_a = 2; /* (3(a-2) + b)/2 - 1 */
    pi_cl_team_fork(8, gapc_add_i8_kernel, &args);
    CHECK_EQ_INT(y[0], 14);
    CHECK_EQ_INT(y[1], -31);
    CHECK_EQ_INT(y[2], 96);
    args.p.qmin = -1; /* ReLU at the output zero point */
    pi_cl_team_fork(8, gapc_add_i8_kernel, &args);
    CHECK_EQ_INT(y[1], -1);

    /* Broadcast: a [2,1,3] + b [2,1] -> [2,2,3], each element as gapc_add_i8. */
    int8_t ba[6] = {10, -20, 100, 1, 2, 3}, bb[2] = {5, -7}, by[12];
    gapc_add_i8_bcast_args_t bc = {ba, bb, by, {3, {2, 2, 3}, {3, 0, 1}, {0, 1, 0}}, args.p};
    for (int cores = 1; cores <= 8; cores += 7) {
        for (int i = 0; i < 12; i++) by[i] = 0x55;
        pi_cl_team_fork(cores, gapc_add_i8_bcast_kernel, &bc);
        for (int i = 0; i < 2; i++)
            for (int j = 0; j < 2; j++)
                for (int k = 0; k < 3; k++)
                    CHECK_EQ_INT(by[(i * 2 + j) * 3 + k], gapc_add_i8(ba[i * 3 + k], bb[j], &args.p));
    }
}

TEST(concat_requant_into_channel_slice)
{
    int8_t x[4] = {4, 6, -2, 10};
    int8_t y[6] = {77, 0, 0, 77, 0, 0};
    gapc_concat_i8_args_t a = {x, y, 2, 2, 3, 1, 2, {1, 1, 0, -128, 127}};
    pi_cl_team_fork(8, gapc_concat_i8, &a);
    static const int8_t want[6] = {77, 1, 2, 77, -2, 4};
    CHECK(memcmp(y, want, 6) == 0);
}

/* Table lookup over all 256 inputs, split over 3 and 8 cores, in place too. */
TEST(lut_i8_maps_every_byte)
{
    gapc_lut_i8_args_t a;
    int8_t x[256], y[256];
    for (int i = 0; i < 256; i++) {
        x[i] = (int8_t)(i - 128);
        a.table[i] = (int8_t)(127 - i); /* y = -1 - x */
    }
    a.x = x;
    a.y = y;
    a.n = 256;
    pi_cl_team_fork(3, gapc_lut_i8, &a);
    for (int i = 0; i < 256; i++) {
        CHECK_EQ_INT(y[i], -1 - x[i]);
    }
    a.x = x;
    a.y = x; /* in place */
    pi_cl_team_fork(8, gapc_lut_i8, &a);
    CHECK(memcmp(x, y, 256) == 0);
}

/* Deterministic bytes for the larger cases. */
static uint32_t lcg_state = 12345;
static int32_t lcg_range(int32_t lo, int32_t hi)
{
    lcg_state = lcg_state * 1664525u + 1013904223u;
    return lo + (int32_t)((lcg_state >> 8) % (uint32_t)(hi - lo + 1));
}

#define H 6
#define W 5
#define CI 16
#define CO 8

/* NE16 job on x + 128 with the folded, signed-input-corrected bias equals
 * the cluster int8 conv on x, for 3x3 (stride 1 and 2), depthwise 3x3, 1x1
 * and linear, int8 and uint8 (ReLU) outputs. */
TEST(ne16_oracle_equals_cluster_conv)
{
    static int8_t x[H * W * CI], w[CO * 9 * CI], wdw[CI * 9];
    static uint8_t xu[H * W * CI];
    static int8_t yc[H * W * CI];
    static uint8_t yn[H * W * CI];
    int32_t bias[CI];
    for (size_t i = 0; i < sizeof x; i++) x[i] = (int8_t)lcg_range(-128, 127);
    for (size_t i = 0; i < sizeof w; i++) w[i] = (int8_t)lcg_range(-128, 127);
    for (size_t i = 0; i < sizeof wdw; i++) wdw[i] = (int8_t)lcg_range(-128, 127);
    for (int i = 0; i < CI; i++) bias[i] = lcg_range(-20000, 20000);
    gapc_ne16_shift_input(x, xu, sizeof x);

    struct {
        gapc_ne16_mode_t mode;
        uint32_t k, stride, pad, out_c;
        int unsigned_out;
    } cases[] = {
        {GAPC_NE16_CONV3X3, 3, 1, 1, CO, 0}, {GAPC_NE16_CONV3X3, 3, 2, 1, CO, 1},
        {GAPC_NE16_CONV3X3, 3, 1, 0, CO, 0}, {GAPC_NE16_DW3X3, 3, 1, 1, CI, 0},
        {GAPC_NE16_DW3X3, 3, 2, 1, CI, 1},   {GAPC_NE16_CONV1X1, 1, 1, 0, CO, 1},
        {GAPC_NE16_LINEAR, 1, 1, 0, CO, 0},
    };
    for (size_t t = 0; t < sizeof cases / sizeof cases[0]; t++) {
        int dw = cases[t].mode == GAPC_NE16_DW3X3;
        int lin = cases[t].mode == GAPC_NE16_LINEAR;
        uint32_t k = cases[t].k, s = cases[t].stride, pad = cases[t].pad, oc = cases[t].out_c;
        uint32_t in_h = lin ? 1 : H, in_w = lin ? 1 : W;
        uint32_t out_h = (in_h + 2 * pad - k) / s + 1, out_w = (in_w + 2 * pad - k) / s + 1;
        uint32_t icw = dw ? 1 : CI;
        const int8_t *wt = dw ? wdw : w;
        gapc_requant_t rq[CI];
        gapc_ne16_norm_t norm[CI];
        int32_t nbias[CI];
        for (uint32_t o = 0; o < oc; o++) {
            int32_t sum = 0;
            for (uint32_t i = 0; i < k * k * icw; i++) sum += wt[o * k * k * icw + i];
            /* NE16 sees x + 128 everywhere, padding included (pad_value 128 =
             * cluster pad 0), so the correction uses the full filter sum. */
            nbias[o] = gapc_ne16_signed_input_bias(bias[o], sum);
            int32_t zp = cases[t].unsigned_out ? 0 : (int32_t)o - 4;
            rq[o] = (gapc_requant_t){(uint32_t)(100 + 9 * o), (uint8_t)(13 + o % 3), zp,
                                     cases[t].unsigned_out ? 0 : -128, cases[t].unsigned_out ? 255 : 127};
            CHECK_EQ_INT(gapc_ne16_fold(nbias[o], &rq[o], 8, &norm[o]), 0);
            /* |acc| <= 144 taps x 255 x 128 = 4700160: folding is exact. */
            CHECK(gapc_ne16_fits_without_wrap(-4700160, 4700160, &norm[o]));
        }
        gapc_conv_i8_args_t c = {x, wt, bias, rq, yc, in_h, in_w, lin ? CI : CI, out_h, out_w, oc, k, k, s, s, 1, 1,
                                 pad, pad, dw ? CI : 1, 0, GAPC_S8, cases[t].unsigned_out ? GAPC_U8 : GAPC_S8};
        pi_cl_team_fork(8, gapc_conv_i8, &c);
        gapc_ne16_ref_job_t j = {cases[t].mode, xu, wt, norm, yn, in_h, in_w, CI, out_h, out_w, oc, s, pad, pad, 0, 0, 128, 0};
        /* Bottom/right padding NE16 needs to give exactly out_h x out_w. */
        j.pad_bottom = (out_h - 1) * s + k - in_h - pad;
        j.pad_right = (out_w - 1) * s + k - in_w - pad;
        CHECK_EQ_INT(gapc_ne16_ref_run(&j), GAPC_NE16_OK);
        size_t n = (size_t)out_h * out_w * oc;
        CHECK(memcmp(yc, yn, n) == 0);
        if (memcmp(yc, yn, n) != 0) printf("  NE16 case %zu differs from the cluster conv\n", t);
    }
}

TEST(ne16_refuses_what_it_cannot_do)
{
    static uint8_t xu[4 * 4 * 16];
    static int8_t w[16 * 16 * 9], y[4 * 4 * 16];
    gapc_ne16_norm_t norm[16];
    for (int i = 0; i < 16; i++) norm[i] = (gapc_ne16_norm_t){1, 8, 0, 0, 0, GAPC_NE16_OUT_S8};
    gapc_ne16_ref_job_t j = {GAPC_NE16_CONV3X3, xu, w, norm, y, 4, 4, 16, 4, 4, 16, 1, 1, 1, 1, 1, 0, 0};
    CHECK_EQ_INT(gapc_ne16_ref_check(&j), GAPC_NE16_OK);
    j.stride = 3;
    CHECK_EQ_INT(gapc_ne16_ref_run(&j), GAPC_NE16_BAD_STRIDE);
    j.stride = 1;
    j.pad_top = 2;
    CHECK_EQ_INT(gapc_ne16_ref_check(&j), GAPC_NE16_BAD_PADDING);
    j.pad_top = 1;
    j.out_h = 5;
    CHECK_EQ_INT(gapc_ne16_ref_check(&j), GAPC_NE16_BAD_SHAPE);
    j.out_h = 4;
    norm[3].scale = 256; /* does not fit 8 bits */
    CHECK_EQ_INT(gapc_ne16_ref_check(&j), GAPC_NE16_BAD_NORM);
    norm[3].scale = 1;
    j.mode = GAPC_NE16_CONV1X1;
    j.stride = 2;
    CHECK_EQ_INT(gapc_ne16_ref_check(&j), GAPC_NE16_BAD_STRIDE);
}

/* A random grouped conv with stride, dilation and asymmetric padding gives
 * the same bytes on 1, 2, 3 and 8 cores and outside a fork. */
TEST(conv_results_independent_of_core_count)
{
    enum { IH = 9, IW = 7, IC = 8, OC = 12, G = 4, KH = 3, KW = 2 };
    static int8_t x[IH * IW * IC], w[OC * KH * KW * (IC / G)];
    static uint8_t y[N_COUNTS][5 * 7 * OC];
    int32_t bias[OC];
    gapc_requant_t rq[OC];
    for (size_t i = 0; i < sizeof x; i++) x[i] = (int8_t)lcg_range(-128, 127);
    for (size_t i = 0; i < sizeof w; i++) w[i] = (int8_t)lcg_range(-128, 127);
    for (int o = 0; o < OC; o++) {
        bias[o] = lcg_range(-5000, 5000);
        rq[o] = (gapc_requant_t){(uint32_t)lcg_range(1, 60000), (uint8_t)lcg_range(10, 20), lcg_range(0, 40), 0, 255};
    }
    for (int c = 0; c < N_COUNTS; c++) {
        /* Stride (2, 1), dilation (2, 1), pad top 2, pad value 3; the last rows and column read padding. */
        gapc_conv_i8_args_t a = {x, w, bias, rq, y[c], IH, IW, IC, 5, 7, OC, KH, KW, 2, 1, 2, 1, 2, 0, G, 3,
                                 GAPC_S8, GAPC_U8};
        run_on(CORE_COUNTS[c], gapc_conv_i8, &a);
    }
    for (int c = 1; c < N_COUNTS; c++) CHECK(memcmp(y[0], y[c], sizeof y[0]) == 0);
    /* One element recomputed by hand from the definition: (oy, ox, oc) = (1, 3, 5). */
    uint32_t acc = (uint32_t)bias[5];
    int g = 5 / (OC / G);
    for (int ky = 0; ky < KH; ky++)
        for (int kx = 0; kx < KW; kx++)
            for (int ic = 0; ic < IC / G; ic++) {
                int iy = 1 * 2 + ky * 2 - 2, ix = 3 * 1 + kx * 1 - 0;
                int32_t v = (iy < 0 || iy >= IH || ix >= IW) ? 3 : x[(iy * IW + ix) * IC + g * (IC / G) + ic];
                acc += (uint32_t)(v * w[((5 * KH + ky) * KW + kx) * (IC / G) + ic]);
            }
    CHECK_EQ_INT(y[0][(1 * 7 + 3) * OC + 5], gapc_requantize(gapc_i32_from_u32(acc), &rq[5]));
}

static gapc_f16_t h(float v) { return gapc_f16_from_f32(v); }

TEST(layernorm_and_softmax_kernels_match_numerics)
{
    enum { R = 5, N = 37 };
    static gapc_f16_t x[R * N], y[N_COUNTS][R * N], gamma[N], beta[N], ref[N];
    for (int i = 0; i < R * N; i++) x[i] = h((float)lcg_range(-3000, 3000) * 0.01f);
    for (int i = 0; i < N; i++) {
        gamma[i] = h((float)lcg_range(50, 150) * 0.01f);
        beta[i] = h((float)lcg_range(-100, 100) * 0.01f);
    }
    float eps = gapc_f32_from_bits(0x3727C5ACu);
    for (int c = 0; c < N_COUNTS; c++) {
        gapc_layernorm_f16_args_t a = {x, gamma, beta, y[c], R, N, eps};
        run_on(CORE_COUNTS[c], gapc_layernorm_f16_kernel, &a);
    }
    for (int r = 0; r < R; r++) {
        CHECK_EQ_INT(gapc_layernorm_f16(x + r * N, gamma, beta, eps, N, ref), 0);
        for (int c = 0; c < N_COUNTS; c++) CHECK(memcmp(y[c] + r * N, ref, sizeof ref) == 0);
    }
    for (int c = 0; c < N_COUNTS; c++) {
        gapc_softmax_f16_args_t a = {x, y[c], R, N};
        run_on(CORE_COUNTS[c], gapc_softmax_f16_kernel, &a);
    }
    for (int r = 0; r < R; r++) {
        CHECK_EQ_INT(gapc_softmax_f16(x + r * N, N, ref), 0);
        for (int c = 0; c < N_COUNTS; c++) CHECK(memcmp(y[c] + r * N, ref, sizeof ref) == 0);
    }
    /* Hand values: layernorm of [1, 3] (eps 0) is [-1, 1]; softmax of [0, 0] is [0.5, 0.5]. */
    gapc_f16_t two[2] = {h(1.0f), h(3.0f)}, ones[2] = {h(1.0f), h(1.0f)}, zeros[2] = {0, 0}, out[2];
    gapc_layernorm_f16_args_t ln = {two, ones, zeros, out, 1, 2, 0.0f};
    pi_cl_team_fork(8, gapc_layernorm_f16_kernel, &ln);
    CHECK_EQ_INT(out[0], 0xBC00);
    CHECK_EQ_INT(out[1], 0x3C00);
    gapc_softmax_f16_args_t sm = {zeros, out, 1, 2};
    pi_cl_team_fork(8, gapc_softmax_f16_kernel, &sm);
    CHECK_EQ_INT(out[0], 0x3800);
    CHECK_EQ_INT(out[1], 0x3800);
    /* In place. */
    gapc_f16_t inplace[2] = {0, 0};
    gapc_softmax_f16_args_t sm2 = {inplace, inplace, 1, 2};
    pi_cl_team_fork(2, gapc_softmax_f16_kernel, &sm2);
    CHECK_EQ_INT(inplace[0], 0x3800);
}

TEST(fc_f16_matches_linear)
{
    gapc_f16_t x[6] = {h(1), h(2), h(3), h(-1), h(0.5f), h(4)};
    gapc_f16_t w[6] = {h(1), h(1), h(1), h(2), h(-1), h(0.25f)};
    gapc_f16_t b[2] = {h(10), h(-5)}, y[4];
    gapc_fc_f16_args_t a = {x, w, b, y, 2, 3, 2};
    pi_cl_team_fork(8, gapc_fc_f16_kernel, &a);
    CHECK_EQ_INT(y[0], h(16));
    CHECK_EQ_INT(y[1], h(-4.25f)); /* 2·1 - 1·2 + 0.25·3 - 5 */
    CHECK_EQ_INT(y[2], h(13.5f));
    CHECK_EQ_INT(y[3], h(-6.5f)); /* -2 - 0.5 + 1 - 5 */
}

TEST(gather_and_scatter_rows)
{
    gapc_f16_t table[6] = {h(1), h(2), h(3), h(4), h(5), h(6)}, y[8];
    int32_t idx[4] = {2, -1, 0, 5};
    int bad = 0;
    gapc_gather_args_t g = {table, idx, y, 4, 3, 2, 2, &bad};
    pi_cl_team_fork(3, gapc_gather_rows, &g);
    CHECK_EQ_INT(y[0], h(5));
    CHECK_EQ_INT(y[2], h(5));
    CHECK_EQ_INT(y[3], h(6));
    CHECK_EQ_INT(y[4], h(1));
    CHECK_EQ_INT(y[6], 0);
    CHECK_EQ_INT(bad, 1);
    /* Scatter-add with duplicates: y[1] = ((y1 + s0) + s2) in index order,
     * f16-rounded after each add: 2048 + 1 rounds to 2048 twice, whereas
     * adding the two sources first would give 2050. */
    int32_t sidx[4] = {1, 0, 1, 7};
    gapc_f16_t src[4] = {h(1), h(3), h(1), h(9)};
    for (int c = 0; c < N_COUNTS; c++) {
        gapc_f16_t acc[2] = {h(10), h(2048)};
        int sbad = 0;
        gapc_scatter_f16_args_t s = {src, sidx, acc, 4, 2, 1, GAPC_SCATTER_ADD, &sbad};
        run_on(CORE_COUNTS[c], gapc_scatter_f16, &s);
        CHECK_EQ_INT(acc[0], h(13));
        CHECK_EQ_INT(acc[1], h(2048));
        CHECK_EQ_INT(sbad, 1);
    }
    gapc_f16_t mx[2] = {h(2), h(0.5f)};
    gapc_scatter_f16_args_t s = {src, sidx, mx, 3, 2, 1, GAPC_SCATTER_MAX, NULL};
    pi_cl_team_fork(8, gapc_scatter_f16, &s);
    CHECK_EQ_INT(mx[0], h(3));
    CHECK_EQ_INT(mx[1], h(1));
}

/* Broadcast binary: [2,1,4] + [3,1] -> [2,3,4] and a rank-0 left operand,
 * against the index arithmetic written out, on 1, 3 and 8 cores. */
TEST(elementwise_broadcast)
{
    gapc_f16_t a[8], b[3], y[24];
    for (int i = 0; i < 8; i++) a[i] = h((float)i);
    for (int i = 0; i < 3; i++) b[i] = h(0.25f * (float)(i + 1));
    gapc_elementwise_bcast_args_t e = {a, b, y, {3, {2, 3, 4}, {4, 0, 1}, {0, 1, 0}}, GAPC_EW_SUB, GAPC_FT_F16};
    int cores[3] = {1, 3, 8};
    for (int c = 0; c < 3; c++) {
        for (int i = 0; i < 24; i++) y[i] = 0xFFFF;
        pi_cl_team_fork(cores[c], gapc_elementwise_bcast_f16, &e);
        for (int i = 0; i < 2; i++)
            for (int j = 0; j < 3; j++)
                for (int k = 0; k < 4; k++)
                    CHECK_EQ_INT(y[(i * 3 + j) * 4 + k], gapc_sub_f16(a[i * 4 + k], b[j]));
    }
    gapc_f16_t s = h(10);
    gapc_elementwise_bcast_args_t l = {&s, a, y, {2, {2, 4}, {0, 0}, {4, 1}}, GAPC_EW_DIV, GAPC_FT_F16};
    pi_cl_team_fork(8, gapc_elementwise_bcast_f16, &l);
    for (int i = 0; i < 8; i++) CHECK_EQ_INT(y[i], gapc_div_f16(s, a[i]));
    /* A unary op or a bad rank does nothing. */
    y[0] = 0x1234;
    l.op = GAPC_EW_EXP;
    pi_cl_team_fork(8, gapc_elementwise_bcast_f16, &l);
    l.op = GAPC_EW_ADD;
    l.bc.rank = GAPC_EW_MAX_RANK + 1;
    pi_cl_team_fork(8, gapc_elementwise_bcast_f16, &l);
    CHECK_EQ_INT(y[0], 0x1234);
}

/* Reduce [2,3,4] over dims {0, 2} (bits 0b101): windows in row-major order,
 * f32 accumulation, on 1 and 8 cores. */
TEST(reduce_f16_over_axes)
{
    gapc_f16_t x[24], y[3];
    for (int i = 0; i < 24; i++) x[i] = h(0.37f * (float)i - 3.0f);
    gapc_reduce_f16_args_t r = {x, y, 3, {2, 3, 4}, 5u, GAPC_REDUCE_SUM};
    for (int kind = 0; kind < 3; kind++) {
        r.kind = (gapc_reduce_kind_t)kind;
        for (int cores = 1; cores <= 8; cores += 7) {
            pi_cl_team_fork(cores, gapc_reduce_f16, &r);
            for (int j = 0; j < 3; j++) {
                float s = 0.0f, m = gapc_f16_to_f32(x[j * 4]);
                for (int i = 0; i < 2; i++)
                    for (int k = 0; k < 4; k++) {
                        float v = gapc_f16_to_f32(x[(i * 3 + j) * 4 + k]);
                        s = s + v;
                        if (v > m) m = v;
                    }
                float want = kind == GAPC_REDUCE_SUM ? s : kind == GAPC_REDUCE_MEAN ? s * gapc_recip_f32(8.0f) : m;
                CHECK_EQ_INT(y[j], gapc_f16_from_f32(want));
            }
        }
    }
}

/* Softmax over the middle axis of [2,3,4] equals gapc_softmax_f16 of each
 * gathered column. */
TEST(softmax_f16_over_an_inner_axis)
{
    gapc_f16_t x[24], y[24], col[3], want[3];
    for (int i = 0; i < 24; i++) x[i] = h(0.5f * (float)((i * 7) % 11) - 2.0f);
    gapc_softmax_axis_f16_args_t a = {x, y, 2, 3, 4};
    pi_cl_team_fork(8, gapc_softmax_axis_f16_kernel, &a);
    for (int o = 0; o < 2; o++)
        for (int i = 0; i < 4; i++) {
            for (int t = 0; t < 3; t++) col[t] = x[(o * 3 + t) * 4 + i];
            CHECK(gapc_softmax_f16(col, 3, want) == 0);
            for (int t = 0; t < 3; t++) CHECK_EQ_INT(y[(o * 3 + t) * 4 + i], want[t]);
        }
    /* In place on 3 cores gives the same bits. */
    pi_cl_team_fork(3, gapc_softmax_axis_f16_kernel, &(gapc_softmax_axis_f16_args_t){x, x, 2, 3, 4});
    for (int i = 0; i < 24; i++) CHECK_EQ_INT(x[i], y[i]);
}

/* BatchNorm [4 pixels][3 channels] against the contract written out. */
TEST(batchnorm_f16_per_channel)
{
    gapc_f16_t x[12], y[12];
    gapc_f16_t sc[3] = {h(1), h(0.5f), h(-2)}, bi[3] = {h(0), h(1), h(0.25f)};
    gapc_f16_t mu[3] = {h(0.5f), h(-1), h(0)}, va[3] = {h(1), h(4), h(0.01f)};
    for (int i = 0; i < 12; i++) x[i] = h(0.3f * (float)i - 1.0f);
    gapc_batchnorm_f16_args_t a = {x, sc, bi, mu, va, y, 4, 3, 1e-5f};
    pi_cl_team_fork(8, gapc_batchnorm_f16_kernel, &a);
    for (int i = 0; i < 12; i++) {
        int c = i % 3;
        float k = gapc_f16_to_f32(sc[c]) * gapc_rsqrt_f32(gapc_f16_to_f32(va[c]) + 1e-5f);
        float b = gapc_f16_to_f32(bi[c]) - gapc_f16_to_f32(mu[c]) * k;
        CHECK_EQ_INT(y[i], gapc_f16_from_f32(gapc_f16_to_f32(x[i]) * k + b));
    }
    CHECK_EQ_INT(y[0], h(-1.5f)); /* (-1 - 0.5) * 1/sqrt(1) within f16 */
}

TEST(elementwise_and_conversions)
{
    gapc_f16_t a[4] = {h(1), h(2), h(0), h(-3)}, b[2] = {h(2), h(0.5f)}, y[4];
    gapc_elementwise_args_t e = {a, b, y, 4, 2, GAPC_EW_MUL, GAPC_FT_F16};
    pi_cl_team_fork(3, gapc_elementwise_f16, &e);
    CHECK_EQ_INT(y[0], h(2));
    CHECK_EQ_INT(y[1], h(1));
    CHECK_EQ_INT(y[2], 0);
    CHECK_EQ_INT(y[3], h(-1.5f));
    e.op = GAPC_EW_SIGMOID;
    pi_cl_team_fork(8, gapc_elementwise_f16, &e);
    CHECK_EQ_INT(y[2], 0x3800);
    for (int i = 0; i < 4; i++) CHECK_EQ_INT(y[i], gapc_sigmoid_f16(a[i]));
    e.op = GAPC_EW_EXP;
    pi_cl_team_fork(8, gapc_elementwise_f16, &e);
    CHECK_EQ_INT(y[2], 0x3C00);
    e.op = GAPC_EW_DIV;
    e.b_len = 0;
    gapc_f16_t d[4] = {h(2), h(0), h(0), h(2)};
    e.b = d;
    pi_cl_team_fork(8, gapc_elementwise_f16, &e);
    CHECK_EQ_INT(y[1], 0x7C00); /* 2/0 = inf */
    CHECK_EQ_INT(y[2], GAPC_F16_CANONICAL_NAN); /* 0/0 */
    uint16_t ba[2] = {0x3F80, 0x4040}, bb[2] = {0x3F80, 0x3F80}, by[2]; /* bf16 1, 3 */
    gapc_elementwise_args_t eb = {ba, bb, by, 2, 2, GAPC_EW_ADD, GAPC_FT_BF16};
    pi_cl_team_fork(2, gapc_elementwise_f16, &eb);
    CHECK_EQ_INT(by[0], 0x4000);
    CHECK_EQ_INT(by[1], 0x4080);

    /* Sqrt = x * rsqrt(x) rounded once, 0 stays 0; square = x * x. */
    gapc_f16_t sq[4] = {h(4), h(0), h(2), h(-3)};
    gapc_elementwise_args_t es = {sq, NULL, y, 4, 0, GAPC_EW_SQRT, GAPC_FT_F16};
    pi_cl_team_fork(8, gapc_elementwise_f16, &es);
    CHECK_EQ_INT(y[0], h(2));
    CHECK_EQ_INT(y[1], 0);
    CHECK_EQ_INT(y[2], gapc_f16_from_f32(2.0f * gapc_rsqrt_f32(2.0f)));
    CHECK((y[3] & 0x7C00) == 0x7C00 && (y[3] & 0x03FF) != 0); /* sqrt(-3) is NaN */
    es.op = GAPC_EW_SQUARE;
    pi_cl_team_fork(3, gapc_elementwise_f16, &es);
    CHECK_EQ_INT(y[0], h(16));
    CHECK_EQ_INT(y[3], h(9));

    int8_t q[3] = {-3, 127, -128};
    gapc_f16_t f[3];
    gapc_convert_args_t c = {q, f, 3, GAPC_CVT_I8_TO_F16, 0.5f, 2.0f, -1};
    pi_cl_team_fork(2, gapc_convert, &c);
    CHECK_EQ_INT(f[0], 0xBC00); /* (-3 + 1) / 2 = -1 */
    CHECK_EQ_INT(f[1], h(64));
    int8_t back[3];
    gapc_convert_args_t c2 = {f, back, 3, GAPC_CVT_F16_TO_I8, 0.5f, 2.0f, -1};
    pi_cl_team_fork(8, gapc_convert, &c2);
    CHECK(memcmp(back, q, 3) == 0);
    gapc_f16_t halves[2] = {h(2.5f), h(-0.5f)};
    int8_t r[2];
    gapc_convert_args_t c3 = {halves, r, 2, GAPC_CVT_F16_TO_I8, 1.0f, 1.0f, 0};
    gapc_convert(&c3);
    CHECK_EQ_INT(r[0], 2); /* ties to even */
    CHECK_EQ_INT(r[1], 0);
    float fs[3] = {1.0f, 65520.0f, gapc_f32_from_bits(0x7FA00000u)};
    uint16_t o[3];
    gapc_convert_args_t c4 = {fs, o, 3, GAPC_CVT_F32_TO_F16, 0, 0, 0};
    gapc_convert(&c4);
    CHECK_EQ_INT(o[0], 0x3C00);
    CHECK_EQ_INT(o[1], 0x7C00);
    CHECK_EQ_INT(o[2], GAPC_F16_CANONICAL_NAN);
    c4.kind = GAPC_CVT_F32_TO_BF16;
    gapc_convert(&c4);
    CHECK_EQ_INT(o[0], 0x3F80);
    CHECK_EQ_INT(o[2], GAPC_BF16_CANONICAL_NAN);
    float wide[3];
    gapc_convert_args_t c5 = {o, wide, 3, GAPC_CVT_BF16_TO_F32, 0, 0, 0};
    gapc_convert(&c5);
    CHECK(wide[0] == 1.0f);
}

/* The executed job sequence of a small L2 -> L1 -> kernel -> L2 program,
 * as an emitted program would log it. */
TEST(tile_pipeline_through_dma_logs_jobs)
{
    gapc_host_reset();
    gapc_host_log_capture(1);
    int8_t *l2_in = pi_l2_malloc(16), *l2_out = pi_l2_malloc(4);
    int8_t *l1_in = pi_cl_l1_malloc(NULL, 16), *l1_out = pi_cl_l1_malloc(NULL, 4);
    for (int i = 0; i < 16; i++) l2_in[i] = (int8_t)(i + 1);
    pi_cl_dma_cmd_t cmd;
    pi_cl_dma_cmd((uintptr_t)l2_in, (uintptr_t)l1_in, 16, PI_CL_DMA_DIR_EXT2LOC, &cmd);
    pi_cl_dma_wait(&cmd);
    gapc_pool_i8_args_t a = {l1_in, l1_out, 4, 4, 1, 2, 2, 2, 2, 2, 2, 0, 0, GAPC_POOL_MAX, 0, NULL, NULL};
    gapc_log_job("kernel", "ClusterPoolInt8 cluster(8)");
    pi_cl_team_fork(8, gapc_pool_i8, &a);
    pi_cl_dma_cmd((uintptr_t)l2_out, (uintptr_t)l1_out, 4, PI_CL_DMA_DIR_LOC2EXT, &cmd);
    pi_cl_dma_wait(&cmd);
    CHECK_EQ_INT(l2_out[3], 16);
    const char *want = "dma cldma in L2@0x0 -> L1@0x0 bytes=0x10 rows=1 sstride=0x10 dstride=0x10 #1\n"
                       "wait cldma #1\n"
                       "kernel ClusterPoolInt8 cluster(8)\n"
                       "dma cldma out L1@0x10 -> L2@0x10 bytes=0x4 rows=1 sstride=0x4 dstride=0x4 #2\n"
                       "wait cldma #2\n";
    CHECK(strcmp(gapc_host_log_text(), want) == 0);
    if (strcmp(gapc_host_log_text(), want) != 0) printf("log was:\n%s", gapc_host_log_text());
    gapc_host_log_capture(0);
}

/* PatchCorr: the hand case of patchcorr.rs (1 channel, f = 1, g = 2: an
 * output is 2 x the weight of its inside taps), then a random case against
 * a direct evaluation of the full (2r+2)^2 map, on every core count. */
TEST(patchcorr_hand_and_direct)
{
    gapc_f16_t g1[9], f1[16], y1[9 * 9];
    float c1[18];
    for (int i = 0; i < 9; i++) { g1[i] = h(2); c1[i] = 0.5f; c1[9 + i] = 0.25f; }
    for (int i = 0; i < 16; i++) f1[i] = h(1);
    int32_t k0 = 0, j0 = 0;
    gapc_patchcorr_f16_args_t a1 = {g1, f1, c1, &k0, &j0, y1, 1, 1, 1, 1, 4, 4, 1, NULL};
    pi_cl_team_fork(8, gapc_patchcorr_f16, &a1);
    CHECK_EQ_INT(y1[(1 * 3 + 0) * 9], h(1));
    CHECK_EQ_INT(y1[(1 * 3 + 1) * 9], h(2));
    CHECK_EQ_INT(y1[(0 * 3 + 1) * 9], h(0.5f));
    CHECK_EQ_INT(y1[(0 * 3 + 0) * 9], h(0.25f));

    enum { PC_P = 3, PC_F = 2, PC_C = 5, PC_H = 6, PC_W = 7, PC_E = 5, PC_R = 3, PC_N = 7, PC_T = 8 };
    static gapc_f16_t g[PC_P * PC_C * 9], f[PC_F * PC_C * PC_H * PC_W], y[PC_E * PC_N * PC_N * 9], y_ref[PC_E * PC_N * PC_N * 9];
    static float co[PC_E * 18];
    int32_t kk[PC_E] = {0, 2, 1, 1, 7}, jj[PC_E] = {1, 0, 1, 0, 0};
    for (int i = 0; i < PC_P * PC_C * 9; i++) g[i] = h((float)lcg_range(-100, 100) / 37.0f);
    for (int i = 0; i < PC_F * PC_C * PC_H * PC_W; i++) f[i] = h((float)lcg_range(-100, 100) / 29.0f);
    for (int i = 0; i < PC_E * 18; i++) co[i] = (float)lcg_range(-300, 900) / 97.0f;
    co[3] = -0.0f;
    memset(y_ref, 0, sizeof y_ref);
    for (int e = 0; e < PC_E - 1; e++) {
        for (int p = 0; p < 9; p++) {
            float x = co[e * 18 + p], yv = co[e * 18 + 9 + p];
            float xf = (float)(int)x, yf = (float)(int)yv;
            if (xf > x) xf -= 1.0f;
            if (yf > yv) yf -= 1.0f;
            float ax = x - xf, ay = yv - yf, raw[PC_T][PC_T];
            for (int b = 0; b < PC_T; b++) {
                for (int t = 0; t < PC_T; t++) {
                    int yy = (int)yf + b - PC_R, xx = (int)xf + t - PC_R;
                    float acc = 0.0f;
                    if (yy >= 0 && yy < PC_H && xx >= 0 && xx < PC_W) {
                        for (int c = 0; c < PC_C; c++) {
                            acc = acc + gapc_f16_to_f32(g[(kk[e] * PC_C + c) * 9 + p]) *
                                            gapc_f16_to_f32(f[((jj[e] * PC_C + c) * PC_H + yy) * PC_W + xx]);
                        }
                    }
                    raw[b][t] = acc;
                }
            }
            for (int dy = 0; dy < PC_N; dy++) {
                for (int dx = 0; dx < PC_N; dx++) {
                    float v = (1.0f - ay) * (1.0f - ax) * raw[dy][dx] + (1.0f - ay) * ax * raw[dy][dx + 1] +
                              ay * (1.0f - ax) * raw[dy + 1][dx] + ay * ax * raw[dy + 1][dx + 1];
                    y_ref[((e * PC_N + dy) * PC_N + dx) * 9 + p] = gapc_f16_from_f32(v);
                }
            }
        }
    }
    for (int c = 0; c < N_COUNTS; c++) {
        int bad = 0;
        memset(y, 0x55, sizeof y);
        gapc_patchcorr_f16_args_t a = {g, f, co, kk, jj, y, PC_E, PC_P, PC_F, PC_C, PC_H, PC_W, PC_R, &bad};
        run_on(CORE_COUNTS[c], gapc_patchcorr_f16, &a);
        CHECK(memcmp(y, y_ref, sizeof y) == 0);
        CHECK_EQ_INT(bad, 1); /* kk[4] = 7 >= PC_P: that edge is zeros */
    }
}

/* BundleAdjust: a synthetic 4-pose window (t0 = 1) gives the same bytes
 * outside a fork and on 8 cores (core 0 computes), keeps pose 0, moves the
 * free poses and depths, and reports a bad index as status 1. */
TEST(bundle_adjust_runs_on_core0)
{
    enum { BA_N = 4, BA_P = 6, BA_E = 24 };
    float poses[BA_N * 7], patches[BA_P * 3], intr[4] = {64.875f, 64.875f, 43.125f, 32.375f};
    float target[BA_E * 2], weight[BA_E * 2], out_a[BA_N * 7 + BA_P * 3], out_b[BA_N * 7 + BA_P * 3];
    int32_t ii[BA_E], jj[BA_E], kk[BA_E];
    static float scratch[24 * 24 + 24 * BA_P + 4 * BA_P + 48 + 7 * BA_N + 3 * BA_P];
    for (int n = 0; n < BA_N; n++) {
        for (int c = 0; c < 3; c++) poses[n * 7 + c] = (float)lcg_range(-100, 100) / 1000.0f;
        for (int c = 3; c < 6; c++) poses[n * 7 + c] = (float)lcg_range(-20, 20) / 1000.0f;
        poses[n * 7 + 6] = 1.0f;
    }
    for (int k = 0; k < BA_P; k++) {
        patches[k * 3] = (float)lcg_range(5, 80);
        patches[k * 3 + 1] = (float)lcg_range(5, 60);
        patches[k * 3 + 2] = (float)lcg_range(200, 1000) / 1000.0f;
    }
    for (int e = 0; e < BA_E; e++) {
        ii[e] = e % BA_N;
        jj[e] = (e * 3 + 1) % BA_N;
        kk[e] = e % BA_P;
        target[e * 2] = patches[kk[e] * 3] + (float)lcg_range(-100, 100) / 100.0f;
        target[e * 2 + 1] = patches[kk[e] * 3 + 1] + (float)lcg_range(-100, 100) / 100.0f;
        weight[e * 2] = weight[e * 2 + 1] = 0.5f;
    }
    int st = -1;
    gapc_bundle_adjust_f32_args_t a = {poses, patches, intr, target, weight, ii, jj, kk, out_a, out_a + BA_N * 7,
                                       scratch, BA_N, BA_P, BA_E, 1, 2, 1e-4f, 1e-4f, &st};
    gapc_bundle_adjust_f32(&a);
    CHECK_EQ_INT(st, 0);
    a.poses_out = out_b;
    a.patches_out = out_b + BA_N * 7;
    st = -1;
    pi_cl_team_fork(8, gapc_bundle_adjust_f32, &a);
    CHECK_EQ_INT(st, 0);
    CHECK(memcmp(out_a, out_b, sizeof out_a) == 0);
    CHECK(memcmp(out_a, poses, 7 * sizeof(float)) == 0);
    CHECK(memcmp(out_a + 7, poses + 7, 7 * sizeof(float)) != 0);
    CHECK(out_a[BA_N * 7 + 2] != patches[2]);
    kk[3] = BA_P;
    pi_cl_team_fork(8, gapc_bundle_adjust_f32, &a);
    CHECK_EQ_INT(st, 1);
}

TEST(remap_pads_and_slices)
{
    /* x = [[1 2 3] [4 5 6]] (int8), padded by 1 row before and 2 columns
     * on both sides: constant 9, edge, reflect. */
    const int8_t x[6] = {1, 2, 3, 4, 5, 6};
    static const int8_t want[3][21] = {
        {9, 9, 9, 9, 9, 9, 9, 9, 9, 1, 2, 3, 9, 9, 9, 9, 4, 5, 6, 9, 9},
        {1, 1, 1, 2, 3, 3, 3, 1, 1, 1, 2, 3, 3, 3, 4, 4, 4, 5, 6, 6, 6},
        {6, 5, 4, 5, 6, 5, 4, 3, 2, 1, 2, 3, 2, 1, 6, 5, 4, 5, 6, 5, 4},
    };
    const gapc_border_t borders[3] = {GAPC_BORDER_CONSTANT, GAPC_BORDER_EDGE, GAPC_BORDER_REFLECT};
    for (int b = 0; b < 3; b++) {
        for (int c = 0; c < N_COUNTS; c++) {
            int8_t y[21];
            memset(y, 0x55, sizeof y);
            gapc_remap_args_t a = {
                .src = (const uint8_t *)x, .dst = (uint8_t *)y, .rank = 2, .elem_bytes = 1,
                .shape = {3, 7}, .dst_strides = {7, 1}, .src_strides = {3, 1},
                .first = {-1, -2}, .step = {1, 1}, .extent = {2, 3}, .origin = {0, 0},
                .border = borders[b], .value = 9,
            };
            run_on(CORE_COUNTS[c], gapc_remap_nd, &a);
            CHECK(memcmp(y, want[b], sizeof y) == 0);
        }
    }
    /* Slice of a 16-bit [3][4]: rows 2, 0 (step -2), columns 1, 3 (step 2);
     * the source tile is rows 0..2 at origin 0. Then a tile whose source
     * starts at row 1 (origin 1) reading rows 1..2 reversed. */
    const uint16_t m[12] = {0, 1, 2, 3, 10, 11, 12, 13, 20, 21, 22, 23};
    uint16_t y[4];
    gapc_remap_args_t s = {
        .src = (const uint8_t *)m, .dst = (uint8_t *)y, .rank = 2, .elem_bytes = 2,
        .shape = {2, 2}, .dst_strides = {4, 2}, .src_strides = {8, 2},
        .first = {2, 1}, .step = {-2, 2}, .extent = {3, 4}, .origin = {0, 0},
        .border = GAPC_BORDER_CONSTANT, .value = 0,
    };
    pi_cl_team_fork(8, gapc_remap_nd, &s);
    CHECK_EQ_INT(y[0], 21);
    CHECK_EQ_INT(y[1], 23);
    CHECK_EQ_INT(y[2], 1);
    CHECK_EQ_INT(y[3], 3);
    s.src = (const uint8_t *)(m + 4);
    s.first[0] = 2;
    s.step[0] = -1;
    s.origin[0] = 1;
    pi_cl_team_fork(3, gapc_remap_nd, &s);
    CHECK_EQ_INT(y[0], 21);
    CHECK_EQ_INT(y[2], 11);
    /* Nothing is written for a rank the struct cannot hold. */
    s.rank = GAPC_REMAP_MAX_RANK + 1;
    y[0] = 77;
    gapc_remap_nd(&s);
    CHECK_EQ_INT(y[0], 77);
}

int main(void)
{
    RUN(conv3x3_on_4x4_hand_computed);
    RUN(depthwise_hand_computed);
    RUN(fc_hand_computed);
    RUN(pools_hand_computed);
    RUN(residual_add_with_two_scales);
    RUN(concat_requant_into_channel_slice);
    RUN(lut_i8_maps_every_byte);
    RUN(ne16_oracle_equals_cluster_conv);
    RUN(ne16_refuses_what_it_cannot_do);
    RUN(conv_results_independent_of_core_count);
    RUN(layernorm_and_softmax_kernels_match_numerics);
    RUN(fc_f16_matches_linear);
    RUN(gather_and_scatter_rows);
    RUN(remap_pads_and_slices);
    RUN(patchcorr_hand_and_direct);
    RUN(bundle_adjust_runs_on_core0);
    RUN(elementwise_broadcast);
    RUN(reduce_f16_over_axes);
    RUN(softmax_f16_over_an_inner_axis);
    RUN(batchnorm_f16_per_channel);
    RUN(elementwise_and_conversions);
    RUN(tile_pipeline_through_dma_logs_jobs);
    return gapc_test_summary("test_kernels");
}
