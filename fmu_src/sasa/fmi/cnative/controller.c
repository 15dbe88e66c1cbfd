/* SasaController: sasa.control.SasaController behind the shell logic of
 * sasa.fmi.shells.ControllerLogic: direct feedthrough, evaluated lazily at the current inputs
 * and states; doStep advances (eta_r, eta_r_dot) exactly with the inputs held. The operations
 * follow control.py in order. */
#include <math.h>
#include <string.h>

#include "galerkin.h"
#include "linalg.h"
#include "sasa_model.h"

#define NF N_FUN

const int MODEL_FEEDTHROUGH = 1;

/* The sampled-data realisation (sample_period > 0, sasa.sampled) is not in the native
 * controller yet: refused with a message naming the FMU that has it. */
int model_fixed_at_build(ModelInstance *inst, int vr, double value)
{
    if ((vr == vr_sample_period || vr == vr_sample_delay) && value != 0.0) {
        sasa_logf(inst, SASA_ERROR, "%s = %g: the native SasaController runs the continuous law "
                  "only (sample_period = 0); for the sampled-data realisation use the pythonfmu "
                  "controller, build/SasaController.fmu (`sasa build`)", VARIABLES[vr].name, value);
        return 1;
    }
    return 0;
}

void model_inputs_set(ModelInstance *inst) { inst->x.s.held_current = 0; }

/* the inputs in the order of State.last */
static void hold_current_inputs(ModelInstance *inst)
{
    const ModelData *v = &inst->x.v;
    double *u = inst->x.s.last;
    u[0] = v->theta;
    u[1] = v->theta_dot;
    for (int j = 0; j < NF; j++) { u[2 + j] = v->eta[j]; u[2 + NF + j] = v->eta_dot[j]; }
    u[2 + 2 * NF] = v->theta_d;
    u[3 + 2 * NF] = v->theta_d_dot;
    u[4 + 2 * NF] = v->theta_d_ddot;
    inst->x.s.has_last = 1;
    inst->x.s.held_current = 1;
}

static double dot(const double *a, const double *b)
{
    double s = 0.0;
    for (int j = 0; j < NF; j++) s += a[j] * b[j];
    return s;
}

static void matvec(const double *A, const double *x, double *out)
{
    for (int i = 0; i < NF; i++) out[i] = dot(A + i * NF, x);
}

/* theta_r_dot = theta_d_dot - lambda (theta - theta_d), theta_r_ddot likewise (Eqs. 34-35) */
static void reference_rates(const ModelData *v, const double *u, double *thr_d, double *thr_dd)
{
    const double lam = v->lambda_theta;
    *thr_d = u[3 + 2 * NF] - lam * (u[0] - u[2 + 2 * NF]);
    *thr_dd = u[4 + 2 * NF] - lam * (u[1] - u[3 + 2 * NF]);
}

/* the law at the held inputs and the state eta_r_dot (SasaController.law) */
static void law(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    const Derived *d = &inst->d;
    const double *u = inst->x.s.last, *eta = u + 2, *etad = u + 2 + NF, *err = inst->x.s.eta_r_dot;
    const double thd = u[1];
    double thr_d, thr_dd, Se[NF], s_eta[NF], c12[NF], tau[NF], x[NF], Ex[NF], Ks[NF], As[NF];
    double m11, c11, s_theta, rhs, a_r, Vmax = v->V_max, worst = 0.0;
    reference_rates(v, u, &thr_d, &thr_dd);
    matvec(d->S, eta, Se);
    m11 = d->J0 + 2.0 * dot(eta, Se);                       /* Eq. 56 */
    c11 = 2.0 * dot(etad, Se);                              /* Eq. 57 */
    for (int j = 0; j < NF; j++) c12[j] = 2.0 * thd * Se[j];
    s_theta = thd - thr_d;
    for (int j = 0; j < NF; j++) s_eta[j] = etad[j] - err[j];
    rhs = v->K_theta * d->l * s_theta - m11 * thr_dd - c11 * thr_d;
    a_r = rhs - dot(c12, err);                              /* Eq. 66: eta_r_ddot = (2C)^+ a_r */
    for (int j = 0; j < NF; j++) x[j] = eta[j] + d->mu * etad[j];
    matvec(d->twoE, x, Ex);
    matvec(d->KxiDf, s_eta, Ks);
    for (int j = 0; j < NF; j++)                            /* Eq. 67 */
        tau[j] = d->twoC[j] * thr_dd + d->twoA_Cpinv[j] * a_r - 2.0 * Se[j] * (thd * thr_d)
                 + v->delta * Ex[j] - Ks[j];
    for (int i = 0; i < N_PATCH; i++) {                     /* Eqs. 63-65, clipped to +-V_max */
        const double Vls = dot(d->allocation + i * NF, tau);
        if (fabs(Vls) > worst) worst = fabs(Vls);
        v->V[i] = fmin(fmax(Vls, -Vmax), Vmax);
    }
    for (int j = 0; j < NF; j++) v->tau[j] = tau[j];
    v->theta_r_dot = thr_d;
    v->s_theta = s_theta;
    v->saturated = worst > Vmax;
    matvec(d->twoA, s_eta, As);                             /* V_L = 1/2 q_s^T M q_s */
    v->lyapunov = 0.5 * (m11 * s_theta * s_theta + 2.0 * s_theta * dot(d->twoC, s_eta) + dot(s_eta, As));
}

