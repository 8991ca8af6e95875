/*
 * NE16 host model: a functional, bit-exact model of what an NE16 job
 * computes (docs/numerics.md "NE16 normquant as the hardware does it"):
 * uint8 activations times int8 weights accumulated in wrapping int32, then
 * per-channel normquant (scale, pre-scaled bias, truncating shift,
 * saturation to int8 or uint8). It does not model the register interface,
 * bit-plane weight packing or timing; on GAP9 the emitted code programs
 * the NE16 registers instead (not part of this file).
 */
#include "gapc_kernels.h"

#ifdef GAPC_HOST
#include "pmsis_host.h"
#endif

void gapc_ne16_shift_input(const int8_t *in, uint8_t *out, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        out[i] = (uint8_t)((int32_t)in[i] + 128);
    }
}

int gapc_ne16_check(const gapc_ne16_job_t *j)
{
    if (j->mode > GAPC_NE16_LINEAR) {
        return GAPC_NE16_BAD_MODE;
    }
    if (j->in_c == 0 || j->out_c == 0) {
        return GAPC_NE16_BAD_SHAPE;
    }
    for (uint32_t c = 0; c < j->out_c; c++) {
        const gapc_ne16_norm_t *n = &j->norm[c];
        uint32_t max = n->scale_bits == 8 ? 0xFFu : n->scale_bits == 16 ? 0xFFFFu : 0xFFFFFFFFu;
        if ((n->scale_bits != 8 && n->scale_bits != 16 && n->scale_bits != 32) || n->scale > max ||
            n->shift > GAPC_MAX_SHIFT || n->out != j->norm[0].out) {
            return GAPC_NE16_BAD_NORM;
        }
    }
    if (j->mode == GAPC_NE16_LINEAR) {
        return j->stride == 1 ? GAPC_NE16_OK : GAPC_NE16_BAD_STRIDE;
    }
    uint32_t k = j->mode == GAPC_NE16_CONV1X1 ? 1 : 3;
    if (j->stride != 1 && !(j->stride == 2 && k == 3)) {
        return GAPC_NE16_BAD_STRIDE;
    }
    if (j->pad_top > k / 2 || j->pad_left > k / 2 || j->pad_bottom > k / 2 || j->pad_right > k / 2) {
        return GAPC_NE16_BAD_PADDING;
    }
    if (j->mode == GAPC_NE16_DW3X3 && j->in_c != j->out_c) {
        return GAPC_NE16_BAD_SHAPE;
    }
    /* The output must be exactly what the padded input gives. */
    uint64_t ph = (uint64_t)j->in_h + j->pad_top + j->pad_bottom;
    uint64_t pw = (uint64_t)j->in_w + j->pad_left + j->pad_right;
    if (ph < k || pw < k || j->out_h != (ph - k) / j->stride + 1 || j->out_w != (pw - k) / j->stride + 1) {
        return GAPC_NE16_BAD_SHAPE;
    }
    return GAPC_NE16_OK;
}

static void store(const gapc_ne16_job_t *j, size_t i, int32_t v)
{
    if (j->norm[0].out == GAPC_NE16_OUT_U8) {
        ((uint8_t *)j->out)[i] = (uint8_t)v;
    } else {
        ((int8_t *)j->out)[i] = (int8_t)v;
    }
}

int gapc_ne16_run(const gapc_ne16_job_t *j)
{
    int rc = gapc_ne16_check(j);
    if (rc != GAPC_NE16_OK) {
        return rc;
    }
    if (j->mode == GAPC_NE16_LINEAR) {
        for (uint32_t o = 0; o < j->out_c; o++) {
            size_t ws = j->w_stride ? j->w_stride : j->in_c;
            int32_t acc = gapc_dot_u8_i8(j->in, j->w + (size_t)o * ws, j->in_c);
            store(j, o, gapc_ne16_normquant(acc, &j->norm[o]));
        }
        return GAPC_NE16_OK;
    }
    uint32_t k = j->mode == GAPC_NE16_CONV1X1 ? 1 : 3;
    int dw = j->mode == GAPC_NE16_DW3X3;
    uint32_t icw = dw ? 1 : j->in_c; /* input channels per weight filter */
    for (uint32_t oy = 0; oy < j->out_h; oy++) {
        for (uint32_t ox = 0; ox < j->out_w; ox++) {
            for (uint32_t oc = 0; oc < j->out_c; oc++) {
                uint32_t acc = 0;
                size_t ws = j->w_stride ? j->w_stride : (size_t)k * k * icw;
                const int8_t *wo = j->w + (size_t)oc * ws;
                for (uint32_t ky = 0; ky < k; ky++) {
                    int64_t iy = (int64_t)oy * j->stride + ky - j->pad_top;
                    for (uint32_t kx = 0; kx < k; kx++) {
                        int64_t ix = (int64_t)ox * j->stride + kx - j->pad_left;
                        int inside = iy >= 0 && iy < j->in_h && ix >= 0 && ix < j->in_w;
                        const int8_t *wk = wo + ((size_t)ky * k + kx) * icw;
                        size_t base = inside ? ((size_t)iy * j->in_w + (size_t)ix) * j->in_c : 0;
                        for (uint32_t ic = 0; ic < icw; ic++) {
                            uint32_t ch = dw ? oc : ic;
                            int32_t x = inside ? (int32_t)j->in[base + ch] : (int32_t)j->pad_value;
                            acc += (uint32_t)(x * (int32_t)wk[ic]);
                        }
                    }
                }
                int32_t y = gapc_ne16_normquant(gapc_i32_from_u32(acc), &j->norm[oc]);
                store(j, ((size_t)oy * j->out_w + ox) * j->out_c + oc, y);
            }
        }
    }
    return GAPC_NE16_OK;
}

static int slot_busy[2];

int gapc_ne16_enqueue(uint32_t slot, const gapc_ne16_job_t *job)
{
    if (slot > 1) {
        return GAPC_NE16_BAD_SLOT;
    }
    if (slot_busy[slot]) {
        return GAPC_NE16_SLOT_BUSY;
    }
    int rc = gapc_ne16_run(job);
    if (rc == GAPC_NE16_OK) {
        slot_busy[slot] = 1;
    }
    return rc;
}

int gapc_ne16_wait(uint32_t slot)
{
    if (slot > 1) {
        return GAPC_NE16_BAD_SLOT;
    }
    slot_busy[slot] = 0;
#ifdef GAPC_HOST
    gapc_log_job("ne16-wait", "s%u", (unsigned)slot);
#endif
    return GAPC_NE16_OK;
}
