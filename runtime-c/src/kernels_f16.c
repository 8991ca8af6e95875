/*
 * Cluster fp16/bf16 kernels: LayerNorm, softmax, FC, gather, scatter-add/max,
 * elementwise ops and conversions. All arithmetic is the numerics contract's
 * (gapc_numerics.h); kernels only split rows/elements across cores.
 */
#include "gapc_kernels.h"

#include <string.h>

#ifdef GAPC_HOST
#include "pmsis_host.h"
#else
#include "pmsis.h"
#endif

void gapc_layernorm_f16_kernel(void *args)
{
    const gapc_layernorm_f16_args_t *a = (const gapc_layernorm_f16_args_t *)args;
    uint32_t r0, r1;
    gapc_core_split(a->rows, &r0, &r1);
    for (uint32_t r = r0; r < r1; r++) {
        (void)gapc_layernorm_f16(a->x + (size_t)r * a->n, a->gamma, a->beta, a->eps, a->n, a->y + (size_t)r * a->n);
    }
}

void gapc_instancenorm_f16_kernel(void *args)
{
    const gapc_instancenorm_f16_args_t *a = (const gapc_instancenorm_f16_args_t *)args;
    uint32_t c0, c1;
    gapc_core_split(a->channels, &c0, &c1);
    for (uint32_t c = c0; c < c1; c++) {
        (void)gapc_layernorm_f16_strided(a->x + c, a->channels, a->gamma + c, a->beta + c, 0, a->eps, a->hw,
                                         a->y + c, a->channels);
    }
}

void gapc_softmax_f16_kernel(void *args)
{
    const gapc_softmax_f16_args_t *a = (const gapc_softmax_f16_args_t *)args;
    uint32_t r0, r1;
    gapc_core_split(a->rows, &r0, &r1);
    for (uint32_t r = r0; r < r1; r++) {
        (void)gapc_softmax_f16(a->x + (size_t)r * a->n, a->n, a->y + (size_t)r * a->n);
    }
}

void gapc_fc_f16_kernel(void *args)
{
    const gapc_fc_f16_args_t *a = (const gapc_fc_f16_args_t *)args;
    uint32_t n0, n1;
    gapc_core_split(a->n, &n0, &n1);
    for (uint32_t row = 0; row < a->m; row++) {
        for (uint32_t o = n0; o < n1; o++) {
            gapc_f16_t bias = a->bias ? a->bias[o] : 0;
            a->y[(size_t)row * a->n + o] = gapc_linear_f16(a->x + (size_t)row * a->k, a->w + (size_t)o * a->k, a->k, bias);
        }
    }
}

void gapc_gather_rows(void *args)
{
    const gapc_gather_args_t *a = (const gapc_gather_args_t *)args;
    size_t row_bytes = (size_t)a->row_len * a->elem_bytes;
    uint32_t i0, i1;
    gapc_core_split(a->n_idx, &i0, &i1);
    for (uint32_t i = i0; i < i1; i++) {
        int64_t k = a->idx[i];
        if (k < 0) {
            k += a->n_rows;
        }
        uint8_t *dst = (uint8_t *)a->y + (size_t)i * row_bytes;
        if (k < 0 || k >= a->n_rows) {
            memset(dst, 0, row_bytes);
            if (a->bad_index) {
                *a->bad_index = 1;
            }
        } else {
            memcpy(dst, (const uint8_t *)a->table + (size_t)k * row_bytes, row_bytes);
        }
    }
}

