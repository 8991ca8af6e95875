/*
 * gapc cluster kernels, the NE16 functional oracle and the NE16 driver.
 *
 * Cluster kernels take one argument struct and are written to be the entry
 * of pi_cl_team_fork(n, kernel, &args): each core computes the output rows
 * (or elements) [core·chunk, (core+1)·chunk) with chunk = ceil(rows / n),
 * using pi_core_id() and pi_cl_team_nb_cores(). Every output element is
 * computed by one loop in a fixed order, so results do not depend on the
 * core count; called outside a fork a kernel computes everything.
 *
 * Layouts: activations HWC (channels last, contiguous), conv weights OHWI
 * ([out_c][k_h][k_w][in_c / groups]), FC weights [N][K]. int32 accumulators
 * wrap; requantization is gapc_requantize per output channel with the
 * layer bias added to the accumulator first (numerics contract). An input
 * zero point is folded into the bias by the compiler; padding reads
 * `pad_value` (the input zero point) so that folding stays exact.
 */
#ifndef GAPC_KERNELS_H
#define GAPC_KERNELS_H

#include "gapc_numerics.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Element type of an int8-family tensor. */
typedef enum { GAPC_S8 = 0, GAPC_U8 = 1 } gapc_i8type_t;

/* Rows [*start, *end) of `rows` this core computes. */
void gapc_core_split(uint32_t rows, uint32_t *start, uint32_t *end);

/* Broadcast index walk shared by the broadcasting binary kernels: an output
 * index space of `rank` dims of `shape`, two operands read at
 * sum(index[d] * strides[d]) (element strides, 0 along a broadcast dim).
 * gapc_bcast_start positions the walk at flat output index i0;
 * gapc_bcast_step advances it by one (the innermost dim first, carrying
 * outwards, as an odometer). */
#define GAPC_EW_MAX_RANK 6
typedef struct {
    uint32_t rank;
    uint32_t shape[GAPC_EW_MAX_RANK];
    uint32_t a_strides[GAPC_EW_MAX_RANK];
    uint32_t b_strides[GAPC_EW_MAX_RANK];
} gapc_bcast_t;
typedef struct {
    uint32_t idx[GAPC_EW_MAX_RANK];
    size_t ao, bo;
} gapc_bcast_walk_t;
/* Output elements of a broadcast (0 for a rank outside 1..GAPC_EW_MAX_RANK). */
static inline uint32_t gapc_bcast_elems(const gapc_bcast_t *g)
{
    if (g->rank == 0 || g->rank > GAPC_EW_MAX_RANK) {
        return 0;
    }
    uint32_t n = 1;
    for (uint32_t d = 0; d < g->rank; d++) {
        n *= g->shape[d];
    }
    return n;
}
static inline void gapc_bcast_start(const gapc_bcast_t *g, uint32_t i0, gapc_bcast_walk_t *w)
{
    w->ao = 0;
    w->bo = 0;
    for (uint32_t d = g->rank; d-- > 0;) {
        w->idx[d] = i0 % g->shape[d];
        i0 /= g->shape[d];
        w->ao += (size_t)w->idx[d] * g->a_strides[d];
        w->bo += (size_t)w->idx[d] * g->b_strides[d];
    }
}
static inline void gapc_bcast_step(const gapc_bcast_t *g, gapc_bcast_walk_t *w)
{
    for (uint32_t d = g->rank; d-- > 0;) {
        w->ao += g->a_strides[d];
        w->bo += g->b_strides[d];
        if (++w->idx[d] < g->shape[d]) {
            return;
        }
        w->ao -= (size_t)g->shape[d] * g->a_strides[d];
        w->bo -= (size_t)g->shape[d] * g->b_strides[d];
        w->idx[d] = 0;
    }
}

/* ------------------------------------------------------ cluster int8 ---- */

