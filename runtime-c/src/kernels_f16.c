/*
 * Cluster fp16/bf16 kernels: LayerNorm, softmax, FC, gather, scatter-add/max,
 * elementwise ops and conversions; the Slice/Pad remap of any element type. All arithmetic is the numerics contract's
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

void gapc_batchnorm_f16_kernel(void *args)
{
    const gapc_batchnorm_f16_args_t *a = (const gapc_batchnorm_f16_args_t *)args;
    uint32_t c0, c1;
    gapc_core_split(a->channels, &c0, &c1);
    for (uint32_t c = c0; c < c1; c++) {
        float k = gapc_f16_to_f32(a->scale[c]) * gapc_rsqrt_f32(gapc_f16_to_f32(a->var[c]) + a->eps);
        float b = gapc_f16_to_f32(a->bias[c]) - gapc_f16_to_f32(a->mean[c]) * k;
        for (uint32_t p = 0; p < a->pixels; p++) {
            size_t i = (size_t)p * a->channels + c;
            float t = gapc_f16_to_f32(a->x[i]) * k;
            a->y[i] = gapc_f16_from_f32(t + b);
        }
    }
}

void gapc_softmax_axis_f16_kernel(void *args)
{
    const gapc_softmax_axis_f16_args_t *a = (const gapc_softmax_axis_f16_args_t *)args;
    if (a->n == 0 || a->inner == 0) {
        return;
    }
    uint32_t c0, c1;
    gapc_core_split(a->outer * a->inner, &c0, &c1);
    for (uint32_t c = c0; c < c1; c++) {
        size_t base = (size_t)(c / a->inner) * a->n * a->inner + c % a->inner;
        const gapc_f16_t *x = a->x + base;
        gapc_f16_t *y = a->y + base;
        size_t st = a->inner;
        float m = gapc_f16_to_f32(x[0]);
        for (uint32_t i = 1; i < a->n; i++) {
            float v = gapc_f16_to_f32(x[i * st]);
            if (v > m) {
                m = v;
            }
        }
        float s = 0.0f;
        for (uint32_t i = 0; i < a->n; i++) {
            s = s + gapc_exp_f32(gapc_f16_to_f32(x[i * st]) - m);
        }
        float inv = gapc_recip_f32(s);
        for (uint32_t i = 0; i < a->n; i++) {
            y[i * st] = gapc_f16_from_f32(gapc_exp_f32(gapc_f16_to_f32(x[i * st]) - m) * inv);
        }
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

/* Input index of index i on an axis of extent n under the border; -1 for
 * the constant. n > 0 unless the border is the constant. */
static int64_t remap_index(int64_t i, int64_t n, gapc_border_t border)
{
    if (i >= 0 && i < n) {
        return i;
    }
    if (border == GAPC_BORDER_EDGE) {
        return i < 0 ? 0 : n - 1;
    }
    if (border == GAPC_BORDER_REFLECT) {
        if (n == 1) {
            return 0;
        }
        int64_t period = 2 * (n - 1);
        int64_t m = i % period;
        if (m < 0) {
            m += period;
        }
        return m >= n ? period - m : m;
    }
    return -1;
}

