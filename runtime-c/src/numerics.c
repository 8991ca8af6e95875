/*
 * The numerics contract (compiler/numerics, docs/numerics.md) in C.
 * Each function mirrors its Rust counterpart operation by operation; the
 * comments only note where C needs a different spelling to stay defined.
 */
#include "gapc_numerics.h"

#include <float.h>
#include <string.h>

#if !defined(FLT_EVAL_METHOD) || FLT_EVAL_METHOD != 0
#error "the numerics contract needs f32 arithmetic evaluated in f32 (FLT_EVAL_METHOD == 0)"
#endif
#if defined(__FAST_MATH__)
#error "the numerics contract forbids -ffast-math"
#endif

/* ------------------------------------------------------------- int8 ---- */

int32_t gapc_i32_from_u32(uint32_t u)
{
    if (u <= 0x7FFFFFFFu) {
        return (int32_t)u;
    }
    return (int32_t)(u - 0x80000000u) - 0x7FFFFFFF - 1;
}

/* Arithmetic right shift of a signed value, spelled without relying on
 * the implementation-defined >> of negative numbers: floor(v / 2^s). */
static int64_t asr64(int64_t v, unsigned s)
{
    if (s == 0) {
        return v;
    }
    if (v >= 0) {
        return v >> s;
    }
    /* -((-v - 1) >> s) - 1 == floor(v / 2^s); -v - 1 cannot overflow. */
    return -((-(v + 1)) >> s) - 1;
}

int64_t gapc_rounding_shift_right(int64_t v, uint8_t shift)
{
    unsigned s = shift > GAPC_MAX_SHIFT ? GAPC_MAX_SHIFT : shift;
    if (s == 0) {
        return v;
    }
    return asr64(v + ((int64_t)1 << (s - 1)), s);
}

int32_t gapc_requantize(int32_t acc, const gapc_requant_t *p)
{
    int64_t prod = (int64_t)acc * (int64_t)p->scale;
    int64_t y = gapc_rounding_shift_right(prod, p->shift);
    int64_t lo = (int64_t)p->qmin - (int64_t)p->zero_point;
    int64_t hi = (int64_t)p->qmax - (int64_t)p->zero_point;
    if (y < lo) {
        return p->qmin;
    }
    if (y > hi) {
        return p->qmax;
    }
    return (int32_t)(y + (int64_t)p->zero_point);
}

static int hwc_check(size_t n, const gapc_requant_t *params, size_t c, int32_t lo, int32_t hi)
{
    if (c == 0 || n % c != 0) {
        return -1;
    }
    for (size_t i = 0; i < c; i++) {
        if (params[i].qmin < lo || params[i].qmax > hi) {
            return -1;
        }
    }
    return 0;
}

int gapc_requantize_hwc_i8(const int32_t *acc, size_t n, const gapc_requant_t *params, size_t c,
                           int8_t *out)
{
    if (hwc_check(n, params, c, -128, 127) != 0) {
        return -1;
    }
    for (size_t i = 0; i < n; i++) {
        out[i] = (int8_t)gapc_requantize(acc[i], &params[i % c]);
    }
    return 0;
}

int gapc_requantize_hwc_u8(const int32_t *acc, size_t n, const gapc_requant_t *params, size_t c,
                           uint8_t *out)
{
    if (hwc_check(n, params, c, 0, 255) != 0) {
        return -1;
    }
    for (size_t i = 0; i < n; i++) {
        out[i] = (uint8_t)gapc_requantize(acc[i], &params[i % c]);
    }
    return 0;
}

int32_t gapc_dot_i8(const int8_t *x, const int8_t *w, size_t n)
{
    uint32_t acc = 0;
    for (size_t i = 0; i < n; i++) {
        acc += (uint32_t)((int32_t)x[i] * (int32_t)w[i]);
    }
    return gapc_i32_from_u32(acc);
}

