/* SasaPlant: the bus and two composite beams under patch voltages (sasa.plant.Plant with the
 * Galerkin discretisation; discretisation = fem: fem_plant.c), stepped with V held or ramped
 * over each communication step.
 *
 * Equations of motion (paper Eqs. 56-58, docs/model.md section 4), y = [theta, eta, theta_dot, eta_dot]:
 *   M(eta) q_ddot + C_g q_dot + [b theta_dot; 2E (eta + mu eta_dot)] = [tau_f; 2 Phi diag(c) V],
 * tau_f the Coulomb bearing's torque (bearing_coulomb, bearing_breakaway; bearing.h, 0 by default),
 * integrated by the exponential Runge-Kutta substeps of sasa.stepper (ETDRK4, ETD2RK for substeps
 * <= 1e-4 s; the linear part y' = L y is exact): the step matrices are the phi-functions of hs L,
 * from one augmented matrix exponential (the stepper's data, the step matrices and the bearing
 * substeps: modal_plant.c, which the finite-element plant shares), and the substep loop is
 * stepper_kernel.c's, with the matrices stored by columns (plant_kernel.c, bit-identical). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fem_plant_api.h"
#include "galerkin.h"
#include "modal_plant.h"
#include "sasa_model.h"
#include "stepper_kernel.h"

#define NF N_FUN
#define N1 (N_FUN + 1)
#define MS PLANT_M

/* the outputs of the state (modal_plant.c for those that are maps of eta) */
static void publish(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    const Derived *d = &inst->d;
    const double *y = inst->x.s.y;
    v->theta = y[0];
    v->theta_dot = y[NF + 1];
    for (int j = 0; j < NF; j++) {
        v->eta[j] = y[1 + j];
        v->eta_dot[j] = y[NF + 2 + j];
    }
    sasa_modal_outputs(NF, N_MARK, y, d->tip_map, d->root_strain_map, d->marker_map, d->S, d->C,
                       d->J0, &v->tip_deflection, &v->root_strain, v->marker_deflection,
                       &v->angular_momentum);
}

int model_build(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    Derived *d = &inst->d;
    SasaParams p;
    GalerkinModel g;
    char msg[512];
    double twoE[NF * NF], G[NF * N_PATCH];
    const int clamped = v->clamped != 0;

    SASA_PARAMS_FROM(p, *v);
    if (sasa_params_check(&p, v->marker_position, N_MARK, msg, sizeof msg)) {
        sasa_logf(inst, SASA_ERROR, "%s", msg);
        return SASA_ERROR;
    }
    if (v->bearing_breakaway > 0.0 && v->bearing_breakaway < v->bearing_coulomb) {
        /* sasa.friction.BearingFriction */
        sasa_logf(inst, SASA_ERROR, "invalid parameter bearing_breakaway = %.17g: allowed 0 "
                  "(= bearing_coulomb) or >= bearing_coulomb = %.17g N m", v->bearing_breakaway,
                  v->bearing_coulomb);
        return SASA_ERROR;
    }
    for (int i = 0; i < N_PATCH; i++) v->V_applied[i] = v->V[i];   /* no step yet: the V set */
    d->is_fem = v->discretisation == 1;
    if (d->is_fem) return sasa_fem_plant_build(inst, &p);
    g.N = NF; g.n_patch = N_PATCH;
    g.A = d->A; g.B = d->B; g.D_f = d->D_f; g.E = d->E; g.C = d->C; g.Phi = d->Phi; g.c = d->c;
    if (sasa_galerkin(&p, &g)) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed: out of memory");
        return SASA_ERROR;
    }
    d->J0 = g.J0;
    for (int i = 0; i < NF * NF; i++) { d->S[i] = d->A[i] - d->B[i]; twoE[i] = 2.0 * d->E[i]; }
    for (int j = 0; j < NF; j++) d->twoC[j] = 2.0 * d->C[j];
    for (int j = 0; j < NF; j++)              /* G = 2 Phi diag(c) (Eq. 63) */
        for (int i = 0; i < N_PATCH; i++) G[j * N_PATCH + i] = 2.0 * d->Phi[j * N_PATCH + i] * d->c[i];

    {   /* the stepper's data (modal_plant.c), and the held bus's if the bearing has Coulomb friction */
        const SasaModalModel mm = {NF, N_PATCH, d->J0, v->mu, v->bearing_friction, d->A, twoE, d->C, G};
        if (sasa_modal_linear_part(&mm, clamped, d->L, d->Minv_t, d->w, d->Minv_e, d->Bacc,
                                   d->lin_row, d->bw))
            goto singular;
        for (int c = 0; c < PLANT_CACHE; c++) d->coef[c].valid = 0;
        d->next_coef = 0;
        if ((v->bearing_coulomb > 0.0 || v->bearing_breakaway > 0.0) && !clamped) {
            if (sasa_modal_held_part(&mm, d->L_held, d->Minv_e_held, d->Bacc_held, d->zero_held,
                                     PLANT_M + N_PATCH))
                goto singular;
            for (int c = 0; c < PLANT_CACHE; c++) d->coef_held[c].valid = 0;
            d->next_coef_held = 0;
        }
    }
    /* output maps: phi at the tip and the markers, root strain = outer fibre distance phi''(0) */
    sasa_phi(v->l, NF, v->l, d->tip_map);
    for (int k = 0; k < N_MARK; k++) sasa_phi(v->marker_position[k], NF, v->l, d->marker_map + k * NF);
    {
        double dd[NF];
        const double dist = sasa_outer_fibre_distance(&p, 0.0);
        sasa_ddphi(0.0, NF, v->l, dd);
        for (int j = 0; j < NF; j++) d->root_strain_map[j] = dist * dd[j];
    }
    /* the initial state (Plant.reset) */
    inst->x.s.t = 0.0;
    inst->x.s.y[0] = v->theta_0;
    inst->x.s.y[NF + 1] = v->theta_dot_0;
    for (int j = 0; j < NF; j++) {
        inst->x.s.y[1 + j] = v->eta_0[j];
        inst->x.s.y[NF + 2 + j] = v->eta_dot_0[j];
    }
    publish(inst);
    return SASA_OK;
