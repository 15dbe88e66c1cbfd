/* Small dense linear algebra: matrix product, LU solve, inverse, matrix exponential. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "linalg.h"

void sasa_matmul(int n, const double *A, const double *B, double *C)
{
    for (int i = 0; i < n; i++) {
        double *c = C + (size_t)i * n;
        for (int j = 0; j < n; j++) c[j] = 0.0;
        for (int k = 0; k < n; k++) {
            const double a = A[(size_t)i * n + k];
            const double *b = B + (size_t)k * n;
            if (a == 0.0) continue;
            for (int j = 0; j < n; j++) c[j] += a * b[j];
        }
    }
}

int sasa_lu_solve(int n, double *A, double *B, int nrhs)
{
    for (int k = 0; k < n; k++) {
        int p = k;
        double best = fabs(A[(size_t)k * n + k]);
        for (int i = k + 1; i < n; i++) {
            double v = fabs(A[(size_t)i * n + k]);
            if (v > best) { best = v; p = i; }
        }
        if (best == 0.0) return 1;
        if (p != k) {
            for (int j = 0; j < n; j++) {
                double t = A[(size_t)k * n + j];
                A[(size_t)k * n + j] = A[(size_t)p * n + j];
                A[(size_t)p * n + j] = t;
            }
            for (int j = 0; j < nrhs; j++) {
                double t = B[(size_t)k * nrhs + j];
                B[(size_t)k * nrhs + j] = B[(size_t)p * nrhs + j];
                B[(size_t)p * nrhs + j] = t;
            }
        }
        for (int i = k + 1; i < n; i++) {
            const double f = A[(size_t)i * n + k] / A[(size_t)k * n + k];
            A[(size_t)i * n + k] = f;
            for (int j = k + 1; j < n; j++) A[(size_t)i * n + j] -= f * A[(size_t)k * n + j];
            for (int j = 0; j < nrhs; j++) B[(size_t)i * nrhs + j] -= f * B[(size_t)k * nrhs + j];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        for (int j = 0; j < nrhs; j++) {
            double s = B[(size_t)i * nrhs + j];
            for (int k = i + 1; k < n; k++) s -= A[(size_t)i * n + k] * B[(size_t)k * nrhs + j];
            B[(size_t)i * nrhs + j] = s / A[(size_t)i * n + i];
        }
    }
    return 0;
}

int sasa_inverse(int n, const double *A, double *Ainv)
{
    double *LU = malloc(sizeof(double) * (size_t)n * n);
    int r;
    if (LU == NULL) return 1;
    memcpy(LU, A, sizeof(double) * (size_t)n * n);
    memset(Ainv, 0, sizeof(double) * (size_t)n * n);
    for (int i = 0; i < n; i++) Ainv[(size_t)i * n + i] = 1.0;
    r = sasa_lu_solve(n, LU, Ainv, n);
    free(LU);
    return r;
}

static double norm1(int n, const double *A)
{
    double best = 0.0;
    for (int j = 0; j < n; j++) {
        double s = 0.0;
        for (int i = 0; i < n; i++) s += fabs(A[(size_t)i * n + j]);
        if (s > best || isnan(s)) best = s;
    }
    return best;
}

static int pade_and_squaring(int n, const double *A, int m, int s, double *E);

/* || |A|^p ||_1, the largest column sum of |A|^p: v <- |A|^T v from v = 1, p times */
static double abs_power_norm1(int n, const double *A, int p, double *v, double *t)
{
    double best = 0.0;
    for (int i = 0; i < n; i++) v[i] = 1.0;
    for (int k = 0; k < p; k++) {
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int i = 0; i < n; i++) s += fabs(A[(size_t)i * n + j]) * v[i];
            t[j] = s;
        }
        memcpy(v, t, sizeof(double) * (size_t)n);
    }
    for (int i = 0; i < n; i++) best = fmax(best, v[i]);
    return best;
}

/* ell(A, m) of Al-Mohy & Higham (2009), with the exact norm: the extra squarings that
 * keep the backward error of the degree-m approximant below u = 2^-53, from
 * alpha = |c_{2m+1}| || |A|^{2m+1} ||_1 / ||A||_1 (inv_c: 1 / |c_{2m+1}|) */
static int ell(int n, const double *A, double normA, int m, double inv_c, double *v, double *t)
{
    const double u = ldexp(1.0, -53);
    const double alpha = abs_power_norm1(n, A, 2 * m + 1, v, t) / normA / (u * inv_c);
    const int l = (int)ceil(log2(alpha) / (2 * m));
    return l > 0 ? l : 0;
}