void gapc_remap_nd(void *args)
{
    const gapc_remap_args_t *a = (const gapc_remap_args_t *)args;
    uint32_t rank = a->rank;
    if (rank == 0 || rank > GAPC_REMAP_MAX_RANK || a->elem_bytes == 0 || a->elem_bytes > 4) {
        return;
    }
    for (uint32_t d = 0; d < rank; d++) {
        if (a->shape[d] == 0 || (a->extent[d] == 0 && a->border != GAPC_BORDER_CONSTANT)) {
            return;
        }
    }
    uint8_t value[4] = { (uint8_t)a->value, (uint8_t)(a->value >> 8), (uint8_t)(a->value >> 16),
                         (uint8_t)(a->value >> 24) };
    uint32_t start, end;
    gapc_core_split(a->shape[0], &start, &end);
    if (start >= end) {
        return;
    }
    /* Odometer over this core's output elements, innermost axis fastest. */
    uint32_t idx[GAPC_REMAP_MAX_RANK] = { 0 };
    idx[0] = start;
    for (;;) {
        size_t dof = 0;
        int64_t so = 0;
        int fill = 0;
        for (uint32_t d = 0; d < rank; d++) {
            dof += (size_t)idx[d] * a->dst_strides[d];
            int64_t i = remap_index((int64_t)a->first[d] + (int64_t)idx[d] * a->step[d], a->extent[d],
                                    a->border);
            if (i < 0) {
                fill = 1;
            } else {
                so += (i - (int64_t)a->origin[d]) * (int64_t)a->src_strides[d];
            }
        }
        memcpy(a->dst + dof, fill ? value : a->src + so, a->elem_bytes);
        uint32_t d = rank;
        while (d-- > 0) {
            if (++idx[d] < (d == 0 ? end : a->shape[d])) {
                break;
            }
            if (d == 0) {
                return;
            }
            idx[d] = 0;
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

/* sqrt as x * rsqrt(x) in f32 (the reference's definition): +-0 stays, a
 * negative x gives rsqrt's NaN. */
static float ew_sqrt(float x)
{
    return x == 0.0f ? x : x * gapc_rsqrt_f32(x);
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
    case GAPC_EW_SQRT: return gapc_f16_from_f32(ew_sqrt(gapc_f16_to_f32(x)));
    case GAPC_EW_SQUARE: {
        float f = gapc_f16_to_f32(x);
        return gapc_f16_from_f32(f * f);
    }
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
    case GAPC_EW_SQRT: return gapc_bf16_from_f32(ew_sqrt(gapc_bf16_to_f32(x)));
    case GAPC_EW_SQUARE: {
        float f = gapc_bf16_to_f32(x);
        return gapc_bf16_from_f32(f * f);
    }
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

void gapc_elementwise_bcast_f16(void *args)
{
    const gapc_elementwise_bcast_args_t *a = (const gapc_elementwise_bcast_args_t *)args;
    if (a->op > GAPC_EW_DIV) {
        return;
    }
    uint32_t i0, i1;
    gapc_core_split(gapc_bcast_elems(&a->bc), &i0, &i1);
    if (i0 >= i1) {
        return;
    }
    gapc_bcast_walk_t w;
    gapc_bcast_start(&a->bc, i0, &w);
    for (uint32_t i = i0; i < i1; i++) {
        uint16_t x = a->a[w.ao], b = a->b[w.bo];
        a->y[i] = a->type == GAPC_FT_BF16 ? ew_bf16(a->op, x, b) : ew_f16(a->op, x, b);
        gapc_bcast_step(&a->bc, &w);
    }
}

void gapc_reduce_f16(void *args)
{
    const gapc_reduce_f16_args_t *a = (const gapc_reduce_f16_args_t *)args;
    if (a->rank == 0 || a->rank > GAPC_EW_MAX_RANK) {
        return;
    }
    uint32_t stride[GAPC_EW_MAX_RANK];
    uint32_t outs = 1, n = 1, s = 1;
    for (uint32_t d = a->rank; d-- > 0;) {
        stride[d] = s;
        s *= a->shape[d];
        if (a->reduced & (1u << d)) {
            n *= a->shape[d];
        } else {
            outs *= a->shape[d];
        }
    }
    if (n == 0) {
        return;
    }
    float n_inv = gapc_recip_f32((float)n);
    uint32_t o0, o1;
    gapc_core_split(outs, &o0, &o1);
    for (uint32_t o = o0; o < o1; o++) {
        /* Base offset of output o: its kept index, decoded innermost first. */
        size_t base = 0;
        uint32_t rest = o;
        for (uint32_t d = a->rank; d-- > 0;) {
            if (!(a->reduced & (1u << d))) {
                base += (size_t)(rest % a->shape[d]) * stride[d];
                rest /= a->shape[d];
            }
        }
        /* The window in row-major order: an odometer over the reduced dims. */
        uint32_t idx[GAPC_EW_MAX_RANK] = {0};
        size_t off = base;
        float acc = a->kind == GAPC_REDUCE_MAX ? gapc_f16_to_f32(a->x[off]) : 0.0f;
        for (uint32_t t = 0; t < n; t++) {
            float v = gapc_f16_to_f32(a->x[off]);
            if (a->kind == GAPC_REDUCE_MAX) {
                if (v > acc) {
                    acc = v;
                }
            } else {
                acc = acc + v;
            }
            for (uint32_t d = a->rank; d-- > 0;) {
                if (!(a->reduced & (1u << d))) {
                    continue;
                }
                off += stride[d];
                if (++idx[d] < a->shape[d]) {
                    break;
                }
                off -= (size_t)a->shape[d] * stride[d];
                idx[d] = 0;
            }
        }
        a->y[o] = gapc_f16_from_f32(a->kind == GAPC_REDUCE_MEAN ? acc * n_inv : acc);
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

/* row[a] = dot(g[0..channels), fmap[.., yy, x0 + a - r]) for a < taps (0 outside). */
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
                acc = acc + gapc_f16_to_f32(g[ch]) * gapc_f16_to_f32(fp[(size_t)ch * plane]);
            }
        }
        row[t] = acc;
    }
}

void gapc_patchcorr_f16(void *args)
{
    const gapc_patchcorr_f16_args_t *a = (const gapc_patchcorr_f16_args_t *)args;
    if (a->radius > GAPC_PATCHCORR_MAX_RADIUS || a->channels > GAPC_PATCHCORR_MAX_CHANNELS) {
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
            const gapc_f16_t *gsrc = a->gmap + (size_t)k * a->channels * 9 + p;
            gapc_f16_t g[GAPC_PATCHCORR_MAX_CHANNELS];
            for (uint32_t ch = 0; ch < a->channels; ch++) {
                g[ch] = gsrc[(size_t)ch * 9];
            }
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

/* ---- BundleAdjust (f32), line for line with gapc-numerics bundle.rs ---- */

static float f32_bits(uint32_t b)
{
    float f;
    memcpy(&f, &b, sizeof f);
    return f;
}

static void ba_sincos(float x, float *so, float *co)
{
    if (x != x || x < -1048576.0f || x > 1048576.0f) {
        *so = f32_bits(0x7FC00000u);
        *co = f32_bits(0x7FC00000u);
        return;
    }
    int32_t k = gapc_round_half_even_f32(x * f32_bits(0x3F22F983u));
    float kf = (float)k;
    float r = (x - kf * f32_bits(0x3FC90000u)) - kf * f32_bits(0x39FDAA22u);
    float r2 = r * r;
    float s = f32_bits(0x3638EF1Du);
    s = s * r2 + f32_bits(0xB9500D01u);
    s = s * r2 + f32_bits(0x3C088889u);
    s = s * r2 + f32_bits(0xBE2AAAABu);
    s = s * r2 + 1.0f;
    s = s * r;
    float c = f32_bits(0x37D00D01u);
    c = c * r2 + f32_bits(0xBAB60B61u);
    c = c * r2 + f32_bits(0x3D2AAAABu);
    c = c * r2 - 0.5f;
    c = c * r2 + 1.0f;
    switch (k & 3) {
    case 0: *so = s; *co = c; break;
    case 1: *so = c; *co = -s; break;
    case 2: *so = -s; *co = -c; break;
    default: *so = -c; *co = s; break;
    }
}

static void ba_mat_vec(const float m[3][3], const float v[3], float out[3])
{
    for (int r = 0; r < 3; r++) {
        out[r] = m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2];
    }
}

static void ba_mat_mul(const float a[3][3], const float b[3][3], float out[3][3])
{
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            out[r][c] = a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c];
        }
    }
}