void gapc_scatter_f16(void *args)
{
    const gapc_scatter_f16_args_t *a = (const gapc_scatter_f16_args_t *)args;
    uint32_t d0, d1;
    gapc_core_split(a->n_rows, &d0, &d1);
    for (uint32_t i = 0; i < a->n_src; i++) {
        int32_t d = a->idx[i];
        if (d < 0 || (uint32_t)d >= a->n_rows) {
            /* Reported once, by the core that owns row 0. */
            if (d0 == 0 && d1 > 0 && a->bad_index) {
                *a->bad_index = 1;
            }
            continue;
        }
        if ((uint32_t)d < d0 || (uint32_t)d >= d1) {
            continue;
        }
        gapc_f16_t *y = a->y + (size_t)d * a->row_len;
        const gapc_f16_t *s = a->src + (size_t)i * a->row_len;
        for (uint32_t j = 0; j < a->row_len; j++) {
            if (a->kind == GAPC_SCATTER_ADD) {
                y[j] = gapc_add_f16(y[j], s[j]);
            } else if (gapc_f16_to_f32(s[j]) > gapc_f16_to_f32(y[j])) {
                y[j] = s[j];
            }
        }
    }
}

void gapc_scatter_elements_f16(void *args)
{
    const gapc_scatter_elements_f16_args_t *a = (const gapc_scatter_elements_f16_args_t *)args;
    uint32_t c0, c1;
    gapc_core_split(a->row_len, &c0, &c1);
    for (uint32_t i = 0; i < a->n_src; i++) {
        for (uint32_t j = c0; j < c1; j++) {
            size_t at = (size_t)i * a->row_len + j;
            int64_t d = a->idx[at];
            if (d < 0) {
                d += a->n_rows;
            }
            if (d < 0 || d >= a->n_rows) {
                if (a->bad_index) {
                    *a->bad_index = 1;
                }
                continue;
            }
            gapc_f16_t *y = a->y + (size_t)d * a->row_len + j;
            gapc_f16_t s = a->src[at];
            switch (a->kind) {
            case GAPC_SCATTER_EL_ADD: *y = gapc_add_f16(*y, s); break;
            case GAPC_SCATTER_EL_MUL: *y = gapc_mul_f16(*y, s); break;
            case GAPC_SCATTER_EL_NONE: *y = s; break;
            case GAPC_SCATTER_EL_MAX:
                if (gapc_f16_to_f32(s) > gapc_f16_to_f32(*y)) {
                    *y = s;
                }
                break;
            }
        }
    }
}

static uint16_t ew_f16(gapc_ew_op_t op, uint16_t x, uint16_t b)
{
    switch (op) {
    case GAPC_EW_ADD: return gapc_add_f16(x, b);
    case GAPC_EW_SUB: return gapc_sub_f16(x, b);
    case GAPC_EW_MUL: return gapc_mul_f16(x, b);
    case GAPC_EW_DIV: return gapc_div_f16(x, b);
    case GAPC_EW_EXP: return gapc_exp_f16(x);
    case GAPC_EW_SIGMOID: return gapc_sigmoid_f16(x);
    case GAPC_EW_TANH: return gapc_tanh_f16(x);
    case GAPC_EW_RSQRT: return gapc_rsqrt_f16(x);
    case GAPC_EW_RECIP: return gapc_recip_f16(x);
    case GAPC_EW_RELU: return gapc_f16_to_f32(x) > 0.0f ? x : 0;
    }
    return GAPC_F16_CANONICAL_NAN;
}

static uint16_t ew_bf16(gapc_ew_op_t op, uint16_t x, uint16_t b)
{
    switch (op) {
    case GAPC_EW_ADD: return gapc_add_bf16(x, b);
    case GAPC_EW_SUB: return gapc_sub_bf16(x, b);
    case GAPC_EW_MUL: return gapc_mul_bf16(x, b);
    case GAPC_EW_DIV: return gapc_div_bf16(x, b);
    case GAPC_EW_EXP: return gapc_exp_bf16(x);
    case GAPC_EW_SIGMOID: return gapc_sigmoid_bf16(x);
    case GAPC_EW_TANH: return gapc_tanh_bf16(x);
    case GAPC_EW_RSQRT: return gapc_rsqrt_bf16(x);
    case GAPC_EW_RECIP: return gapc_recip_bf16(x);
    case GAPC_EW_RELU: return gapc_bf16_to_f32(x) > 0.0f ? x : 0;
    }
    return GAPC_BF16_CANONICAL_NAN;
}

