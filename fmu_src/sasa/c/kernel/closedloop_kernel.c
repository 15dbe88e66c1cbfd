/* sasa.closedloop.ClosedLoopODE.rhs in C, line for line (the numpy method stays the reference and
 * the fallback): the paper's law (Eqs. 34-35, 66-67, 63-65) composed with the equations of
 * motion (Eqs. 56-58). Declarations: ../include/closedloop_kernel.h. */
#include "closedloop_kernel.h"   /* sasa_closed_loop, the entry point */

static double dot(int k, const double *a, const double *b)
{
    double s = 0.0;
    for (int i = 0; i < k; i++) s += a[i] * b[i];
    return s;
}

/* y = A x, A (rows x cols) row-major */
static void matvec(int rows, int cols, const double *A, const double *x, double *y)
{
    for (int i = 0; i < rows; i++) y[i] = dot(cols, A + (long)i * cols, x);
}

int sasa_closed_loop_rhs(const sasa_closed_loop *c, double d, double dd, double ddd,
                         const double *z, double *out)
{
    const int n = c->n, N = c->N, p = c->p, m = 2 * n + 2 + 2 * N;
    const double th = z[0], thd = z[n + 1];
    const double *eta = z + 1, *etad = z + n + 2, *erd = z + 2 * n + 2 + N;
    double ebuf[N > 0 ? N : 1], edbuf[N > 0 ? N : 1], Sec[N > 0 ? N : 1], aSe[p > 0 ? p : 1];
    double Kzz[p > 0 ? p : 1], V[p > 0 ? p : 1], Sep[n > 0 ? n : 1], f1[n > 0 ? n : 1];
    double Ezz[n > 0 ? n : 1], GV[n > 0 ? n : 1], a[n + 1];
    const double *e = eta, *ed = etad;
    if (!c->identity) {
        matvec(N, n, c->P, eta, ebuf);
        matvec(N, n, c->P, etad, edbuf);
        e = ebuf;
        ed = edbuf;
    }
    /* Eqs. 34-35 */
    const double thr_d = dd - c->lam * (th - d);
    const double thr_dd = ddd - c->lam * (thd - dd);
    matvec(N, N, c->Sc, e, Sec);
    const double m11 = c->J0c + 2.0 * dot(N, e, Sec);          /* Eq. 56 */
    const double c11 = 2.0 * dot(N, ed, Sec);                  /* Eq. 57 */
    const double Ser = dot(N, Sec, erd);
    /* Eq. 66 */
    const double a_r = c->Kl * (thd - thr_d) - m11 * thr_dd - c11 * thr_d - 2.0 * thd * Ser;
    matvec(p, N, c->aS, e, aSe);
    matvec(p, m, c->Kz, z, Kzz);
    for (int i = 0; i < p; i++) {                              /* Eq. 67 and the clip */
        const double v = c->aC[i] * thr_dd + c->aT[i] * a_r - (2.0 * thd * thr_d) * aSe[i] + Kzz[i];
        V[i] = v < -c->V_max ? -c->V_max : (v > c->V_max ? c->V_max : v);
    }
    /* Eq. 58 */
    matvec(n, n, c->Sp, eta, Sep);
    const double f0 = -4.0 * thd * dot(n, etad, Sep) - c->b * thd;
    matvec(n, m, c->Ez, z, Ezz);
    matvec(n, p, c->G, V, GV);
    for (int j = 0; j < n; j++) f1[j] = (2.0 * thd * thd) * Sep[j] - Ezz[j] + GV[j];
    for (int i = 0; i <= n; i++) a[i] = c->m0col[i] * f0 + dot(n, c->m0rest + (long)i * n, f1);
    const double delta = 2.0 * dot(n, eta, Sep);
    const double k = delta * a[0] / (1.0 + delta * c->w0);     /* Sherman-Morrison */
    for (int i = 0; i <= n; i++) a[i] -= c->w[i] * k;
    for (int i = 0; i <= n; i++) out[i] = z[n + 1 + i];
    for (int i = 0; i <= n; i++) out[n + 1 + i] = a[i];
    for (int j = 0; j < N; j++) out[2 * n + 2 + j] = erd[j];
    for (int j = 0; j < N; j++) out[2 * n + 2 + N + j] = c->Cp[j] * a_r;
    return 0;
}
