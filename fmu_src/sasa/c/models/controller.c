/* SasaController: sasa.control.SasaController behind the shell logic of
 * sasa.fmi.controller_shell.ControllerLogic: direct feedthrough, evaluated lazily at the current
 * inputs and states; doStep advances (eta_r, eta_r_dot) exactly with the inputs held. With
 * sample_period > 0, the sampled-data realisation of sasa.sampled.SampledController instead:
 * doStep takes the sample of the period, an output read returns it (section below); with
 * sample_period < 0 (the default) the same at each doStep's step, its matrices computed at the
 * first doStep (and again when the step changes), the law's output before it. sample_delay = 2
 * (the default) reads the delay from the V_applied echo (ControllerLogic's docstring). The
 * operations follow control.py, sampled.py and controller_shell.py in order. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "galerkin.h"
#include "linalg.h"
#include "sasa_model.h"

#define NF N_FUN

/* sample_period, sample_delay, sample_hold select the realisation at initialisation. Fixed at
 * build: design_model = 0 (design_model = 1, fem, needs the finite-element model and
 * its eigen-analysis, sasa.fem) and metric 0 or 1 (the pullback metric of sasa.control is not
 * implemented here) */
int model_fixed_at_build(ModelInstance *inst, int vr, double value)
{
    if (vr == vr_design_model && value == 1)
        return sasa_fixed_at_build(inst, "design_model = %g (fem): fixed at build in the native "
                                   "SasaController (Galerkin, N = %d); the finite-element design "
                                   "model needs its eigen-analysis at initialisation", value, NF);
    if (vr == vr_metric && value == 2)
        return sasa_fixed_at_build(inst, "metric = %g (pullback): fixed at build to 0 (euclidean) "
                                   "or 1 (mass) in the native SasaController; the pullback metric "
                                   "needs sasa.control's basis change", value);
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

/* The law's outputs (sasa.control.ControlOutput, the part the FMU uses) */
typedef struct {
    double V[N_PATCH], V_ls[N_PATCH], tau[N_FUN], eta_r_ddot[N_FUN];
    double theta_r_dot, s_theta, lyapunov;
    int saturated;
} LawOutput;

/* the law at inputs u (order of State.last) and controller state eta_r_dot (SasaController.law) */
static void evaluate_law(const ModelData *v, const Derived *d, const double *u, const double *err,
                         LawOutput *o)
{
    const double *eta = u + 2, *etad = u + 2 + NF;
    const double thd = u[1];
    double thr_d, thr_dd, Se[NF], s_eta[NF], c12[NF], x[NF], Ex[NF], Ks[NF], As[NF];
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
    for (int j = 0; j < NF; j++) o->eta_r_ddot[j] = d->C_pinv[j] * a_r;
    for (int j = 0; j < NF; j++) x[j] = eta[j] + d->mu * etad[j];
    matvec(d->twoE, x, Ex);
    matvec(d->KxiDf, s_eta, Ks);
    for (int j = 0; j < NF; j++)                            /* Eq. 67 */
        o->tau[j] = d->twoC[j] * thr_dd + d->twoA_Cpinv[j] * a_r - 2.0 * Se[j] * (thd * thr_d)
                    + v->delta * Ex[j] - Ks[j];
    for (int i = 0; i < N_PATCH; i++) {                     /* Eqs. 63-65, clipped to +-V_max */
        const double Vls = dot(d->allocation + i * NF, o->tau);
        if (fabs(Vls) > worst) worst = fabs(Vls);
        o->V_ls[i] = Vls;
        o->V[i] = fmin(fmax(Vls, -Vmax), Vmax);
    }
    o->theta_r_dot = thr_d;
    o->s_theta = s_theta;
    o->saturated = worst > Vmax;
    matvec(d->twoA, s_eta, As);                             /* V_L = 1/2 q_s^T M q_s */
    o->lyapunov = 0.5 * (m11 * s_theta * s_theta + 2.0 * s_theta * dot(d->twoC, s_eta) + dot(s_eta, As));
}

static void publish(ModelData *v, const double *V, const double *tau, double theta_r_dot,
                    double s_theta, double lyapunov, int saturated)
{
    for (int i = 0; i < N_PATCH; i++) v->V[i] = V[i];
    for (int j = 0; j < NF; j++) v->tau[j] = tau[j];
    v->theta_r_dot = theta_r_dot;
    v->s_theta = s_theta;
    v->lyapunov = lyapunov;
    v->saturated = saturated;
}

/* the continuous law at the held inputs and the state eta_r_dot */
static void law(ModelInstance *inst)
{
    LawOutput o;
    evaluate_law(&inst->x.v, &inst->d, inst->x.s.last, inst->x.s.eta_r_dot, &o);
    publish(&inst->x.v, o.V, o.tau, o.theta_r_dot, o.s_theta, o.lyapunov, o.saturated);
}

/* ---- the sampled-data realisation (sample_period > 0): sasa.sampled.SampledController ----
 * At each doStep the measured state (sample_hold = 0, hold = "theta" of sampled.py) or the
 * internal model's state (sample_hold = 1, hold = "model"; the measured state at the first
 * sample) starts a prediction over one period T: the controller's own
 * model driven by the unclipped law (the closed loop of Eqs. 56-58 with 34-35, 66-67, 63-65),
 * integrated by exponential Euler, x <- e^{Mh} x + h phi1(Mh) (f(x) - M x), M the closed loop's
 * Jacobian at rest; the output is the prediction's mean voltage, corrected so that the model
 * under that held voltage, from the measured state, ends the period at the predicted theta,
 * clipped to +-V_max; the internal model moves to the prediction's end. sample_delay = 1 first
 * propagates the measured state over one period under the voltage held meanwhile. The operations
 * follow sampled.py in order; one substep per period (the FMU's SampledController has
 * substeps = 1). */
#define NY CTRL_NY
#define NX SAMPLED_NX
#define NZ SAMPLED_NZ
#define N1 (N_FUN + 1)
#define SUBSTEPS 1
/* offsets in the prediction's state x: y, eta_r_dot, eta_r, d, int V, int tau */
#define XE NY
#define XR (NY + NF)
#define XD (NY + 2 * NF)
#define XV (NY + 2 * NF + 3)
#define XT (NY + 2 * NF + 3 + N_PATCH)

static void matvec_n(int n, const double *A, const double *x, double *out)
{
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        for (int j = 0; j < n; j++) s += A[i * n + j] * x[j];
        out[i] = s;
    }
}

