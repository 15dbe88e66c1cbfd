/* SasaPlant with discretisation = fem (sasa.plant.Plant with sasa.fem.fem_model truncated by
 * sasa.fem.modal_truncation to K = fem_modes clamped modes): the Hermite cubic beam of
 * fem_elements elements is assembled and its generalized eigenproblem solved at initialisation
 * (fem.c, eigen.c); the state y = [theta, q, theta_dot, q_dot] holds the K modal coordinates q.
 * The equations of motion and the exponential integrator are those of the Galerkin plant
 * (plant.c, paper Eqs. 56-58, with the Coulomb bearing of bearing.h), with the modal matrices
 * (the stepper's data, the step matrices and the bearing substeps: modal_plant.c, shared);
 * the substep loop is stepper_kernel.c's with its sizes at run time (fem_kernel.c). The Galerkin outputs eta, eta_dot are the L2
 * least-squares projection of the deflection field onto the N comparison functions, and eta_0,
 * eta_dot_0 are mapped to modal coordinates by the projection the other way (sasa.plant.basis_change). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "eigen.h"
#include "fem.h"
#include "fem_plant_api.h"
#include "linalg.h"
#include "modal_plant.h"
#include "sasa_model.h"
#include "stepper_kernel.h"

#define BASIS_POINTS 24         /* sasa.plant.basis_change: Gauss points per element */

int sasa_fem_substeps(const sasa_plant_terms *t, const sasa_step_matrices *c, int k, int etd2,
                      double hs, const double *V, const double *Vrate, double *y);
/* the same for K = SASA_FEM_FAST_K with the matrices stored transposed: bit-identical */
int sasa_fem_fast_substeps_t(const sasa_plant_terms *t, const sasa_step_matrices *c, int k, int etd2,
                             double hs, const double *V, const double *Vrate, double *y);

/* out = X^T M X (X n x K row-major, M n x n) */
static void congruence(int n, int K, const double *X, const double *M, double *work, double *out)
{
    for (int i = 0; i < n; i++)                      /* work = M X (n x K) */
        for (int q = 0; q < K; q++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += M[(size_t)i * n + k] * X[(size_t)k * K + q];
            work[(size_t)i * K + q] = s;
        }
    for (int a = 0; a < K; a++)
        for (int b = 0; b < K; b++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += X[(size_t)k * K + a] * work[(size_t)k * K + b];
            out[a * K + b] = s;
        }
}

/* row = basis(x) U: the modal basis at x (sasa.fem.modal_truncation's deflection_basis etc.) */
static void modal_row(const SasaFem *f, const double *U, int K, double x, int deriv, double *tmp, double *row)
{
    sasa_fem_basis(f, x, deriv, tmp);
    for (int q = 0; q < K; q++) {
        double s = 0.0;
        for (int i = 0; i < f->n; i++) s += tmp[i] * U[(size_t)i * K + q];
        row[q] = s;
    }
}

/* to_galerkin (N x K) and from_galerkin (K x N): sasa.plant.basis_change both ways, the L2 fit
 * over [0, l] by composite Gauss-Legendre on the element edges */
static int basis_changes(const SasaFem *f, const double *U, int K, double l, FemPlant *fp)
{
    const int N = N_FUN, ne = f->n_nodes - 1;
    double gx[BASIS_POINTS], gw[BASIS_POINTS], *tmp, psi[SASA_FEM_MAX_MODES], phi[N_FUN > 0 ? N_FUN : 1];
    double Gg[N_FUN * N_FUN > 0 ? N_FUN * N_FUN : 1], Rg[N_FUN * SASA_FEM_MAX_MODES > 0 ? N_FUN * SASA_FEM_MAX_MODES : 1];
    double Gf[SASA_FEM_MAX_MODES * SASA_FEM_MAX_MODES], Rf[SASA_FEM_MAX_MODES * (N_FUN > 0 ? N_FUN : 1)];
    if (N == 0) return 0;
    tmp = malloc(sizeof(double) * (size_t)f->n);
    if (tmp == NULL) return 3;
    memset(Gg, 0, sizeof Gg); memset(Rg, 0, sizeof Rg); memset(Gf, 0, sizeof Gf); memset(Rf, 0, sizeof Rf);
    sasa_gauss_legendre(BASIS_POINTS, gx, gw);
    for (int e = 0; e < ne; e++) {
        const double a = f->x[e], b = f->x[e + 1], half = 0.5 * (b - a), mid = 0.5 * (a + b);
        for (int g = 0; g < BASIS_POINTS; g++) {
            const double x = mid + half * gx[g], w = half * gw[g];
            sasa_phi(x, N, l, phi);
            modal_row(f, U, K, x, 0, tmp, psi);
            for (int i = 0; i < N; i++) {
                for (int j = 0; j < N; j++) Gg[i * N + j] += phi[i] * w * phi[j];
                for (int q = 0; q < K; q++) Rg[i * K + q] += phi[i] * w * psi[q];
            }
            for (int q = 0; q < K; q++) {
                for (int r = 0; r < K; r++) Gf[q * K + r] += psi[q] * w * psi[r];
                for (int j = 0; j < N; j++) Rf[q * N + j] += psi[q] * w * phi[j];
            }
        }
    }
    free(tmp);
    if (sasa_lu_solve(N, Gg, Rg, K) || sasa_lu_solve(K, Gf, Rf, N)) return 4;
    memcpy(fp->to_galerkin, Rg, sizeof(double) * N * K);
    memcpy(fp->from_galerkin, Rf, sizeof(double) * K * N);
    return 0;
}

