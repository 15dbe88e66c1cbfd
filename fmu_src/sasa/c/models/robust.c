/* SasaRobustController: sasa.robust.RobustLaw behind the shell logic of
 * sasa.fmi.robust_shell.RobustControllerLogic: direct feedthrough, evaluated lazily at the
 * current inputs and states; doStep(t, h) discretises the law at h (kept while h is unchanged:
 * the sample period follows the host's step), advances its states over one period with the
 * sample held since the previous doStep (the first doStep with the inputs as they are then),
 * then holds the inputs as they are now (the shell's docstring says why). At initialisation: the design model (the Galerkin matrices of
 * galerkin.c, or the finite-element beam of fem.c truncated to its design_modes lowest clamped
 * modes by eigen.c), its static gains g = -(2C/J0) (2E)^-1 2 Phi diag(c), its first beam mode
 * (2E u = w^2 (2A - 4 C C^T / J0) u), and the Galerkin slopes Phi of the measured coordinates.
 * The operations follow robust.py in order. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "eigen.h"
#include "fem.h"
#include "galerkin.h"
#include "linalg.h"
#include "sasa_model.h"

#define NF N_FUN
#define MAX_MODES 32            /* design_modes of the native controller: 1 .. this */

int sasa_tustin(int n, const double *A, const double *B, const double *C, double alpha,
                double *Ad, double *Bd, double *Dd)
{
    double M[16], Minv[16], s2[16];
    if (n > 4) return 1;
    for (int i = 0; i < n * n; i++) M[i] = -A[i];
    for (int i = 0; i < n; i++) M[i * n + i] = alpha - A[i * n + i];
    if (sasa_inverse(n, M, Minv)) return 1;
    for (int i = 0; i < n; i++)                 /* Ad = Minv (alpha I + A) */
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int k = 0; k < n; k++)
                s += Minv[i * n + k] * ((k == j ? alpha : 0.0) + A[k * n + j]);
            Ad[i * n + j] = s;
        }
    for (int i = 0; i < n * n; i++) s2[i] = 2.0 * alpha * Minv[i];
    for (int i = 0; i < n; i++) {               /* Bd = ((2 alpha Minv) Minv) B */
        double b = 0.0;
        for (int k = 0; k < n; k++) {
            double s = 0.0;
            for (int q = 0; q < n; q++) s += s2[i * n + q] * Minv[q * n + k];
            b += s * B[k];
        }
        Bd[i] = b;
    }
    {                                           /* Dd = (C Minv) B */
        double d = 0.0;
        for (int k = 0; k < n; k++) {
            double s = 0.0;
            for (int q = 0; q < n; q++) s += C[q] * Minv[q * n + k];
            d += s * B[k];
        }
        *Dd = 0.0 + d;
    }
    return 0;
}

