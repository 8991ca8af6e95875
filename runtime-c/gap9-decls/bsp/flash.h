/*
 * Declaration-only stand-in for the GAP SDK's <bsp/flash.h> (see ../README.md),
 * following gap_sdk rtos/pmsis/bsp/include/bsp/flash.h (open/close only).
 */
#ifndef GAPC_DECLS_BSP_FLASH_H
#define GAPC_DECLS_BSP_FLASH_H

#include "pmsis.h"

typedef struct __pi_flash_api_t pi_flash_api_t;

struct pi_flash_conf {
    pi_flash_api_t *api;
};

int pi_flash_open(struct pi_device *device);
void pi_flash_close(struct pi_device *device);

#endif /* GAPC_DECLS_BSP_FLASH_H */
