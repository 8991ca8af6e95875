/*
 * Cluster int8 kernels: conv (dense, grouped, depthwise), FC, max/avg pool,
 * residual add, concat-requant. Reference loops (no SIMD yet), each output
 * element computed by one loop in a fixed order.
 */
#include "gapc_kernels.h"

#ifdef GAPC_HOST
#include "pmsis_host.h"
#else
#include "pmsis.h"
#endif

void gapc_core_split(uint32_t rows, uint32_t *start, uint32_t *end)
{
    uint32_t n = (uint32_t)pi_cl_team_nb_cores();
    uint32_t core = pi_core_id();
    if (n == 0) {
        n = 1;
    }
    uint32_t chunk = (rows + n - 1) / n;
    uint32_t s = core * chunk;
    uint32_t e = s + chunk;
    *start = s < rows ? s : rows;
    *end = e < rows ? e : rows;
}

static int32_t load_i8(const void *p, gapc_i8type_t t, size_t i)
{
    return t == GAPC_U8 ? (int32_t)((const uint8_t *)p)[i] : (int32_t)((const int8_t *)p)[i];
}

static void store_i8(void *p, gapc_i8type_t t, size_t i, int32_t v)
{
    if (t == GAPC_U8) {
        ((uint8_t *)p)[i] = (uint8_t)v;
    } else {
        ((int8_t *)p)[i] = (int8_t)v;
    }
}

void gapc_conv_i8(void *args)
{
    const gapc_conv_i8_args_t *a = (const gapc_conv_i8_args_t *)args;
    uint32_t groups = a->groups ? a->groups : 1;
    uint32_t icg = a->in_c / groups;  /* input channels per group */
    uint32_t ocg = a->out_c / groups; /* output channels per group */
    uint32_t dh = a->dil_h ? a->dil_h : 1, dw = a->dil_w ? a->dil_w : 1;
    uint32_t r0, r1;
    gapc_core_split(a->out_h, &r0, &r1);
    for (uint32_t oy = r0; oy < r1; oy++) {
        for (uint32_t ox = 0; ox < a->out_w; ox++) {
            for (uint32_t oc = 0; oc < a->out_c; oc++) {
                uint32_t g = oc / ocg;
                uint32_t acc = a->bias ? (uint32_t)a->bias[oc] : 0u;
                const int8_t *wo = a->w + (size_t)oc * a->k_h * a->k_w * icg;
                for (uint32_t ky = 0; ky < a->k_h; ky++) {
                    int64_t iy = (int64_t)oy * a->stride_h + (int64_t)ky * dh - a->pad_top;
                    for (uint32_t kx = 0; kx < a->k_w; kx++) {
                        int64_t ix = (int64_t)ox * a->stride_w + (int64_t)kx * dw - a->pad_left;
                        const int8_t *wk = wo + ((size_t)ky * a->k_w + kx) * icg;
                        int inside = iy >= 0 && iy < a->in_h && ix >= 0 && ix < a->in_w;
                        size_t base = inside ? ((size_t)iy * a->in_w + (size_t)ix) * a->in_c + (size_t)g * icg : 0;
                        for (uint32_t ic = 0; ic < icg; ic++) {
                            int32_t x = inside ? load_i8(a->in, a->in_type, base + ic) : a->pad_value;
                            acc += (uint32_t)(x * (int32_t)wk[ic]);
                        }
                    }
                }
                int32_t y = gapc_requantize(gapc_i32_from_u32(acc), &a->rq[oc]);
                store_i8(a->out, a->out_type, ((size_t)oy * a->out_w + ox) * a->out_c + oc, y);
            }
        }
    }
}

void gapc_fc_i8(void *args)
{
    const gapc_fc_i8_args_t *a = (const gapc_fc_i8_args_t *)args;
    uint32_t n0, n1;
    gapc_core_split(a->n, &n0, &n1);
    for (uint32_t row = 0; row < a->m; row++) {
        for (uint32_t o = n0; o < n1; o++) {
            uint32_t acc = a->bias ? (uint32_t)a->bias[o] : 0u;
            const int8_t *w = a->w + (size_t)o * a->k;
            for (uint32_t i = 0; i < a->k; i++) {
                acc += (uint32_t)(load_i8(a->in, a->in_type, (size_t)row * a->k + i) * (int32_t)w[i]);
            }
            store_i8(a->out, a->out_type, (size_t)row * a->n + o, gapc_requantize(gapc_i32_from_u32(acc), &a->rq[o]));
        }
    }
}

