/* Symmetric eigenproblems (see eigen.h): tred2 / tql2 and the Cholesky reduction of A u = lam E u. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "eigen.h"

#define MAX_QL_ITERATIONS 64    /* per eigenvalue (EISPACK's tql2 allows 30) */

/* Householder reduction of the symmetric V to tridiagonal form (diagonal d, subdiagonal e[1..n-1]),
 * V overwritten by the accumulated orthogonal transformation */
static void tred2(int n, double *V, double *d, double *e)
{
#define v(i, j) V[(size_t)(i) * n + (j)]
    for (int j = 0; j < n; j++) d[j] = v(n - 1, j);
    for (int i = n - 1; i > 0; i--) {
        double scale = 0.0, h = 0.0;
        for (int k = 0; k < i; k++) scale += fabs(d[k]);
        if (scale == 0.0) {
            e[i] = d[i - 1];
            for (int j = 0; j < i; j++) {
                d[j] = v(i - 1, j);
                v(i, j) = 0.0;
                v(j, i) = 0.0;
            }
        } else {
            double f, g, hh;
            for (int k = 0; k < i; k++) {
                d[k] /= scale;
                h += d[k] * d[k];
            }
            f = d[i - 1];
            g = sqrt(h);
            if (f > 0) g = -g;
            e[i] = scale * g;
            h -= f * g;
            d[i - 1] = f - g;
            for (int j = 0; j < i; j++) e[j] = 0.0;
            for (int j = 0; j < i; j++) {
                f = d[j];
                v(j, i) = f;
                g = e[j] + v(j, j) * f;
                for (int k = j + 1; k <= i - 1; k++) {
                    g += v(k, j) * d[k];
                    e[k] += v(k, j) * f;
                }
                e[j] = g;
            }
            f = 0.0;
            for (int j = 0; j < i; j++) {
                e[j] /= h;
                f += e[j] * d[j];
            }
            hh = f / (h + h);
            for (int j = 0; j < i; j++) e[j] -= hh * d[j];
            for (int j = 0; j < i; j++) {
                f = d[j];
                g = e[j];
                for (int k = j; k <= i - 1; k++) v(k, j) -= (f * e[k] + g * d[k]);
                d[j] = v(i - 1, j);
                v(i, j) = 0.0;
            }
        }
        d[i] = h;
    }
    for (int i = 0; i < n - 1; i++) {    /* accumulate the transformations */
        double h;
        v(n - 1, i) = v(i, i);
        v(i, i) = 1.0;
        h = d[i + 1];
        if (h != 0.0) {
            for (int k = 0; k <= i; k++) d[k] = v(k, i + 1) / h;
            for (int j = 0; j <= i; j++) {
                double g = 0.0;
                for (int k = 0; k <= i; k++) g += v(k, i + 1) * v(k, j);
                for (int k = 0; k <= i; k++) v(k, j) -= g * d[k];
            }
        }
        for (int k = 0; k <= i; k++) v(k, i + 1) = 0.0;
    }
    for (int j = 0; j < n; j++) {
        d[j] = v(n - 1, j);
        v(n - 1, j) = 0.0;
    }
    v(n - 1, n - 1) = 1.0;
    e[0] = 0.0;
#undef v
}

/* implicit QL iteration on the tridiagonal (d, e) with the eigenvectors accumulated into V, then
 * the eigenpairs sorted by ascending eigenvalue */
static int tql2(int n, double *V, double *d, double *e)
{
#define v(i, j) V[(size_t)(i) * n + (j)]
    const double eps = 0x1p-52;
    double f = 0.0, tst1 = 0.0;
    for (int i = 1; i < n; i++) e[i - 1] = e[i];
    e[n - 1] = 0.0;
    for (int l = 0; l < n; l++) {
        int m = l;
        tst1 = fmax(tst1, fabs(d[l]) + fabs(e[l]));
        while (m < n - 1 && !(fabs(e[m]) <= eps * tst1)) m++;
        if (m > l) {
            int iter = 0;
            do {
                double g = d[l], p = (d[l + 1] - g) / (2.0 * e[l]), r = hypot(p, 1.0), dl1, h;
                double c = 1.0, c2 = 1.0, c3 = 1.0, el1, s = 0.0, s2 = 0.0;
                if (++iter > MAX_QL_ITERATIONS) return 1;
                if (p < 0) r = -r;
                d[l] = e[l] / (p + r);
                d[l + 1] = e[l] * (p + r);
                dl1 = d[l + 1];
                h = g - d[l];
                for (int i = l + 2; i < n; i++) d[i] -= h;
                f += h;
                p = d[m];
                el1 = e[l + 1];
                for (int i = m - 1; i >= l; i--) {
                    c3 = c2;
                    c2 = c;
                    s2 = s;
                    g = c * e[i];
                    h = c * p;
                    r = hypot(p, e[i]);
                    e[i + 1] = s * r;
                    s = e[i] / r;
                    c = p / r;
                    p = c * d[i] - s * g;
                    d[i + 1] = h + s * (c * g + s * d[i]);
                    for (int k = 0; k < n; k++) {
                        h = v(k, i + 1);
                        v(k, i + 1) = s * v(k, i) + c * h;
                        v(k, i) = c * v(k, i) - s * h;
                    }
                }
                p = -s * s2 * c3 * el1 * e[l] / dl1;
                e[l] = s * p;
                d[l] = c * p;
            } while (fabs(e[l]) > eps * tst1);
        }
        d[l] += f;
        e[l] = 0.0;
    }
    for (int i = 0; i < n - 1; i++) {     /* selection sort, ascending */
        int k = i;
        double p = d[i];
        for (int j = i + 1; j < n; j++)
            if (d[j] < p) { k = j; p = d[j]; }
        if (k != i) {
            d[k] = d[i];
            d[i] = p;
            for (int j = 0; j < n; j++) {
                const double t = v(j, i);
                v(j, i) = v(j, k);
                v(j, k) = t;
            }
        }
    }
    return 0;
#undef v
}

