/* Compiled inner loop of sasa.stepper.PlantStepper.step: the same ETDRK4 / ETD2RK substeps of the
 * plant's equations of motion (paper Eqs. 56-58), line for line, without Python's per-operation
 * cost. The numpy code in stepper.py is the reference and the fallback; tests/test_stepper_kernel.py
 * checks that both agree to round-off.
 *
 * State y = [theta, eta (n), theta_dot, eta_dot (n)], m = 2n + 2. All matrices are row-major.
 * Only the lower half of g (the accelerations) is non-zero, so only the last n + 1 columns of the
 * step matrices are used.
 */
#include <math.h>
#include <string.h>

#include "stepper_kernel.h"   /* sasa_plant_terms, sasa_step_matrices, the entry point */

/* The sizes n and p are t->n and t->p; a file that includes this one may fix them at compile time
 * (SASA_KERNEL_N, SASA_KERNEL_P: plant_kernel.c, for the native plant, whose sizes are fixed at
 * build), so that the loops have constant trip counts. Only the sizes change, not the operations
 * or their order. */
#ifdef SASA_KERNEL_N
#define KERNEL_N(t) SASA_KERNEL_N
#else
#define KERNEL_N(t) ((t)->n)
#endif
#ifdef SASA_KERNEL_P
#define KERNEL_P(t) SASA_KERNEL_P
#else
#define KERNEL_P(t) ((t)->p)
#endif

/* acc = the lower half of g(y, V) (stepper.PlantStepper._nonlinear); the arrays do not overlap */
static void nonlinear(const sasa_plant_terms *t, const double *restrict y,
                      const double *restrict GVacc, double wGV, double *restrict acc,
                      double *restrict Se, double *restrict dfe)
{
    const int n = KERNEL_N(t), n1 = n + 1;
    const double *eta = y + 1, *etad = y + n + 2;
    const double thd = y[n + 1];
    double etadSe = 0.0, d = 0.0;
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        const double *row = t->S + (size_t)i * n;
        for (int j = 0; j < n; j++) s += row[j] * eta[j];
        Se[i] = s;
    }
    for (int i = 0; i < n; i++) etadSe += etad[i] * Se[i];
    const double df0 = -4.0 * thd * etadSe;
    const double c2 = 2.0 * thd * thd;
    for (int i = 0; i < n; i++) dfe[i] = c2 * Se[i];
    for (int i = 0; i < n1; i++) {
        double s = 0.0;
        const double *row = t->Minv_e + (size_t)i * n;
        for (int j = 0; j < n; j++) s += row[j] * dfe[j];
        acc[i] = GVacc[i] + t->Minv_t[i] * df0 + s;
    }
    if (!t->clamped) {
        const int m = 2 * n + 2;
        const double *w = t->w;
        double a0 = wGV + w[0] * df0;
        for (int i = 0; i < n; i++) d += eta[i] * Se[i];
        d *= 2.0;
        for (int i = 0; i < m; i++) a0 += t->lin_row[i] * y[i];
        for (int i = 0; i < n; i++) a0 += w[i + 1] * dfe[i];
        const double f = d * a0 / (1.0 + d * w[0]);
        for (int i = 0; i < n1; i++) acc[i] -= w[i] * f;
    } else {
        acc[0] = 0.0;
    }
}

/* I(y) = m11(eta) theta_dot + 2 C . eta_dot + b theta, m11 = J0 + 2 eta^T S eta: the total angular
 * momentum (Eq. 30) plus the bearing friction's angular impulse. The patches exert internal moments
 * only, so dI/dt = 0 along every solution, whatever the voltages. Returns I, sets *m11. */
static double invariant(const sasa_plant_terms *t, const double *y, double *m11)
{
    const int n = KERNEL_N(t);
    const double *eta = y + 1, *etad = y + n + 2;
    double q = 0.0, c = 0.0;
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        const double *row = t->S + (size_t)i * n;
        for (int j = 0; j < n; j++) s += row[j] * eta[j];
        q += eta[i] * s;
    }
    for (int i = 0; i < n; i++) c += t->twoC[i] * etad[i];
    *m11 = t->J0 + 2.0 * q;
    return *m11 * y[n + 1] + c + t->b * y[0];
}

/* Project y back onto I = I0 along theta_dot (a free bus: not clamped). The substeps conserve I
 * only approximately (biased round-off; the nonlinear remainder's truncation at large rates):
 * without this projection the bus drifts at (I - I0) / J, which no internal control can correct
 * (docs/model.md section 4). */
static void conserve_momentum(const sasa_plant_terms *t, double I0, double *y)
{
    double m11;
    const double I = invariant(t, y, &m11);
    y[KERNEL_N(t) + 1] += (I0 - I) / m11;
}

/* out = A x (m x m), out may not alias x */
static void matvec(const double *A, const double *x, double *out, int m)
{
    for (int i = 0; i < m; i++) {
        double s = 0.0;
        const double *row = A + (size_t)i * m;
        for (int j = 0; j < m; j++) s += row[j] * x[j];
        out[i] = s;
    }
}

