/* The plant's substep loop with the step matrices stored by columns (transposed): the ETDRK4 /
 * ETD2RK substeps of stepper_kernel.c (included below, unchanged, for its nonlinear remainder,
 * voltage forcing and momentum projection), with every matrix-vector product accumulated over the
 * columns in the same order as its row-by-row dot products, so the results are bit-identical to
 * stepper_kernel.c (tests/test_native_fmus.py), while the loops over the rows are independent and
 * vectorise. The sizes (N_FUN, N_PATCH; the state size KM = 2 N + 2) are fixed at build
 * (config.h), for stepper_kernel.inc's loops too (SASA_KERNEL_N, SASA_KERNEL_P).
 *
 * plant_kernel_avx2.c compiles this file a second time for AVX2 (GCC on x86-64), and
 * sasa_plant_substeps_t runs that copy when the CPU has AVX2: the same operations in the same
 * order, on 4 rows at a time instead of 2 (SSE2), and bit-identical, since AVX2 has no fused
 * multiply-add (FMA is a separate extension, not enabled) and nothing is reassociated. */
#include "config.h"

#define SASA_KERNEL_N N_FUN     /* the kernel's loops with constant trip counts */
#define SASA_KERNEL_P N_PATCH
#ifdef SASA_PLANT_KERNEL_AVX2
#define sasa_plant_substeps sasa_plant_substeps_avx2    /* not called: the row-stored loop */
#define SUBSTEPS_LINKAGE                                /* hidden: plant_kernel_avx2.c */
#define SUBSTEPS_T sasa_plant_substeps_t_avx2
#else
#define SUBSTEPS_LINKAGE static
#define SUBSTEPS_T substeps_t
#endif
#include "stepper_kernel.inc"

#define KM (2 * N_FUN + 2)
#define K1 (N_FUN + 1)

/* out = A x, AT = A^T */
static void matvec_t(const double *restrict AT, const double *restrict x, double *restrict out)
{
    for (int i = 0; i < KM; i++) out[i] = 0.0;
    for (int j = 0; j < KM; j++) {
        const double xj = x[j], *col = AT + (size_t)j * KM;
        for (int i = 0; i < KM; i++) out[i] += col[i] * xj;
    }
}

/* out = A x and out2 = B x in one pass over x (AT = A^T, BT = B^T): matvec_t of each */
static void matvec2_t(const double *restrict AT, const double *restrict BT, const double *restrict x,
                      double *restrict out, double *restrict out2)
{
    for (int i = 0; i < KM; i++) out[i] = out2[i] = 0.0;
    for (int j = 0; j < KM; j++) {
        const double xj = x[j], *col = AT + (size_t)j * KM, *col2 = BT + (size_t)j * KM;
        for (int i = 0; i < KM; i++) {
            out[i] += col[i] * xj;
            out2[i] += col2[i] * xj;
        }
    }
}

/* out += A[:, K1:] a (the columns that meet the non-zero lower half of g), AT = A^T */
static void matvec_lower_add_t(const double *restrict AT, const double *restrict a,
                               double *restrict out)
{
    double s[KM];
    for (int i = 0; i < KM; i++) s[i] = 0.0;
    for (int j = 0; j < K1; j++) {
        const double aj = a[j], *col = AT + (size_t)(K1 + j) * KM;
        for (int i = 0; i < KM; i++) s[i] += col[i] * aj;
    }
    for (int i = 0; i < KM; i++) out[i] += s[i];
}

/* sasa_plant_substeps with transposed step matrices (c->E etc. hold A^T); t->n must be N_FUN and
 * t->p N_PATCH */
SUBSTEPS_LINKAGE int SUBSTEPS_T(const sasa_plant_terms *t, const sasa_step_matrices *c, int k,
                                int etd2, double hs, const double *V, const double *Vrate, double *y)
{
    double G0[K1], Gh[K1], G1[K1], u[KM], a[KM], b[KM], cc[KM], tmp[KM], Eu[KM], un[KM];
    double Nu[K1], Na[K1], Nb[K1], Nc[K1], Se[N_FUN], dfe[N_FUN];
    double w0, wh, w1, I0 = 0.0, m11;
    if (t->n != N_FUN || t->p != N_PATCH) return 1;
    if (!t->clamped) I0 = invariant(t, y, &m11);
    w1 = forcing(t, V, Vrate, 0.0, G1);
    memcpy(u, y, sizeof u);
    for (int s = 0; s < k; s++) {
        memcpy(G0, G1, sizeof G0);
        w0 = w1;
        if (Vrate) {
            wh = forcing(t, V, Vrate, (s + 0.5) * hs, Gh);
            w1 = forcing(t, V, Vrate, (s + 1.0) * hs, G1);
        } else {
            memcpy(Gh, G0, sizeof Gh);
            wh = w0;
        }
        nonlinear(t, u, G0, w0, Nu, Se, dfe);
        if (etd2) {
            matvec_t(c->E, u, a);
            matvec_lower_add_t(c->P1, Nu, a);
            nonlinear(t, a, G1, w1, Na, Se, dfe);
            for (int i = 0; i < K1; i++) Na[i] -= Nu[i];
            matvec_lower_add_t(c->P2, Na, a);
            memcpy(u, a, sizeof u);
            continue;
        }
        matvec2_t(c->E2, c->E, u, Eu, un);     /* E2 u now, E u for the step's end */
        memcpy(a, Eu, sizeof a);
        matvec_lower_add_t(c->Q2, Nu, a);
        nonlinear(t, a, Gh, wh, Na, Se, dfe);
        memcpy(b, Eu, sizeof b);
        matvec_lower_add_t(c->Q2, Na, b);
        nonlinear(t, b, Gh, wh, Nb, Se, dfe);
        matvec_t(c->E2, a, cc);
        for (int i = 0; i < K1; i++) tmp[i] = 2.0 * Nb[i] - Nu[i];
        matvec_lower_add_t(c->Q2, tmp, cc);
        nonlinear(t, cc, G1, w1, Nc, Se, dfe);
        memcpy(a, un, sizeof a);
        matvec_lower_add_t(c->F1, Nu, a);
        for (int i = 0; i < K1; i++) tmp[i] = Na[i] + Nb[i];
        matvec_lower_add_t(c->F2, tmp, a);
        matvec_lower_add_t(c->F3, Nc, a);
        memcpy(u, a, sizeof u);
    }
    if (!t->clamped) conserve_momentum(t, I0, u);
    for (int i = 0; i < KM; i++)
        if (!isfinite(u[i])) return 1;
    memcpy(y, u, sizeof u);
    return 0;
}

#ifndef SASA_PLANT_KERNEL_AVX2
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && !defined(SASA_NO_AVX2)
#define HAVE_AVX2_KERNEL 1
int sasa_plant_substeps_t_avx2(const sasa_plant_terms *t, const sasa_step_matrices *c, int k,
                               int etd2, double hs, const double *V, const double *Vrate, double *y);
#endif

/* the AVX2 copy if the CPU (and the operating system) support it, else this file's */
int sasa_plant_substeps_t(const sasa_plant_terms *t, const sasa_step_matrices *c, int k, int etd2,
                          double hs, const double *V, const double *Vrate, double *y)
{
#ifdef HAVE_AVX2_KERNEL
    if (__builtin_cpu_supports("avx2"))
        return sasa_plant_substeps_t_avx2(t, c, k, etd2, hs, V, Vrate, y);
#endif
    return substeps_t(t, c, k, etd2, hs, V, Vrate, y);
}
#endif