typedef struct {
    const void *in;   /* [in_h][in_w][in_c], in_type */
    const int8_t *w;  /* [out_c][k_h][k_w][in_c / groups] */
    const int32_t *bias;          /* [out_c] or NULL */
    const gapc_requant_t *rq;     /* [out_c] */
    void *out;        /* [out_h][out_w][out_c], out_type */
    uint32_t in_h, in_w, in_c;
    uint32_t out_h, out_w, out_c;
    uint32_t k_h, k_w, stride_h, stride_w, dil_h, dil_w; /* dilation 0 means 1 */
    uint32_t pad_top, pad_left; /* bottom/right padding follows from out_h/out_w */
    uint32_t groups;            /* 1 = dense, in_c = out_c = groups: depthwise */
    int32_t pad_value;
    gapc_i8type_t in_type, out_type;
} gapc_conv_i8_args_t;
/* Entry for pi_cl_team_fork; splits output rows. */
void gapc_conv_i8(void *args);

typedef struct {
    const void *in;  /* [m][k], in_type */
    const int8_t *w; /* [n][k] */
    const int32_t *bias;      /* [n] or NULL */
    const gapc_requant_t *rq; /* [n] */
    void *out;       /* [m][n], out_type */
    uint32_t m, k, n;
    gapc_i8type_t in_type, out_type;
} gapc_fc_i8_args_t;
/* Splits output features n across cores (all m rows per feature). */
void gapc_fc_i8(void *args);

typedef enum { GAPC_POOL_MAX = 0, GAPC_POOL_AVG = 1 } gapc_pool_kind_t;
typedef struct {
    const int8_t *in; /* [in_h][in_w][c] */
    int8_t *out;      /* [out_h][out_w][c] */
    uint32_t in_h, in_w, c, out_h, out_w;
    uint32_t k_h, k_w, stride_h, stride_w, pad_top, pad_left;
    gapc_pool_kind_t kind;
    /* avg: requantize(sum over in-bounds (x - zp_in)) with rq_by_count[count]
     * when rq_by_count is set (count_include_pad = 0: count = in-bounds
     * elements, 1..k_h*k_w), else with rq (padding counted as zp_in). */
    int32_t zp_in;
    const gapc_requant_t *rq;
    const gapc_requant_t *rq_by_count; /* [k_h*k_w + 1] or NULL */
} gapc_pool_i8_args_t;
/* Max pool ignores padding (window clipped to the input). Splits rows. */
void gapc_pool_i8(void *args);

typedef struct {
    const int8_t *a, *b;
    int8_t *out;
    uint32_t n;
    gapc_add_params_t p;
} gapc_add_i8_args_t;
/* Residual add with two scales (gapc_add_i8); splits elements. */
void gapc_add_i8_kernel(void *args);

/* The same add with numpy broadcasting: out is contiguous [bc.shape], a and
 * b are read through the walk of bc (gapc_bcast_t). Splits output elements. */
typedef struct {
    const int8_t *a, *b;
    int8_t *out;
    gapc_bcast_t bc;
    gapc_add_params_t p;
} gapc_add_i8_bcast_args_t;
void gapc_add_i8_bcast_kernel(void *args);

typedef struct {
    const int8_t *in; /* [pixels][in_c] */
    int8_t *out;      /* [pixels][out_c], writes channels [c_offset, c_offset + in_c) */
    uint32_t pixels, in_c, out_c, c_offset;
    int32_t zp_in;
    gapc_requant_t rq; /* gapc_rescale(x, zp_in, rq) */
} gapc_concat_i8_args_t;
/* One input of a concat along channels, requantized to the output scale. */
void gapc_concat_i8(void *args);

typedef struct {
    const int8_t *x;
    int8_t *y; /* may alias x */
    uint32_t n;
    int32_t zero_point; /* y = max(x, zero_point): ReLU on int8 */
} gapc_relu_i8_args_t;
/* Standalone int8 ReLU (one not fused into a conv's clip); splits elements. */
void gapc_relu_i8(void *args);

typedef struct {
    const int8_t *x;
    int8_t *y; /* may alias x */
    uint32_t n;
    int32_t lo, hi; /* y = min(max(x, lo), hi): Clip with constant bounds */
} gapc_clip_i8_args_t;
/* int8 Clip (ReLU6 and friends) on the input's grid; splits elements. */
void gapc_clip_i8(void *args);

typedef struct {
    const int8_t *x;
    int8_t *y; /* may alias x */
    uint32_t n;
    int8_t table[256]; /* y = table[x + 128], computed by the compiler */
} gapc_lut_i8_args_t;
/* int8 elementwise unary by table lookup (LeakyRelu, HardSwish, ...); splits elements. */
void gapc_lut_i8(void *args);