int32_t gapc_dot_u8_i8(const uint8_t *x, const int8_t *w, size_t n)
{
    uint32_t acc = 0;
    for (size_t i = 0; i < n; i++) {
        acc += (uint32_t)((int32_t)x[i] * (int32_t)w[i]);
    }
    return gapc_i32_from_u32(acc);
}

int32_t gapc_ne16_normquant(int32_t acc, const gapc_ne16_norm_t *p)
{
    int64_t prod = (int64_t)acc * (int64_t)p->scale;
    int64_t t;
    if (p->has_bias) {
        /* (prod as i32).wrapping_add(bias): low 32 bits, wrapping add. */
        uint32_t lo = (uint32_t)(uint64_t)prod;
        t = gapc_i32_from_u32(lo + (uint32_t)p->bias);
    } else {
        /* sign_extend_48(prod), without shifting a negative value left. */
        uint64_t u = (uint64_t)prod & 0xFFFFFFFFFFFFull;
        t = (u & 0x800000000000ull) ? (int64_t)u - ((int64_t)1 << 48) : (int64_t)u;
    }
    int64_t y = asr64(t, p->shift > GAPC_MAX_SHIFT ? GAPC_MAX_SHIFT : p->shift);
    int64_t lo = p->out == GAPC_NE16_OUT_S8 ? -128 : 0;
    int64_t hi = p->out == GAPC_NE16_OUT_S8 ? 127 : 255;
    return (int32_t)(y < lo ? lo : y > hi ? hi : y);
}

static int max_scale_of_bits(uint8_t bits, uint32_t *max)
{
    switch (bits) {
    case 8: *max = 0xFFu; return 0;
    case 16: *max = 0xFFFFu; return 0;
    case 32: *max = 0xFFFFFFFFu; return 0;
    default: return -1;
    }
}

int gapc_ne16_fold(int32_t bias, const gapc_requant_t *p, uint8_t scale_bits, gapc_ne16_norm_t *out)
{
    gapc_ne16_out_t o;
    if (p->qmin == -128 && p->qmax == 127) {
        o = GAPC_NE16_OUT_S8;
    } else if (p->qmin == 0 && p->qmax == 255) {
        o = GAPC_NE16_OUT_U8;
    } else {
        return GAPC_NE16_FOLD_UNSUPPORTED_CLIP;
    }
    uint32_t max;
    if (max_scale_of_bits(scale_bits, &max) != 0) {
        return GAPC_NE16_FOLD_BAD_BITS;
    }
    if (p->scale > max) {
        return GAPC_NE16_FOLD_SCALE_TOO_WIDE;
    }
    /* Requant::new guarantees shift <= 31 on the Rust side. */
    unsigned s = p->shift > GAPC_MAX_SHIFT ? GAPC_MAX_SHIFT : p->shift;
    int64_t round = s == 0 ? 0 : (int64_t)1 << (s - 1);
    int64_t folded = (int64_t)bias * (int64_t)p->scale + round + (int64_t)p->zero_point * ((int64_t)1 << s);
    if (folded < INT32_MIN || folded > INT32_MAX) {
        return GAPC_NE16_FOLD_BIAS_OVERFLOW;
    }
    out->scale = p->scale;
    out->scale_bits = scale_bits;
    out->shift = (uint8_t)s;
    out->has_bias = 1;
    out->bias = (int32_t)folded;
    out->out = o;
    return 0;
}

int gapc_ne16_fits_without_wrap(int32_t acc_min, int32_t acc_max, const gapc_ne16_norm_t *p)
{
    int64_t b = p->has_bias ? p->bias : 0;
    int64_t v0 = (int64_t)acc_min * (int64_t)p->scale + b;
    int64_t v1 = (int64_t)acc_max * (int64_t)p->scale + b;
    return v0 >= INT32_MIN && v0 <= INT32_MAX && v1 >= INT32_MIN && v1 <= INT32_MAX;
}

int32_t gapc_ne16_signed_input_bias(int32_t bias, int32_t weight_sum)
{
    return gapc_i32_from_u32((uint32_t)bias - (uint32_t)weight_sum * 128u);
}