static void ba_skew(const float v[3], float s[3][3])
{
    s[0][0] = 0.0f; s[0][1] = -v[2]; s[0][2] = v[1];
    s[1][0] = v[2]; s[1][1] = 0.0f; s[1][2] = -v[0];
    s[2][0] = -v[1]; s[2][1] = v[0]; s[2][2] = 0.0f;
}

static void ba_normalised(const float q[4], float out[4])
{
    float n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    float inv = gapc_rsqrt_f32(n2);
    for (int i = 0; i < 4; i++) {
        out[i] = q[i] * inv;
    }
}

static void ba_quat_to_rot(const float q0[4], float m[3][3])
{
    float q[4];
    ba_normalised(q0, q);
    float x = q[0], y = q[1], z = q[2], w = q[3];
    m[0][0] = 1.0f - 2.0f * (y * y + z * z);
    m[0][1] = 2.0f * (x * y - z * w);
    m[0][2] = 2.0f * (x * z + y * w);
    m[1][0] = 2.0f * (x * y + z * w);
    m[1][1] = 1.0f - 2.0f * (x * x + z * z);
    m[1][2] = 2.0f * (y * z - x * w);
    m[2][0] = 2.0f * (x * z - y * w);
    m[2][1] = 2.0f * (y * z + x * w);
    m[2][2] = 1.0f - 2.0f * (x * x + y * y);
}