/* dy/dt of the controller's model under voltages V (EquationsOfMotion.rhs, Eqs. 56-58):
 * f = -C_g q_dot - [b theta_dot; 2E (eta + mu eta_dot)] + [0; G V], q_ddot = M(eta)^-1 f with
 * M(eta)^-1 from M(0)^-1 by Sherman-Morrison */
static void model_rate(const Derived *d, const double *y, const double *V, double *dy)
{
    const double *eta = y + 1, *etad = y + NF + 2, thd = y[NF + 1];
    double Se[NF], x[NF], Ex[NF], f[N1], a[N1], eS[NF], delta = 0.0, k;
    matvec(d->S, eta, Se);
    f[0] = -4.0 * thd * dot(etad, Se) - d->b * thd;
    for (int j = 0; j < NF; j++) x[j] = eta[j] + d->mu * etad[j];
    matvec(d->twoE, x, Ex);
    for (int j = 0; j < NF; j++) {
        double GV = 0.0;
        for (int i = 0; i < N_PATCH; i++) GV += d->G[j * N_PATCH + i] * V[i];
        f[j + 1] = 2.0 * Se[j] * thd * thd - Ex[j] + GV;
    }
    matvec_n(N1, d->M0inv, f, a);
    for (int i = 0; i < NF; i++) {          /* delta = (2 eta)^T S eta, the change of m11 */
        double s = 0.0;
        for (int j = 0; j < NF; j++) s += 2.0 * eta[j] * d->S[j * NF + i];
        eS[i] = s;
    }
    for (int i = 0; i < NF; i++) delta += eS[i] * eta[i];
    k = delta * a[0] / (1.0 + delta * d->w[0]);
    for (int i = 0; i < N1; i++) dy[i] = y[N1 + i];
    for (int i = 0; i < N1; i++) dy[N1 + i] = a[i] - d->w[i] * k;
}

/* x' of the prediction (SampledController._f): the model under the unclipped law, eta_r' =
 * eta_r_dot, the desired attitude with held acceleration, the integrals of V and tau */