/* ------------------------------------------------------ elementwise ---- */

int32_t gapc_add_requant(int32_t a, int32_t b, const gapc_add_params_t *p)
{
    int64_t acc = ((int64_t)a - (int64_t)p->zero_a) * (int64_t)p->scale_a +
                  ((int64_t)b - (int64_t)p->zero_b) * (int64_t)p->scale_b;
    int64_t y = gapc_rounding_shift_right(acc, p->shift) + (int64_t)p->zero_out;
    return (int32_t)(y < p->qmin ? p->qmin : y > p->qmax ? p->qmax : y);
}

int8_t gapc_add_i8(int8_t a, int8_t b, const gapc_add_params_t *p)
{
    int32_t v = gapc_add_requant(a, b, p);
    return (int8_t)(v < -128 ? -128 : v > 127 ? 127 : v);
}

int32_t gapc_avgpool_i8(const int8_t *window, size_t n, int32_t zp_in, const gapc_requant_t *p)
{
    uint32_t sum = 0;
    for (size_t i = 0; i < n; i++) {
        sum += (uint32_t)((int32_t)window[i]) - (uint32_t)zp_in;
    }
    return gapc_requantize(gapc_i32_from_u32(sum), p);
}

int gapc_maxpool_i8(const int8_t *window, size_t n, int8_t *out)
{
    if (n == 0) {
        return -1;
    }
    int8_t m = window[0];
    for (size_t i = 1; i < n; i++) {
        if (window[i] > m) {
            m = window[i];
        }
    }
    *out = m;
    return 0;
}

int32_t gapc_rescale(int32_t x, int32_t zp_in, const gapc_requant_t *p)
{
    return gapc_requantize(gapc_i32_from_u32((uint32_t)x - (uint32_t)zp_in), p);
}

/* ------------------------------------------------------------ float ---- */

uint32_t gapc_f32_bits(float x)
{
    uint32_t b;
    memcpy(&b, &x, sizeof b);
    return b;
}

float gapc_f32_from_bits(uint32_t b)
{
    float x;
    memcpy(&x, &b, sizeof x);
    return x;
}

static int is_nan_f32(float x)
{
    return x != x;
}

gapc_f16_t gapc_f16_from_f32(float x)
{
    uint32_t b = gapc_f32_bits(x);
    uint16_t sign = (uint16_t)((b >> 16) & 0x8000u);
    int32_t e = (int32_t)((b >> 23) & 0xFFu);
    uint32_t m = b & 0x007FFFFFu;
    if (e == 0xFF) {
        return m != 0 ? (uint16_t)GAPC_F16_CANONICAL_NAN : (uint16_t)(sign | 0x7C00u);
    }
    int32_t exp = e - 127;
    if (exp > 15) {
        return (uint16_t)(sign | 0x7C00u);
    }
    if (exp >= -14) {
        uint32_t h = ((uint32_t)(exp + 15) << 10) | (m >> 13);
        uint32_t rem = m & 0x1FFFu;
        uint32_t up = rem > 0x1000u || (rem == 0x1000u && (h & 1u) == 1u);
        return (uint16_t)(sign | (uint16_t)(h + up));
    }
    if (exp >= -25) {
        uint32_t full = m | 0x00800000u;
        uint32_t s = (uint32_t)(-(exp + 1)); /* 14..=24 */
        uint32_t k = full >> s;
        uint32_t rem = full & ((1u << s) - 1u);
        uint32_t half = 1u << (s - 1u);
        uint32_t up = rem > half || (rem == half && (k & 1u) == 1u);
        return (uint16_t)(sign | (uint16_t)(k + up));
    }
    return sign;
}