int sasa_robust_discretise(double wr, double wf, double zf, double wb, double zb, double ph,
                           double mult, double T, RobustDiscrete *out)
{
    double aug[25], E[25], A[16], B[4], C[4], Bd[4], Dd, wp;
    /* reference model forced by q(tau) = q0 + q1 tau + q2 tau^2 / 2 */
    memset(aug, 0, sizeof aug);
    aug[1] = 1.0;
    aug[5] = -wr * wr;
    aug[6] = -2.0 * wr;
    aug[5 + 2] = 1.0;
    aug[10 + 3] = 1.0;
    aug[15 + 4] = 1.0;
    for (int i = 0; i < 25; i++) aug[i] = aug[i] * T;
    if (sasa_expm_ah2009(5, aug, E)) return 1;
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++) out->Ar[i * 2 + j] = E[i * 5 + j];
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 3; j++) out->Gr[i * 3 + j] = E[i * 5 + 2 + j];
    if (wf > 0) {                               /* roll-off, prewarped at wf (below Nyquist) */
        const double Af[4] = {0.0, 1.0, -wf * wf, -2.0 * zf * wf};
        const double Bf[2] = {0.0, wf * wf}, Cf[2] = {1.0, 0.0};
        wp = wf < 0.99 * SASA_PI / T ? wf : 0.99 * SASA_PI / T;   /* Python's min */
        if (sasa_tustin(2, Af, Bf, Cf, wp / tan(wp * T / 2.0), out->Af, Bd, &Dd)) return 1;
        out->Bf[0] = Bd[0]; out->Bf[1] = Bd[1];
        out->Cf[0] = Cf[0]; out->Cf[1] = Cf[1];
        out->Df = Dd;
    } else {
        memset(out->Af, 0, sizeof out->Af);
        out->Bf[0] = out->Bf[1] = 0.0;
        out->Cf[0] = out->Cf[1] = 0.0;
        out->Df = 1.0;
    }
    {                                           /* damping band-pass (and low-pass) */
        /* H(s) s on the rotation y (robust.py): output Cbp (q, q') + Dbp y */
        const double k = 2.0 * zb * wb;
        const double Cbp[2] = {k * (-wb * wb * cos(ph)), k * (-wb * sin(ph) - 2.0 * zb * wb * cos(ph))};
        const double Dbp = k * cos(ph);
        memset(A, 0, sizeof A);
        memset(C, 0, sizeof C);
        A[1] = 1.0;
        A[4] = -wb * wb;
        A[5] = -2.0 * zb * wb;
        B[0] = 0.0; B[1] = 1.0; B[2] = 0.0; B[3] = 0.0;
        if (mult > 0) {
            const double wl = mult * wb;
            A[2 * 4 + 3] = 1.0;
            A[3 * 4 + 2] = -wl * wl;
            A[3 * 4 + 3] = -1.4 * wl;
            A[3 * 4 + 0] = wl * wl * Cbp[0];
            A[3 * 4 + 1] = wl * wl * Cbp[1];
            B[3] = wl * wl * Dbp;
            C[2] = 1.0;
        } else {                                /* d3, d4 unused: kept at rest */
            A[2 * 4 + 2] = -wb;
            A[3 * 4 + 3] = -wb;
            C[0] = Cbp[0];
            C[1] = Cbp[1];
        }
        wp = wb < 0.99 * SASA_PI / T ? wb : 0.99 * SASA_PI / T;
        if (sasa_tustin(4, A, B, C, wp / tan(wp * T / 2.0), out->Ad, out->Bd, &out->Dd)) return 1;
        if (mult <= 0) out->Dd = Dbp + out->Dd;  /* the feedthrough D of the bare band-pass */
        memcpy(out->Cd, C, sizeof out->Cd);
    }
    return 0;
}

/* the drive list as Python prints it: [True, False] */
static void drive_text(const ModelData *v, char *buf, size_t len)
{
    size_t k = 0;
    k += (size_t)snprintf(buf, len, "[");
    for (int i = 0; i < N_PATCH && k < len; i++)
        k += (size_t)snprintf(buf + k, len - k, "%s%s", i ? ", " : "", v->drive[i] ? "True" : "False");
    if (k < len) snprintf(buf + k, len - k, "]");
}

/* the design model's static gains (static_gains) and first beam mode (first_mode_frequency)
 * from A, C, E (K x K), G = 2 Phi diag(c) (K x n) and J0 */
