/* SasaPlant with discretisation = fem: the finite-element beam truncated to K = fem_modes clamped
 * modes (sasa.plant.Plant with sasa.fem), its step matrices and output maps. Included by plant.h
 * (after config.h: N_FUN, N_PATCH, N_MARK). */
#ifndef SASA_FEM_PLANT_H
#define SASA_FEM_PLANT_H

#define SASA_FEM_MAX_MODES 32                          /* fem_modes of the native plant: 1 .. this */
#define FEM_M_MAX (2 * SASA_FEM_MAX_MODES + 2)         /* largest state size 2 K + 2 */
#define FEM_CACHE 4                                    /* step coefficients kept per substep size */
#define SASA_FEM_FAST_K 8       /* fem_modes with the column-stored loop of fixed size (fem_kernel8.c) */

/* the ETDRK4 / ETD2RK matrices of one substep size (sasa.stepper._StepCoefficients), m x m with
 * m = 2 K + 2: row-major, or stored transposed for K = SASA_FEM_FAST_K (fem_kernel8.c) */
typedef struct {
    double hs;
    int valid;
    double E[FEM_M_MAX * FEM_M_MAX], E2[FEM_M_MAX * FEM_M_MAX], Q2[FEM_M_MAX * FEM_M_MAX];
    double F1[FEM_M_MAX * FEM_M_MAX], F2[FEM_M_MAX * FEM_M_MAX], F3[FEM_M_MAX * FEM_M_MAX];
    double P1[FEM_M_MAX * FEM_M_MAX], P2[FEM_M_MAX * FEM_M_MAX];
    double r[FEM_M_MAX];            /* response to a bus torque held over the substep (bearing.h) */
} FemCoefficients;

/* every array row-major with the runtime sizes K (modes) and m = 2 K + 2 */
typedef struct {
    int K, m;
    /* the modal model (sasa.fem.modal_truncation): S = A - B, C, J0 */
    double S[SASA_FEM_MAX_MODES * SASA_FEM_MAX_MODES], C[SASA_FEM_MAX_MODES], twoC[SASA_FEM_MAX_MODES], J0;
    /* the stepper (sasa.stepper.PlantStepper) */
    double L[FEM_M_MAX * FEM_M_MAX];
    double Minv_t[SASA_FEM_MAX_MODES + 1], Minv_e[(SASA_FEM_MAX_MODES + 1) * SASA_FEM_MAX_MODES];
    double w[SASA_FEM_MAX_MODES + 1], lin_row[FEM_M_MAX];
    double Bacc[(SASA_FEM_MAX_MODES + 1) * (N_PATCH > 0 ? N_PATCH : 1)], bw[N_PATCH > 0 ? N_PATCH : 1];
    FemCoefficients coef[FEM_CACHE];
    int next_coef;
    /* the bus held (stuck on a Coulomb bearing, bearing.h): the clamped model's stepper, built
     * when bearing_coulomb or bearing_breakaway > 0 */
    double L_held[FEM_M_MAX * FEM_M_MAX], Minv_e_held[(SASA_FEM_MAX_MODES + 1) * SASA_FEM_MAX_MODES];
    double Bacc_held[(SASA_FEM_MAX_MODES + 1) * (N_PATCH > 0 ? N_PATCH : 1)];
    double zero_held[FEM_M_MAX + N_PATCH];
    FemCoefficients coef_held[FEM_CACHE];
    int next_coef_held;
    /* output maps (sasa.plant.Plant): Galerkin coordinates = to_galerkin q (N x K), the initial
     * modal coordinates = from_galerkin eta_0 (K x N), tip, markers (M x K), root strain */
    double to_galerkin[N_FUN * SASA_FEM_MAX_MODES], from_galerkin[SASA_FEM_MAX_MODES * N_FUN];
    double tip_map[SASA_FEM_MAX_MODES], marker_map[(N_MARK > 0 ? N_MARK : 1) * SASA_FEM_MAX_MODES];
    double root_strain_map[SASA_FEM_MAX_MODES];
} FemPlant;

#endif