float gapc_f16_to_f32(gapc_f16_t hb)
{
    uint32_t h = hb;
    uint32_t sign = (h & 0x8000u) << 16;
    uint32_t e = (h >> 10) & 0x1Fu;
    uint32_t m = h & 0x3FFu;
    uint32_t bits;
    if (e == 0x1F) {
        bits = m != 0 ? GAPC_F32_CANONICAL_NAN : (sign | 0x7F800000u);
    } else if (e == 0) {
        if (m == 0) {
            bits = sign;
        } else {
            uint32_t mm = m;
            int32_t ee = -14;
            while ((mm & 0x400u) == 0) {
                mm <<= 1;
                ee -= 1;
            }
            bits = sign | ((uint32_t)(ee + 127) << 23) | ((mm & 0x3FFu) << 13);
        }
    } else {
        bits = sign | ((e + 112u) << 23) | (m << 13);
    }
    return gapc_f32_from_bits(bits);
}

gapc_bf16_t gapc_bf16_from_f32(float x)
{
    if (is_nan_f32(x)) {
        return (uint16_t)GAPC_BF16_CANONICAL_NAN;
    }
    uint32_t b = gapc_f32_bits(x);
    uint32_t r = b + 0x7FFFu + ((b >> 16) & 1u);
    return (uint16_t)(r >> 16);
}

float gapc_bf16_to_f32(gapc_bf16_t h)
{
    float x = gapc_f32_from_bits((uint32_t)h << 16);
    return is_nan_f32(x) ? gapc_f32_from_bits(GAPC_F32_CANONICAL_NAN) : x;
}

gapc_f16_t gapc_bf16_to_f16(gapc_bf16_t h)
{
    return gapc_f16_from_f32(gapc_bf16_to_f32(h));
}

gapc_bf16_t gapc_f16_to_bf16(gapc_f16_t h)
{
    return gapc_bf16_from_f32(gapc_f16_to_f32(h));
}

gapc_f16_t gapc_add_f16(gapc_f16_t a, gapc_f16_t b) { return gapc_f16_from_f32(gapc_f16_to_f32(a) + gapc_f16_to_f32(b)); }
gapc_f16_t gapc_sub_f16(gapc_f16_t a, gapc_f16_t b) { return gapc_f16_from_f32(gapc_f16_to_f32(a) - gapc_f16_to_f32(b)); }
gapc_f16_t gapc_mul_f16(gapc_f16_t a, gapc_f16_t b) { return gapc_f16_from_f32(gapc_f16_to_f32(a) * gapc_f16_to_f32(b)); }
gapc_f16_t gapc_div_f16(gapc_f16_t a, gapc_f16_t b) { return gapc_f16_from_f32(gapc_f16_to_f32(a) / gapc_f16_to_f32(b)); }
gapc_bf16_t gapc_add_bf16(gapc_bf16_t a, gapc_bf16_t b) { return gapc_bf16_from_f32(gapc_bf16_to_f32(a) + gapc_bf16_to_f32(b)); }
gapc_bf16_t gapc_sub_bf16(gapc_bf16_t a, gapc_bf16_t b) { return gapc_bf16_from_f32(gapc_bf16_to_f32(a) - gapc_bf16_to_f32(b)); }
gapc_bf16_t gapc_mul_bf16(gapc_bf16_t a, gapc_bf16_t b) { return gapc_bf16_from_f32(gapc_bf16_to_f32(a) * gapc_bf16_to_f32(b)); }
gapc_bf16_t gapc_div_bf16(gapc_bf16_t a, gapc_bf16_t b) { return gapc_bf16_from_f32(gapc_bf16_to_f32(a) / gapc_bf16_to_f32(b)); }

int32_t gapc_round_half_even_f32(float v)
{
    const float lim = 4194304.0f;    /* 2^22 */
    const float magic = 12582912.0f; /* 1.5 * 2^23 */
    if (is_nan_f32(v)) {
        return 0;
    }
    float c = v < -lim ? -lim : v > lim ? lim : v;
    float r = (c + magic) - magic;
    return (int32_t)r; /* integral and |r| <= 2^22: exact */
}

gapc_f16_t gapc_dequantize_f16(int32_t q, int32_t zero_point, float scale)
{
    int32_t d = gapc_i32_from_u32((uint32_t)q - (uint32_t)zero_point);
    return gapc_f16_from_f32((float)d * scale);
}