/* ---------------------------------------------------------- NE16 ------- */

typedef enum {
    GAPC_NE16_CONV3X3 = 0,
    GAPC_NE16_DW3X3 = 1,
    GAPC_NE16_CONV1X1 = 2,
    GAPC_NE16_LINEAR = 3
} gapc_ne16_mode_t;

enum {
    GAPC_NE16_OK = 0,
    GAPC_NE16_BAD_MODE = -1,
    GAPC_NE16_BAD_STRIDE = -2,
    GAPC_NE16_BAD_PADDING = -3,
    GAPC_NE16_BAD_SHAPE = -4,
    GAPC_NE16_BAD_NORM = -5,
    GAPC_NE16_BAD_SLOT = -6,
    GAPC_NE16_SLOT_BUSY = -7,
    /* Host register model only: a register value it does not model. */
    GAPC_NE16_BAD_REGS = -8,
    /* Host register model only: a bus address outside every known region. */
    GAPC_NE16_BAD_ADDR = -9
};

/* The functional NE16 oracle (ne16_host.c): what a job computes, bit for
 * bit, from unpacked operands; the unit tests compare the register path
 * against it. uint8 HWC input, int8 OHWI weights (unpacked), per-channel
 * normquant with the bias folded in (gapc_ne16_fold), int8 or uint8 output
 * per norm[0].out. Linear: in is [in_c], out [out_c], weights
 * [out_c][in_c]. Depthwise: in_c == out_c. */
typedef struct {
    gapc_ne16_mode_t mode;
    const uint8_t *in;
    const int8_t *w;
    const gapc_ne16_norm_t *norm; /* [out_c] */
    void *out;
    uint32_t in_h, in_w, in_c, out_h, out_w, out_c;
    uint32_t stride; /* 1 or 2 (3x3 modes); 1 for 1x1 and linear */
    uint32_t pad_top, pad_left, pad_bottom, pad_right; /* 0 or 1 each, 3x3 modes */
    uint8_t pad_value;
    /* Bytes from one output channel's weights to the next; 0 = dense
     * (k*k*in_c, depthwise k*k). */
    uint32_t w_stride;
} gapc_ne16_ref_job_t;

/* Checks the job against what NE16 can do; 0 or a negative code. */
int gapc_ne16_ref_check(const gapc_ne16_ref_job_t *job);
/* Runs the job to completion; returns gapc_ne16_ref_check's code. */
int gapc_ne16_ref_run(const gapc_ne16_ref_job_t *job);

/* An NE16 job as the hardware takes it (docs/ne16.md): operands in NE16's
 * memory layouts, which the compiler writes at compile time.
 * - w: bit-plane weights (gapc_ne16_pack_weights): output channel o's
 *   slot starts at o*w_stride and holds, per group of 16 input channels,
 *   8 bit planes x (9 taps | 1) x 2 bytes of 16 one-bit lanes of w+128.
 *   Depthwise: the 16-channel group g sits in the slot of channel 16g.
 *   Linear runs as a 1x1 job on a 1x1 image (1x1 layout).
 * - norm: 12 bytes per output channel, in blocks of 32 channels
 *   (gapc_ne16_pack_norm): a block of n channels at byte 384*b holds
 *   scale[n] (scale_bits wide, LE) at 0, int32 bias[n] at 4n and uint8
 *   shift[n] at 8n.
 * Everything else as in gapc_ne16_ref_job_t. */
typedef struct {
    gapc_ne16_mode_t mode;
    const uint8_t *in;
    const uint8_t *w;
    const uint8_t *norm;
    void *out;
    uint32_t in_h, in_w, in_c, out_h, out_w, out_c;
    uint32_t stride;
    uint32_t pad_top, pad_left, pad_bottom, pad_right;
    uint8_t pad_value;
    uint32_t w_stride;     /* bytes per output-channel weight slot */
    uint8_t scale_bits;    /* 8, 16 or 32 */
    gapc_ne16_out_t out_type;
} gapc_ne16_job_t;