/* the outputs of the state: the Galerkin coordinates eta, eta_dot (to_galerkin q, q_dot), and
 * the maps of q and the angular momentum (modal_plant.c) */
void sasa_fem_plant_publish(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    const FemPlant *fp = &inst->d.fem;
    const int K = fp->K;
    const double *y = inst->x.s.y, *q = y + 1, *qd = y + K + 2;
    v->theta = y[0];
    v->theta_dot = y[K + 1];
    for (int j = 0; j < N_FUN; j++) {
        double s = 0.0, sd = 0.0;
        for (int i = 0; i < K; i++) {
            s += fp->to_galerkin[j * K + i] * q[i];
            sd += fp->to_galerkin[j * K + i] * qd[i];
        }
        v->eta[j] = s;
        v->eta_dot[j] = sd;
    }
    sasa_modal_outputs(K, N_MARK, y, fp->tip_map, fp->root_strain_map, fp->marker_map, fp->S, fp->C,
                       fp->J0, &v->tip_deflection, &v->root_strain, v->marker_deflection,
                       &v->angular_momentum);
}

int sasa_fem_plant_build(ModelInstance *inst, const SasaParams *p)
{
    ModelData *v = &inst->x.v;
    FemPlant *fp = &inst->d.fem;
    const int K = v->fem_modes, ne_req = v->fem_elements, clamped = v->clamped != 0;
    const int m = 2 * K + 2, np = N_PATCH;
    SasaFem f;
    double *U = NULL, *work = NULL, *omega = NULL, *tmp;
    double Ar[SASA_FEM_MAX_MODES * SASA_FEM_MAX_MODES], Br[SASA_FEM_MAX_MODES * SASA_FEM_MAX_MODES];
    double Er[SASA_FEM_MAX_MODES * SASA_FEM_MAX_MODES], twoE[SASA_FEM_MAX_MODES * SASA_FEM_MAX_MODES];
    double G[SASA_FEM_MAX_MODES * (N_PATCH > 0 ? N_PATCH : 1)];
    int status = SASA_ERROR, r;

    if (ne_req > SASA_FEM_MAX_ELEMENTS) {
        sasa_logf(inst, SASA_ERROR, "invalid parameter fem_elements = %d: allowed an integer with "
                  "2 <= fem_elements <= %d in the native SasaPlant", ne_req, SASA_FEM_MAX_ELEMENTS);
        return SASA_ERROR;
    }
    if (K > SASA_FEM_MAX_MODES) {
        sasa_logf(inst, SASA_ERROR, "invalid parameter fem_modes = %d: allowed an integer with "
                  "1 <= fem_modes <= %d in the native SasaPlant", K, SASA_FEM_MAX_MODES);
        return SASA_ERROR;
    }
    if (sasa_fem_model(p, ne_req, &f)) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed: out of memory (fem_elements = %d)", ne_req);
        return SASA_ERROR;
    }
    if (K > f.n) {
        sasa_logf(inst, SASA_ERROR, "invalid parameter fem_modes = %d: allowed an integer with "
                  "1 <= fem_modes <= %d (the coordinates of fem_elements = %d)", K, f.n, ne_req);
        goto done;
    }
    U = malloc(sizeof(double) * ((size_t)f.n * K * 2 + K + f.n));
    if (U == NULL) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed: out of memory");
        goto done;
    }
    work = U + (size_t)f.n * K; omega = work + (size_t)f.n * K; tmp = omega + K;
    r = sasa_fem_modes(&f, K, U, omega);
    if (r) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed: %s", r == 1 ? "the finite-element "
                  "stiffness matrix is not positive definite" : r == 2 ? "the eigen-iteration of the "
                  "clamped modes did not converge" : "out of memory");
        goto done;
    }
    /* the modal model (sasa.fem.modal_truncation): U^T M U, U^T C, U^T Phi */
    fp->K = K; fp->m = m;
    congruence(f.n, K, U, f.A, work, Ar);
    congruence(f.n, K, U, f.B, work, Br);
    congruence(f.n, K, U, f.E, work, Er);
    for (int a = 0; a < K; a++) {
        double s = 0.0;
        for (int k = 0; k < f.n; k++) s += U[(size_t)k * K + a] * f.C[k];
        fp->C[a] = s;
        fp->twoC[a] = 2.0 * s;
        for (int i = 0; i < np; i++) {    /* G = 2 Phi_r diag(c) (Eq. 63) */
            double t = 0.0;
            for (int k = 0; k < f.n; k++) t += U[(size_t)k * K + a] * f.Phi[(size_t)k * np + i];
            G[a * np + i] = 2.0 * t * f.c[i];
        }
    }
    fp->J0 = f.J0;
    for (int i = 0; i < K * K; i++) { fp->S[i] = Ar[i] - Br[i]; twoE[i] = 2.0 * Er[i]; }

    {   /* the stepper's data (modal_plant.c), and the held bus's if the bearing has Coulomb friction */
        const SasaModalModel mm = {K, np, fp->J0, v->mu, v->bearing_friction, Ar, twoE, fp->C, G};
        if (sasa_modal_linear_part(&mm, clamped, fp->L, fp->Minv_t, fp->w, fp->Minv_e, fp->Bacc,
                                   fp->lin_row, fp->bw))
            goto singular;
        for (int c = 0; c < FEM_CACHE; c++) fp->coef[c].valid = 0;
        fp->next_coef = 0;
        if ((v->bearing_coulomb > 0.0 || v->bearing_breakaway > 0.0) && !clamped) {
            if (sasa_modal_held_part(&mm, fp->L_held, fp->Minv_e_held, fp->Bacc_held,
                                     fp->zero_held, FEM_M_MAX + N_PATCH))
                goto singular;
            for (int c = 0; c < FEM_CACHE; c++) fp->coef_held[c].valid = 0;
            fp->next_coef_held = 0;
        }
    }
    /* output maps: the modal basis at the tip and the markers; root strain = outer fibre
     * distance times the curvature of the first element at x = 0 */
    modal_row(&f, U, K, v->l, 0, tmp, fp->tip_map);
    for (int k = 0; k < N_MARK; k++) modal_row(&f, U, K, v->marker_position[k], 0, tmp, fp->marker_map + k * K);
    {
        const double dist = sasa_outer_fibre_distance(p, 0.0);
        modal_row(&f, U, K, 0.0, 2, tmp, fp->root_strain_map);
        for (int j = 0; j < K; j++) fp->root_strain_map[j] = dist * fp->root_strain_map[j];
    }
    r = basis_changes(&f, U, K, v->l, fp);
    if (r == 3) { sasa_logf(inst, SASA_ERROR, "initialisation failed: out of memory"); goto done; }
    if (r) { sasa_logf(inst, SASA_ERROR, "initialisation failed: the Galerkin projection is singular"); goto done; }
    /* the initial state (Plant.reset): Galerkin eta_0, eta_dot_0 mapped to modal coordinates */
    memset(inst->x.s.y, 0, sizeof inst->x.s.y);
    inst->x.s.t = 0.0;
    inst->x.s.y[0] = v->theta_0;
    inst->x.s.y[K + 1] = v->theta_dot_0;
    for (int i = 0; i < K; i++) {
        double s = 0.0, sd = 0.0;
        for (int j = 0; j < N_FUN; j++) {
            s += fp->from_galerkin[i * N_FUN + j] * v->eta_0[j];
            sd += fp->from_galerkin[i * N_FUN + j] * v->eta_dot_0[j];
        }
        inst->x.s.y[1 + i] = s;
        inst->x.s.y[K + 2 + i] = sd;
    }
    sasa_fem_plant_publish(inst);
    status = SASA_OK;
    goto done;
