/*
 * gapc numerics contract in C: the run-time half of compiler/numerics
 * (crate gapc-numerics), function for function, bit for bit.
 * docs/numerics.md is the prose definition; each function names its Rust
 * counterpart. Compile with -std=c11 -ffp-contract=off, no fast-math,
 * FLT_EVAL_METHOD == 0 (checked below), subnormals on.
 *
 * Storage types: f16 and bf16 values are passed as their uint16_t bit
 * patterns (no compiler support for _Float16 needed). int32 accumulators
 * wrap (accumulate in uint32_t, reinterpret with gapc_i32_from_u32).
 */
#ifndef GAPC_NUMERICS_H
#define GAPC_NUMERICS_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef uint16_t gapc_f16_t;  /* IEEE binary16 bits */
typedef uint16_t gapc_bf16_t; /* bfloat16 bits */

#define GAPC_F16_CANONICAL_NAN 0x7E00u
#define GAPC_BF16_CANONICAL_NAN 0x7FC0u
#define GAPC_F32_CANONICAL_NAN 0x7FC00000u
#define GAPC_MAX_SHIFT 31

/* ------------------------------------------------------------- int8 ---- */

/* One output channel's requantization (Rust: int8::Requant with its
 * Multiplier flattened). shift ∈ [0, 31]; larger shifts are clamped to 31
 * like the Rust code does. */
typedef struct {
    uint32_t scale;
    uint8_t shift;
    int32_t zero_point;
    int32_t qmin;
    int32_t qmax;
} gapc_requant_t;

/* Defined two's-complement reinterpretation (C's conversion of an
 * out-of-range unsigned value is implementation-defined). */
int32_t gapc_i32_from_u32(uint32_t u);

/* int8::rounding_shift_right: (v + 2^(shift-1)) >> shift, shift 0 = identity. */
int64_t gapc_rounding_shift_right(int64_t v, uint8_t shift);

/* int8::requantize: result in [qmin, qmax]. */
int32_t gapc_requantize(int32_t acc, const gapc_requant_t *p);

/* int8::requantize_hwc_i8/u8: n accumulators, channels-last with c channels
 * (element i uses params[i % c]). Returns 0, or -1 if c == 0, n % c != 0 or
 * a channel's [qmin, qmax] leaves the output type (nothing written then). */
int gapc_requantize_hwc_i8(const int32_t *acc, size_t n, const gapc_requant_t *params, size_t c,
                           int8_t *out);
int gapc_requantize_hwc_u8(const int32_t *acc, size_t n, const gapc_requant_t *params, size_t c,
                           uint8_t *out);

/* int8::dot_i8 / dot_u8_i8: wrapping int32 dot products over n elements. */
int32_t gapc_dot_i8(const int8_t *x, const int8_t *w, size_t n);
int32_t gapc_dot_u8_i8(const uint8_t *x, const int8_t *w, size_t n);

/* NE16 normquant of one channel (Rust: int8::Ne16Norm). */
typedef enum { GAPC_NE16_OUT_S8 = 0, GAPC_NE16_OUT_U8 = 1 } gapc_ne16_out_t;
typedef struct {
    uint32_t scale;
    uint8_t scale_bits; /* 8, 16 or 32 */
    uint8_t shift;
    uint8_t has_bias; /* NORM_BIAS */
    int32_t bias;     /* pre-scaled bias, used when has_bias */
    gapc_ne16_out_t out;
} gapc_ne16_norm_t;

/* int8::ne16_normquant: the hardware's multiply, 32-bit wrapping bias add
 * (48-bit sign extension without bias), truncating shift, saturation. */
int32_t gapc_ne16_normquant(int32_t acc, const gapc_ne16_norm_t *p);

/* int8::ne16_fold: bias_ne16 = bias*scale + 2^(shift-1) + zp*2^shift.
 * Returns 0 on success, or a negative gapc_ne16_fold_error. */
enum {
    GAPC_NE16_FOLD_UNSUPPORTED_CLIP = -1,
    GAPC_NE16_FOLD_SCALE_TOO_WIDE = -2,
    GAPC_NE16_FOLD_BIAS_OVERFLOW = -3,
    GAPC_NE16_FOLD_BAD_BITS = -4
};
int gapc_ne16_fold(int32_t bias, const gapc_requant_t *p, uint8_t scale_bits, gapc_ne16_norm_t *out);

/* int8::ne16_fits_without_wrap. */
int gapc_ne16_fits_without_wrap(int32_t acc_min, int32_t acc_max, const gapc_ne16_norm_t *p);

/* int8::ne16_signed_input_bias: bias - 128*weight_sum, wrapping. */
int32_t gapc_ne16_signed_input_bias(int32_t bias, int32_t weight_sum);

/* ------------------------------------------------------ elementwise ---- */

/* elementwise::AddParams. */
typedef struct {
    uint32_t scale_a;
    uint32_t scale_b;
    uint8_t shift;
    int32_t zero_a;
    int32_t zero_b;
    int32_t zero_out;
    int32_t qmin;
    int32_t qmax;
} gapc_add_params_t;

int32_t gapc_add_requant(int32_t a, int32_t b, const gapc_add_params_t *p); /* add_requant */
int8_t gapc_add_i8(int8_t a, int8_t b, const gapc_add_params_t *p);          /* add_i8 */
/* avgpool_i8: requantize(sum (x - zp_in)) over n window elements. */
int32_t gapc_avgpool_i8(const int8_t *window, size_t n, int32_t zp_in, const gapc_requant_t *p);
/* maxpool_i8: returns 0 and writes *out, or -1 for an empty window. */
int gapc_maxpool_i8(const int8_t *window, size_t n, int8_t *out);
int32_t gapc_rescale(int32_t x, int32_t zp_in, const gapc_requant_t *p); /* rescale */