void gapc_elementwise_f16(void *args)
{
    const gapc_elementwise_args_t *a = (const gapc_elementwise_args_t *)args;
    int binary = a->op <= GAPC_EW_DIV;
    uint32_t i0, i1;
    gapc_core_split(a->n, &i0, &i1);
    for (uint32_t i = i0; i < i1; i++) {
        uint16_t b = binary ? a->b[a->b_len ? i % a->b_len : i] : 0;
        a->y[i] = a->type == GAPC_FT_BF16 ? ew_bf16(a->op, a->a[i], b) : ew_f16(a->op, a->a[i], b);
    }
}

void gapc_convert(void *args)
{
    const gapc_convert_args_t *a = (const gapc_convert_args_t *)args;
    uint32_t i0, i1;
    gapc_core_split(a->n, &i0, &i1);
    const int8_t *xs8 = (const int8_t *)a->x;
    const uint8_t *xu8 = (const uint8_t *)a->x;
    const uint16_t *x16 = (const uint16_t *)a->x;
    const float *x32 = (const float *)a->x;
    int8_t *ys8 = (int8_t *)a->y;
    uint8_t *yu8 = (uint8_t *)a->y;
    uint16_t *y16 = (uint16_t *)a->y;
    float *y32 = (float *)a->y;
    for (uint32_t i = i0; i < i1; i++) {
        switch (a->kind) {
        case GAPC_CVT_I8_TO_F16: y16[i] = gapc_dequantize_f16(xs8[i], a->zero_point, a->scale); break;
        case GAPC_CVT_U8_TO_F16: y16[i] = gapc_dequantize_f16(xu8[i], a->zero_point, a->scale); break;
        case GAPC_CVT_F16_TO_I8: ys8[i] = (int8_t)gapc_quantize_f16(x16[i], a->inv_scale, a->zero_point, -128, 127); break;
        case GAPC_CVT_F16_TO_U8: yu8[i] = (uint8_t)gapc_quantize_f16(x16[i], a->inv_scale, a->zero_point, 0, 255); break;
        case GAPC_CVT_I8_TO_BF16: y16[i] = gapc_dequantize_bf16(xs8[i], a->zero_point, a->scale); break;
        case GAPC_CVT_BF16_TO_I8: ys8[i] = (int8_t)gapc_quantize_bf16(x16[i], a->inv_scale, a->zero_point, -128, 127); break;
        case GAPC_CVT_F32_TO_F16: y16[i] = gapc_f16_from_f32(x32[i]); break;
        case GAPC_CVT_F16_TO_F32: y32[i] = gapc_f16_to_f32(x16[i]); break;
        case GAPC_CVT_F32_TO_BF16: y16[i] = gapc_bf16_from_f32(x32[i]); break;
        case GAPC_CVT_BF16_TO_F32: y32[i] = gapc_bf16_to_f32(x16[i]); break;
        case GAPC_CVT_F16_TO_BF16: y16[i] = gapc_f16_to_bf16(x16[i]); break;
        case GAPC_CVT_BF16_TO_F16: y16[i] = gapc_bf16_to_f16(x16[i]); break;
        case GAPC_CVT_F32_TO_I8: ys8[i] = (int8_t)gapc_quantize_f32(x32[i], a->inv_scale, a->zero_point, -128, 127); break;
        case GAPC_CVT_I8_TO_F32: y32[i] = (float)((int32_t)xs8[i] - a->zero_point) * a->scale; break;
        }
    }
}

/* floor of a coordinate clamped to +-2^20 (NaN -> -2^20) and its exact
 * fractional part (patchcorr.rs coord_floor). */