static void ba_quat_mul(const float a[4], const float b[4], float out[4])
{
    float ax = a[0], ay = a[1], az = a[2], aw = a[3];
    float bx = b[0], by = b[1], bz = b[2], bw = b[3];
    out[0] = aw * bx + ax * bw + ay * bz - az * by;
    out[1] = aw * by - ax * bz + ay * bw + az * bx;
    out[2] = aw * bz + ax * by - ay * bx + az * bw;
    out[3] = aw * bw - ax * bx - ay * by - az * bz;
}

static void ba_se3_exp(const float xi[6], float dt[3], float dq[4])
{
    const float *tau = xi, *phi = xi + 3;
    float th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2];
    float k[3][3], kk[3][3], v[3][3], q[4];
    ba_skew(phi, k);
    ba_mat_mul(k, k, kk);
    if (th2 < 1e-12f) {
        for (int r = 0; r < 3; r++) {
            for (int c = 0; c < 3; c++) {
                v[r][c] = (r == c ? 1.0f : 0.0f) + 0.5f * k[r][c];
            }
        }
        q[0] = 0.5f * phi[0]; q[1] = 0.5f * phi[1]; q[2] = 0.5f * phi[2]; q[3] = 1.0f;
    } else {
        float th = th2 * gapc_rsqrt_f32(th2);
        float s, c;
        ba_sincos(0.5f * th, &s, &c);
        float a = (2.0f * (s * s)) / th2;
        float b;
        if (th < 0.5f) {
            float p = f32_bits(0xB638EF1Du);
            p = p * th2 + f32_bits(0x39500D01u);
            p = p * th2 + f32_bits(0xBC088889u);
            b = p * th2 + f32_bits(0x3E2AAAABu);
        } else {
            b = (th - 2.0f * (s * c)) / (th2 * th);
        }
        for (int r = 0; r < 3; r++) {
            for (int cc = 0; cc < 3; cc++) {
                v[r][cc] = (r == cc ? 1.0f : 0.0f) + a * k[r][cc] + b * kk[r][cc];
            }
        }
        float sc = s / th;
        q[0] = sc * phi[0]; q[1] = sc * phi[1]; q[2] = sc * phi[2]; q[3] = c;
    }
    ba_mat_vec((const float (*)[3])v, tau, dt);
    ba_normalised(q, dq);
}

/* out (2x6) = jp (2x3) * m (3x6) */
static void ba_jac_times(const float jp[2][3], const float m[3][6], float out[2][6])
{
    for (int r = 0; r < 2; r++) {
        for (int c = 0; c < 6; c++) {
            out[r][c] = jp[r][0] * m[0][c] + jp[r][1] * m[1][c] + jp[r][2] * m[2][c];
        }
    }
}

static void ba_pose_factor(float d, const float v[3], float out[3][6])
{
    float s[3][3];
    ba_skew(v, s);
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 6; c++) {
            out[r][c] = 0.0f;
        }
        out[r][r] = d;
        for (int c = 0; c < 3; c++) {
            out[r][3 + c] = -s[r][c];
        }
    }
}

static int ba_finite(float v)
{
    return v == v && v - v == 0.0f;
}