static int design_figures(ModelInstance *inst, int K, const double *A, const double *C,
                          const double *E, const double *G, double J0)
{
    Derived *d = &inst->d;
    double *twoE = malloc(sizeof(double) * (size_t)K * K * 3 + sizeof(double) * (size_t)K * N_PATCH);
    double *Meff, *LU, *X, lam;
    int r;
    if (twoE == NULL) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed: out of memory");
        return SASA_ERROR;
    }
    Meff = twoE + (size_t)K * K; LU = Meff + (size_t)K * K; X = LU + (size_t)K * K;
    for (int i = 0; i < K * K; i++) { twoE[i] = 2.0 * E[i]; LU[i] = twoE[i]; }
    memcpy(X, G, sizeof(double) * (size_t)K * N_PATCH);
    if (sasa_lu_solve(K, LU, X, N_PATCH)) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed: the design model's stiffness 2E is singular");
        free(twoE);
        return SASA_ERROR;
    }
    for (int i = 0; i < N_PATCH; i++) {         /* g = -(2 C / J0) (2E)^-1 G */
        double s = 0.0;
        for (int j = 0; j < K; j++) s += -(2.0 * C[j] / J0) * X[j * N_PATCH + i];
        d->g[i] = s;
    }
    /* the first mode: the largest lam of Meff u = lam 2E u is 1 / w^2 */
    for (int i = 0; i < K; i++)
        for (int j = 0; j < K; j++)
            Meff[i * K + j] = 2.0 * A[i * K + j] - (2.0 * C[i]) * (2.0 * C[j]) / J0;
    r = sasa_gen_eigen_largest(K, Meff, twoE, 1, &lam, X);
    free(twoE);
    if (r || !(lam > 0)) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed: the design model's first beam mode "
                  "(generalized eigenproblem) %s", r == 1 ? "has a stiffness that is not positive "
                  "definite" : r == 2 ? "did not converge" : r == 3 ? "ran out of memory" :
                  "is not a positive frequency");
        return SASA_ERROR;
    }
    d->first_mode = sqrt(1.0 / lam);
    return SASA_OK;
}

/* the design model: Galerkin (0) or the finite-element clamped modes (1), its figures; the
 * Galerkin slopes (always) */
