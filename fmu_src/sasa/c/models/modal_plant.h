/* What the Galerkin SasaPlant (plant.c, n = N_FUN comparison functions) and the finite-element
 * one (fem_plant.c, n = fem_modes clamped modes) share, with the sizes at run time: from the
 * structural matrices to the stepper's data (sasa.stepper.PlantStepper), the step matrices of a
 * substep size (sasa.stepper._StepCoefficients) and the substeps with the Coulomb bearing
 * (bearing.h). State y = [theta, q (n), theta_dot, q_dot (n)], m = 2 n + 2; every array
 * row-major. */
#ifndef SASA_MODAL_PLANT_H
#define SASA_MODAL_PLANT_H

#include "stepper_kernel.h"

#define SASA_MAX_SUBSTEP 1e-3   /* sasa.plant.Plant: max_substep [s] */
#define SASA_ETD2_BELOW 1e-4    /* sasa.stepper.PlantStepper: etd2_below [s] (ETD2RK at or below) */

/* the structural model in the plant's coordinates (paper Eqs. 56-58) */
typedef struct {
    int n;                  /* beam coordinates */
    int np;                 /* patches */
    double J0;              /* bus + undeformed beams moment of inertia [kg m^2] */
    double mu;              /* Kelvin-Voigt damping coefficient [s] */
    double b;               /* bearing viscous friction [N m s/rad] */
    const double *A;        /* n x n, beam mass */
    const double *twoE;     /* n x n, 2 E: beam stiffness */
    const double *C;        /* n, bus-beam coupling */
    const double *G;        /* n x np, 2 Phi diag(c): moment per volt (Eq. 63) */
} SasaModalModel;

/* The linear part L = [[0, I], [-M0^-1 K, -M0^-1 D]] (M0 = [[J0, 2C], [2C^T, 2A]], Eq. 56; K =
 * diag(0, 2E), D = mu K + b e1 e1^T; clamped: theta held, only 2A inverted) and the constants of
 * the nonlinear remainder (sasa.stepper.PlantStepper._prepare_nonlinear): Minv_t = w = M0^-1 e1
 * (n + 1), Minv_e ((n + 1) x n), Bacc ((n + 1) x np), lin_row (m), bw (np). 0, or 1 if the mass
 * matrix is singular. */
int sasa_modal_linear_part(const SasaModalModel *mm, int clamped, double *L, double *Minv_t,
                           double *w, double *Minv_e, double *Bacc, double *lin_row, double *bw);

/* The held bus's stepper data (the clamped model; bearing.h): L_held = [[0, I], [-M^-1 K,
 * -M^-1 D]] with M^-1 = diag(0, (2A)^-1) and no theta_dot -> theta coupling, Minv_e_held = M^-1
 * on the beam forces, Bacc_held = M^-1 [0; G], and zero_held (n_zero zeros). 0, or 1 if 2A is
 * singular. */
int sasa_modal_held_part(const SasaModalModel *mm, double *L_held, double *Minv_e_held,
                         double *Bacc_held, double *zero_held, int n_zero);

/* The ETDRK4 / ETD2RK matrices of substep hs [s] for the linear part L (m x m): E, E2, Q2, F1,
 * F2, F3, P1, P2 (m x m each, stored transposed if ``transposed``) and the response r (m) to a
 * bus torque held over the substep (Minv_t = M0^-1 e1; bearing.h). 0, or 1 if the matrix
 * exponential failed. */
int sasa_modal_step_matrices(int n, const double *L, const double *Minv_t, double hs,
                             int transposed, double *E, double *E2, double *Q2, double *F1,
                             double *F2, double *F3, double *P1, double *P2, double *r);

/* The outputs that are maps of the state: tip deflection, root strain, the n_mark marker
 * deflections (the maps' rows dotted with q) and the angular momentum z1 = m11 theta_dot +
 * 2 C . q_dot, m11 = J0 + 2 q^T S q (Eq. 30). */
void sasa_modal_outputs(int n, int n_mark, const double *y, const double *tip_map,
                        const double *root_strain_map, const double *marker_map, const double *S,
                        const double *C, double J0, double *tip, double *root, double *markers,
                        double *momentum);

/* a substep loop: sasa_plant_substeps_t, or the finite-element plant's */
typedef int (*sasa_substeps_fn)(const sasa_plant_terms *t, const sasa_step_matrices *c, int k,
                                int etd2, double hs, const double *V, const double *Vrate,
                                double *y);

/* The number k of equal substeps of a communication step h [s]: the fewest of at most
 * SASA_MAX_SUBSTEP each (sasa.stepper.PlantStepper.step). */
int sasa_modal_substep_count(double h);

/* k substeps of hs (ETD2RK if etd2, else ETDRK4) of the frictionless plant (mats; mh NULL) or of
 * the stick/slip model of a Coulomb bearing (bearing.h; sasa.stepper.PlantStepper.
 * _step_with_friction): a stuck bus takes the held bus's substep (mh, the terms of the held
 * model: Minv_e_held, Bacc_held, zeros elsewhere) while the holding torque at its end is at most
 * the breakaway torque (the Coulomb torque if breakaway is 0), else the frictionless substep
 * (mats) with the Coulomb torque's response r. V (np) held, or ramped at V_rate (NULL: held).
 * 0, or 1 with y unchanged if the state became non-finite. */
int sasa_modal_substeps(sasa_substeps_fn substeps, const sasa_plant_terms *terms,
                        const sasa_step_matrices *mats, const double *r,
                        const double *Minv_e_held, const double *Bacc_held,
                        const double *zero_held, const double *L_held,
                        const sasa_step_matrices *mh, int k, int etd2, double hs,
                        const double *V, const double *V_rate, double coulomb,
                        double breakaway, double *y);

#endif