static void prediction_rate(const ModelData *v, const Derived *d, const double *x, double *dx,
                            LawOutput *o)
{
    double u[CTRL_NIN];
    u[0] = x[0];
    u[1] = x[NF + 1];
    for (int j = 0; j < NF; j++) { u[2 + j] = x[1 + j]; u[2 + NF + j] = x[NF + 2 + j]; }
    for (int k = 0; k < 3; k++) u[2 + 2 * NF + k] = x[XD + k];
    evaluate_law(v, d, u, x + XE, o);
    model_rate(d, x, o->V_ls, dx);
    for (int j = 0; j < NF; j++) {
        dx[XE + j] = o->eta_r_ddot[j];
        dx[XR + j] = x[XE + j];
        dx[XT + j] = o->tau[j];
    }
    dx[XD] = x[XD + 1];
    dx[XD + 1] = x[XD + 2];
    dx[XD + 2] = 0.0;
    for (int i = 0; i < N_PATCH; i++) dx[XV + i] = o->V_ls[i];
}

/* z' of the open-loop propagation (SampledController._f_open): the model under the held V */
static void propagation_rate(const Derived *d, const double *z, double *dz)
{
    memset(dz, 0, sizeof(double) * NZ);
    model_rate(d, z, z + NY + 3, dz);
    dz[NY] = z[NY + 1];
    dz[NY + 1] = z[NY + 2];
    dz[NY + 2] = 0.0;
}

static void prediction_rate_only(const ModelData *v, const Derived *d, const double *x, double *dx)
{
    LawOutput o;
    prediction_rate(v, d, x, dx, &o);
}

/* one exponential-Euler step x <- E x + P (f - M x) */
static void exponential_euler(int n, const double *E, const double *P, const double *M,
                              const double *f, double *x)
{
    double Mx[NX], r[NX], Ex[NX], Pr[NX];
    matvec_n(n, M, x, Mx);
    for (int i = 0; i < n; i++) r[i] = f[i] - Mx[i];
    matvec_n(n, E, x, Ex);
    matvec_n(n, P, r, Pr);
    for (int i = 0; i < n; i++) x[i] = Ex[i] + Pr[i];
}

/* z over one period under the held voltage, z = [y, d, V] */
static void propagate_held(const Derived *d, double *z)
{
    double dz[NZ];
    for (int k = 0; k < SUBSTEPS; k++) {
        propagation_rate(d, z, dz);
        exponential_euler(NZ, d->Eol, d->Pol, d->Mol, dz, z);
    }
}

/* the sample from inputs u and states (eta_r_dot, eta_r) (SampledController.predict): the
 * period's end states in eta_r_end, eta_r_dot_end, y_model_end. V_held: the voltage the plant
 * holds over the coming period (sample_delay = 1; NULL at the first sample). y_model: the
 * internal model's state at the period's start (NULL at the first sample: the measured one) */