singular:
    sasa_logf(inst, SASA_ERROR, "initialisation failed: the mass matrix is singular");
    return SASA_ERROR;
}

/* the matrices of one substep size hs of the linear part L (modal_plant.c), stored transposed
 * for sasa_plant_substeps_t, cached in coef[PLANT_CACHE] (next: the entry to replace) */
static const PlantCoefficients *coefficients_of(const double *L, const double *Minv_t,
                                                PlantCoefficients *coef, int *next, double hs)
{
    PlantCoefficients *c;
    for (int k = 0; k < PLANT_CACHE; k++)
        if (coef[k].valid && coef[k].hs == hs) return &coef[k];
    c = &coef[*next];
    *next = (*next + 1) % PLANT_CACHE;
    c->valid = 0;
    if (sasa_modal_step_matrices(NF, L, Minv_t, hs, 1, c->E, c->E2, c->Q2, c->F1, c->F2, c->F3,
                                 c->P1, c->P2, c->r))
        return NULL;
    c->hs = hs;
    c->valid = 1;
    return c;
}

/* the step matrices of the plant's own linear part */
static const PlantCoefficients *coefficients(ModelInstance *inst, double hs)
{
    Derived *d = &inst->d;
    return coefficients_of(d->L, d->Minv_t, d->coef, &d->next_coef, hs);
}

/* one communication step of the Galerkin plant: status, the state unchanged unless SASA_OK */
static int galerkin_step(ModelInstance *inst, double t, double h)
{
    const Derived *d = &inst->d;
    const ModelData *v = &inst->x.v;
    const int k = sasa_modal_substep_count(h);
    const double hs = h / k;
    const PlantCoefficients *c = coefficients(inst, hs);
    const int bearing = (v->bearing_coulomb > 0.0 || v->bearing_breakaway > 0.0) && !v->clamped;
    const PlantCoefficients *ch = bearing ? coefficients_of(inst->d.L_held, inst->d.zero_held,
                                                            inst->d.coef_held, &inst->d.next_coef_held, hs)
                                          : NULL;
    sasa_plant_terms terms = {NF, N_PATCH, v->clamped != 0, d->S, d->Minv_t, d->Minv_e, d->w,
                              d->lin_row, d->Bacc, d->bw, d->twoC, d->J0, v->bearing_friction};
    sasa_step_matrices m, mh;
    int ramp = 0, failed;
    (void)t;
    if (c == NULL || (bearing && ch == NULL)) {
        sasa_logf(inst, SASA_DISCARD, "doStep(h = %.17g): the step matrices could not be computed; "
                  "state unchanged", h);
        return SASA_DISCARD;
    }
    m.E = c->E; m.E2 = c->E2; m.Q2 = c->Q2; m.F1 = c->F1; m.F2 = c->F2; m.F3 = c->F3;
    m.P1 = c->P1; m.P2 = c->P2;
    for (int i = 0; i < N_PATCH; i++) ramp |= v->V_rate[i] != 0.0;
    if (bearing)
        mh = (sasa_step_matrices){ch->E, ch->E2, ch->Q2, ch->F1, ch->F2, ch->F3, ch->P1, ch->P2};
    failed = sasa_modal_substeps(sasa_plant_substeps_t, &terms, &m, c->r, d->Minv_e_held, d->Bacc_held,
                                 d->zero_held, d->L_held, bearing ? &mh : NULL, k,
                                 hs <= SASA_ETD2_BELOW, hs, v->V, ramp ? v->V_rate : NULL,
                                 v->bearing_coulomb, v->bearing_breakaway, inst->x.s.y);
    if (failed) {
        sasa_logf(inst, SASA_DISCARD, "doStep(t = %.17g, h = %.17g) failed: the plant state became "
                  "non-finite; state unchanged", t, h);
        return SASA_DISCARD;
    }
    inst->x.s.t += h;
    publish(inst);
    return SASA_OK;
}

int model_step(ModelInstance *inst, double t, double h)
{
    const int status = inst->d.is_fem ? sasa_fem_plant_step(inst, t, h) : galerkin_step(inst, t, h);
    if (status == SASA_OK)
        for (int i = 0; i < N_PATCH; i++) inst->x.v.V_applied[i] = inst->x.v.V[i];   /* held over this step */
    return status;
}
