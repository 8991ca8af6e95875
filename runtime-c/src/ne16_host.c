/*
 * NE16 functional oracle: a bit-exact model of what an NE16 job computes
 * (docs/numerics.md "NE16 normquant as the hardware does it") from
 * unpacked operands: uint8 activations times int8 weights accumulated in
 * wrapping int32, then per-channel normquant (scale, pre-scaled bias,
 * truncating shift, saturation to int8 or uint8). The register driver and
 * the host register model (ne16_hal.c) are tested against it. Also the
 * packers of NE16's weight and normquant layouts (docs/ne16.md), which the
 * compiler mirrors at compile time.
 */
#include "gapc_kernels.h"

#include <string.h>

void gapc_ne16_shift_input(const int8_t *in, uint8_t *out, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        out[i] = (uint8_t)((int32_t)in[i] + 128);
    }
}

int gapc_ne16_ref_check(const gapc_ne16_ref_job_t *j)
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

static void store(const gapc_ne16_ref_job_t *j, size_t i, int32_t v)
{
    if (j->norm[0].out == GAPC_NE16_OUT_U8) {
        ((uint8_t *)j->out)[i] = (uint8_t)v;
    } else {
        ((int8_t *)j->out)[i] = (int8_t)v;
    }
}

int gapc_ne16_ref_run(const gapc_ne16_ref_job_t *j)
{
    int rc = gapc_ne16_ref_check(j);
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

/* ------------------------------------------------------- packing ---- */

uint32_t gapc_ne16_weight_slot_bytes(gapc_ne16_mode_t mode, uint32_t in_c)
{
    uint32_t groups = (in_c + 15u) / 16u;
    switch (mode) {
    case GAPC_NE16_CONV3X3: return groups * 8u * 9u * 2u;
    case GAPC_NE16_DW3X3: return 8u * 9u * 2u;
    default: return groups * 8u * 2u;
    }
}

/* Sets lane `lane` (0..15) of the 16-bit bit-plane word at `word`. */
static void set_lane(uint8_t *word, uint32_t lane, uint32_t bit)
{
    word[lane / 8u] |= (uint8_t)(bit << (lane % 8u));
}

void gapc_ne16_pack_weights(gapc_ne16_mode_t mode, const int8_t *w, uint32_t in_c, uint32_t out_c,
                            uint32_t w_stride, uint8_t *dst)
{
    memset(dst, 0, (size_t)out_c * w_stride);
    if (mode == GAPC_NE16_DW3X3) {
        /* Group g (channels 16g..16g+15) in the slot of channel 16g:
         * [bit][tap][2 bytes of 16 channel lanes]. */
        for (uint32_t o = 0; o < out_c; o++) {
            uint8_t *g = dst + (size_t)(o / 16u) * 16u * w_stride;
            for (uint32_t t = 0; t < 9u; t++) {
                uint32_t u = (uint32_t)((int32_t)w[(size_t)o * 9u + t] + 128);
                for (uint32_t b = 0; b < 8u; b++) {
                    set_lane(g + (b * 9u + t) * 2u, o % 16u, (u >> b) & 1u);
                }
            }
        }
        return;
    }
    uint32_t taps = mode == GAPC_NE16_CONV3X3 ? 9u : 1u;
    /* Slot of channel o: [in_c group][bit][tap][2 bytes of 16 input lanes]. */
    for (uint32_t o = 0; o < out_c; o++) {
        for (uint32_t t = 0; t < taps; t++) {
            for (uint32_t i = 0; i < in_c; i++) {
                uint32_t u = (uint32_t)((int32_t)w[((size_t)o * taps + t) * in_c + i] + 128);
                uint8_t *grp = dst + (size_t)o * w_stride + (size_t)(i / 16u) * 8u * taps * 2u;
                for (uint32_t b = 0; b < 8u; b++) {
                    set_lane(grp + (b * taps + t) * 2u, i % 16u, (u >> b) & 1u);
                }
            }
        }
    }
}

static void put_le(uint8_t *p, uint32_t v, uint32_t bytes)
{
    for (uint32_t i = 0; i < bytes; i++) {
        p[i] = (uint8_t)(v >> (8u * i));
    }
}

int gapc_ne16_pack_norm(const gapc_ne16_norm_t *norm, uint32_t out_c, uint8_t scale_bits, uint8_t *dst)
{
    if (scale_bits != 8 && scale_bits != 16 && scale_bits != 32) {
        return GAPC_NE16_BAD_NORM;
    }
    memset(dst, 0, (size_t)out_c * 12u);
    uint32_t sb = scale_bits / 8u;
    for (uint32_t c = 0; c < out_c; c++) {
        const gapc_ne16_norm_t *n = &norm[c];
        uint32_t max = sb == 1 ? 0xFFu : sb == 2 ? 0xFFFFu : 0xFFFFFFFFu;
        if (!n->has_bias || n->scale > max || n->shift > GAPC_MAX_SHIFT || n->out != norm[0].out) {
            return GAPC_NE16_BAD_NORM;
        }
        uint32_t b0 = c / 32u * 32u;
        uint32_t nb = out_c - b0 < 32u ? out_c - b0 : 32u;
        uint8_t *blk = dst + (size_t)b0 * 12u;
        uint32_t k = c - b0;
        put_le(blk + k * sb, n->scale, sb);
        put_le(blk + 4u * nb + 4u * k, (uint32_t)n->bias, 4u);
        blk[8u * nb + k] = n->shift;
    }
    return GAPC_NE16_OK;
}