static void predict(const ModelData *v, const Derived *d, double T, int delay, const double *u,
                    const double *eta_r_dot, const double *eta_r, const double *V_held,
                    const double *y_model, Sample *o, double *eta_r_end, double *eta_r_dot_end,
                    double *y_model_end)
{
    const double Vmax = v->V_max;
    double y[NY], dd[3], x[NX], fx[NX], z[NZ], miss, worst = 0.0;
    LawOutput out, first;
    y[0] = u[0];
    y[NF + 1] = u[1];
    for (int j = 0; j < NF; j++) { y[1 + j] = u[2 + j]; y[NF + 2 + j] = u[2 + NF + j]; }
    for (int k = 0; k < 3; k++) dd[k] = u[2 + 2 * NF + k];
    if (delay && V_held != NULL) {                /* delay compensation: y, d one period on */
        memcpy(z, y, sizeof y);
        memcpy(z + NY, dd, sizeof dd);
        memcpy(z + NY + 3, V_held, sizeof(double) * N_PATCH);
        propagate_held(d, z);
        memcpy(y, z, sizeof y);
        memcpy(dd, z + NY, sizeof dd);
    }
    memset(x, 0, sizeof x);
    memcpy(x, y_model != NULL ? y_model : y, sizeof y);
    memcpy(x + XE, eta_r_dot, sizeof(double) * NF);
    memcpy(x + XR, eta_r, sizeof(double) * NF);
    memcpy(x + XD, dd, sizeof dd);
    for (int k = 0; k < SUBSTEPS; k++) {          /* the closed-loop prediction over T */
        prediction_rate(v, d, x, fx, &out);
        if (k == 0) first = out;
        exponential_euler(NX, d->Ecl, d->Pcl, d->Mcl, fx, x);
    }
    for (int i = 0; i < N_PATCH; i++) o->V_ls[i] = x[XV + i] / T;   /* the mean voltage */
    /* land theta of the held-voltage run from the measured state where the prediction puts it */
    memcpy(z, y, sizeof y);
    memcpy(z + NY, dd, sizeof dd);
    memcpy(z + NY + 3, o->V_ls, sizeof(double) * N_PATCH);
    propagate_held(d, z);
    miss = x[0] - z[0];
    for (int i = 0; i < N_PATCH; i++) o->V_ls[i] = o->V_ls[i] + d->cB_pinv[i] * miss;
    for (int i = 0; i < N_PATCH; i++) {
        o->V[i] = fmin(fmax(o->V_ls[i], -Vmax), Vmax);
        if (fabs(o->V_ls[i]) > worst) worst = fabs(o->V_ls[i]);
    }
    for (int j = 0; j < NF; j++) o->tau[j] = x[XT + j] / T;          /* mean tau (Eq. 67) */
    o->saturated = worst > Vmax;
    o->theta_r_dot = first.theta_r_dot;
    o->s_theta = first.s_theta;
    o->lyapunov = first.lyapunov;
    memcpy(eta_r_end, x + XR, sizeof(double) * NF);
    memcpy(eta_r_dot_end, x + XE, sizeof(double) * NF);
    memcpy(y_model_end, x, sizeof(double) * NY);
}

/* doStep: the sample of the period from the held inputs; the states move to its end and its
 * voltage becomes the held one (SampledController.sample) */
static void take_sample(ModelInstance *inst)
{
    const ModelData *v = &inst->x.v;
    State *s = &inst->x.s;
    double r[NF], e[NF], V0[N_PATCH], ym[NY];
    const double *Vh = s->has_V_held ? s->V_held : NULL;
    const double *Ym = v->sample_hold == 1 && s->has_y_model ? s->y_model : NULL;
    Sample first;
    if (s->delay && Vh == NULL) {                 /* the plant holds the uncompensated sample */
        predict(v, &inst->d, s->period, 0, s->last, s->eta_r_dot, s->eta_r, NULL, Ym, &first, r,
                e, ym);
        memcpy(V0, first.V, sizeof V0);
        Vh = V0;
    }
    predict(v, &inst->d, s->period, s->delay, s->last, s->eta_r_dot, s->eta_r, Vh, Ym, &s->sample,
            r, e, ym);
    memcpy(s->y_model, ym, sizeof ym);
    s->has_y_model = 1;
    memcpy(s->eta_r, r, sizeof r);
    memcpy(s->eta_r_dot, e, sizeof e);
    memcpy(s->V_held, s->sample.V, sizeof s->V_held);
    s->has_V_held = 1;
    memcpy(s->sample_inputs, s->last, sizeof s->sample_inputs);
    s->has_sample = 1;
}

/* an output read: the last sample if the held inputs are its inputs, else a fresh prediction
 * (SampledController.output); no state changes */
static void sampled_outputs(ModelInstance *inst)
{
    const State *s = &inst->x.s;
    Sample o;
    double r[NF], e[NF], ym[NY];
    int same = s->has_sample;
    for (int k = 0; same && k < CTRL_NIN; k++) same = s->last[k] == s->sample_inputs[k];
    if (same) o = s->sample;
    else predict(&inst->x.v, &inst->d, s->period, s->delay, s->last, s->eta_r_dot, s->eta_r,
                 s->has_V_held ? s->V_held : NULL,
                 inst->x.v.sample_hold == 1 && s->has_y_model ? s->y_model : NULL, &o, r, e, ym);
    publish(&inst->x.v, o.V, o.tau, o.theta_r_dot, o.s_theta, o.lyapunov, o.saturated);
}

