/* SasaPlant: bus + two composite beams with PZT patches, Galerkin discretisation (N = N_FUN) or
 * finite-element modes (discretisation = fem: fem_plant.h). */
#ifndef SASA_PLANT_H
#define SASA_PLANT_H

#include "fem_plant.h"

#define PLANT_M (2 * N_FUN + 2)     /* state size: y = [theta, eta, theta_dot, eta_dot] */
#define PLANT_CACHE 4               /* step coefficients kept for this many substep sizes */
#define PLANT_Y (PLANT_M > FEM_M_MAX ? PLANT_M : FEM_M_MAX)   /* room for either state */

typedef struct {
    double t;                       /* plant time [s] (sasa.plant.Plant.t) */
    double y[PLANT_Y];              /* Galerkin: 2 N + 2 entries; fem: 2 fem_modes + 2 */
} State;

/* the ETDRK4 / ETD2RK matrices of one substep size (sasa.stepper._StepCoefficients), stored
 * transposed for plant_kernel.c */
typedef struct {
    double hs;
    int valid;
    double E[PLANT_M * PLANT_M], E2[PLANT_M * PLANT_M], Q2[PLANT_M * PLANT_M];
    double F1[PLANT_M * PLANT_M], F2[PLANT_M * PLANT_M], F3[PLANT_M * PLANT_M];
    double P1[PLANT_M * PLANT_M], P2[PLANT_M * PLANT_M];
    double r[PLANT_M];              /* response to a bus torque held over the substep (bearing.h) */
} PlantCoefficients;

typedef struct {
    /* the structural model (sasa.model.StructuralModel) */
    double A[N_FUN * N_FUN], B[N_FUN * N_FUN], D_f[N_FUN * N_FUN], E[N_FUN * N_FUN];
    double S[N_FUN * N_FUN];        /* A - B */
    double C[N_FUN], twoC[N_FUN], J0;
    double Phi[N_FUN * N_PATCH], c[N_PATCH];
    /* the stepper (sasa.stepper.PlantStepper) */
    double L[PLANT_M * PLANT_M];
    double Minv_t[N_FUN + 1], Minv_e[(N_FUN + 1) * N_FUN], w[N_FUN + 1], lin_row[PLANT_M];
    double Bacc[(N_FUN + 1) * N_PATCH], bw[N_PATCH];
    PlantCoefficients coef[PLANT_CACHE];
    int next_coef;
    /* the bus held (stuck on a Coulomb bearing, bearing.h): the clamped model's stepper, built
     * when bearing_coulomb or bearing_breakaway > 0 */
    double L_held[PLANT_M * PLANT_M], Minv_e_held[(N_FUN + 1) * N_FUN];
    double Bacc_held[(N_FUN + 1) * N_PATCH], zero_held[PLANT_M + N_PATCH];
    PlantCoefficients coef_held[PLANT_CACHE];
    int next_coef_held;
    /* output maps (sasa.plant.Plant) */
    double tip_map[N_FUN], marker_map[N_MARK > 0 ? N_MARK * N_FUN : 1], root_strain_map[N_FUN];
    /* discretisation = fem: the finite-element plant (fem_plant.c) instead of the above */
    int is_fem;
    FemPlant fem;
} Derived;

#endif