static int design(ModelInstance *inst, const SasaParams *p)
{
    const ModelData *v = &inst->x.v;
    double A[NF * NF], B[NF * NF], D_f[NF * NF], E[NF * NF], C[NF], Phi[NF * N_PATCH], c[N_PATCH];
    double G[NF * N_PATCH];
    GalerkinModel g;
    Derived *d = &inst->d;
    g.N = NF; g.n_patch = N_PATCH;
    g.A = A; g.B = B; g.D_f = D_f; g.E = E; g.C = C; g.Phi = Phi; g.c = c;
    if (sasa_galerkin(p, &g)) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed: out of memory");
        return SASA_ERROR;
    }
    for (int j = 0; j < NF; j++)                /* the input matrix 2 Phi diag(c) (Eq. 63) */
        for (int i = 0; i < N_PATCH; i++) G[j * N_PATCH + i] = 2.0 * Phi[j * N_PATCH + i] * c[i];
    if (v->design_model == 0) {
        if (design_figures(inst, NF, A, C, E, G, g.J0) != SASA_OK) return SASA_ERROR;
    } else {
        const int K = v->design_modes, ne = v->design_elements;
        SasaFem f;
        double *U, *omega, *work, *Ar, *Er, *Cr, *Gr;
        int r, status = SASA_ERROR;
        if (ne > SASA_FEM_MAX_ELEMENTS) {
            sasa_logf(inst, SASA_ERROR, "invalid parameter design_elements = %d: allowed an integer "
                      "with 2 <= design_elements <= %d in the native SasaRobustController", ne,
                      SASA_FEM_MAX_ELEMENTS);
            return SASA_ERROR;
        }
        if (K > MAX_MODES) {
            sasa_logf(inst, SASA_ERROR, "invalid parameter design_modes = %d: allowed an integer "
                      "with 1 <= design_modes <= %d in the native SasaRobustController", K, MAX_MODES);
            return SASA_ERROR;
        }
        if (sasa_fem_model(p, ne, &f)) {
            sasa_logf(inst, SASA_ERROR, "initialisation failed: out of memory (design_elements = %d)", ne);
            return SASA_ERROR;
        }
        if (K > f.n) {      /* sasa.fem.modal_truncation's count check, named as the reader does */
            sasa_logf(inst, SASA_ERROR, "invalid parameter design_modes = %d: allowed an integer "
                      "with 1 <= K <= %d", K, f.n);
            sasa_fem_free(&f);
            return SASA_ERROR;
        }
        U = malloc(sizeof(double) * ((size_t)f.n * K * 2 + K + 2 * (size_t)K * K + K + (size_t)K * N_PATCH));
        if (U == NULL) {
            sasa_logf(inst, SASA_ERROR, "initialisation failed: out of memory");
            sasa_fem_free(&f);
            return SASA_ERROR;
        }
        work = U + (size_t)f.n * K; omega = work + (size_t)f.n * K; Ar = omega + K;
        Er = Ar + (size_t)K * K; Cr = Er + (size_t)K * K; Gr = Cr + K;
        r = sasa_fem_modes(&f, K, U, omega);
        if (r) {
            sasa_logf(inst, SASA_ERROR, "initialisation failed: %s", r == 1 ? "the finite-element "
                      "stiffness matrix is not positive definite" : r == 2 ? "the eigen-iteration of "
                      "the clamped modes did not converge" : "out of memory");
            goto done;
        }
        /* the modal model (sasa.fem.modal_truncation): U^T A U, U^T E U, U^T C, U^T Phi */
        for (int pass = 0; pass < 2; pass++) {
            const double *M = pass == 0 ? f.A : f.E;
            double *out = pass == 0 ? Ar : Er;
            for (int i = 0; i < f.n; i++)
                for (int q = 0; q < K; q++) {
                    double s = 0.0;
                    for (int k = 0; k < f.n; k++) s += M[(size_t)i * f.n + k] * U[(size_t)k * K + q];
                    work[(size_t)i * K + q] = s;
                }
            for (int a = 0; a < K; a++)
                for (int b = 0; b < K; b++) {
                    double s = 0.0;
                    for (int k = 0; k < f.n; k++) s += U[(size_t)k * K + a] * work[(size_t)k * K + b];
                    out[a * K + b] = s;
                }
        }
        for (int a = 0; a < K; a++) {
            double s = 0.0;
            for (int k = 0; k < f.n; k++) s += U[(size_t)k * K + a] * f.C[k];
            Cr[a] = s;
            for (int i = 0; i < N_PATCH; i++) {
                double t = 0.0;
                for (int k = 0; k < f.n; k++) t += U[(size_t)k * K + a] * f.Phi[(size_t)k * N_PATCH + i];
                Gr[a * N_PATCH + i] = 2.0 * t * f.c[i];
            }
        }
        status = design_figures(inst, K, Ar, Cr, Er, Gr, f.J0);
done:
        free(U);
        sasa_fem_free(&f);
        if (status != SASA_OK) return status;
    }
    /* the driven patches' signs, g_u, k_i, the collocated rate row (RobustLaw.__init__) */
    d->g_u = 0.0;
    for (int i = 0; i < N_PATCH; i++) {
        if (!v->drive[i]) { d->signs[i] = 0.0; continue; }
        if (!(isfinite(d->g[i]) && d->g[i] != 0.0)) {
            sasa_logf(inst, SASA_ERROR, "invalid parameter drive[%d] = True: allowed a patch with a "
                      "non-zero static gain (g = %.17g rad/V: check d31, the patch span and the "
                      "actuator constant)", i + 1, d->g[i]);
            return SASA_ERROR;
        }
        d->signs[i] = d->g[i] > 0 ? 1.0 : -1.0;
        d->g_u += fabs(d->g[i]);
    }
    d->ki = v->bandwidth / d->g_u;
    for (int j = 0; j < NF; j++) {
        double s = 0.0;
        for (int i = 0; i < N_PATCH; i++) s += Phi[j * N_PATCH + i] * d->signs[i];
        d->slope_row[j] = s;
    }
    d->w_b = v->damping_frequency != 0.0 ? v->damping_frequency : d->first_mode;
    return SASA_OK;
}