gapc_bf16_t gapc_dequantize_bf16(int32_t q, int32_t zero_point, float scale)
{
    int32_t d = gapc_i32_from_u32((uint32_t)q - (uint32_t)zero_point);
    return gapc_bf16_from_f32((float)d * scale);
}

static int32_t quantize_f32(float v, float inv_scale, int32_t zero_point, int32_t qmin, int32_t qmax)
{
    int64_t r = (int64_t)gapc_round_half_even_f32(v * inv_scale) + (int64_t)zero_point;
    return (int32_t)(r < qmin ? qmin : r > qmax ? qmax : r);
}

int32_t gapc_quantize_f32(float x, float inv_scale, int32_t zero_point, int32_t qmin, int32_t qmax)
{
    return quantize_f32(x, inv_scale, zero_point, qmin, qmax);
}

int32_t gapc_quantize_f16(gapc_f16_t x, float inv_scale, int32_t zero_point, int32_t qmin, int32_t qmax)
{
    return quantize_f32(gapc_f16_to_f32(x), inv_scale, zero_point, qmin, qmax);
}

int32_t gapc_quantize_bf16(gapc_bf16_t x, float inv_scale, int32_t zero_point, int32_t qmin, int32_t qmax)
{
    return quantize_f32(gapc_bf16_to_f32(x), inv_scale, zero_point, qmin, qmax);
}

/* ----------------------------------------------------------- approx ---- */

#define LOG2E_BITS 0x3FB8AA3Bu
#define LN2_HI_BITS 0x3F318000u
#define LN2_LO_BITS 0xB95E8083u
#define MAGIC_ROUND 12582912.0f /* 1.5 * 2^23 */
#define EXP_OVERFLOW 89.0f
#define EXP_UNDERFLOW (-104.0f)

/* 2^k for k in [-126, 127] from its bit pattern. */
static float pow2(int32_t k)
{
    return gapc_f32_from_bits((uint32_t)(k + 127) << 23);
}

float gapc_exp_f32(float x)
{
    /* Taylor coefficients 1/n!, n = 0..=6. */
    const float poly[7] = {
        1.0f, 1.0f, 0.5f,
        gapc_f32_from_bits(0x3E2AAAABu), /* 1/6 */
        gapc_f32_from_bits(0x3D2AAAABu), /* 1/24 */
        gapc_f32_from_bits(0x3C088889u), /* 1/120 */
        gapc_f32_from_bits(0x3AB60B61u), /* 1/720 */
    };
    if (is_nan_f32(x)) {
        return x;
    }
    if (x > EXP_OVERFLOW) {
        return gapc_f32_from_bits(0x7F800000u);
    }
    if (x < EXP_UNDERFLOW) {
        return 0.0f;
    }
    float kf = (x * gapc_f32_from_bits(LOG2E_BITS) + MAGIC_ROUND) - MAGIC_ROUND;
    int32_t k = (int32_t)kf; /* integral, |kf| <= 151: exact */
    float r = (x - kf * gapc_f32_from_bits(LN2_HI_BITS)) - kf * gapc_f32_from_bits(LN2_LO_BITS);
    float p = poly[6];
    for (int i = 5; i >= 0; i--) {
        p = p * r + poly[i];
    }
    int32_t k1 = k >= 0 ? k / 2 : -((-k + 1) / 2); /* k >> 1, arithmetic */
    int32_t k2 = k - k1;
    return (p * pow2(k1)) * pow2(k2);
}

static float recip_core(float a)
{
    float y = gapc_f32_from_bits(0x7EF311C3u - gapc_f32_bits(a));
    for (int i = 0; i < 3; i++) {
        float e = 1.0f - a * y;
        y = y + y * e;
    }
    return y;
}