singular:
    sasa_logf(inst, SASA_ERROR, "initialisation failed: the mass matrix is singular");
done:
    free(U);
    sasa_fem_free(&f);
    return status;
}

/* the matrices of one substep size hs of the linear part L (modal_plant.c), cached in
 * coef[FEM_CACHE] (next: the entry to replace); stored transposed for K = SASA_FEM_FAST_K
 * (sasa_fem_fast_substeps_t), else row-major */
static const FemCoefficients *coefficients_of(const FemPlant *fp, const double *L, const double *Minv_t,
                                              FemCoefficients *coef, int *next, double hs)
{
    FemCoefficients *c;
    for (int k = 0; k < FEM_CACHE; k++)
        if (coef[k].valid && coef[k].hs == hs) return &coef[k];
    c = &coef[*next];
    *next = (*next + 1) % FEM_CACHE;
    c->valid = 0;
    if (sasa_modal_step_matrices(fp->K, L, Minv_t, hs, fp->K == SASA_FEM_FAST_K, c->E, c->E2, c->Q2,
                                 c->F1, c->F2, c->F3, c->P1, c->P2, c->r))
        return NULL;
    c->hs = hs;
    c->valid = 1;
    return c;
}

/* the step matrices of the plant's own linear part */
static const FemCoefficients *coefficients(FemPlant *fp, double hs)
{
    return coefficients_of(fp, fp->L, fp->Minv_t, fp->coef, &fp->next_coef, hs);
}