/* ------------------------------------------------------------ float ---- */

uint32_t gapc_f32_bits(float x);
float gapc_f32_from_bits(uint32_t b);

gapc_f16_t gapc_f16_from_f32(float x);    /* RNE, overflow to inf, NaN -> 0x7E00 */
float gapc_f16_to_f32(gapc_f16_t h);      /* exact, NaN -> 0x7FC00000 */
gapc_bf16_t gapc_bf16_from_f32(float x);  /* RNE, NaN -> 0x7FC0 */
float gapc_bf16_to_f32(gapc_bf16_t h);    /* exact, NaN -> 0x7FC00000 */
gapc_f16_t gapc_bf16_to_f16(gapc_bf16_t h);
gapc_bf16_t gapc_f16_to_bf16(gapc_f16_t h);

gapc_f16_t gapc_add_f16(gapc_f16_t a, gapc_f16_t b);
gapc_f16_t gapc_sub_f16(gapc_f16_t a, gapc_f16_t b);
gapc_f16_t gapc_mul_f16(gapc_f16_t a, gapc_f16_t b);
gapc_f16_t gapc_div_f16(gapc_f16_t a, gapc_f16_t b);
gapc_bf16_t gapc_add_bf16(gapc_bf16_t a, gapc_bf16_t b);
gapc_bf16_t gapc_sub_bf16(gapc_bf16_t a, gapc_bf16_t b);
gapc_bf16_t gapc_mul_bf16(gapc_bf16_t a, gapc_bf16_t b);
gapc_bf16_t gapc_div_bf16(gapc_bf16_t a, gapc_bf16_t b);

/* float::round_half_even_f32: NaN -> 0, clamp to ±2^22, magic-number RNE. */
int32_t gapc_round_half_even_f32(float v);
gapc_f16_t gapc_dequantize_f16(int32_t q, int32_t zero_point, float scale);
gapc_bf16_t gapc_dequantize_bf16(int32_t q, int32_t zero_point, float scale);
/* f32 -> int: clamp(rhe(x * inv_scale) + zp, qmin, qmax) (graph inputs). */
int32_t gapc_quantize_f32(float x, float inv_scale, int32_t zero_point, int32_t qmin, int32_t qmax);
int32_t gapc_quantize_f16(gapc_f16_t x, float inv_scale, int32_t zero_point, int32_t qmin, int32_t qmax);
int32_t gapc_quantize_bf16(gapc_bf16_t x, float inv_scale, int32_t zero_point, int32_t qmin,
                           int32_t qmax);

/* ----------------------------------------------------------- approx ---- */

float gapc_exp_f32(float x);
float gapc_recip_f32(float x);
float gapc_rsqrt_f32(float x);
float gapc_sigmoid_f32(float x);
float gapc_tanh_f32(float x);
/* Storage versions: widen, f32 sequence, round once. */
gapc_f16_t gapc_exp_f16(gapc_f16_t x);
gapc_f16_t gapc_sigmoid_f16(gapc_f16_t x);
gapc_f16_t gapc_tanh_f16(gapc_f16_t x);
gapc_f16_t gapc_rsqrt_f16(gapc_f16_t x);
gapc_f16_t gapc_recip_f16(gapc_f16_t x);
gapc_bf16_t gapc_exp_bf16(gapc_bf16_t x);
gapc_bf16_t gapc_sigmoid_bf16(gapc_bf16_t x);
gapc_bf16_t gapc_tanh_bf16(gapc_bf16_t x);
gapc_bf16_t gapc_rsqrt_bf16(gapc_bf16_t x);
gapc_bf16_t gapc_recip_bf16(gapc_bf16_t x);

/* ---------------------------------------------------------- kernels ---- */

/* kernels::dot_f16 / dot_bf16: f32 accumulation in index order from 0. */
float gapc_dot_f16(const gapc_f16_t *x, const gapc_f16_t *w, size_t n);
float gapc_dot_bf16(const gapc_bf16_t *x, const gapc_bf16_t *w, size_t n);
/* kernels::linear_f16: f16(dot + f32(bias)). */
gapc_f16_t gapc_linear_f16(const gapc_f16_t *x, const gapc_f16_t *w, size_t n, gapc_f16_t bias);
/* kernels::layernorm_f16 over one row of n; returns -1 if n == 0. y may alias x. */
int gapc_layernorm_f16(const gapc_f16_t *x, const gapc_f16_t *gamma, const gapc_f16_t *beta, float eps,
                       size_t n, gapc_f16_t *y);
/* The same over strided elements: x[i*x_stride], gamma/beta[i*gb_stride]
 * (0: one scalar for the row, as InstanceNorm's per-channel scale), y[i*y_stride]. */
int gapc_layernorm_f16_strided(const gapc_f16_t *x, size_t x_stride, const gapc_f16_t *gamma,
                               const gapc_f16_t *beta, size_t gb_stride, float eps, size_t n,
                               gapc_f16_t *y, size_t y_stride);
/* kernels::softmax_f16 over one row of n (exp recomputed: same bits);
 * returns -1 if n == 0. y may alias x. */
int gapc_softmax_f16(const gapc_f16_t *x, size_t n, gapc_f16_t *y);

#ifdef __cplusplus
}
#endif

#endif /* GAPC_NUMERICS_H */