float gapc_recip_f32(float x)
{
    uint32_t sign = gapc_f32_bits(x) & 0x80000000u;
    float a = gapc_f32_from_bits(gapc_f32_bits(x) & 0x7FFFFFFFu);
    float y;
    if (is_nan_f32(a)) {
        return x;
    } else if (a == 0.0f || a < pow2(-126) * 0.25f) {
        y = gapc_f32_from_bits(0x7F800000u);
    } else if (a == gapc_f32_from_bits(0x7F800000u)) {
        y = 0.0f;
    } else if (a > pow2(125)) {
        y = recip_core(a * pow2(-8)) * pow2(-8);
    } else if (a < pow2(-125)) {
        y = recip_core(a * pow2(8)) * pow2(8);
    } else {
        y = recip_core(a);
    }
    return gapc_f32_from_bits(gapc_f32_bits(y) | sign);
}

static float rsqrt_core(float x)
{
    float h = 0.5f * x;
    float y = gapc_f32_from_bits(0x5F375A86u - (gapc_f32_bits(x) >> 1));
    for (int i = 0; i < 3; i++) {
        float r = 0.5f - h * (y * y);
        y = y + y * r;
    }
    return y;
}

float gapc_rsqrt_f32(float x)
{
    if (is_nan_f32(x) || x < 0.0f) {
        return gapc_f32_from_bits(GAPC_F32_CANONICAL_NAN);
    }
    if (x == 0.0f) {
        return gapc_f32_from_bits(0x7F800000u);
    }
    if (x == gapc_f32_from_bits(0x7F800000u)) {
        return 0.0f;
    }
    if (x < pow2(-125)) {
        return rsqrt_core(x * pow2(24)) * pow2(12);
    }
    return rsqrt_core(x);
}

float gapc_sigmoid_f32(float x)
{
    if (x >= 0.0f) {
        return gapc_recip_f32(1.0f + gapc_exp_f32(-x));
    }
    float e = gapc_exp_f32(x);
    return e * gapc_recip_f32(1.0f + e);
}

float gapc_tanh_f32(float x)
{
    const float small = 0.015625f; /* 2^-6 */
    const float one = 10.0f;
    uint32_t sign = gapc_f32_bits(x) & 0x80000000u;
    float a = gapc_f32_from_bits(gapc_f32_bits(x) & 0x7FFFFFFFu);
    float y;
    if (a < small) {
        y = a + a * ((a * a) * gapc_f32_from_bits(0xBEAAAAABu));
    } else if (a > one) {
        y = 1.0f;
    } else {
        /* NaN reaches this branch (both comparisons false), as in Rust. */
        float t = gapc_exp_f32(-2.0f * a);
        y = (1.0f - t) * gapc_recip_f32(1.0f + t);
    }
    return gapc_f32_from_bits(gapc_f32_bits(y) | sign);
}

gapc_f16_t gapc_exp_f16(gapc_f16_t x) { return gapc_f16_from_f32(gapc_exp_f32(gapc_f16_to_f32(x))); }
gapc_f16_t gapc_sigmoid_f16(gapc_f16_t x) { return gapc_f16_from_f32(gapc_sigmoid_f32(gapc_f16_to_f32(x))); }
gapc_f16_t gapc_tanh_f16(gapc_f16_t x) { return gapc_f16_from_f32(gapc_tanh_f32(gapc_f16_to_f32(x))); }
gapc_f16_t gapc_rsqrt_f16(gapc_f16_t x) { return gapc_f16_from_f32(gapc_rsqrt_f32(gapc_f16_to_f32(x))); }
gapc_f16_t gapc_recip_f16(gapc_f16_t x) { return gapc_f16_from_f32(gapc_recip_f32(gapc_f16_to_f32(x))); }
gapc_bf16_t gapc_exp_bf16(gapc_bf16_t x) { return gapc_bf16_from_f32(gapc_exp_f32(gapc_bf16_to_f32(x))); }
gapc_bf16_t gapc_sigmoid_bf16(gapc_bf16_t x) { return gapc_bf16_from_f32(gapc_sigmoid_f32(gapc_bf16_to_f32(x))); }
gapc_bf16_t gapc_tanh_bf16(gapc_bf16_t x) { return gapc_bf16_from_f32(gapc_tanh_f32(gapc_bf16_to_f32(x))); }
gapc_bf16_t gapc_rsqrt_bf16(gapc_bf16_t x) { return gapc_bf16_from_f32(gapc_rsqrt_f32(gapc_bf16_to_f32(x))); }
gapc_bf16_t gapc_recip_bf16(gapc_bf16_t x) { return gapc_bf16_from_f32(gapc_recip_f32(gapc_bf16_to_f32(x))); }