void model_refresh(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    inst->x.dirty = 0;
    if (!inst->x.ready) return;
    if (!inst->x.s.held_current) {
        int bad = 0;
        for (int vr = 0; vr < N_VARIABLES; vr++)
            if (VARIABLES[vr].causality == 'i' && !sasa_is_finite(*sasa_real(inst, vr))) {
                sasa_logf(inst, SASA_ERROR, "non-finite input %s: outputs set to NaN", VARIABLES[vr].name);
                bad = 1;
            }
        if (bad) {
            for (int i = 0; i < N_PATCH; i++) v->V[i] = NAN;
            for (int j = 0; j < NF; j++) v->tau[j] = NAN;
            v->theta_r_dot = v->s_theta = v->lyapunov = NAN;
            return;
        }
        hold_current_inputs(inst);
    }
    law(inst);
}

int model_build(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    Derived *d = &inst->d;
    SasaParams p;
    GalerkinModel g;
    double A[NF * NF], B[NF * NF], D_f[NF * NF], E[NF * NF], Phi[NF * N_PATCH], c[N_PATCH];
    double Ga[NF * N_PATCH], GtG[N_PATCH * N_PATCH], X[N_PATCH * NF], cc;
    int a = 0, driven[N_PATCH];
    char msg[512];

    if (model_fixed_at_build(inst, vr_sample_period, v->sample_period) ||
        model_fixed_at_build(inst, vr_sample_delay, v->sample_delay))
        return SASA_ERROR;

    SASA_PARAMS_FROM(p, *v);
    if (sasa_params_check(&p, v->marker_position, N_MARK, msg, sizeof msg)) {
        sasa_logf(inst, SASA_ERROR, "%s", msg);
        return SASA_ERROR;
    }
    g.N = NF; g.n_patch = N_PATCH;
    g.A = A; g.B = B; g.D_f = D_f; g.E = E; g.C = d->twoC; g.Phi = Phi; g.c = c;
    if (sasa_galerkin(&p, &g)) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed: out of memory");
        return SASA_ERROR;
    }
    d->J0 = g.J0;
    d->l = v->l;
    d->mu = v->mu;
    for (int j = 0; j < NF; j++) d->twoC[j] *= 2.0;          /* g.C was written there */
    for (int i = 0; i < NF * NF; i++) {
        d->S[i] = A[i] - B[i];
        d->twoA[i] = 2.0 * A[i];
        d->twoE[i] = 2.0 * E[i];
        d->KxiDf[i] = v->K_xi * D_f[i];
    }
    cc = dot(d->twoC, d->twoC);
    for (int j = 0; j < NF; j++) d->C_pinv[j] = d->twoC[j] / cc;   /* (2C)^+ of the row 2C */
    matvec(d->twoA, d->C_pinv, d->twoA_Cpinv);
    /* allocation: pinv(2 Phi_a diag(c_a)) over the driven patches a, zero rows elsewhere
     * (full column rank: (G_a^T G_a)^-1 G_a^T) */
    memset(d->allocation, 0, sizeof d->allocation);
    for (int i = 0; i < N_PATCH; i++)
        if (v->drive[i]) driven[a++] = i;
    if (a > 0) {
        for (int j = 0; j < NF; j++)
            for (int q = 0; q < a; q++) Ga[j * a + q] = 2.0 * Phi[j * N_PATCH + driven[q]] * c[driven[q]];
        for (int q = 0; q < a; q++)
            for (int r = 0; r < a; r++) {
                double s = 0.0;
                for (int j = 0; j < NF; j++) s += Ga[j * a + q] * Ga[j * a + r];
                GtG[q * a + r] = s;
            }
        for (int q = 0; q < a; q++)
            for (int j = 0; j < NF; j++) X[q * NF + j] = Ga[j * a + q];
        if (sasa_lu_solve(a, GtG, X, NF)) {
            sasa_logf(inst, SASA_ERROR, "initialisation failed: the driven patches' input matrix "
                      "has no full column rank");
            return SASA_ERROR;
        }
        for (int q = 0; q < a; q++)
            for (int j = 0; j < NF; j++) d->allocation[driven[q] * NF + j] = X[q * NF + j];
    }
    memset(&inst->x.s, 0, sizeof inst->x.s);
    inst->x.ready = 1;      /* model_refresh needs it; exitInitializationMode sets it anyway */
    model_refresh(inst);
    return SASA_OK;
}