int sasa_expm_ah2009(int n, const double *A, double *E)
{
    static const double theta[] = {1.495585217958292e-2, 2.539398330063230e-1,
                                   9.504178996162932e-1, 2.097847961257068e0, 4.25};
    static const double inv_c[] = {100800., 10059033600., 4487938430976000.,
                                   5914384781877411840000., 113250775606021113483283660800000000.};
    const size_t nn = (size_t)n * n;
    const double normA = norm1(n, A);
    double *w, *A2, *A4, *A6, *A8, *A10, *As, *v, *t, d4, d6, d8, d10, eta1, eta3, eta5;
    int m = 13, s = 0, status;

    if (!isfinite(normA)) return 1;
    if (normA == 0.0) return pade_and_squaring(n, A, 3, 0, E);
    w = calloc(nn * 6 + 2 * (size_t)n, sizeof(double));
    if (w == NULL) return 2;
    A2 = w; A4 = w + nn; A6 = w + 2 * nn; A8 = w + 3 * nn; A10 = w + 4 * nn; As = w + 5 * nn;
    v = w + 6 * nn; t = v + n;
    sasa_matmul(n, A, A, A2);
    sasa_matmul(n, A2, A2, A4);
    sasa_matmul(n, A4, A2, A6);
    d4 = pow(norm1(n, A4), 1.0 / 4);
    d6 = pow(norm1(n, A6), 1.0 / 6);
    eta1 = fmax(d4, d6);
    if (eta1 < theta[0] && ell(n, A, normA, 3, inv_c[0], v, t) == 0) { m = 3; goto done; }
    if (eta1 < theta[1] && ell(n, A, normA, 5, inv_c[1], v, t) == 0) { m = 5; goto done; }
    sasa_matmul(n, A4, A4, A8);
    d8 = pow(norm1(n, A8), 1.0 / 8);
    eta3 = fmax(d6, d8);
    if (eta3 < theta[2] && ell(n, A, normA, 7, inv_c[2], v, t) == 0) { m = 7; goto done; }
    if (eta3 < theta[3] && ell(n, A, normA, 9, inv_c[3], v, t) == 0) { m = 9; goto done; }
    sasa_matmul(n, A6, A4, A10);
    d10 = pow(norm1(n, A10), 1.0 / 10);
    eta5 = fmin(eta3, fmax(d8, d10));
    if (eta5 > theta[4]) s = (int)ceil(log2(eta5 / theta[4]));
    {
        const double scale = ldexp(1.0, -s);
        for (size_t i = 0; i < nn; i++) As[i] = A[i] * scale;
        s += ell(n, As, normA * scale, 13, inv_c[4], v, t);
    }
done:
    free(w);
    status = pade_and_squaring(n, A, m, s, E);
    return status;
}

/* E = r_m(2^-s A)^(2^s): the degree-m Pade approximant of the scaled matrix, squared s times;
 * r_m = (V - U)^-1 (V + U) solved as I + 2 (V - U)^-1 U, as scipy does */
