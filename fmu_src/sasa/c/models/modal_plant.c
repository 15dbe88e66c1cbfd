/* The stepper data, step matrices and bearing substeps the Galerkin and the finite-element
 * SasaPlant share (modal_plant.h): the operations of sasa.stepper in the same order for any n. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "bearing.h"
#include "linalg.h"
#include "modal_plant.h"

int sasa_modal_linear_part(const SasaModalModel *mm, int clamped, double *L, double *Minv_t,
                           double *w, double *Minv_e, double *Bacc, double *lin_row, double *bw)
{
    const int n = mm->n, n1 = n + 1, m = 2 * n + 2, np = mm->np;
    const double *A = mm->A, *twoE = mm->twoE, *G = mm->G;
    double M0[n1 * n1], Minv[n1 * n1];

    /* M0 = M(0) = [[J0, 2C], [2C^T, 2A]] (Eq. 56); clamped: theta held, only 2A is inverted */
    memset(Minv, 0, sizeof(double) * n1 * n1);
    if (clamped) {
        double twoA[n * n], inv[n * n];
        for (int i = 0; i < n * n; i++) twoA[i] = 2.0 * A[i];
        if (sasa_inverse(n, twoA, inv)) return 1;
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) Minv[(i + 1) * n1 + j + 1] = inv[i * n + j];
    } else {
        M0[0] = mm->J0;
        for (int j = 0; j < n; j++) {
            M0[j + 1] = M0[(j + 1) * n1] = 2.0 * mm->C[j];
            for (int k = 0; k < n; k++) M0[(j + 1) * n1 + k + 1] = 2.0 * A[j * n + k];
        }
        if (sasa_inverse(n1, M0, Minv)) return 1;
    }
    /* L = [[0, I], [-M0^-1 K, -M0^-1 D]], K = diag(0, 2E), D = mu K + b e1 e1^T */
    memset(L, 0, sizeof(double) * m * m);
    for (int i = 0; i < n1; i++) L[i * m + n1 + i] = 1.0;
    for (int i = 0; i < n1; i++) {
        L[(n1 + i) * m + n1] = -(Minv[i * n1] * mm->b);
        for (int j = 0; j < n; j++) {
            double sk = 0.0, sd = 0.0;
            for (int k = 0; k < n; k++) {
                sk += Minv[i * n1 + k + 1] * twoE[k * n + j];
                sd += Minv[i * n1 + k + 1] * (mm->mu * twoE[k * n + j]);
            }
            L[(n1 + i) * m + j + 1] = -sk;
            L[(n1 + i) * m + n1 + j + 1] = -sd;
        }
    }
    if (clamped) L[n1] = 0.0;
    /* the constants of the nonlinear remainder g (sasa.stepper.PlantStepper._prepare_nonlinear) */
    for (int i = 0; i < n1; i++) {
        Minv_t[i] = Minv[i * n1];
        w[i] = Minv[i * n1];
        for (int j = 0; j < n; j++) Minv_e[i * n + j] = Minv[i * n1 + j + 1];
        for (int q = 0; q < np; q++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += Minv[i * n1 + k + 1] * G[k * np + q];
            Bacc[i * np + q] = s;
        }
    }
    memset(lin_row, 0, sizeof(double) * m);
    for (int j = 0; j < n; j++) {
        double we = 0.0;
        for (int k = 0; k < n; k++) we += w[k + 1] * twoE[k * n + j];
        lin_row[1 + j] = -we;
        lin_row[n + 2 + j] = -mm->mu * we;
    }
    lin_row[n + 1] = -mm->b * w[0];
    for (int q = 0; q < np; q++) {
        double s = 0.0;
        for (int k = 0; k < n; k++) s += w[k + 1] * G[k * np + q];
        bw[q] = s;
    }
    return 0;
}

