/* SasaPlant: the bus and two composite beams under patch voltages (sasa.plant.Plant with the
 * Galerkin discretisation; discretisation = fem: fem_plant.c), stepped with V held or ramped
 * over each communication step.
 *
 * Equations of motion (paper Eqs. 56-58, docs/model.md section 4), y = [theta, eta, theta_dot, eta_dot]:
 *   M(eta) q_ddot + C_g q_dot + [b theta_dot; 2E (eta + mu eta_dot)] = [tau_f; 2 Phi diag(c) V],
 * tau_f the Coulomb bearing's torque (bearing_coulomb, bearing_breakaway; bearing.h, 0 by default),
 * integrated by the exponential Runge-Kutta substeps of sasa.stepper (ETDRK4, ETD2RK for substeps
 * <= 1e-4 s; the linear part y' = L y is exact): the step matrices are the phi-functions of hs L,
 * from one augmented matrix exponential, and the substep loop is stepper_kernel.c's, with the
 * matrices stored by columns (plant_kernel.c, bit-identical). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "bearing.h"
#include "fem_plant_api.h"
#include "galerkin.h"
#include "linalg.h"
#include "sasa_model.h"
#include "stepper_kernel.h"

#define NF N_FUN
#define N1 (N_FUN + 1)
#define MS PLANT_M
#define MAX_SUBSTEP 1e-3        /* sasa.plant.Plant: max_substep [s] */
#define ETD2_BELOW 1e-4         /* sasa.stepper.PlantStepper: etd2_below [s] */

/* the linear outputs and the angular momentum z1 = m11 theta_dot + 2 C eta_dot (Eq. 30) */
static void publish(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    const Derived *d = &inst->d;
    const double *y = inst->x.s.y, *eta = y + 1, *etad = y + NF + 2;
    double tip = 0.0, root = 0.0, eSe = 0.0, Cd = 0.0;
    v->theta = y[0];
    v->theta_dot = y[NF + 1];
    for (int j = 0; j < NF; j++) {
        v->eta[j] = eta[j];
        v->eta_dot[j] = etad[j];
        tip += d->tip_map[j] * eta[j];
        root += d->root_strain_map[j] * eta[j];
    }
    v->tip_deflection = tip;
    for (int k = 0; k < N_MARK; k++) {
        double s = 0.0;
        for (int j = 0; j < NF; j++) s += d->marker_map[k * NF + j] * eta[j];
        v->marker_deflection[k] = s;
    }
    v->root_strain = root;
    for (int i = 0; i < NF; i++) {
        double s = 0.0;    /* (eta^T S)_i */
        for (int j = 0; j < NF; j++) s += eta[j] * d->S[j * NF + i];
        eSe += s * eta[i];
        Cd += d->C[i] * etad[i];
    }
    v->angular_momentum = (d->J0 + 2.0 * eSe) * y[NF + 1] + 2.0 * Cd;   /* Eq. 30 */
}

/* the held bus's stepper data (the clamped model, as model_build's clamped branch; bearing.h):
 * L_held = [[0, I], [-M^-1 K, -M^-1 D]] with M^-1 = diag(0, (2A)^-1) and no theta_dot -> theta
 * coupling, Minv_e_held = M^-1 on the beam forces, Bacc_held = M^-1 [0; G]; 0, or 1 if 2A is
 * singular */
static int held_build(Derived *d, const double *twoE, const double *G, double mu)
{
    double twoA[NF * NF], inv[NF * NF];
    for (int i = 0; i < NF * NF; i++) twoA[i] = 2.0 * d->A[i];
    if (sasa_inverse(NF, twoA, inv)) return 1;
    memset(d->L_held, 0, sizeof d->L_held);
    memset(d->Minv_e_held, 0, sizeof d->Minv_e_held);
    memset(d->Bacc_held, 0, sizeof d->Bacc_held);
    memset(d->zero_held, 0, sizeof d->zero_held);
    for (int i = 1; i < N1; i++) d->L_held[i * MS + N1 + i] = 1.0;
    for (int i = 0; i < NF; i++) {
        for (int j = 0; j < NF; j++) {
            double sk = 0.0, sd = 0.0;
            for (int k = 0; k < NF; k++) {
                sk += inv[i * NF + k] * twoE[k * NF + j];
                sd += inv[i * NF + k] * (mu * twoE[k * NF + j]);
            }
            d->L_held[(N1 + 1 + i) * MS + j + 1] = -sk;
            d->L_held[(N1 + 1 + i) * MS + N1 + j + 1] = -sd;
            d->Minv_e_held[(i + 1) * NF + j] = inv[i * NF + j];
        }
        for (int q = 0; q < N_PATCH; q++) {
            double s = 0.0;
            for (int k = 0; k < NF; k++) s += inv[i * NF + k] * G[k * N_PATCH + q];
            d->Bacc_held[(i + 1) * N_PATCH + q] = s;
        }
    }
    for (int c = 0; c < PLANT_CACHE; c++) d->coef_held[c].valid = 0;
    d->next_coef_held = 0;
    return 0;
}