static int32_t patchcorr_floor(float c, float *frac)
{
    const float lim = 1048576.0f;
    if (c != c || c < -lim) {
        c = -lim;
    } else if (c > lim) {
        c = lim;
    }
    int32_t t = (int32_t)c;
    if ((float)t > c) {
        t -= 1;
    }
    *frac = c - (float)t;
    return t;
}

/* row[a] = dot(gmap column, fmap[.., yy, x0 + a - r]) for a < taps (0 outside). */
static void patchcorr_row(const gapc_patchcorr_f16_args_t *a, const gapc_f16_t *g, const gapc_f16_t *f,
                          int64_t yy, int64_t x0, uint32_t taps, float *row)
{
    size_t plane = (size_t)a->height * a->width;
    for (uint32_t t = 0; t < taps; t++) {
        int64_t xx = x0 + (int64_t)t - (int64_t)a->radius;
        float acc = 0.0f;
        if (yy >= 0 && yy < (int64_t)a->height && xx >= 0 && xx < (int64_t)a->width) {
            const gapc_f16_t *fp = f + (size_t)yy * a->width + (size_t)xx;
            for (uint32_t ch = 0; ch < a->channels; ch++) {
                acc = acc + gapc_f16_to_f32(g[(size_t)ch * 9]) * gapc_f16_to_f32(fp[(size_t)ch * plane]);
            }
        }
        row[t] = acc;
    }
}

void gapc_patchcorr_f16(void *args)
{
    const gapc_patchcorr_f16_args_t *a = (const gapc_patchcorr_f16_args_t *)args;
    if (a->radius > GAPC_PATCHCORR_MAX_RADIUS) {
        if (a->bad_index) {
            *a->bad_index = 1;
        }
        return;
    }
    uint32_t n = 2 * a->radius + 1, taps = n + 1;
    size_t per_edge = (size_t)n * n * 9;
    uint32_t e0, e1;
    gapc_core_split(a->edges, &e0, &e1);
    for (uint32_t e = e0; e < e1; e++) {
        gapc_f16_t *ye = a->y + (size_t)e * per_edge;
        int32_t k = a->kk[e], j = a->jj[e];
        if (k < 0 || (uint32_t)k >= a->patches || j < 0 || (uint32_t)j >= a->frames) {
            memset(ye, 0, per_edge * sizeof(gapc_f16_t));
            if (a->bad_index) {
                *a->bad_index = 1;
            }
            continue;
        }
        const gapc_f16_t *f = a->fmap + (size_t)j * a->channels * a->height * a->width;
        for (uint32_t p = 0; p < 9; p++) {
            const gapc_f16_t *g = a->gmap + (size_t)k * a->channels * 9 + p;
            float ax, ay;
            int64_t x0 = patchcorr_floor(a->coords[(size_t)e * 18 + p], &ax);
            int64_t y0 = patchcorr_floor(a->coords[(size_t)e * 18 + 9 + p], &ay);
            float w00 = (1.0f - ay) * (1.0f - ax);
            float w01 = (1.0f - ay) * ax;
            float w10 = ay * (1.0f - ax);
            float w11 = ay * ax;
            float top[2 * GAPC_PATCHCORR_MAX_RADIUS + 2], bot[2 * GAPC_PATCHCORR_MAX_RADIUS + 2];
            int64_t r = (int64_t)a->radius;
            patchcorr_row(a, g, f, y0 - r, x0, taps, top);
            for (uint32_t dy = 0; dy < n; dy++) {
                patchcorr_row(a, g, f, y0 + (int64_t)dy + 1 - r, x0, taps, bot);
                for (uint32_t dx = 0; dx < n; dx++) {
                    float v = w00 * top[dx] + w01 * top[dx + 1] + w10 * bot[dx] + w11 * bot[dx + 1];
                    ye[((size_t)dy * n + dx) * 9 + p] = gapc_f16_from_f32(v);
                }
                memcpy(top, bot, sizeof(float) * taps);
            }
        }
    }
}