int sasa_modal_held_part(const SasaModalModel *mm, double *L_held, double *Minv_e_held,
                         double *Bacc_held, double *zero_held, int n_zero)
{
    const int n = mm->n, n1 = n + 1, m = 2 * n + 2, np = mm->np;
    double twoA[n * n], inv[n * n];
    for (int i = 0; i < n * n; i++) twoA[i] = 2.0 * mm->A[i];
    if (sasa_inverse(n, twoA, inv)) return 1;
    memset(L_held, 0, sizeof(double) * m * m);
    memset(Minv_e_held, 0, sizeof(double) * n1 * n);
    memset(Bacc_held, 0, sizeof(double) * n1 * np);
    memset(zero_held, 0, sizeof(double) * n_zero);
    for (int i = 1; i < n1; i++) L_held[i * m + n1 + i] = 1.0;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) {
            double sk = 0.0, sd = 0.0;
            for (int k = 0; k < n; k++) {
                sk += inv[i * n + k] * mm->twoE[k * n + j];
                sd += inv[i * n + k] * (mm->mu * mm->twoE[k * n + j]);
            }
            L_held[(n1 + 1 + i) * m + j + 1] = -sk;
            L_held[(n1 + 1 + i) * m + n1 + j + 1] = -sd;
            Minv_e_held[(i + 1) * n + j] = inv[i * n + j];
        }
        for (int q = 0; q < np; q++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += inv[i * n + k] * mm->G[k * np + q];
            Bacc_held[(i + 1) * np + q] = s;
        }
    }
    return 0;
}

/* [exp(Z), phi_1(Z), phi_2(Z), phi_3(Z)] of the m x m matrix Z from one exponential of
 * [[Z, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]] (Sidje 1998; sasa.stepper.
 * phi_functions), by the algorithm of scipy's expm (Al-Mohy & Higham 2009: here degree 9, no
 * squaring; Higham 2005's choice squares 11 times at 5e-5 s and is 200 times less accurate,
 * docs/measurements/native-vs-pythonfmu-agreement.md) */
static int phi_functions(int m, const double *Z, double *out[4])
{
    const int big_n = 4 * m;
    double *big = calloc((size_t)big_n * big_n * 2, sizeof(double)), *ex;
    int r;
    if (big == NULL) return 2;
    ex = big + (size_t)big_n * big_n;
    for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++) big[i * big_n + j] = Z[i * m + j];
    for (int k = 0; k < 3; k++)
        for (int i = 0; i < m; i++) big[(k * m + i) * big_n + (k + 1) * m + i] = 1.0;
    r = sasa_expm_ah2009(big_n, big, ex);
    for (int k = 0; k < 4; k++)
        for (int i = 0; i < m; i++)
            for (int j = 0; j < m; j++) out[k][i * m + j] = ex[i * big_n + k * m + j];
    free(big);
    return r;
}

int sasa_modal_step_matrices(int n, const double *L, const double *Minv_t, double hs,
                             int transposed, double *E, double *E2, double *Q2, double *F1,
                             double *F2, double *F3, double *P1, double *P2, double *r)
{
    const int m = 2 * n + 2, mm = m * m;
    double *Z = calloc((size_t)mm * 7, sizeof(double)), *p1h, *x2, *x3, *p1, *p2, *p3;
    if (Z == NULL) return 1;
    p1h = Z + mm; x2 = p1h + mm; x3 = x2 + mm; p1 = x3 + mm; p2 = p1 + mm; p3 = p2 + mm;
    {
        double *o[4] = {E2, p1h, x2, x3};
        for (int i = 0; i < mm; i++) Z[i] = 0.5 * hs * L[i];
        if (phi_functions(m, Z, o)) { free(Z); return 1; }
    }
    {
        double *o[4] = {E, p1, p2, p3};
        for (int i = 0; i < mm; i++) Z[i] = hs * L[i];
        if (phi_functions(m, Z, o)) { free(Z); return 1; }
    }
    for (int i = 0; i < mm; i++) {
        P1[i] = hs * p1[i];
        P2[i] = hs * p2[i];
        Q2[i] = 0.5 * hs * p1h[i];
        F1[i] = hs * (p1[i] - 3 * p2[i] + 4 * p3[i]);
        F2[i] = hs * 2 * (p2[i] - 2 * p3[i]);
        F3[i] = hs * (4 * p3[i] - p2[i]);
    }
    sasa_bearing_response(n, P1, Minv_t, r);   /* before any transposition */
    if (transposed) {
        double *mats[8] = {E, E2, Q2, F1, F2, F3, P1, P2};
        for (int q = 0; q < 8; q++)
            for (int i = 0; i < m; i++)
                for (int j = i + 1; j < m; j++) {
                    const double x = mats[q][i * m + j];
                    mats[q][i * m + j] = mats[q][j * m + i];
                    mats[q][j * m + i] = x;
                }
    }
    free(Z);
    return 0;
}