/* the Jacobian at 0 by central differences, column j with step steps[j] (sampled._fd_jacobian) */
static void jacobian_at_rest(int n, const double *steps, const ModelData *v, const Derived *d,
                             int closed_loop, double *J)
{
    double ep[NX], em[NX], fp[NX], fm[NX];
    for (int j = 0; j < n; j++) {
        memset(ep, 0, sizeof ep);
        ep[j] = steps[j];
        for (int i = 0; i < n; i++) em[i] = -ep[i];
        if (closed_loop) {
            prediction_rate_only(v, d, ep, fp);
            prediction_rate_only(v, d, em, fm);
        } else {
            propagation_rate(d, ep, fp);
            propagation_rate(d, em, fm);
        }
        for (int i = 0; i < n; i++) J[i * n + j] = (fp[i] - fm[i]) / (2 * steps[j]);
    }
}

/* (e^{Mh}, h phi1(Mh)) from one matrix exponential of [[M h, I h], [0, 0]] (sampled._etd_matrices) */
static int exponential_euler_matrices(int n, const double *M, double h, double *E, double *P)
{
    const int m = 2 * n;
    double *big = calloc((size_t)m * m * 2, sizeof(double)), *ex;
    int r;
    if (big == NULL) return 2;
    ex = big + (size_t)m * m;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) big[i * m + j] = M[i * n + j] * h;
        big[i * m + n + i] = h;          /* np.eye(n) * h */
    }
    r = sasa_expm_ah2009(m, big, ex);
    if (r == 0)
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) {
                E[i * n + j] = ex[i * m + j];
                P[i * n + j] = ex[i * m + n + j];
            }
    free(big);
    return r;
}

/* the equations of motion of the controller's model and the Jacobians at rest of the prediction
 * and the propagation (SampledController.__init__, before its matrix exponentials); the law's
 * terms in d must be built */
static int build_sampled(ModelInstance *inst, const double *A, const double *Phi, const double *c)
{
    const ModelData *v = &inst->x.v;
    Derived *d = &inst->d;
    double M0[N1 * N1], scale[NX], zscale[NZ];
    int k = 0;
    M0[0] = d->J0;                                 /* M(0) = [[J0, 2C], [2C^T, 2A]] (Eq. 56) */
    for (int j = 0; j < NF; j++) {
        M0[j + 1] = M0[(j + 1) * N1] = d->twoC[j];
        for (int q = 0; q < NF; q++) M0[(j + 1) * N1 + q + 1] = 2.0 * A[j * NF + q];
    }
    if (sasa_inverse(N1, M0, d->M0inv)) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed: the mass matrix M(0) is singular");
        return SASA_ERROR;
    }
    for (int i = 0; i < N1; i++) d->w[i] = d->M0inv[i * N1];
    for (int j = 0; j < NF; j++)
        for (int i = 0; i < N_PATCH; i++) d->G[j * N_PATCH + i] = 2.0 * Phi[j * N_PATCH + i] * c[i];
    d->b = v->bearing_friction;
    /* difference steps: typical sizes of the state's components times 1e-6 */
    scale[k++] = 1e-3;
    for (int j = 0; j < NF; j++) scale[k++] = 1e-5;
    scale[k++] = 1e-1;
    for (int j = 0; j < NF; j++) scale[k++] = 1e-3;
    for (int j = 0; j < NF; j++) scale[k++] = 1e-3;     /* eta_r_dot */
    for (int j = 0; j < NF; j++) scale[k++] = 1e-5;     /* eta_r */
    scale[k++] = 1e-3; scale[k++] = 1e-2; scale[k++] = 1e-1;
    for (int i = 0; i < N_PATCH; i++) scale[k++] = 1.0;
    for (int j = 0; j < NF; j++) scale[k++] = 1.0;
    for (int i = 0; i < NX; i++) scale[i] *= 1e-6;
    for (int i = 0; i < NY; i++) zscale[i] = scale[i];
    for (int q = 0; q < 3; q++) zscale[NY + q] = scale[XD + q];
    for (int i = 0; i < N_PATCH; i++) zscale[NY + 3 + i] = 1e-6;
    jacobian_at_rest(NX, scale, v, d, 1, d->Mcl);
    jacobian_at_rest(NZ, zscale, v, d, 0, d->Mol);
    d->matrices_period = 0.0;
    return SASA_OK;
}

/* the exponential-Euler matrices of period T and the theta landing's (c Bd)^+
 * (SampledController.__init__) */