int model_build(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    Derived *d = &inst->d;
    SasaParams p;
    GalerkinModel g;
    char msg[512];
    double M0[N1 * N1], Minv[N1 * N1], twoE[NF * NF], G[NF * N_PATCH];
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

    /* M0 = M(0) = [[J0, 2C], [2C^T, 2A]] (Eq. 56); clamped: theta held, only 2A is inverted */
    memset(Minv, 0, sizeof Minv);
    if (clamped) {
        double twoA[NF * NF], inv[NF * NF];
        for (int i = 0; i < NF * NF; i++) twoA[i] = 2.0 * d->A[i];
        if (sasa_inverse(NF, twoA, inv)) goto singular;
        for (int i = 0; i < NF; i++)
            for (int j = 0; j < NF; j++) Minv[(i + 1) * N1 + j + 1] = inv[i * NF + j];
    } else {
        M0[0] = d->J0;
        for (int j = 0; j < NF; j++) {
            M0[j + 1] = M0[(j + 1) * N1] = 2.0 * d->C[j];
            for (int k = 0; k < NF; k++) M0[(j + 1) * N1 + k + 1] = 2.0 * d->A[j * NF + k];
        }
        if (sasa_inverse(N1, M0, Minv)) goto singular;
    }
    /* L = [[0, I], [-M0^-1 K, -M0^-1 D]], K = diag(0, 2E), D = mu K + b e1 e1^T */
    memset(d->L, 0, sizeof d->L);
    for (int i = 0; i < N1; i++) d->L[i * MS + N1 + i] = 1.0;
    for (int i = 0; i < N1; i++) {
        d->L[(N1 + i) * MS + N1] = -(Minv[i * N1] * v->bearing_friction);
        for (int j = 0; j < NF; j++) {
            double sk = 0.0, sd = 0.0;
            for (int k = 0; k < NF; k++) {
                sk += Minv[i * N1 + k + 1] * twoE[k * NF + j];
                sd += Minv[i * N1 + k + 1] * (v->mu * twoE[k * NF + j]);
            }
            d->L[(N1 + i) * MS + j + 1] = -sk;
            d->L[(N1 + i) * MS + N1 + j + 1] = -sd;
        }
    }
    if (clamped) d->L[N1] = 0.0;
    /* the constants of the nonlinear remainder g (sasa.stepper.PlantStepper._prepare_nonlinear) */
    for (int i = 0; i < N1; i++) {
        d->Minv_t[i] = Minv[i * N1];
        d->w[i] = Minv[i * N1];
        for (int j = 0; j < NF; j++) d->Minv_e[i * NF + j] = Minv[i * N1 + j + 1];
        for (int q = 0; q < N_PATCH; q++) {
            double s = 0.0;
            for (int k = 0; k < NF; k++) s += Minv[i * N1 + k + 1] * G[k * N_PATCH + q];
            d->Bacc[i * N_PATCH + q] = s;
        }
    }
    memset(d->lin_row, 0, sizeof d->lin_row);
    for (int j = 0; j < NF; j++) {
        double we = 0.0;
        for (int k = 0; k < NF; k++) we += d->w[k + 1] * twoE[k * NF + j];
        d->lin_row[1 + j] = -we;
        d->lin_row[NF + 2 + j] = -v->mu * we;
    }
    d->lin_row[NF + 1] = -v->bearing_friction * d->w[0];
    for (int q = 0; q < N_PATCH; q++) {
        double s = 0.0;
        for (int k = 0; k < NF; k++) s += d->w[k + 1] * G[k * N_PATCH + q];
        d->bw[q] = s;
    }
    for (int c = 0; c < PLANT_CACHE; c++) d->coef[c].valid = 0;
    d->next_coef = 0;
    if ((v->bearing_coulomb > 0.0 || v->bearing_breakaway > 0.0) && !clamped
        && held_build(d, twoE, G, v->mu))
        goto singular;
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
    for (int i = 0; i < N_PATCH; i++) v->V_applied[i] = v->V[i];   /* no step yet: the V set */
    publish(inst);
    return SASA_OK;
singular:
    sasa_logf(inst, SASA_ERROR, "initialisation failed: the mass matrix is singular");
    return SASA_ERROR;
}