/* Bytes of one output channel's packed weights (the smallest w_stride). */
uint32_t gapc_ne16_weight_slot_bytes(gapc_ne16_mode_t mode, uint32_t in_c);
/* Packs int8 OHWI weights ([out_c][k][k][in_c], depthwise [out_c][k][k],
 * linear [out_c][in_c]) into `dst` (out_c * w_stride bytes, zeroed first). */
void gapc_ne16_pack_weights(gapc_ne16_mode_t mode, const int8_t *w, uint32_t in_c, uint32_t out_c,
                            uint32_t w_stride, uint8_t *dst);
/* Packs per-channel normquant parameters (bias on, one output type) into
 * `dst` (12 * out_c bytes, zeroed first); 0 or GAPC_NE16_BAD_NORM. */
int gapc_ne16_pack_norm(const gapc_ne16_norm_t *norm, uint32_t out_c, uint8_t scale_bits, uint8_t *dst);

/* Checks a hardware job; 0 or a negative code. */
int gapc_ne16_check(const gapc_ne16_job_t *job);
/* The register driver (ne16_hal.c): enqueue splits the job into NE16
 * tasks (one per output-channel subtile; stride 2 also per 2x2 output
 * block, as pulp-nnx does), programs each through the task registers and
 * commits it; wait blocks until the tasks are done. Two job slots (0, 1);
 * wait logs "ne16-wait s<slot>" on the host. On the host, the writes land
 * in a register file and the host register model (ne16_hal.c) executes
 * each committed task from the register file alone. */
int gapc_ne16_enqueue(uint32_t slot, const gapc_ne16_job_t *job);
int gapc_ne16_wait(uint32_t slot);
/* Signed int8 activations fed as x + 128 (in place allowed). */
void gapc_ne16_shift_input(const int8_t *in, uint8_t *out, size_t n);

#ifdef GAPC_HOST
/* Host register model hooks for tests: called with the task register file
 * (24 words, NE16_REG_* order) after programming and before execution. */
void gapc_ne16_host_set_tamper(void (*hook)(uint32_t *task_regs));
/* Tasks the host register model executed since the start. */
uint32_t gapc_ne16_host_tasks(void);
#endif

/* ------------------------------------------------------- cluster f16 ---- */

typedef struct {
    const gapc_f16_t *x; /* [rows][n] */
    const gapc_f16_t *gamma, *beta; /* [n] */
    gapc_f16_t *y;       /* [rows][n], may alias x */
    uint32_t rows, n;
    float eps;
} gapc_layernorm_f16_args_t;
void gapc_layernorm_f16_kernel(void *args); /* splits rows */

/* InstanceNorm over an HWC tile holding `channels` whole channels of hw
 * pixels each: per channel c, layernorm of x[i*channels + c] with the
 * scalars gamma[c], beta[c] (kernels::layernorm_f16 per channel). */
typedef struct {
    const gapc_f16_t *x;
    const gapc_f16_t *gamma, *beta; /* [channels]: this tile's channels */
    gapc_f16_t *y;
    uint32_t hw, channels;
    float eps;
} gapc_instancenorm_f16_args_t;
void gapc_instancenorm_f16_kernel(void *args); /* splits channels */

/* Inference BatchNorm over channels-last f16 pixels (kernels::batchnorm_f16):
 * per channel a = f32(scale)*rsqrt_f32(f32(var)+eps), b = f32(bias) -
 * f32(mean)*a, then y = f16(f32(x)*a + b) (multiply, then add). Splits
 * channels: each core computes its channels' a, b once. y may alias x. */
typedef struct {
    const gapc_f16_t *x; /* [pixels][channels] */
    const gapc_f16_t *scale, *bias, *mean, *var; /* [channels] */
    gapc_f16_t *y;
    uint32_t pixels, channels;
    float eps;
} gapc_batchnorm_f16_args_t;
void gapc_batchnorm_f16_kernel(void *args);

typedef struct {
    const gapc_f16_t *x; /* [rows][n] */
    gapc_f16_t *y;       /* may alias x */
    uint32_t rows, n;
} gapc_softmax_f16_args_t;
void gapc_softmax_f16_kernel(void *args); /* splits rows */