int sasa_modal_substep_count(double h)
{
    return (int)fmax(1.0, ceil(h / SASA_MAX_SUBSTEP - 1e-9));
}

int sasa_modal_substeps(sasa_substeps_fn substeps, const sasa_plant_terms *terms,
                        const sasa_step_matrices *mats, const double *r,
                        const double *Minv_e_held, const double *Bacc_held,
                        const double *zero_held, const double *L_held,
                        const sasa_step_matrices *mh, int k, int etd2, double hs,
                        const double *V, const double *V_rate, double coulomb,
                        double breakaway, double *y)
{
    if (mh == NULL)             /* no Coulomb bearing: the k substeps in one call */
        return substeps(terms, mats, k, etd2, hs, V, V_rate, y);
    const int n = terms->n, np = terms->p, n1 = n + 1, m = 2 * n + 2;
    const double *z = zero_held;
    const double tau_s = breakaway > 0.0 ? breakaway : coulomb;
    const sasa_plant_terms held = {n, np, 1, terms->S, z, Minv_e_held, z, z, Bacc_held, z,
                                   terms->twoC, terms->J0, terms->b};
    double u[m], uh[m], Vs[np > 0 ? np : 1], V1[np > 0 ? np : 1];
    memcpy(u, y, sizeof(double) * m);
    for (int s = 0; s < k; s++) {
        for (int i = 0; i < np; i++) Vs[i] = V_rate ? V[i] + (s * hs) * V_rate[i] : V[i];
        if (u[n1] == 0.0) {     /* stuck */
            memcpy(uh, u, sizeof(double) * m);
            if (substeps(&held, mh, 1, etd2, hs, Vs, V_rate, uh)) return 1;
            uh[0] = u[0];
            uh[n1] = 0.0;
            for (int i = 0; i < np; i++) V1[i] = V_rate ? V[i] + ((s + 1) * hs) * V_rate[i] : V[i];
            if (fabs(sasa_bearing_holding(n, np, L_held, Bacc_held, terms->twoC, uh, V1)) <= tau_s) {
                memcpy(u, uh, sizeof(double) * m);
                continue;
            }
        }
        if (substeps(terms, mats, 1, etd2, hs, Vs, V_rate, u)) return 1;
        sasa_bearing_slip(n, terms->S, terms->twoC, terms->J0, terms->b, r, hs, coulomb, u);
    }
    for (int i = 0; i < m; i++)
        if (!isfinite(u[i])) return 1;
    memcpy(y, u, sizeof(double) * m);
    return 0;
}

void sasa_modal_outputs(int n, int n_mark, const double *y, const double *tip_map,
                        const double *root_strain_map, const double *marker_map, const double *S,
                        const double *C, double J0, double *tip, double *root, double *markers,
                        double *momentum)
{
    const double *q = y + 1, *qd = y + n + 2;
    double t = 0.0, r = 0.0, qSq = 0.0, Cd = 0.0;
    for (int i = 0; i < n; i++) {
        t += tip_map[i] * q[i];
        r += root_strain_map[i] * q[i];
    }
    *tip = t;
    *root = r;
    for (int k = 0; k < n_mark; k++) {
        double s = 0.0;
        for (int i = 0; i < n; i++) s += marker_map[k * n + i] * q[i];
        markers[k] = s;
    }
    for (int i = 0; i < n; i++) {
        double s = 0.0;    /* (q^T S)_i */
        for (int j = 0; j < n; j++) s += q[j] * S[j * n + i];
        qSq += s * q[i];
        Cd += C[i] * qd[i];
    }
    *momentum = (J0 + 2.0 * qSq) * y[n + 1] + 2.0 * Cd;   /* Eq. 30 */
}