static int pade_and_squaring(int n, const double *A, int m, int s, double *E)
{
    static const double b3[] = {120., 60., 12., 1.};
    static const double b5[] = {30240., 15120., 3360., 420., 30., 1.};
    static const double b7[] = {17297280., 8648640., 1995840., 277200., 25200., 1512., 56., 1.};
    static const double b9[] = {17643225600., 8821612800., 2075673600., 302702400., 30270240.,
                                2162160., 110880., 3960., 90., 1.};
    static const double b13[] = {64764752532480000., 32382376266240000., 7771770303897600.,
                                 1187353796428800., 129060195264000., 10559470521600.,
                                 670442572800., 33522128640., 1323241920., 40840800., 960960.,
                                 16380., 182., 1.};
    const size_t nn = (size_t)n * n;
    double *w, *As, *A2, *A4, *A6, *U, *V, *T, *P;
    int status = 0;
    const double *b = m == 3 ? b3 : m == 5 ? b5 : m == 7 ? b7 : m == 9 ? b9 : b13;

    w = calloc(nn * 8, sizeof(double));
    if (w == NULL) return 2;
    As = w; A2 = w + nn; A4 = w + 2 * nn; A6 = w + 3 * nn; U = w + 4 * nn; V = w + 5 * nn;
    T = w + 6 * nn; P = w + 7 * nn;
    {
        const double scale = ldexp(1.0, -s);
        for (size_t i = 0; i < nn; i++) As[i] = A[i] * scale;
    }
    sasa_matmul(n, As, As, A2);
    if (m == 13) {
        sasa_matmul(n, A2, A2, A4);
        sasa_matmul(n, A4, A2, A6);
        /* U = A [A6 (b13 A6 + b11 A4 + b9 A2) + b7 A6 + b5 A4 + b3 A2 + b1 I] */
        for (size_t i = 0; i < nn; i++) T[i] = b[13] * A6[i] + b[11] * A4[i] + b[9] * A2[i];
        sasa_matmul(n, A6, T, P);
        for (size_t i = 0; i < nn; i++) P[i] += b[7] * A6[i] + b[5] * A4[i] + b[3] * A2[i];
        for (int i = 0; i < n; i++) P[(size_t)i * n + i] += b[1];
        sasa_matmul(n, As, P, U);
        /* V = A6 (b12 A6 + b10 A4 + b8 A2) + b6 A6 + b4 A4 + b2 A2 + b0 I */
        for (size_t i = 0; i < nn; i++) T[i] = b[12] * A6[i] + b[10] * A4[i] + b[8] * A2[i];
        sasa_matmul(n, A6, T, V);
        for (size_t i = 0; i < nn; i++) V[i] += b[6] * A6[i] + b[4] * A4[i] + b[2] * A2[i];
        for (int i = 0; i < n; i++) V[(size_t)i * n + i] += b[0];
    } else {
        /* U = A sum_k b[2k+1] A^(2k), V = sum_k b[2k] A^(2k) */
        double *Pk = A4;   /* the current even power */
        memset(P, 0, sizeof(double) * nn);
        memset(V, 0, sizeof(double) * nn);
        for (int i = 0; i < n; i++) { P[(size_t)i * n + i] = b[1]; V[(size_t)i * n + i] = b[0]; }
        memcpy(Pk, A2, sizeof(double) * nn);
        for (int k = 1; 2 * k <= m; k++) {
            for (size_t i = 0; i < nn; i++) { P[i] += b[2 * k + 1] * Pk[i]; V[i] += b[2 * k] * Pk[i]; }
            if (2 * (k + 1) <= m) {
                sasa_matmul(n, Pk, A2, T);
                memcpy(Pk, T, sizeof(double) * nn);
            }
        }
        sasa_matmul(n, As, P, U);
    }
    /* (V - U) X = U, E = I + 2 X */
    for (size_t i = 0; i < nn; i++) { T[i] = V[i] - U[i]; E[i] = U[i]; }
    if (sasa_lu_solve(n, T, E, n)) status = 1;
    for (size_t i = 0; i < nn; i++) E[i] *= 2.0;
    for (int i = 0; i < n; i++) E[(size_t)i * n + i] += 1.0;
    for (int k = 0; k < s && !status; k++) {
        sasa_matmul(n, E, E, T);
        memcpy(E, T, sizeof(double) * nn);
    }
    free(w);
    return status;
}

int sasa_pinv_full_column_rank(int m, int n, const double *A, double *P)
{
    double *R = malloc(sizeof(double) * (size_t)m * n), *Q = malloc(sizeof(double) * (size_t)m * m);
    double *v = malloc(sizeof(double) * (size_t)m), rmax = 0.0;
    int status = 0;
    if (R == NULL || Q == NULL || v == NULL || m < n) { status = 1; goto done; }
    memcpy(R, A, sizeof(double) * (size_t)m * n);
    for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++) Q[(size_t)i * m + j] = i == j;   /* Q^T, built as H_k ... H_1 */
    for (int k = 0; k < n; k++) {
        double norm = 0.0, vv = 0.0;
        for (int i = k; i < m; i++) norm += R[(size_t)i * n + k] * R[(size_t)i * n + k];
        norm = sqrt(norm);
        if (norm == 0.0) continue;
        for (int i = 0; i < m; i++) v[i] = i < k ? 0.0 : R[(size_t)i * n + k];
        v[k] += R[(size_t)k * n + k] >= 0 ? norm : -norm;
        for (int i = k; i < m; i++) vv += v[i] * v[i];
        for (int j = 0; j < n; j++) {          /* R = (I - 2 v v^T / v^T v) R */
            double s = 0.0;
            for (int i = k; i < m; i++) s += v[i] * R[(size_t)i * n + j];
            s *= 2.0 / vv;
            for (int i = k; i < m; i++) R[(size_t)i * n + j] -= s * v[i];
        }
        for (int j = 0; j < m; j++) {          /* Q^T = H_k Q^T */
            double s = 0.0;
            for (int i = k; i < m; i++) s += v[i] * Q[(size_t)i * m + j];
            s *= 2.0 / vv;
            for (int i = k; i < m; i++) Q[(size_t)i * m + j] -= s * v[i];
        }
    }
    for (int k = 0; k < n; k++) rmax = fmax(rmax, fabs(R[(size_t)k * n + k]));
    for (int k = 0; k < n; k++)
        if (!(fabs(R[(size_t)k * n + k]) > m * 2.220446049250313e-16 * rmax)) { status = 1; goto done; }
    /* P = R1^-1 (Q^T)[:n, :] by back substitution, column by column */
    for (int j = 0; j < m; j++)
        for (int i = n - 1; i >= 0; i--) {
            double s = Q[(size_t)i * m + j];
            for (int k = i + 1; k < n; k++) s -= R[(size_t)i * n + k] * P[(size_t)k * m + j];
            P[(size_t)i * m + j] = s / R[(size_t)i * n + i];
        }
done:
    free(R); free(Q); free(v);
    return status;
}