/* RobustLaw.at_period: discretise at T unless already at T */
static int at_period(ModelInstance *inst, double T)
{
    const ModelData *v = &inst->x.v;
    State *s = &inst->x.s;
    if (s->period != 0.0 && T == s->period) return SASA_OK;
    if (sasa_robust_discretise(v->reference_bandwidth, v->rolloff, v->rolloff_damping,
                               inst->d.w_b, v->damping_width, v->damping_phase,
                               v->damping_rolloff, T, &s->m)) {
        sasa_logf(inst, SASA_ERROR, "discretising the law at the sample period %.17g s failed", T);
        return SASA_ERROR;
    }
    s->period = T;
    return SASA_OK;
}

/* RobustLaw._terms: (u_ff, e_f, u_fb, u_d) at the current states and inputs */
/* the inputs as they are now become the held sample */
static void hold_inputs(ModelInstance *inst)
{
    const ModelData *v = &inst->x.v;
    State *s = &inst->x.s;
    s->held_theta = v->theta;
    memcpy(s->held_eta, v->eta, sizeof s->held_eta);
    s->held_ref[0] = v->theta_d;
    s->held_ref[1] = v->theta_d_dot;
    s->held_ref[2] = v->theta_d_ddot;
    s->held = 1;
}

static void terms(const ModelInstance *inst, double theta, const double *eta, double *u_ff,
                  double *e_f, double *u_fb, double *u_d, double *y_out)
{
    const ModelData *v = &inst->x.v;
    const State *s = &inst->x.s;
    const Derived *d = &inst->d;
    const double T = s->period, r = s->z[0], rd = s->z[1];
    double y = 0.0;
    *u_ff = v->feedforward * (r + v->lead_samples * T * rd) / d->g_u;
    *e_f = (s->m.Cf[0] * s->w[0] + s->m.Cf[1] * s->w[1])
           + s->m.Df * (r - v->feedback_delay * T * rd - theta);
    *u_fb = s->x + d->ki * T * *e_f;
    for (int j = 0; j < NF; j++) y += d->slope_row[j] * eta[j];
    {
        double cd = 0.0;
        for (int k = 0; k < 4; k++) cd += s->m.Cd[k] * s->d[k];
        *u_d = -v->damping_gain * (cd + s->m.Dd * y);
    }
    *y_out = y;
}

void model_refresh(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    const Derived *d = &inst->d;
    double u_ff, e_f, u_fb, u_d, y, u;
    char bad[512];
    size_t k = 0;
    inst->x.dirty = 0;
    if (!inst->x.ready) return;
    bad[0] = '\0';
    for (int vr = 0; vr < N_VARIABLES; vr++)
        if (VARIABLES[vr].causality == 'i' && !sasa_is_finite(*sasa_real(inst, vr)) && k < sizeof bad)
            k += (size_t)snprintf(bad + k, sizeof bad - k, "%s%s", k ? ", " : "", VARIABLES[vr].name);
    if (k) {
        sasa_logf(inst, SASA_ERROR, "non-finite inputs %s: outputs set to NaN", bad);
        for (int i = 0; i < N_PATCH; i++) v->V[i] = NAN;
        v->u = NAN;
        return;
    }
    v->theta_ref = inst->x.s.z[0];
    if (inst->x.s.period == 0.0 && at_period(inst, v->first_period) != SASA_OK) return;
    terms(inst, v->theta, v->eta, &u_ff, &e_f, &u_fb, &u_d, &y);
    u = u_ff + u_fb + u_d;
    for (int i = 0; i < N_PATCH; i++) {         /* np.clip(signs u, -V_max, V_max) */
        const double Vls = d->signs[i] * u;
        v->V[i] = Vls < -v->V_max ? -v->V_max : Vls > v->V_max ? v->V_max : Vls;
    }
    v->u = u;
    v->saturated = fabs(u) > v->V_max;
}

