/* The finite-element plant's substep loop for fem_modes = SASA_FEM_FAST_K (8, the default):
 * plant_kernel.c, the Galerkin plant's column-stored loop, compiled a second time with its sizes
 * fixed at K = 8 coordinates instead of N_FUN, under other names; bit-identical to the run-time
 * sized loop of fem_kernel.c (stepper_kernel.c's operations in the same order), and with an AVX2
 * copy (fem_kernel8_avx2.c) chosen at run time, as the Galerkin plant's. */
#include "config.h"
#undef N_FUN
#define N_FUN SASA_FEM_FAST_K
#define sasa_plant_substeps sasa_fem_fast_substeps_rows        /* not called: the row-stored loop */
#define sasa_plant_substeps_t sasa_fem_fast_substeps_t
#define sasa_plant_substeps_t_avx2 sasa_fem_fast_substeps_t_avx2
#include "plant_kernel.c"