static int sampled_matrices(ModelInstance *inst, double T)
{
    const ModelData *v = &inst->x.v;
    Derived *d = &inst->d;
    const double h = T / SUBSTEPS;
    double cB[N_PATCH], cc = 0.0;
    if (exponential_euler_matrices(NX, d->Mcl, h, d->Ecl, d->Pcl) ||
        exponential_euler_matrices(NZ, d->Mol, h, d->Eol, d->Pol)) {
        sasa_logf(inst, SASA_ERROR, "the matrix exponential of the sampled prediction (period "
                  "%.17g s) is not finite", T);
        d->matrices_period = 0.0;
        return SASA_ERROR;
    }
    /* theta landing: c y = theta; Bd = dy(T)/dV held, the model's zero-order hold (with one
     * substep, the rows of e^{M_ol T} above), cB = c Bd, (c Bd)^+ on the driven patches */
    memset(d->cB_pinv, 0, sizeof d->cB_pinv);
    for (int i = 0; i < N_PATCH; i++) {
        cB[i] = d->Eol[0 * NZ + NY + 3 + i];
        if (v->drive[i]) cc += cB[i] * cB[i];
    }
    for (int i = 0; i < N_PATCH; i++)
        if (v->drive[i]) d->cB_pinv[i] = cB[i] / cc;
    d->matrices_period = T;
    return SASA_OK;
}

/* the matrices of the state's period (a restored FMU state may hold another one) */
static int ensure_matrices(ModelInstance *inst)
{
    const double T = inst->x.s.period;
    if (T > 0 && inst->d.matrices_period != T) return sampled_matrices(inst, T);
    return SASA_OK;
}

/* sample_delay = 2: the delay of this sample from the V_applied echo (ControllerLogic._read_delay):
 * none while the echo equals the last output, one period while it equals the one before; the last
 * reading while it equals both or neither; none while it is not finite (unconnected) */
static void read_delay(ModelInstance *inst)
{
    const ModelData *v = &inst->x.v;
    State *s = &inst->x.s;
    int finite = 1, at_once = 1, late = 1;
    for (int i = 0; i < N_PATCH; i++) finite &= isfinite(v->V_applied[i]) != 0;
    if (!finite) {
        s->delay = 0;
        return;
    }
    if (!s->has_V_held || !s->has_V_before) return;
    for (int i = 0; i < N_PATCH; i++) {
        at_once &= v->V_applied[i] == s->V_held[i];
        late &= v->V_applied[i] == s->V_before[i];
    }
    if (at_once != late) s->delay = at_once ? 0 : 1;
}

static int is_echo_input(int vr) { return vr >= vr_V_applied && vr < vr_V_applied + N_PATCH; }