static int ba_run(const gapc_bundle_adjust_f32_args_t *a)
{
    uint32_t n_poses = a->n_poses, np = a->n_patches, edges = a->edges, t0 = a->t0;
    if (t0 > n_poses || n_poses - t0 > GAPC_BUNDLE_MAX_FREE_POSES) {
        return 1;
    }
    for (uint32_t e = 0; e < edges; e++) {
        if (a->ii[e] < 0 || (uint32_t)a->ii[e] >= n_poses || a->jj[e] < 0 || (uint32_t)a->jj[e] >= n_poses ||
            a->kk[e] < 0 || (uint32_t)a->kk[e] >= np) {
            return 1;
        }
    }
    float *tp = a->poses_out, *xp = a->patches_out;
    memcpy(tp, a->poses, sizeof(float) * 7 * n_poses);
    memcpy(xp, a->patches, sizeof(float) * 3 * np);
    float fx = a->intrinsics[0], fy = a->intrinsics[1], cx = a->intrinsics[2], cy = a->intrinsics[3];
    size_t nv = n_poses - t0, dim = 6 * nv;
    float *bm = a->scratch, *em = bm + dim * dim, *cv = em + dim * np, *wv = cv + np, *q = wv + np, *dz = q + np;
    float *vv = dz + np, *y = vv + dim;
    for (uint32_t iter = 0; iter < a->iterations; iter++) {
        memset(bm, 0, sizeof(float) * dim * dim);
        memset(em, 0, sizeof(float) * dim * np);
        memset(cv, 0, sizeof(float) * np);
        memset(vv, 0, sizeof(float) * dim);
        memset(wv, 0, sizeof(float) * np);
        for (uint32_t e = 0; e < edges; e++) {
            size_t i = (size_t)a->ii[e], j = (size_t)a->jj[e], k = (size_t)a->kk[e];
            float ri[3][3], rj[3][3], rit[3][3], rij[3][3], rti[3], tij[3], pv[3], rp[3], pj[3];
            ba_quat_to_rot(tp + i * 7 + 3, ri);
            ba_quat_to_rot(tp + j * 7 + 3, rj);
            for (int r = 0; r < 3; r++) {
                for (int c = 0; c < 3; c++) {
                    rit[r][c] = ri[c][r];
                }
            }
            ba_mat_mul((const float (*)[3])rj, (const float (*)[3])rit, rij);
            ba_mat_vec((const float (*)[3])rij, tp + i * 7, rti);
            for (int r = 0; r < 3; r++) {
                tij[r] = tp[j * 7 + r] - rti[r];
            }
            pv[0] = (xp[k * 3] - cx) / fx;
            pv[1] = (xp[k * 3 + 1] - cy) / fy;
            pv[2] = 1.0f;
            float dep = xp[k * 3 + 2];
            ba_mat_vec((const float (*)[3])rij, pv, rp);
            for (int r = 0; r < 3; r++) {
                pj[r] = rp[r] + tij[r] * dep;
            }
            float xc = pj[0], yc = pj[1], zc = pj[2];
            if (!(zc >= 0.01f)) {
                continue;
            }
            float res[2] = {a->target[e * 2] - (fx * xc / zc + cx), a->target[e * 2 + 1] - (fy * yc / zc + cy)};
            float jp[2][3] = {{fx / zc, 0.0f, -fx * xc / (zc * zc)}, {0.0f, fy / zc, -fy * yc / (zc * zc)}};
            float pf[3][6], jjm[2][6], jpr[2][3], ji[2][6], jz[2];
            ba_pose_factor(dep, pj, pf);
            ba_jac_times((const float (*)[3])jp, (const float (*)[6])pf, jjm);
            for (int r = 0; r < 2; r++) {
                for (int c = 0; c < 3; c++) {
                    jpr[r][c] = jp[r][0] * rij[0][c] + jp[r][1] * rij[1][c] + jp[r][2] * rij[2][c];
                }
            }
            ba_pose_factor(dep, pv, pf);
            ba_jac_times((const float (*)[3])jpr, (const float (*)[6])pf, ji);
            for (int r = 0; r < 2; r++) {
                for (int c = 0; c < 6; c++) {
                    ji[r][c] = -ji[r][c];
                }
            }
            for (int r = 0; r < 2; r++) {
                jz[r] = jp[r][0] * tij[0] + jp[r][1] * tij[1] + jp[r][2] * tij[2];
            }
            float w[2] = {a->weight[e * 2], a->weight[e * 2 + 1]};
            size_t bpose[2] = {i, j};
            float (*bjac[2])[6] = {ji, jjm};
            for (int x = 0; x < 2; x++) {
                if (bpose[x] < t0) {
                    continue;
                }
                float (*ja)[6] = bjac[x];
                size_t sa = 6 * (bpose[x] - t0);
                for (int r = 0; r < 6; r++) {
                    vv[sa + r] += ja[0][r] * w[0] * res[0] + ja[1][r] * w[1] * res[1];
                    em[(sa + r) * np + k] += ja[0][r] * w[0] * jz[0] + ja[1][r] * w[1] * jz[1];
                }
                for (int z = 0; z < 2; z++) {
                    if (bpose[z] < t0) {
                        continue;
                    }
                    float (*jb)[6] = bjac[z];
                    size_t sb = 6 * (bpose[z] - t0);
                    for (int r = 0; r < 6; r++) {
                        for (int c = 0; c < 6; c++) {
                            bm[(sa + r) * dim + sb + c] += ja[0][r] * w[0] * jb[0][c] + ja[1][r] * w[1] * jb[1][c];
                        }
                    }
                }
            }
            cv[k] += jz[0] * w[0] * jz[0] + jz[1] * w[1] * jz[1];
            wv[k] += jz[0] * w[0] * res[0] + jz[1] * w[1] * res[1];
        }
        for (size_t k = 0; k < np; k++) {
            float den = cv[k] + a->lmbda;
            if (!(den != 0.0f && ba_finite(den))) {
                return 2;
            }
            q[k] = 1.0f / den;
        }
        for (size_t r = 0; r < dim; r++) {
            for (size_t c = 0; c < dim; c++) {
                float acc = 0.0f;
                for (size_t k = 0; k < np; k++) {
                    acc += em[r * np + k] * q[k] * em[c * np + k];
                }
                bm[r * dim + c] -= acc;
            }
            float acc = 0.0f;
            for (size_t k = 0; k < np; k++) {
                acc += em[r * np + k] * q[k] * wv[k];
            }
            y[r] = vv[r] - acc;
        }
        for (size_t r = 0; r < dim; r++) {
            bm[r * dim + r] += a->ep + a->lmbda * bm[r * dim + r];
        }
        for (size_t jc = 0; jc < dim; jc++) {
            float dj = bm[jc * dim + jc];
            for (size_t k = 0; k < jc; k++) {
                dj -= bm[jc * dim + k] * bm[jc * dim + k] * bm[k * dim + k];
            }
            if (!(dj > 0.0f && ba_finite(dj))) {
                return 3;
            }
            bm[jc * dim + jc] = dj;
            for (size_t r = jc + 1; r < dim; r++) {
                float v = bm[r * dim + jc];
                for (size_t k = 0; k < jc; k++) {
                    v -= bm[r * dim + k] * bm[jc * dim + k] * bm[k * dim + k];
                }
                bm[r * dim + jc] = v / dj;
            }
        }
        for (size_t r = 0; r < dim; r++) {
            for (size_t k = 0; k < r; k++) {
                y[r] -= bm[r * dim + k] * y[k];
            }
        }
        for (size_t r = 0; r < dim; r++) {
            y[r] /= bm[r * dim + r];
        }
        for (size_t r = dim; r-- > 0;) {
            for (size_t k = r + 1; k < dim; k++) {
                y[r] -= bm[k * dim + r] * y[k];
            }
        }
        for (size_t k = 0; k < np; k++) {
            float acc = 0.0f;
            for (size_t r = 0; r < dim; r++) {
                acc += em[r * np + k] * y[r];
            }
            dz[k] = q[k] * (wv[k] - acc);
        }
        for (size_t r = 0; r < dim; r++) {
            if (!ba_finite(y[r])) {
                return 4;
            }
        }
        for (size_t k = 0; k < np; k++) {
            if (!ba_finite(dz[k])) {
                return 4;
            }
        }
        for (size_t x = 0; x < nv; x++) {
            float dt[3], dq[4], rm[3][3], rt[3], qn[4], qm[4];
            ba_se3_exp(y + 6 * x, dt, dq);
            ba_quat_to_rot(dq, rm);
            size_t n = t0 + x;
            ba_mat_vec((const float (*)[3])rm, tp + n * 7, rt);
            ba_quat_mul(dq, tp + n * 7 + 3, qm);
            ba_normalised(qm, qn);
            for (int c = 0; c < 3; c++) {
                tp[n * 7 + c] = rt[c] + dt[c];
            }
            memcpy(tp + n * 7 + 3, qn, sizeof qn);
        }
        for (size_t k = 0; k < np; k++) {
            float v = xp[k * 3 + 2] + dz[k];
            xp[k * 3 + 2] = v > 0.001f ? v : 0.001f;
        }
        for (size_t i = 0; i < 7 * (size_t)n_poses; i++) {
            if (!ba_finite(tp[i])) {
                return 4;
            }
        }
        for (size_t i = 0; i < 3 * (size_t)np; i++) {
            if (!ba_finite(xp[i])) {
                return 4;
            }
        }
    }
    return 0;
}

void gapc_bundle_adjust_f32(void *args)
{
    const gapc_bundle_adjust_f32_args_t *a = (const gapc_bundle_adjust_f32_args_t *)args;
    if (pi_core_id() != 0) {
        return;
    }
    int st = ba_run(a);
    if (a->status) {
        *a->status = st;
    }
}