/* ---------------------------------------------------------- kernels ---- */

float gapc_dot_f16(const gapc_f16_t *x, const gapc_f16_t *w, size_t n)
{
    float acc = 0.0f;
    for (size_t i = 0; i < n; i++) {
        acc = acc + gapc_f16_to_f32(x[i]) * gapc_f16_to_f32(w[i]);
    }
    return acc;
}

float gapc_dot_bf16(const gapc_bf16_t *x, const gapc_bf16_t *w, size_t n)
{
    float acc = 0.0f;
    for (size_t i = 0; i < n; i++) {
        acc = acc + gapc_bf16_to_f32(x[i]) * gapc_bf16_to_f32(w[i]);
    }
    return acc;
}

gapc_f16_t gapc_linear_f16(const gapc_f16_t *x, const gapc_f16_t *w, size_t n, gapc_f16_t bias)
{
    return gapc_f16_from_f32(gapc_dot_f16(x, w, n) + gapc_f16_to_f32(bias));
}

int gapc_layernorm_f16(const gapc_f16_t *x, const gapc_f16_t *gamma, const gapc_f16_t *beta, float eps,
                       size_t n, gapc_f16_t *y)
{
    return gapc_layernorm_f16_strided(x, 1, gamma, beta, 1, eps, n, y, 1);
}

int gapc_layernorm_f16_strided(const gapc_f16_t *x, size_t x_stride, const gapc_f16_t *gamma,
                               const gapc_f16_t *beta, size_t gb_stride, float eps, size_t n,
                               gapc_f16_t *y, size_t y_stride)
{
    if (n == 0) {
        return -1;
    }
    /* Rust: x.len() as f32 (round to nearest for n > 2^24). */
    float n_inv = gapc_recip_f32((float)n);
    float s = 0.0f;
    for (size_t i = 0; i < n; i++) {
        s = s + gapc_f16_to_f32(x[i * x_stride]);
    }
    float mean = s * n_inv;
    float q = 0.0f;
    for (size_t i = 0; i < n; i++) {
        float d = gapc_f16_to_f32(x[i * x_stride]) - mean;
        q = q + d * d;
    }
    float rstd = gapc_rsqrt_f32(q * n_inv + eps);
    for (size_t i = 0; i < n; i++) {
        float v = ((gapc_f16_to_f32(x[i * x_stride]) - mean) * rstd) * gapc_f16_to_f32(gamma[i * gb_stride]) +
                  gapc_f16_to_f32(beta[i * gb_stride]);
        y[i * y_stride] = gapc_f16_from_f32(v);
    }
    return 0;
}

int gapc_softmax_f16(const gapc_f16_t *x, size_t n, gapc_f16_t *y)
{
    if (n == 0) {
        return -1;
    }
    float m = gapc_f16_to_f32(x[0]);
    for (size_t i = 1; i < n; i++) {
        float v = gapc_f16_to_f32(x[i]);
        if (v > m) {
            m = v;
        }
    }
    float s = 0.0f;
    for (size_t i = 0; i < n; i++) {
        s = s + gapc_exp_f32(gapc_f16_to_f32(x[i]) - m);
    }
    float inv = gapc_recip_f32(s);
    /* Each x[i] is read before y[i] is written, so y may alias x. */
    for (size_t i = 0; i < n; i++) {
        y[i] = gapc_f16_from_f32(gapc_exp_f32(gapc_f16_to_f32(x[i]) - m) * inv);
    }
    return 0;
}
