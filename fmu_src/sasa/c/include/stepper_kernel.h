/* The one declaration of the plant's substep loop: its structures and entry points, for
 * kernel/stepper_kernel.c (the loop of the pythonfmu plant, compiled by sasa.stepper_kernel and
 * shipped unchanged to the native plant as stepper_kernel.inc), its column-stored variant in
 * models/plant_kernel.c (which the native plant calls) and the ctypes mirrors of
 * sasa.stepper_kernel (PlantTerms, StepMatrices, SIGNATURES; tests/test_ctypes_mirrors.py
 * compares them with this file). */
#ifndef SASA_STEPPER_KERNEL_H
#define SASA_STEPPER_KERNEL_H

typedef struct {
    int n;                 /* number of beam coordinates */
    int p;                 /* number of patch voltages */
    int clamped;           /* 1: theta held (bus acceleration zero) */
    const double *S;       /* n x n, A - B */
    const double *Minv_t;  /* n + 1, M0^-1 e1 */
    const double *Minv_e;  /* (n + 1) x n, M0^-1 on beam forces */
    const double *w;       /* n + 1, M0^-1 e1 (Sherman-Morrison vector) */
    const double *lin_row; /* m, w . f_lin as a row over y */
    const double *Bacc;    /* (n + 1) x p, M0^-1 [0; G]: acceleration per volt */
    const double *bw;      /* p, w . [0; G] */
    const double *twoC;    /* n, 2 C: the bus-beam coupling row of M (Eq. 56) */
    double J0;             /* bus + undeformed beams moment of inertia [kg m^2] */
    double b;              /* bearing friction [N m s/rad] */
} sasa_plant_terms;

typedef struct {
    const double *E, *E2, *Q2, *F1, *F2, *F3;  /* ETDRK4 (m x m) */
    const double *P1, *P2;                     /* ETD2RK (m x m) */
} sasa_step_matrices;

int sasa_plant_substeps(const sasa_plant_terms *t, const sasa_step_matrices *c, int k, int etd2,
                        double hs, const double *V, const double *Vrate, double *y);
/* the same with every matrix of c stored transposed: bit-identical results */
int sasa_plant_substeps_t(const sasa_plant_terms *t, const sasa_step_matrices *c, int k, int etd2,
                          double hs, const double *V, const double *Vrate, double *y);

#endif