void model_refresh(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    inst->x.dirty = 0;
    if (!inst->x.ready) return;
    if (!inst->x.s.held_current) {
        int bad = 0;
        for (int vr = 0; vr < N_VARIABLES; vr++)
            if (VARIABLES[vr].causality == 'i' && !is_echo_input(vr)
                && !sasa_is_finite(*sasa_real(inst, vr))) {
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
    if (inst->x.s.period > 0 && ensure_matrices(inst) == SASA_OK)
        sampled_outputs(inst);                   /* the last sample, or a fresh one */
    else law(inst);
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

    if ((v->design_model == 1 && model_fixed_at_build(inst, vr_design_model, v->design_model)) ||
        (v->metric == 2 && model_fixed_at_build(inst, vr_metric, v->metric)))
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
    if (v->metric == 1) {       /* mass metric W = A: W^-1 2C^T / (2C W^-1 2C^T) (metric_matrix) */
        double LU[NF * NF], WiC[NF];
        memcpy(LU, A, sizeof LU);
        memcpy(WiC, d->twoC, sizeof WiC);
        if (sasa_lu_solve(NF, LU, WiC, 1)) {
            sasa_logf(inst, SASA_ERROR, "initialisation failed: the mass matrix A is singular");
            return SASA_ERROR;
        }
        cc = dot(d->twoC, WiC);
        for (int j = 0; j < NF; j++) d->C_pinv[j] = WiC[j] / cc;
    } else {
        cc = dot(d->twoC, d->twoC);
        for (int j = 0; j < NF; j++) d->C_pinv[j] = d->twoC[j] / cc;   /* (2C)^+ of the row 2C */
    }
    matvec(d->twoA, d->C_pinv, d->twoA_Cpinv);
    /* allocation: pinv(2 Phi_a diag(c_a)) over the driven patches a, zero rows elsewhere
     * (full column rank: (G_a^T G_a)^-1 G_a^T) */
    memset(d->allocation, 0, sizeof d->allocation);
    for (int i = 0; i < N_PATCH; i++)
        if (v->drive[i]) driven[a++] = i;
    if (a > 0) {
        double WiG[NF * N_PATCH];      /* W^-1 G_a (W = I: G_a) */
        for (int j = 0; j < NF; j++)
            for (int q = 0; q < a; q++) Ga[j * a + q] = 2.0 * Phi[j * N_PATCH + driven[q]] * c[driven[q]];
        memcpy(WiG, Ga, sizeof(double) * NF * a);
        if (v->metric == 1) {   /* (G_a^T A^-1 G_a)^-1 G_a^T A^-1 (allocation_matrix with W = A) */
            double LU[NF * NF];
            memcpy(LU, A, sizeof LU);
            if (sasa_lu_solve(NF, LU, WiG, a)) {
                sasa_logf(inst, SASA_ERROR, "initialisation failed: the mass matrix A is singular");
                return SASA_ERROR;
            }
        }
        for (int q = 0; q < a; q++)
            for (int r = 0; r < a; r++) {
                double s = 0.0;
                for (int j = 0; j < NF; j++) s += Ga[j * a + q] * WiG[j * a + r];
                GtG[q * a + r] = s;
            }
        for (int q = 0; q < a; q++)
            for (int j = 0; j < NF; j++) X[q * NF + j] = WiG[j * a + q];
        if (sasa_lu_solve(a, GtG, X, NF)) {
            sasa_logf(inst, SASA_ERROR, "initialisation failed: the driven patches' input matrix "
                      "has no full column rank");
            return SASA_ERROR;
        }
        for (int q = 0; q < a; q++)
            for (int j = 0; j < NF; j++) d->allocation[driven[q] * NF + j] = X[q * NF + j];
    }
    if (v->sample_period != 0 && build_sampled(inst, A, Phi, c) != SASA_OK) return SASA_ERROR;
    if (v->sample_period > 0 && sampled_matrices(inst, v->sample_period) != SASA_OK) {
        sasa_logf(inst, SASA_ERROR, "initialisation failed (sample_period = %.17g s)",
                  v->sample_period);
        return SASA_ERROR;
    }
    memset(&inst->x.s, 0, sizeof inst->x.s);
    inst->x.s.period = v->sample_period > 0 ? v->sample_period : 0.0;
    inst->x.s.delay = v->sample_delay == 2 ? 0 : v->sample_delay;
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
    if (v->sample_period < 0 && (s->period == 0 || fabs(h - s->period) > 1e-9 * s->period)) {
        /* the period follows the step: from the first doStep, or a new step */
        if (!s->held_current) hold_current_inputs(inst);
        if (s->period == 0) {            /* the plant holds the law's output meanwhile */
            law(inst);
            memcpy(s->V_held, v->V, sizeof s->V_held);
            s->has_V_held = 1;
        }
        if (sampled_matrices(inst, h) != SASA_OK) return SASA_ERROR;
        s->period = h;
        s->has_sample = 0;
    }
    if (s->period > 0) {
        const double T = s->period;
        if (ensure_matrices(inst) != SASA_OK) return SASA_ERROR;
        if (fabs(h - T) > 1e-9 * T) {
            sasa_logf(inst, SASA_ERROR, "communication step %.17g s differs from sample_period = "
                      "%.17g s (the sampled-data realisation predicts over exactly one period); "
                      "step rejected, state unchanged", h, T);
            return SASA_ERROR;
        }
        if (!s->held_current) hold_current_inputs(inst);
        if (v->sample_delay == 2) {
            if (!s->has_V_held) {        /* the first sample: the output the host read */
                sampled_outputs(inst);
                memcpy(s->V_before, v->V, sizeof s->V_before);
            } else {
                read_delay(inst);
                memcpy(s->V_before, s->V_held, sizeof s->V_before);
            }
            s->has_V_before = 1;
        }
        take_sample(inst);          /* from the inputs as they are now (sasa.sampled: timing) */
        inst->x.dirty = 1;
        return SASA_OK;
    }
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