/* [exp(Z), phi_1(Z), phi_2(Z), phi_3(Z)] from one exponential of [[Z, I, 0, 0], [0, 0, I, 0],
 * [0, 0, 0, I], [0, 0, 0, 0]] (Sidje 1998; sasa.stepper.phi_functions), by the algorithm of
 * scipy's expm (Al-Mohy & Higham 2009: here degree 9, no squaring; Higham 2005's choice
 * squares 11 times at 5e-5 s and is 200 times less accurate, docs/measurements/native-vs-pythonfmu-agreement.md) */
static int phi_functions(const double *Z, double *out[4])
{
    enum { BIG = 4 * MS };
    double *big = calloc((size_t)BIG * BIG * 2, sizeof(double)), *ex;
    int r;
    if (big == NULL) return 2;
    ex = big + BIG * BIG;
    for (int i = 0; i < MS; i++)
        for (int j = 0; j < MS; j++) big[i * BIG + j] = Z[i * MS + j];
    for (int k = 0; k < 3; k++)
        for (int i = 0; i < MS; i++) big[(k * MS + i) * BIG + (k + 1) * MS + i] = 1.0;
    r = sasa_expm_ah2009(BIG, big, ex);
    for (int k = 0; k < 4; k++)
        for (int i = 0; i < MS; i++)
            for (int j = 0; j < MS; j++) out[k][i * MS + j] = ex[i * BIG + k * MS + j];
    free(big);
    return r;
}

/* the matrices of one substep size hs of the linear part L (sasa.stepper._StepCoefficients),
 * cached in coef[PLANT_CACHE] (next: the entry to replace), and the response r to a bus torque
 * (Minv_t = M0^-1 e1; bearing.h) */
static const PlantCoefficients *coefficients_of(const double *L, const double *Minv_t,
                                                PlantCoefficients *coef, int *next, double hs)
{
    PlantCoefficients *c;
    double Z[MS * MS], *e2p, *p1h, *x2, *x3, *p1, *p2, *p3;
    for (int k = 0; k < PLANT_CACHE; k++)
        if (coef[k].valid && coef[k].hs == hs) return &coef[k];
    e2p = malloc(sizeof(double) * MS * MS * 6);
    if (e2p == NULL) return NULL;
    p1h = e2p; x2 = p1h + MS * MS; x3 = x2 + MS * MS; p1 = x3 + MS * MS; p2 = p1 + MS * MS; p3 = p2 + MS * MS;
    c = &coef[*next];
    *next = (*next + 1) % PLANT_CACHE;
    c->valid = 0;
    {
        double *o[4] = {c->E2, p1h, x2, x3};
        for (int i = 0; i < MS * MS; i++) Z[i] = 0.5 * hs * L[i];
        if (phi_functions(Z, o)) { free(e2p); return NULL; }
    }
    {
        double *o[4] = {c->E, p1, p2, p3};
        for (int i = 0; i < MS * MS; i++) Z[i] = hs * L[i];
        if (phi_functions(Z, o)) { free(e2p); return NULL; }
    }
    for (int i = 0; i < MS * MS; i++) {
        c->P1[i] = hs * p1[i];
        c->P2[i] = hs * p2[i];
        c->Q2[i] = 0.5 * hs * p1h[i];
        c->F1[i] = hs * (p1[i] - 3 * p2[i] + 4 * p3[i]);
        c->F2[i] = hs * 2 * (p2[i] - 2 * p3[i]);
        c->F3[i] = hs * (4 * p3[i] - p2[i]);
    }
    sasa_bearing_response(NF, c->P1, Minv_t, c->r);   /* before the transposition */
    {   /* stored transposed, for sasa_plant_substeps_t */
        double *mats[8] = {c->E, c->E2, c->Q2, c->F1, c->F2, c->F3, c->P1, c->P2};
        for (int q = 0; q < 8; q++)
            for (int i = 0; i < MS; i++)
                for (int j = i + 1; j < MS; j++) {
                    const double x = mats[q][i * MS + j];
                    mats[q][i * MS + j] = mats[q][j * MS + i];
                    mats[q][j * MS + i] = x;
                }
    }
    c->hs = hs;
    c->valid = 1;
    free(e2p);
    return c;
}

/* the step matrices of the plant's own linear part */
static const PlantCoefficients *coefficients(ModelInstance *inst, double hs)
{
    Derived *d = &inst->d;
    return coefficients_of(d->L, d->Minv_t, d->coef, &d->next_coef, hs);
}

/* k substeps of hs of the stick/slip model (bearing.h; sasa.stepper.PlantStepper._step_with_friction):
 * a stuck bus takes the held bus's substep (ch) while the holding torque at its end is at most the
 * breakaway torque, else the frictionless substep (m) with the Coulomb torque's response r; 0, or
 * 1 with the state unchanged if it became non-finite */