/* Softmax along a non-last axis: x is [outer][n][inner], each of the
 * outer*inner columns of n elements at stride inner is one softmax_f16 row
 * (same operation order as gapc_softmax_f16). Splits columns; y may alias x. */
typedef struct {
    const gapc_f16_t *x;
    gapc_f16_t *y;
    uint32_t outer, n, inner;
} gapc_softmax_axis_f16_args_t;
void gapc_softmax_axis_f16_kernel(void *args);

typedef struct {
    const gapc_f16_t *x; /* [m][k] */
    const gapc_f16_t *w; /* [n][k] */
    const gapc_f16_t *bias; /* [n] or NULL (zero) */
    gapc_f16_t *y;       /* [m][n] */
    uint32_t m, k, n;
} gapc_fc_f16_args_t;
void gapc_fc_f16_kernel(void *args); /* splits output features */

/* Gather rows: y[i] = table[idx[i]] (rows of row_len elements of elem_bytes).
 * Negative indices count from the end (ONNX); an index outside
 * [-n_rows, n_rows) writes a zero row and sets *bad_index (if not NULL). */
typedef struct {
    const void *table;
    const int32_t *idx;
    void *y;
    uint32_t n_idx, n_rows, row_len, elem_bytes;
    int *bad_index;
} gapc_gather_args_t;
void gapc_gather_rows(void *args); /* splits indices */

/* Slice and Pad of a tile, any element type (elem_bytes 1..4): output
 * element (j_0, .., j_{rank-1}) reads input index i_d = first[d] + j_d * step[d]
 * on every axis d. An index outside [0, extent[d]) takes the border: the
 * constant `value` (its elem_bytes low bytes, little-endian), the nearest edge,
 * or the reflection without repeating the edge (period 2 * (extent - 1)),
 * as ONNX Pad. The source tile starts at input index origin[d] with byte
 * strides src_strides; the output tile has byte strides dst_strides. Splits
 * the outermost output dimension; each element is one copy, so the result
 * does not depend on the core count. */
#define GAPC_REMAP_MAX_RANK 8
typedef enum { GAPC_BORDER_CONSTANT = 0, GAPC_BORDER_EDGE = 1, GAPC_BORDER_REFLECT = 2 } gapc_border_t;
typedef struct {
    const uint8_t *src;
    uint8_t *dst;
    uint32_t rank, elem_bytes;
    uint32_t shape[GAPC_REMAP_MAX_RANK];       /* output tile extents */
    uint32_t dst_strides[GAPC_REMAP_MAX_RANK]; /* bytes */
    uint32_t src_strides[GAPC_REMAP_MAX_RANK]; /* bytes per input index */
    int32_t first[GAPC_REMAP_MAX_RANK];
    int32_t step[GAPC_REMAP_MAX_RANK];
    uint32_t extent[GAPC_REMAP_MAX_RANK]; /* the whole input's extents */
    uint32_t origin[GAPC_REMAP_MAX_RANK]; /* input index of the source tile's start */
    gapc_border_t border;
    uint32_t value;
} gapc_remap_args_t;
void gapc_remap_nd(void *args);

typedef enum { GAPC_SCATTER_ADD = 0, GAPC_SCATTER_MAX = 1 } gapc_scatter_kind_t;
/* y[idx[i]] (op)= src[i] for i = 0..n_src-1 in index order, f16 rows,
 * storage-rounded (add_f16; max keeps y unless f32(src) > f32(y)). Each
 * core owns a range of destination rows and scans all i in order, so
 * duplicates accumulate in the same order whatever the core count.
 * Out-of-range indices are skipped and set *bad_index. */
typedef struct {
    const gapc_f16_t *src; /* [n_src][row_len] */
    const int32_t *idx;    /* [n_src] */
    gapc_f16_t *y;         /* [n_rows][row_len], read-modify-write */
    uint32_t n_src, n_rows, row_len;
    gapc_scatter_kind_t kind;
    int *bad_index;
} gapc_scatter_f16_args_t;
void gapc_scatter_f16(void *args);