/* out += A[:, off:] a (the columns that meet the non-zero lower half of g) */
static void matvec_lower_add(const double *A, const double *a, double *out, int m, int off)
{
    for (int i = 0; i < m; i++) {
        double s = 0.0;
        const double *row = A + (size_t)i * m + off;
        for (int j = 0; j < m - off; j++) s += row[j] * a[j];
        out[i] += s;
    }
}

/* GVacc = Bacc V(t), wGV = bw . V(t), V(t) = V + t Vrate (Vrate may be NULL: held V) */
static double forcing(const sasa_plant_terms *t, const double *V, const double *Vrate, double tt,
                      double *GVacc)
{
    const int n1 = KERNEL_N(t) + 1, p = KERNEL_P(t);
    double Vt[p > 0 ? p : 1], wGV = 0.0;
    for (int j = 0; j < p; j++) Vt[j] = Vrate ? V[j] + tt * Vrate[j] : V[j];
    for (int i = 0; i < n1; i++) {
        double s = 0.0;
        for (int j = 0; j < p; j++) s += t->Bacc[(size_t)i * p + j] * Vt[j];
        GVacc[i] = s;
    }
    if (t->clamped) GVacc[0] = 0.0;
    for (int j = 0; j < p; j++) wGV += t->bw[j] * Vt[j];
    return wGV;
}

/* Advance y in place by k substeps of hs [s] with voltages V + t Vrate (t from the start of the
 * step; Vrate NULL: V held); etd2 selects ETD2RK instead of ETDRK4. The stages see the voltage at
 * their own times, which makes both schemes exact for the linear response to a voltage ramp.
 * A free bus ends the step on the invariant I of the step's start (conserve_momentum).
 * Returns 0, or 1 if the result is not finite (y is then left unchanged) or, with the sizes fixed
 * at compile time, if t->n or t->p differ from them. */
int sasa_plant_substeps(const sasa_plant_terms *t, const sasa_step_matrices *c, int k, int etd2,
                        double hs, const double *V, const double *Vrate, double *y)
{
    const int n = t->n, n1 = n + 1, m = 2 * n + 2;
    double G0[n1], Gh[n1], G1[n1], u[m], a[m], b[m], cc[m], tmp[m];
    double Nu[n1], Na[n1], Nb[n1], Nc[n1], Se[n > 0 ? n : 1], dfe[n > 0 ? n : 1];
    double w0, wh, w1, I0 = 0.0, m11;
#ifdef SASA_KERNEL_N
    if (t->n != SASA_KERNEL_N) return 1;
#endif
#ifdef SASA_KERNEL_P
    if (t->p != SASA_KERNEL_P) return 1;
#endif
    if (!t->clamped) I0 = invariant(t, y, &m11);
    w1 = forcing(t, V, Vrate, 0.0, G1);
    memcpy(u, y, sizeof(double) * m);
    for (int s = 0; s < k; s++) {
        memcpy(G0, G1, sizeof(double) * n1);
        w0 = w1;
        if (Vrate) {
            wh = forcing(t, V, Vrate, (s + 0.5) * hs, Gh);
            w1 = forcing(t, V, Vrate, (s + 1.0) * hs, G1);
        } else {
            memcpy(Gh, G0, sizeof(double) * n1);
            wh = w0;
        }
        nonlinear(t, u, G0, w0, Nu, Se, dfe);
        if (etd2) {
            matvec(c->E, u, a, m);
            matvec_lower_add(c->P1, Nu, a, m, n1);
            nonlinear(t, a, G1, w1, Na, Se, dfe);
            for (int i = 0; i < n1; i++) Na[i] -= Nu[i];
            matvec_lower_add(c->P2, Na, a, m, n1);
            memcpy(u, a, sizeof(double) * m);
            continue;
        }
        double Eu[m];
        matvec(c->E2, u, Eu, m);
        memcpy(a, Eu, sizeof(double) * m);
        matvec_lower_add(c->Q2, Nu, a, m, n1);
        nonlinear(t, a, Gh, wh, Na, Se, dfe);
        memcpy(b, Eu, sizeof(double) * m);
        matvec_lower_add(c->Q2, Na, b, m, n1);
        nonlinear(t, b, Gh, wh, Nb, Se, dfe);
        matvec(c->E2, a, cc, m);
        for (int i = 0; i < n1; i++) tmp[i] = 2.0 * Nb[i] - Nu[i];
        matvec_lower_add(c->Q2, tmp, cc, m, n1);
        nonlinear(t, cc, G1, w1, Nc, Se, dfe);
        matvec(c->E, u, a, m);
        matvec_lower_add(c->F1, Nu, a, m, n1);
        for (int i = 0; i < n1; i++) tmp[i] = Na[i] + Nb[i];
        matvec_lower_add(c->F2, tmp, a, m, n1);
        matvec_lower_add(c->F3, Nc, a, m, n1);
        memcpy(u, a, sizeof(double) * m);
    }
    if (!t->clamped) conserve_momentum(t, I0, u);
    for (int i = 0; i < m; i++)
        if (!isfinite(u[i])) return 1;
    memcpy(y, u, sizeof(double) * m);
    return 0;
}
