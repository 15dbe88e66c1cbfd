/* fem_kernel8.c's loop compiled for AVX2 (as plant_kernel_avx2.c: GCC on x86-64, no FMA, hidden
 * symbols; other compilers and targets: an empty file). */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && !defined(SASA_NO_AVX2)
#pragma GCC target("avx2")
#pragma GCC visibility push(hidden)
#define SASA_PLANT_KERNEL_AVX2 1
#include "config.h"
#undef N_FUN
#define N_FUN SASA_FEM_FAST_K
#define sasa_plant_substeps_avx2 sasa_fem_fast_substeps_rows_avx2
#define sasa_plant_substeps_t_avx2 sasa_fem_fast_substeps_t_avx2
#include "plant_kernel.c"
#pragma GCC visibility pop
#else
typedef int sasa_fem_kernel8_avx2_unused;   /* ISO C: a translation unit declares something */
#endif