/* ScatterElements along the row axis with one index per element:
 * for i = 0..n_src-1 (in order), for each column j:
 *   y[idx[i][j]][j] (op)= src[i][j]
 * (negative indices count from the end). ADD rounds to f16 after every
 * update, MAX keeps y unless f32(src) > f32(y), NONE overwrites, MUL
 * multiplies (rounded). Each core owns a range of columns; columns are
 * independent, so results do not depend on the core count. Out-of-range
 * indices are skipped and set *bad_index. */
typedef enum {
    GAPC_SCATTER_EL_ADD = 0,
    GAPC_SCATTER_EL_MAX = 1,
    GAPC_SCATTER_EL_NONE = 2,
    GAPC_SCATTER_EL_MUL = 3
} gapc_scatter_el_kind_t;
typedef struct {
    const gapc_f16_t *src; /* [n_src][row_len] */
    const int32_t *idx;    /* [n_src][row_len] */
    gapc_f16_t *y;         /* [n_rows][row_len], read-modify-write */
    uint32_t n_src, n_rows, row_len;
    gapc_scatter_el_kind_t kind;
    int *bad_index;
} gapc_scatter_elements_f16_args_t;
void gapc_scatter_elements_f16(void *args);

typedef enum {
    GAPC_EW_ADD = 0, GAPC_EW_SUB, GAPC_EW_MUL, GAPC_EW_DIV, /* binary */
    GAPC_EW_EXP, GAPC_EW_SIGMOID, GAPC_EW_TANH, GAPC_EW_RSQRT, GAPC_EW_RECIP, /* unary */
    GAPC_EW_RELU, /* x > 0 ? x : +0 (NaN -> +0), exact */
    GAPC_EW_SQRT, /* x == 0 ? x : x * rsqrt_f32(x), rounded once (Sqrt, Pow(x, 0.5)) */
    GAPC_EW_SQUARE /* x * x, rounded once (Pow(x, 2)) */
} gapc_ew_op_t;
typedef enum { GAPC_FT_F16 = 0, GAPC_FT_BF16 = 1 } gapc_ftype_t;
/* y[i] = op(a[i], b[i]) or op(a[i]); b broadcasts when b_len divides n
 * (b[i % b_len]). Storage-rounded per element, f16 or bf16. Splits
 * elements; y may alias a. */
typedef struct {
    const uint16_t *a, *b;
    uint16_t *y;
    uint32_t n, b_len;
    gapc_ew_op_t op;
    gapc_ftype_t type;
} gapc_elementwise_args_t;
void gapc_elementwise_f16(void *args);

/* Binary elementwise with numpy broadcasting over up to GAPC_EW_MAX_RANK
 * dims: y is contiguous [bc.shape], a and b are read through the walk of bc
 * (gapc_bcast_t), so either operand may broadcast along any dims. Same per-element arithmetic as
 * gapc_elementwise_f16 (binary ops only). Splits output elements; each
 * core walks its range with an odometer. y must not overlap a broadcast
 * operand (it may alias a operand whose strides are y's own). */
typedef struct {
    const uint16_t *a, *b;
    uint16_t *y;
    gapc_bcast_t bc;
    gapc_ew_op_t op;
    gapc_ftype_t type;
} gapc_elementwise_bcast_args_t;
void gapc_elementwise_bcast_f16(void *args);

/* ReduceSum/Mean/Max over a contiguous f16 tile of `shape` (rank
 * 1..GAPC_EW_MAX_RANK), reducing the dims whose bit is set in `reduced`
 * (bit d = dim d); y is contiguous over the kept dims in row-major order.
 * Each output's window is visited in row-major order, accumulated in f32
 * (kernels::reduce_f16: sum s = s + f32(v); mean s * recip_f32(n); max
 * keeps the first element unless a later one is greater). Splits outputs. */
typedef enum { GAPC_REDUCE_SUM = 0, GAPC_REDUCE_MEAN = 1, GAPC_REDUCE_MAX = 2 } gapc_reduce_kind_t;
typedef struct {
    const gapc_f16_t *x;
    gapc_f16_t *y;
    uint32_t rank;
    uint32_t shape[GAPC_EW_MAX_RANK];
    uint32_t reduced;
    gapc_reduce_kind_t kind;
} gapc_reduce_f16_args_t;
void gapc_reduce_f16(void *args);

