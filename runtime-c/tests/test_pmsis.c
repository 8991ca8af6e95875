/* Tests of the host PMSIS subset: team fork, barriers, DMA and RAM transfers
 * with their bounds checks, allocators and the job log. */
#define _POSIX_C_SOURCE 200809L
#include "gapc_test.h"
#include "pmsis_host.h"

#include <setjmp.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static jmp_buf abort_jump;
static char abort_msg[512];

static void abort_hook(const char *msg)
{
    snprintf(abort_msg, sizeof abort_msg, "%s", msg);
    longjmp(abort_jump, 1);
}

/* Runs `body` expecting the host library to abort; returns 1 if it did. */
#define EXPECT_ABORT(body)                                                                         \
    ({                                                                                             \
        volatile int aborted_ = 0;                                                                         \
        abort_msg[0] = '\0';                                                                       \
        gapc_host_set_abort_hook(abort_hook);                                                      \
        if (setjmp(abort_jump) == 0) {                                                             \
            body;                                                                                  \
        } else {                                                                                   \
            aborted_ = 1;                                                                          \
        }                                                                                          \
        gapc_host_set_abort_hook(NULL);                                                            \
        aborted_;                                                                                  \
    })

static uint32_t seen_cores[16];
static int seen_n;
static int seen_nb[16];

static void record_core(void *arg)
{
    (void)arg;
    seen_cores[seen_n] = pi_core_id();
    seen_nb[seen_n] = pi_cl_team_nb_cores();
    seen_n++;
    pi_cl_team_barrier();
}

TEST(fork_runs_core_ids_in_order)
{
    gapc_host_reset();
    seen_n = 0;
    pi_cl_team_fork(3, record_core, NULL);
    CHECK_EQ_INT(seen_n, 3);
    for (int i = 0; i < 3; i++) {
        CHECK_EQ_INT(seen_cores[i], i);
        CHECK_EQ_INT(seen_nb[i], 3);
    }
    seen_n = 0;
    pi_cl_team_fork(0, record_core, NULL);
    CHECK_EQ_INT(seen_n, GAPC_NB_CORES);
    CHECK_EQ_INT(seen_cores[7], 7);
    CHECK_EQ_INT(pi_core_id(), 0);
    CHECK_EQ_INT(pi_cl_team_nb_cores(), 1);
    gapc_host_stats_t s = gapc_host_stats();
    CHECK_EQ_INT(s.forks, 2);
    CHECK_EQ_INT(s.barriers_in_fork, 3 + GAPC_NB_CORES);
    CHECK_EQ_INT(s.barriers, 0);
    CHECK(EXPECT_ABORT(pi_cl_team_fork(9, record_core, NULL)));
    CHECK(strstr(abort_msg, "9 cores") != NULL);
}

TEST(dma_1d_copies_at_wait_and_logs)
{
    gapc_host_reset();
    gapc_host_log_capture(1);
    uint8_t *l2 = pi_l2_malloc(64);
    uint8_t *l1 = pi_cl_l1_malloc(NULL, 64);
    CHECK(l2 != NULL && l1 != NULL);
    for (int i = 0; i < 64; i++) {
        l2[i] = (uint8_t)i;
        l1[i] = 0xEE;
    }
    pi_cl_dma_cmd_t cmd;
    pi_cl_dma_cmd((uintptr_t)(l2 + 8), (uintptr_t)l1, 16, PI_CL_DMA_DIR_EXT2LOC, &cmd);
    CHECK_EQ_INT(l1[0], 0xEE); /* nothing copied before the wait */
    CHECK_EQ_INT(gapc_host_stats().pending, 1);
    pi_cl_dma_wait(&cmd);
    CHECK_EQ_INT(l1[0], 8);
    CHECK_EQ_INT(l1[15], 23);
    CHECK_EQ_INT(l1[16], 0xEE);
    CHECK_EQ_INT(gapc_host_stats().pending, 0);
    pi_cl_team_barrier();
    const char *want = "dma cldma in L2@0x8 -> L1@0x0 bytes=0x10 rows=1 sstride=0x10 dstride=0x10 #1\n"
                       "wait cldma #1\n"
                       "barrier\n";
    CHECK(strcmp(gapc_host_log_text(), want) == 0);
    if (strcmp(gapc_host_log_text(), want) != 0) printf("log was:\n%s", gapc_host_log_text());
}

