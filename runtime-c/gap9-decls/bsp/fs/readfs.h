/*
 * Declaration-only stand-in for the GAP SDK's <bsp/fs/readfs.h> (see
 * ../../README.md), following gap_sdk rtos/pmsis/bsp/include/bsp/fs/readfs.h.
 */
#ifndef GAPC_DECLS_BSP_FS_READFS_H
#define GAPC_DECLS_BSP_FS_READFS_H

#include "bsp/fs.h"

struct pi_readfs_conf {
    struct pi_fs_conf fs;
};

void pi_readfs_conf_init(struct pi_readfs_conf *conf);

#endif /* GAPC_DECLS_BSP_FS_READFS_H */