int sasa_fem_plant_step(ModelInstance *inst, double t, double h)
{
    FemPlant *fp = &inst->d.fem;
    const ModelData *v = &inst->x.v;
    const int k = sasa_modal_substep_count(h);
    const double hs = h / k;
    const FemCoefficients *c = coefficients(fp, hs);
    const int bearing = (v->bearing_coulomb > 0.0 || v->bearing_breakaway > 0.0) && !v->clamped;
    const FemCoefficients *ch = bearing ? coefficients_of(fp, fp->L_held, fp->zero_held, fp->coef_held,
                                                          &fp->next_coef_held, hs)
                                        : NULL;
    sasa_plant_terms terms = {fp->K, N_PATCH, v->clamped != 0, fp->S, fp->Minv_t, fp->Minv_e, fp->w,
                              fp->lin_row, fp->Bacc, fp->bw, fp->twoC, fp->J0, v->bearing_friction};
    const sasa_substeps_fn substeps = fp->K == SASA_FEM_FAST_K ? sasa_fem_fast_substeps_t
                                                                : sasa_fem_substeps;
    sasa_step_matrices mats, mh;
    int ramp = 0, failed;
    if (c == NULL || (bearing && ch == NULL)) {
        sasa_logf(inst, SASA_DISCARD, "doStep(h = %.17g): the step matrices could not be computed; "
                  "state unchanged", h);
        return SASA_DISCARD;
    }
    mats.E = c->E; mats.E2 = c->E2; mats.Q2 = c->Q2; mats.F1 = c->F1; mats.F2 = c->F2; mats.F3 = c->F3;
    mats.P1 = c->P1; mats.P2 = c->P2;
    for (int i = 0; i < N_PATCH; i++) ramp |= v->V_rate[i] != 0.0;
    if (bearing)
        mh = (sasa_step_matrices){ch->E, ch->E2, ch->Q2, ch->F1, ch->F2, ch->F3, ch->P1, ch->P2};
    failed = sasa_modal_substeps(substeps, &terms, &mats, c->r, fp->Minv_e_held, fp->Bacc_held,
                                 fp->zero_held, fp->L_held, bearing ? &mh : NULL, k,
                                 hs <= SASA_ETD2_BELOW, hs, v->V, ramp ? v->V_rate : NULL,
                                 v->bearing_coulomb, v->bearing_breakaway, inst->x.s.y);
    if (failed) {
        sasa_logf(inst, SASA_DISCARD, "doStep(t = %.17g, h = %.17g) failed: the plant state became "
                  "non-finite; state unchanged", t, h);
        return SASA_DISCARD;
    }
    inst->x.s.t += h;
    sasa_fem_plant_publish(inst);
    return SASA_OK;
}