TEST(dma_2d_gathers_strided_rows_and_scatters_back)
{
    gapc_host_reset();
    gapc_host_log_capture(1);
    uint8_t *l2 = pi_l2_malloc(40);
    uint8_t *l1 = pi_cl_l1_malloc(NULL, 12);
    for (int i = 0; i < 40; i++) l2[i] = (uint8_t)i;
    pi_cl_dma_cmd_t cmd;
    /* 3 rows of 4 bytes, 10 bytes apart in L2. */
    pi_cl_dma_cmd_2d((uintptr_t)(l2 + 1), (uintptr_t)l1, 12, 10, 4, PI_CL_DMA_DIR_EXT2LOC, &cmd);
    pi_cl_dma_cmd_wait(&cmd);
    static const uint8_t want[12] = {1, 2, 3, 4, 11, 12, 13, 14, 21, 22, 23, 24};
    CHECK(memcmp(l1, want, 12) == 0);
    for (int i = 0; i < 12; i++) l1[i] = (uint8_t)(100 + i);
    pi_cl_dma_cmd_2d((uintptr_t)(l2 + 1), (uintptr_t)l1, 12, 10, 4, PI_CL_DMA_DIR_LOC2EXT, &cmd);
    pi_cl_dma_wait(&cmd);
    CHECK_EQ_INT(l2[0], 0);
    CHECK_EQ_INT(l2[1], 100);
    CHECK_EQ_INT(l2[5], 5); /* gap between rows untouched */
    CHECK_EQ_INT(l2[24], 111);
    CHECK(strstr(gapc_host_log_text(), "dma cldma in L2@0x1 -> L1@0x0 bytes=0xc rows=3 sstride=0xa dstride=0x4 #1") != NULL);
    CHECK(strstr(gapc_host_log_text(), "dma cldma out L1@0x0 -> L2@0x1 bytes=0xc rows=3 sstride=0x4 dstride=0xa #2") != NULL);
}

TEST(dma_out_of_bounds_aborts_naming_the_transfer)
{
    gapc_host_reset();
    uint8_t *l2 = pi_l2_malloc(64);
    uint8_t *l1 = pi_cl_l1_malloc(NULL, 64);
    pi_cl_dma_cmd_t cmd;
    /* Last row runs past the end of L2. */
    uint8_t *near_end = l2 + (GAPC_L2_SIZE - 20);
    CHECK(EXPECT_ABORT(pi_cl_dma_cmd_2d((uintptr_t)near_end, (uintptr_t)l1, 24, 16, 8, PI_CL_DMA_DIR_EXT2LOC, &cmd)));
    CHECK(strstr(abort_msg, "transfer #1 (pi_cl_dma_cmd_2d ext2loc") != NULL);
    CHECK(strstr(abort_msg, "line 1") != NULL);
    /* The local side must be L1. */
    CHECK(EXPECT_ABORT(pi_cl_dma_cmd((uintptr_t)l2, (uintptr_t)(l2 + 32), 8, PI_CL_DMA_DIR_EXT2LOC, &cmd)));
    CHECK(strstr(abort_msg, "not inside L1") != NULL);
    /* L1 overrun. */
    CHECK(EXPECT_ABORT(pi_cl_dma_cmd((uintptr_t)l2, (uintptr_t)(l1 + GAPC_L1_SIZE - 4), 8, PI_CL_DMA_DIR_EXT2LOC, &cmd)));
    /* An unregistered host buffer is not L2. */
    static uint8_t stray[32];
    CHECK(EXPECT_ABORT(pi_cl_dma_cmd((uintptr_t)stray, (uintptr_t)l1, 8, PI_CL_DMA_DIR_EXT2LOC, &cmd)));
    CHECK(strstr(abort_msg, "host@") != NULL);
    gapc_host_register_region("weights", GAPC_LEVEL_L2, stray, sizeof stray);
    stray[3] = 42;
    pi_cl_dma_cmd((uintptr_t)stray, (uintptr_t)l1, 8, PI_CL_DMA_DIR_EXT2LOC, &cmd);
    pi_cl_dma_wait(&cmd);
    CHECK_EQ_INT(l1[3], 42);
    /* Oversized and empty transfers. */
    CHECK(EXPECT_ABORT(pi_cl_dma_cmd((uintptr_t)l2, (uintptr_t)l1, GAPC_DMA_MAX_BYTES + 1, PI_CL_DMA_DIR_EXT2LOC, &cmd)));
    CHECK(EXPECT_ABORT(pi_cl_dma_cmd((uintptr_t)l2, (uintptr_t)l1, 0, PI_CL_DMA_DIR_EXT2LOC, &cmd)));
}

TEST(dma_wait_without_transfer_and_too_many_in_flight_abort)
{
    gapc_host_reset();
    uint8_t *l2 = pi_l2_malloc(64);
    uint8_t *l1 = pi_cl_l1_malloc(NULL, 64);
    pi_cl_dma_cmd_t cmd;
    pi_cl_dma_cmd((uintptr_t)l2, (uintptr_t)l1, 4, PI_CL_DMA_DIR_EXT2LOC, &cmd);
    pi_cl_dma_wait(&cmd);
    CHECK(EXPECT_ABORT(pi_cl_dma_wait(&cmd)));
    CHECK(strstr(abort_msg, "not in flight") != NULL);
    pi_cl_dma_cmd_t many[GAPC_DMA_MAX_PENDING + 1];
    for (int i = 0; i < GAPC_DMA_MAX_PENDING; i++) {
        pi_cl_dma_cmd((uintptr_t)(l2 + i), (uintptr_t)(l1 + i), 1, PI_CL_DMA_DIR_EXT2LOC, &many[i]);
    }
    CHECK(EXPECT_ABORT(pi_cl_dma_cmd((uintptr_t)l2, (uintptr_t)l1, 1, PI_CL_DMA_DIR_EXT2LOC, &many[GAPC_DMA_MAX_PENDING])));
    CHECK(strstr(abort_msg, "in flight") != NULL);
    for (int i = 0; i < GAPC_DMA_MAX_PENDING; i++) pi_cl_dma_wait(&many[i]);
    CHECK_EQ_INT(gapc_host_stats().pending, 0);
}