static int bearing_substeps(ModelInstance *inst, const sasa_plant_terms *terms,
                            const sasa_step_matrices *m, const PlantCoefficients *c,
                            const PlantCoefficients *ch, int k, double hs, int ramp)
{
    const Derived *d = &inst->d;
    const ModelData *v = &inst->x.v;
    const double *z = d->zero_held;
    const double tau_s = v->bearing_breakaway > 0.0 ? v->bearing_breakaway : v->bearing_coulomb;
    const sasa_plant_terms held = {NF, N_PATCH, 1, d->S, z, d->Minv_e_held, z, z, d->Bacc_held, z,
                                   d->twoC, d->J0, v->bearing_friction};
    const sasa_step_matrices mh = {ch->E, ch->E2, ch->Q2, ch->F1, ch->F2, ch->F3, ch->P1, ch->P2};
    const int etd2 = hs <= ETD2_BELOW;
    const double *rate = ramp ? v->V_rate : NULL;
    double u[MS], uh[MS], Vs[N_PATCH], V1[N_PATCH];
    memcpy(u, inst->x.s.y, sizeof u);
    for (int s = 0; s < k; s++) {
        for (int i = 0; i < N_PATCH; i++) Vs[i] = ramp ? v->V[i] + (s * hs) * v->V_rate[i] : v->V[i];
        if (u[N1] == 0.0) {     /* stuck */
            memcpy(uh, u, sizeof uh);
            if (sasa_plant_substeps_t(&held, &mh, 1, etd2, hs, Vs, rate, uh)) return 1;
            uh[0] = u[0];
            uh[N1] = 0.0;
            for (int i = 0; i < N_PATCH; i++)
                V1[i] = ramp ? v->V[i] + ((s + 1) * hs) * v->V_rate[i] : v->V[i];
            if (fabs(sasa_bearing_holding(NF, N_PATCH, d->L_held, d->Bacc_held, d->twoC, uh, V1)) <= tau_s) {
                memcpy(u, uh, sizeof u);
                continue;
            }
        }
        if (sasa_plant_substeps_t(terms, m, 1, etd2, hs, Vs, rate, u)) return 1;
        sasa_bearing_slip(NF, d->S, d->twoC, d->J0, v->bearing_friction, c->r, hs, v->bearing_coulomb, u);
    }
    for (int i = 0; i < MS; i++)
        if (!isfinite(u[i])) return 1;
    memcpy(inst->x.s.y, u, sizeof u);
    return 0;
}

int model_step(ModelInstance *inst, double t, double h)
{
    if (inst->d.is_fem) return sasa_fem_plant_step(inst, t, h);
    const Derived *d = &inst->d;
    const ModelData *v = &inst->x.v;
    const int k = (int)fmax(1.0, ceil(h / MAX_SUBSTEP - 1e-9));
    const double hs = h / k;
    const PlantCoefficients *c = coefficients(inst, hs);
    const int bearing = (v->bearing_coulomb > 0.0 || v->bearing_breakaway > 0.0) && !v->clamped;
    const PlantCoefficients *ch = bearing ? coefficients_of(inst->d.L_held, inst->d.zero_held,
                                                            inst->d.coef_held, &inst->d.next_coef_held, hs)
                                          : NULL;
    sasa_plant_terms terms = {NF, N_PATCH, v->clamped != 0, d->S, d->Minv_t, d->Minv_e, d->w,
                              d->lin_row, d->Bacc, d->bw, d->twoC, d->J0, v->bearing_friction};
    sasa_step_matrices m;
    int ramp = 0;
    (void)t;
    if (c == NULL || (bearing && ch == NULL)) {
        sasa_logf(inst, SASA_DISCARD, "doStep(h = %.17g): the step matrices could not be computed; "
                  "state unchanged", h);
        return SASA_DISCARD;
    }
    m.E = c->E; m.E2 = c->E2; m.Q2 = c->Q2; m.F1 = c->F1; m.F2 = c->F2; m.F3 = c->F3;
    m.P1 = c->P1; m.P2 = c->P2;
    for (int i = 0; i < N_PATCH; i++) ramp |= v->V_rate[i] != 0.0;
    if (bearing ? bearing_substeps(inst, &terms, &m, c, ch, k, hs, ramp)
        : sasa_plant_substeps_t(&terms, &m, k, hs <= ETD2_BELOW, hs, v->V, ramp ? v->V_rate : NULL,
                                inst->x.s.y)) {
        sasa_logf(inst, SASA_DISCARD, "doStep(t = %.17g, h = %.17g) failed: the plant state became "
                  "non-finite; state unchanged", t, h);
        return SASA_DISCARD;
    }
    inst->x.s.t += h;
    for (int i = 0; i < N_PATCH; i++) inst->x.v.V_applied[i] = v->V[i];   /* held over this step */
    publish(inst);
    return SASA_OK;
}