int model_build(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    SasaParams p;
    char msg[512];
    int any = 0;
    SASA_PARAMS_FROM(p, *v);
    if (sasa_params_check(&p, v->marker_position, N_MARK, msg, sizeof msg)) {
        sasa_logf(inst, SASA_ERROR, "%s", msg);
        return SASA_ERROR;
    }
    for (int i = 0; i < N_PATCH; i++) any |= v->drive[i] != 0;
    if (!any) {
        drive_text(v, msg, sizeof msg);
        sasa_logf(inst, SASA_ERROR, "invalid parameter drive = %s: allowed at least one driven patch", msg);
        return SASA_ERROR;
    }
    if (design(inst, &p) != SASA_OK) return SASA_ERROR;
    memset(&inst->x.s, 0, sizeof inst->x.s);
    inst->x.ready = 1;      /* model_refresh needs it; exitInitializationMode sets it anyway */
    model_refresh(inst);
    return SASA_OK;
}

/* RobustLaw.advance over one period h with the held sample, then hold the inputs as they are */
int model_step(ModelInstance *inst, double t, double h)
{
    const ModelData *v = &inst->x.v;
    State *s = &inst->x.s;
    const double wr = v->reference_bandwidth, Vmax = v->V_max;
    double theta, eta[NF], theta_d, theta_d_dot, theta_d_ddot;
    double u_ff, e_f, u_fb, u_d, y, u, dx, q0, q1, q2, w[2], dd[4], z[2];
    State saved = *s;
    (void)t;
    if (!s->held) hold_inputs(inst);             /* the first doStep: the inputs as they are */
    theta = s->held_theta;
    memcpy(eta, s->held_eta, sizeof eta);
    theta_d = s->held_ref[0];
    theta_d_dot = s->held_ref[1];
    theta_d_ddot = s->held_ref[2];
    if (at_period(inst, h) != SASA_OK) {
        *s = saved;
        return SASA_ERROR;
    }
    terms(inst, theta, eta, &u_ff, &e_f, &u_fb, &u_d, &y);
    u = u_ff + u_fb + u_d;
    dx = inst->d.ki * s->period * e_f;
    if (!(fabs(u) > Vmax && dx * u > 0)) {      /* conditional integration */
        const double xn = s->x + dx;
        const double a = -Vmax > xn ? -Vmax : xn;
        s->x = Vmax < a ? Vmax : a;
    }
    q0 = theta_d_ddot + 2.0 * wr * theta_d_dot + wr * wr * theta_d;
    q1 = 2.0 * wr * theta_d_ddot + wr * wr * theta_d_dot;
    q2 = wr * wr * theta_d_ddot;
    for (int i = 0; i < 2; i++)
        w[i] = (s->m.Af[i * 2] * s->w[0] + s->m.Af[i * 2 + 1] * s->w[1])
               + s->m.Bf[i] * (s->z[0] - v->feedback_delay * s->period * s->z[1] - theta);
    for (int i = 0; i < 4; i++) {
        double a = 0.0;
        for (int k = 0; k < 4; k++) a += s->m.Ad[i * 4 + k] * s->d[k];
        dd[i] = a + s->m.Bd[i] * y;
    }
    for (int i = 0; i < 2; i++)
        z[i] = (s->m.Ar[i * 2] * s->z[0] + s->m.Ar[i * 2 + 1] * s->z[1])
               + (s->m.Gr[i * 3] * q0 + s->m.Gr[i * 3 + 1] * q1 + s->m.Gr[i * 3 + 2] * q2);
    memcpy(s->w, w, sizeof w);
    memcpy(s->d, dd, sizeof dd);
    memcpy(s->z, z, sizeof z);
    hold_inputs(inst);
    inst->x.dirty = 1;
    return SASA_OK;
}