TEST(ram_2d_round_trip_and_bounds)
{
    gapc_host_reset();
    gapc_host_log_capture(1);
    uint32_t a = 0, b = 0;
    CHECK_EQ_INT(pi_ram_alloc(NULL, &a, 100), 0);
    CHECK_EQ_INT(pi_ram_alloc(NULL, &b, 30), 0);
    CHECK_EQ_INT(a, 0);
    CHECK_EQ_INT(b, 104); /* 8-byte aligned */
    uint8_t *l3 = gapc_host_l3(a, 100);
    for (int i = 0; i < 100; i++) l3[i] = (uint8_t)(i * 3);
    uint8_t *l2 = pi_l2_malloc(16);
    pi_cl_ram_req_t req;
    pi_cl_ram_read_2d(NULL, a + 2, l2, 8, 20, 4, &req);
    pi_cl_ram_read_wait(&req);
    static const uint8_t want[8] = {6, 9, 12, 15, 66, 69, 72, 75};
    CHECK(memcmp(l2, want, 8) == 0);
    pi_cl_ram_write(NULL, b, l2, 8, &req);
    CHECK(EXPECT_ABORT(pi_cl_ram_read_wait(&req))); /* a write waited as a read */
    pi_cl_ram_write_wait(&req);
    CHECK(memcmp(gapc_host_l3(b, 8), want, 8) == 0);
    CHECK(EXPECT_ABORT(pi_cl_ram_read(NULL, b + 24, l2, 16, &req)));
    CHECK(strstr(abort_msg, "pi_cl_ram_read") != NULL);
    CHECK(EXPECT_ABORT(gapc_host_l3(130, 8)));
    CHECK(strstr(gapc_host_log_text(), "dma l3dma in L3@0x2 -> L2@0x0 bytes=0x8 rows=2 sstride=0x14 dstride=0x4 #1\nwait l3dma #1\n") != NULL);
    CHECK(strstr(gapc_host_log_text(), "dma l3dma out L2@0x0 -> L3@0x68 bytes=0x8 rows=1") != NULL);
}

TEST(allocators_are_bounded_bump_allocators)
{
    gapc_host_reset();
    uint8_t *a = pi_cl_l1_malloc(NULL, 3);
    uint8_t *b = pi_cl_l1_malloc(NULL, 8);
    CHECK(b - a == 8);
    CHECK(pi_cl_l1_malloc(NULL, GAPC_L1_SIZE) == NULL);
    CHECK(pi_cl_l1_malloc(NULL, GAPC_L1_SIZE - 16) != NULL);
    CHECK(pi_l2_malloc(-1) == NULL);
    CHECK(pi_l2_malloc((int)GAPC_L2_SIZE) != NULL);
    CHECK(pi_l2_malloc(1) == NULL);
    uint32_t addr;
    CHECK_EQ_INT(pi_ram_alloc(NULL, &addr, GAPC_L3_SIZE + 1), -1);
    gapc_host_stats_t s = gapc_host_stats();
    CHECK_EQ_INT(s.l2_used, GAPC_L2_SIZE);
}

TEST(job_log_file_from_environment)
{
    /* main() set GAPC_JOB_LOG before the first log call. */
    gapc_host_reset();
    gapc_log_job("kernel", "ClusterConvInt8 cluster(%d) tile %d/%d", 8, 0, 2);
    gapc_log_job("ne16-wait", "s%d", 1);
    FILE *f = fopen(getenv("GAPC_JOB_LOG"), "r");
    CHECK(f != NULL);
    if (!f) return;
    static char buf[1 << 16];
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[n] = '\0';
    CHECK(strstr(buf, "kernel ClusterConvInt8 cluster(8) tile 0/2\nne16-wait s1\n") != NULL);
}

int main(void)
{
    char path[64];
    snprintf(path, sizeof path, "/tmp/gapc_job_log_%ld.txt", (long)getpid());
    setenv("GAPC_JOB_LOG", path, 1);
    RUN(fork_runs_core_ids_in_order);
    RUN(dma_1d_copies_at_wait_and_logs);
    RUN(dma_2d_gathers_strided_rows_and_scatters_back);
    RUN(dma_out_of_bounds_aborts_naming_the_transfer);
    RUN(dma_wait_without_transfer_and_too_many_in_flight_abort);
    RUN(ram_2d_round_trip_and_bounds);
    RUN(allocators_are_bounded_bump_allocators);
    RUN(job_log_file_from_environment);
    remove(path);
    return gapc_test_summary("test_pmsis");
}
