/* plant_kernel.c compiled for AVX2: sasa_plant_substeps_t_avx2, which sasa_plant_substeps_t calls
 * when the CPU has AVX2 (GCC on x86-64; other compilers and targets: an empty file, and
 * plant_kernel.c's own copy runs). AVX2 only: no FMA (a separate extension), so no multiply-add is
 * contracted and the results are bit-identical to the SSE2 copy and to stepper_kernel.c
 * (tests/test_native_fmus.py). The symbols of this copy are hidden (not exported by the FMU).
 * -DSASA_NO_AVX2 leaves it out (tests: the SSE2 copy on a CPU with AVX2). */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && !defined(SASA_NO_AVX2)
#pragma GCC target("avx2")
#pragma GCC visibility push(hidden)
#define SASA_PLANT_KERNEL_AVX2 1
#include "plant_kernel.c"
#pragma GCC visibility pop
#else
typedef int sasa_plant_kernel_avx2_unused;   /* ISO C: a translation unit declares something */
#endif