/* Conversions (split elements). */
typedef enum {
    GAPC_CVT_I8_TO_F16 = 0, /* dequantize: f16((q - zp) * scale) */
    GAPC_CVT_U8_TO_F16,
    GAPC_CVT_F16_TO_I8,     /* quantize: clamp(rhe(x * inv_scale) + zp) */
    GAPC_CVT_F16_TO_U8,
    GAPC_CVT_I8_TO_BF16,
    GAPC_CVT_BF16_TO_I8,
    GAPC_CVT_F32_TO_F16,
    GAPC_CVT_F16_TO_F32,
    GAPC_CVT_F32_TO_BF16,
    GAPC_CVT_BF16_TO_F32,
    GAPC_CVT_F16_TO_BF16,
    GAPC_CVT_BF16_TO_F16,
    GAPC_CVT_F32_TO_I8,     /* quantize an f32 graph input: clamp(rhe(x * inv_scale) + zp) */
    GAPC_CVT_I8_TO_F32      /* dequantize to an f32 graph output: (float)(q - zp) * scale */
} gapc_cvt_t;
typedef struct {
    const void *x;
    void *y;
    uint32_t n;
    gapc_cvt_t kind;
    float scale;     /* dequantize */
    float inv_scale; /* quantize */
    int32_t zero_point;
} gapc_convert_args_t;
void gapc_convert(void *args);

/* ai.gapc PatchCorr in fp16 (docs/numerics.md "PatchCorr", the contract of
 * gapc-numerics' patchcorr.rs): for each edge e of the tile and patch pixel
 * p, the (2r+2)^2 dot products of gmap[kk[e]][:, p] with fmap[jj[e]] at the
 * integer taps around floor(coords) (f32, channels ascending, 0 outside the
 * map), blended bilinearly in f32 and rounded once to f16:
 * y[e][dy][dx][p]. Splits edges; an index out of range writes zeros for its
 * edge and sets *bad_index (if not NULL). radius <= GAPC_PATCHCORR_MAX_RADIUS,
 * channels <= GAPC_PATCHCORR_MAX_CHANNELS (each patch pixel's gmap column is
 * copied to the core's stack once, so only fmap is read per MAC). */
#define GAPC_PATCHCORR_MAX_RADIUS 7
#define GAPC_PATCHCORR_MAX_CHANNELS 128
typedef struct {
    const gapc_f16_t *gmap;  /* [patches][channels][3][3] */
    const gapc_f16_t *fmap;  /* [frames][channels][height][width] */
    const float *coords;     /* [edges][2][3][3]: x then y */
    const int32_t *kk, *jj;  /* [edges] */
    gapc_f16_t *y;           /* [edges][2r+1][2r+1][3][3] */
    uint32_t edges, patches, frames, channels, height, width, radius;
    int *bad_index;
} gapc_patchcorr_f16_args_t;
void gapc_patchcorr_f16(void *args); /* splits edges */

/* ai.gapc BundleAdjust in f32 (docs/numerics.md "BundleAdjust", the contract
 * of gapc-numerics' bundle.rs, line for line): Gauss-Newton on poses
 * t0..n_poses-1 and every inverse depth. Runs on core 0 only (the phases
 * depend on each other); the other cores return. scratch holds
 * dim*dim + dim*n_patches + 4*n_patches + 2*dim floats, dim = 6*(n_poses - t0)
 * <= 6*GAPC_BUNDLE_MAX_FREE_POSES. *status (if not NULL): 0 ok, 1 bad shape or
 * index, 2 singular depth, 3 not positive definite, 4 non-finite update
 * (outputs then hold the last finite state). */
#define GAPC_BUNDLE_MAX_FREE_POSES 16
typedef struct {
    const float *poses, *patches, *intrinsics, *target, *weight; /* [N][7], [P][3], [4], [E][2], [E][2] */
    const int32_t *ii, *jj, *kk;                                 /* [E] */
    float *poses_out, *patches_out;                              /* [N][7], [P][3] */
    float *scratch;
    uint32_t n_poses, n_patches, edges, t0, iterations;
    float lmbda, ep;
    int *status;
} gapc_bundle_adjust_f32_args_t;
void gapc_bundle_adjust_f32(void *args);

#ifdef __cplusplus
}
#endif

#endif /* GAPC_KERNELS_H */