/* phi_1, phi_2, phi_3 of a scalar (control._phi123) */
static void phi123(double z, double *p1, double *p2, double *p3)
{
    if (fabs(z) < 1e-3) {
        *p1 = 1 + z / 2 + z * z / 6 + z * z * z / 24;
        *p2 = 0.5 + z / 6 + z * z / 24 + z * z * z / 120;
        *p3 = 1.0 / 6 + z / 24 + z * z / 120 + z * z * z / 720;
        return;
    }
    {
        const double e = exp(z);
        *p1 = (e - 1) / z;
        *p2 = (e - 1 - z) / (z * z);
        *p3 = (e - 1 - z - z * z / 2) / (z * z * z);
    }
}

/* (eta_r, eta_r_dot) over h with the held inputs, exactly (SasaController.advance): Eq. 66 is
 * x' = a + u v^T x with x = eta_r_dot, u = (2C)^+, v = -c12, a = u rhs */
int model_step(ModelInstance *inst, double t, double h)
{
    const ModelData *v = &inst->x.v;
    const Derived *d = &inst->d;
    State *s = &inst->x.s;
    double thr_d, thr_dd, Se[NF], vv[NF], x0[NF], m11, rhs, lam, p1, p2, p3, vx, va;
    const double *u;
    (void)t;
    if (!s->held_current) hold_current_inputs(inst);
    u = s->last;
    reference_rates(v, u, &thr_d, &thr_dd);
    matvec(d->S, u + 2, Se);
    m11 = d->J0 + 2.0 * dot(u + 2, Se);
    rhs = v->K_theta * d->l * (u[1] - thr_d) - m11 * thr_dd - 2.0 * dot(u + 2 + NF, Se) * thr_d;
    for (int j = 0; j < NF; j++) vv[j] = -2.0 * u[1] * Se[j];
    lam = dot(vv, d->C_pinv);
    phi123(lam * h, &p1, &p2, &p3);
    memcpy(x0, s->eta_r_dot, sizeof x0);
    vx = dot(vv, x0);
    va = lam * rhs;
    for (int j = 0; j < NF; j++) {
        s->eta_r[j] = s->eta_r[j] + h * x0[j]
                      + d->C_pinv[j] * (0.5 * h * h * rhs + h * h * p2 * vx + pow(h, 3) * p3 * va);
        s->eta_r_dot[j] = x0[j] + d->C_pinv[j] * (h * rhs + h * p1 * vx + h * h * p2 * va);
    }
    inst->x.dirty = 1;      /* states moved: outputs are recomputed at the next get */
    return SASA_OK;
}
