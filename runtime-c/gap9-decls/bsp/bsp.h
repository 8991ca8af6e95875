/*
 * Declaration-only stand-in for the GAP SDK's <bsp/bsp.h> (see ../README.md).
 * The SDK's bsp.h includes the board header selected by CONFIG_<BOARD>
 * (gap_sdk rtos/pmsis/bsp/include/bsp/bsp.h), which maps pi_default_ram_conf
 * and pi_default_flash_conf to the board's parts. This file models the GAP9
 * EVK mapping seen in public GAP9 board headers (octoSPI RAM aps256xxn,
 * octoSPI flash mx25u51245g); the struct shapes follow gap_sdk
 * rtos/pmsis/bsp/include/bsp/ram/aps25xxxn.h and bsp/flash/mx25u51245g.h.
 */
#ifndef GAPC_DECLS_BSP_BSP_H
#define GAPC_DECLS_BSP_BSP_H

#include "pmsis.h"
#include "bsp/flash.h"
#include "bsp/ram.h"

struct pi_aps256xxn_conf {
    struct pi_ram_conf ram;
    int spi_itf;
    int spi_cs;
    int xip_en;
    int ram_start;
    int ram_size;
    uint32_t baudrate;
    int reserve_addr_0;
};
void pi_aps256xxn_conf_init(struct pi_aps256xxn_conf *conf);

struct pi_mx25u51245g_conf {
    struct pi_flash_conf flash;
    int spi_itf;
    int spi_cs;
    int xip_en;
    uint32_t baudrate;
};
void pi_mx25u51245g_conf_init(struct pi_mx25u51245g_conf *conf);

#define pi_default_ram_conf pi_aps256xxn_conf
#define pi_default_ram_conf_init pi_aps256xxn_conf_init
#define pi_default_flash_conf pi_mx25u51245g_conf
#define pi_default_flash_conf_init pi_mx25u51245g_conf_init

#endif /* GAPC_DECLS_BSP_BSP_H */