void gapc_pool_i8(void *args)
{
    const gapc_pool_i8_args_t *a = (const gapc_pool_i8_args_t *)args;
    uint32_t r0, r1;
    gapc_core_split(a->out_h, &r0, &r1);
    for (uint32_t oy = r0; oy < r1; oy++) {
        for (uint32_t ox = 0; ox < a->out_w; ox++) {
            int64_t y0 = (int64_t)oy * a->stride_h - a->pad_top;
            int64_t x0 = (int64_t)ox * a->stride_w - a->pad_left;
            for (uint32_t c = 0; c < a->c; c++) {
                int32_t best = -128;
                uint32_t sum = 0, count = 0;
                for (uint32_t ky = 0; ky < a->k_h; ky++) {
                    int64_t iy = y0 + ky;
                    if (iy < 0 || iy >= a->in_h) continue;
                    for (uint32_t kx = 0; kx < a->k_w; kx++) {
                        int64_t ix = x0 + kx;
                        if (ix < 0 || ix >= a->in_w) continue;
                        int32_t v = a->in[((size_t)iy * a->in_w + (size_t)ix) * a->c + c];
                        if (v > best) best = v;
                        sum += (uint32_t)v - (uint32_t)a->zp_in;
                        count++;
                    }
                }
                int32_t out;
                if (a->kind == GAPC_POOL_MAX) {
                    out = best; /* an all-padding window gives -128 */
                } else {
                    const gapc_requant_t *p = a->rq_by_count ? &a->rq_by_count[count] : a->rq;
                    out = gapc_requantize(gapc_i32_from_u32(sum), p);
                }
                a->out[((size_t)oy * a->out_w + ox) * a->c + c] = (int8_t)out;
            }
        }
    }
}

void gapc_add_i8_kernel(void *args)
{
    const gapc_add_i8_args_t *a = (const gapc_add_i8_args_t *)args;
    uint32_t i0, i1;
    gapc_core_split(a->n, &i0, &i1);
    for (uint32_t i = i0; i < i1; i++) {
        a->out[i] = gapc_add_i8(a->a[i], a->b[i], &a->p);
    }
}

void gapc_add_i8_bcast_kernel(void *args)
{
    const gapc_add_i8_bcast_args_t *a = (const gapc_add_i8_bcast_args_t *)args;
    uint32_t i0, i1;
    gapc_core_split(gapc_bcast_elems(&a->bc), &i0, &i1);
    if (i0 >= i1) {
        return;
    }
    gapc_bcast_walk_t w;
    gapc_bcast_start(&a->bc, i0, &w);
    for (uint32_t i = i0; i < i1; i++) {
        a->out[i] = gapc_add_i8(a->a[w.ao], a->b[w.bo], &a->p);
        gapc_bcast_step(&a->bc, &w);
    }
}

void gapc_relu_i8(void *args)
{
    const gapc_relu_i8_args_t *a = (const gapc_relu_i8_args_t *)args;
    uint32_t i0, i1;
    gapc_core_split(a->n, &i0, &i1);
    for (uint32_t i = i0; i < i1; i++) {
        int32_t v = a->x[i];
        a->y[i] = (int8_t)(v > a->zero_point ? v : a->zero_point);
    }
}

void gapc_clip_i8(void *args)
{
    const gapc_clip_i8_args_t *a = (const gapc_clip_i8_args_t *)args;
    uint32_t i0, i1;
    gapc_core_split(a->n, &i0, &i1);
    for (uint32_t i = i0; i < i1; i++) {
        int32_t v = a->x[i];
        v = v < a->lo ? a->lo : v;
        v = v > a->hi ? a->hi : v;
        a->y[i] = (int8_t)v;
    }
}

void gapc_lut_i8(void *args)
{
    const gapc_lut_i8_args_t *a = (const gapc_lut_i8_args_t *)args;
    uint32_t i0, i1;
    gapc_core_split(a->n, &i0, &i1);
    for (uint32_t i = i0; i < i1; i++) {
        a->y[i] = a->table[(int32_t)a->x[i] + 128];
    }
}

void gapc_concat_i8(void *args)
{
    const gapc_concat_i8_args_t *a = (const gapc_concat_i8_args_t *)args;
    uint32_t p0, p1;
    gapc_core_split(a->pixels, &p0, &p1);
    for (uint32_t p = p0; p < p1; p++) {
        for (uint32_t c = 0; c < a->in_c; c++) {
            int32_t v = gapc_rescale(a->in[(size_t)p * a->in_c + c], a->zp_in, &a->rq);
            a->out[(size_t)p * a->out_c + a->c_offset + c] = (int8_t)v;
        }
    }
}
