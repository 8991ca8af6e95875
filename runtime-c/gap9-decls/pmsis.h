/*
 * Declaration-only stand-in for the GAP SDK's <pmsis.h> (see README.md): the
 * subset gapc's emitted GAP9 code uses, signatures as in the public gap_sdk:
 *   rtos/pmsis/api/include/pmsis/pmsis_types.h          struct pi_device
 *   rtos/pmsis/api/include/pmsis/device.h               pi_open_from_conf
 *   rtos/pmsis/api/include/pmsis/cluster/cl_pmsis_types.h   pi_cluster_conf, pi_cluster_task (__GAP9__ layout)
 *   rtos/pmsis/api/include/pmsis/cluster/cluster_sync/fc_to_cl_delegate.h  pi_cluster_*
 *   rtos/pmsis/api/include/pmsis/cluster/dma/cl_dma.h   pi_cl_dma_*
 *   rtos/pmsis/api/include/pmsis/cluster/cluster_team/cl_team.h  pi_cl_team_*
 *   rtos/pmsis/api/include/pmsis/rtos/malloc/cl_l1_malloc.h, l2_malloc.h
 *   rtos/pmsis/api/include/pmsis/drivers/perf.h, chips/vega/perf.h  pi_perf_*, PI_PERF_CYCLES
 *   rtos/pmsis/api/include/pmsis/rtos/os_frontend_api/os.h, rtos/pulp/pulpos-2/include/pos/implem/implem.h
 *                                                        pmsis_exit, pmsis_kickoff, pi_core_id, pi_is_fc
 *   rtos/pulp/gap_archi/include/hal/eu/eu_v4.h          eu_evt_maskWaitAndClr
 * Functions the SDK defines static inline are prototypes here.
 */
#ifndef GAPC_DECLS_PMSIS_H
#define GAPC_DECLS_PMSIS_H

#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#ifndef __GAP9__
#define __GAP9__ 1
#endif

/* ------------------------------------------------------------ devices ---- */
struct pi_device_api;
typedef struct pi_device {
    struct pi_device_api *api;
    void *config;
    void *data;
} pi_device_t;

void pi_open_from_conf(struct pi_device *device, void *conf);

typedef enum { PI_DEVICE_UNKWN_TYPE, PI_DEVICE_CLUSTER_TYPE } pi_device_e;

/* -------------------------------------------------------------- tasks ---- */
typedef void (*pi_callback_func_t)(void *arg);
typedef struct pi_callback_s {
    struct pi_callback_s *next;
    pi_callback_func_t entry;
    void *arg;
} pi_callback_t;
typedef struct pi_task {
    struct pi_task *next;
    uintptr_t arg[4];
    int8_t done;
} pi_task_t;

/* ------------------------------------------------------------ cluster ---- */
typedef enum {
    PI_CLUSTER_FLAGS_FORK_BASED = (0 << 0),
    PI_CLUSTER_FLAGS_TASK_BASED = (1 << 0)
} pi_cluster_flags_e;

struct pi_cluster_conf {
    pi_device_e device_type;
    int id;
    uint32_t cc_stack_size; /* cluster controller stack */
    uint32_t scratch_size;
    void *heap_start;
    uint32_t heap_size;
    struct pmsis_event_kernel_wrap *event_kernel;
    pi_cluster_flags_e flags;
};

/* GAP9 layout: no master stack_size here (it is cc_stack_size above). */
typedef struct pi_cluster_task {
    void (*entry)(void *);
    void *arg;
    void *stacks;
    uint32_t slave_stack_size;
    int nb_cores;
    struct pi_task *completion_callback;
    int stack_allocated;
    struct pi_cluster_task *next;
    int core_mask;
    uint32_t scratch_size;
    uint8_t priority;
} pi_cluster_task_t;

void pi_cluster_conf_init(struct pi_cluster_conf *conf);
int pi_cluster_open(struct pi_device *device);
int pi_cluster_close(struct pi_device *device);
struct pi_cluster_task *pi_cluster_task(struct pi_cluster_task *task, void (*entry)(void *), void *arg);
pi_cluster_task_t *pi_cluster_task_stacks(pi_cluster_task_t *task, void *stacks, int stack_size);
int pi_cluster_send_task(struct pi_device *device, struct pi_cluster_task *task);
int pi_cluster_send_task_to_cl(struct pi_device *device, struct pi_cluster_task *task);

/* -------------------------------------------------------- cluster DMA ---- */
typedef enum {
    PI_CL_DMA_DIR_LOC2EXT = 0,
    PI_CL_DMA_DIR_EXT2LOC = 1
} pi_cl_dma_dir_e;

typedef struct pi_cl_dma_cmd_s {
    uint32_t id;
    uint32_t size;
    pi_cl_dma_dir_e dir;
    uint8_t merge;
    struct pi_cl_dma_cmd_s *next;
} pi_cl_dma_cmd_t;

void pi_cl_dma_cmd(uint32_t ext, uint32_t loc, uint32_t size, pi_cl_dma_dir_e dir, pi_cl_dma_cmd_t *cmd);
void pi_cl_dma_cmd_2d(uint32_t ext, uint32_t loc, uint32_t size, uint32_t stride, uint32_t length,
                      pi_cl_dma_dir_e dir, pi_cl_dma_cmd_t *cmd);
void pi_cl_dma_cmd_wait(pi_cl_dma_cmd_t *cmd);

/* --------------------------------------------------------------- team ---- */
int pi_cl_team_nb_cores(void);
void pi_cl_team_fork(int nb_cores, void (*entry)(void *), void *arg);
void pi_cl_team_barrier(void);

uint32_t pi_core_id(void);
uint32_t pi_cluster_id(void);
uint32_t pi_is_fc(void);

/* ---------------------------------------------------------- allocators ---- */
void *pi_cl_l1_malloc(struct pi_device *device, uint32_t size);
void pi_cl_l1_free(struct pi_device *device, void *chunk, int size);
void *pi_l2_malloc(int size);
void pi_l2_free(void *chunk, int size);

/* --------------------------------------------------------------- perf ---- */
typedef enum {
    PI_PERF_CYCLES = 16, /* cluster-shared cycle timer */
    PI_PERF_ACTIVE_CYCLES = 0,
    PI_PERF_INSTR = 1
} pi_perf_event_e;

void pi_perf_conf(unsigned events);
void pi_perf_reset(void);
void pi_perf_start(void);
void pi_perf_stop(void);
unsigned int pi_perf_read(int id);

/* ---------------------------------------------------------- event unit ---- */
unsigned int eu_evt_maskWaitAndClr(unsigned evtMask);

/* ----------------------------------------------------------------- OS ---- */
void pmsis_exit(int err);
int pmsis_kickoff(void *arg);

#endif /* GAPC_DECLS_PMSIS_H */