int sasa_sym_eigen(int n, double *V, double *d, double *e)
{
    if (n <= 0) return 0;
    if (n == 1) { d[0] = V[0]; V[0] = 1.0; return 0; }
    tred2(n, V, d, e);
    return tql2(n, V, d, e);
}

int sasa_gen_eigen_largest(int n, const double *A, const double *E, int K, double *lam, double *U)
{
    /* the reduction in extended precision (long double: 64-bit mantissa on x86-64): the Cholesky
     * factor of the stiffness of a fine mesh has a condition number ~ (l/h)^2, which amplifies
     * the round-off of L^-1 A L^-T into the low modes (in double, 1e-10 to 2e-8 relative in the
     * lowest frequency of the shipped beams) */
    typedef long double xreal;
    xreal *L = malloc(sizeof(xreal) * (size_t)3 * n * n), *Y, *Cx;
    double *C = malloc(sizeof(double) * ((size_t)n * n + 2 * (size_t)n)), *d, *e;
    int status = 0;
    if (L == NULL || C == NULL) { free(L); free(C); return 3; }
    Y = L + (size_t)n * n; Cx = Y + (size_t)n * n; d = C + (size_t)n * n; e = d + n;
    /* Cholesky E = L L^T (lower triangle of L, row-major) */
    memset(L, 0, sizeof(xreal) * (size_t)n * n);
    for (int j = 0; j < n; j++) {
        xreal s = E[(size_t)j * n + j];
        for (int k = 0; k < j; k++) s -= L[(size_t)j * n + k] * L[(size_t)j * n + k];
        if (!(s > 0.0L)) { status = 1; goto done; }
        L[(size_t)j * n + j] = sqrtl(s);
        for (int i = j + 1; i < n; i++) {
            xreal t = E[(size_t)i * n + j];
            for (int k = 0; k < j; k++) t -= L[(size_t)i * n + k] * L[(size_t)j * n + k];
            L[(size_t)i * n + j] = t / L[(size_t)j * n + j];
        }
    }
    /* Y = L^-1 A (forward substitution, column by column), then C = L^-1 Y^T = L^-1 A L^-T */
    for (int c = 0; c < n; c++)
        for (int i = 0; i < n; i++) {
            xreal s = A[(size_t)i * n + c];
            for (int k = 0; k < i; k++) s -= L[(size_t)i * n + k] * Y[(size_t)k * n + c];
            Y[(size_t)i * n + c] = s / L[(size_t)i * n + i];
        }
    for (int c = 0; c < n; c++)
        for (int i = 0; i < n; i++) {
            xreal s = Y[(size_t)c * n + i];
            for (int k = 0; k < i; k++) s -= L[(size_t)i * n + k] * Cx[(size_t)k * n + c];
            Cx[(size_t)i * n + c] = s / L[(size_t)i * n + i];
        }
    for (int i = 0; i < n; i++)        /* exactly symmetric, rounded to double */
        for (int j = i; j < n; j++)
            C[(size_t)i * n + j] = C[(size_t)j * n + i] =
                (double)(0.5L * (Cx[(size_t)i * n + j] + Cx[(size_t)j * n + i]));
    if (sasa_sym_eigen(n, C, d, e)) { status = 2; goto done; }
    /* the K largest, descending: u = L^-T v (back substitution) */
    for (int q = 0; q < K; q++) {
        const int col = n - 1 - q;
        lam[q] = d[col];
        for (int i = n - 1; i >= 0; i--) {
            xreal s = C[(size_t)i * n + col];
            for (int k = i + 1; k < n; k++) s -= L[(size_t)k * n + i] * Y[(size_t)k * K + q];
            Y[(size_t)i * K + q] = s / L[(size_t)i * n + i];
        }
    }
    for (size_t i = 0; i < (size_t)n * K; i++) U[i] = (double)Y[i];
done:
    free(L);
    free(C);
    return status;
}
