/* The composite beam and its Galerkin matrices (port of sasa.beam and sasa.galerkin). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "galerkin.h"

#define PI 3.141592653589793238462643383279502884

int sasa_params_check(const SasaParams *p, const double *marker_position, int M, char *msg, size_t len)
{
    const double l = p->l;
    int order[SASA_MAX_PATCHES];
    for (int i = 0; i < p->n_patch; i++) {          /* model_params_from */
        const double a = p->patch_start[i], b = p->patch_end[i];
        if (!(a < b)) {
            snprintf(msg, len, "invalid parameter patch_end[%d] = %.17g: allowed > patch_start[%d] = %g m",
                     i + 1, b, i + 1, a);
            return 1;
        }
        if (!(b <= l)) {
            snprintf(msg, len, "invalid parameter patch_end[%d] = %.17g: allowed <= l = %g m", i + 1, b, l);
            return 1;
        }
    }
    for (int k = 0; k < M; k++) {
        const double x = marker_position[k];
        if (!(0.0 < x && x <= l)) {
            snprintf(msg, len, "invalid parameter marker_position[%d] = %.17g: allowed (0, l = %g] m",
                     k + 1, x, l);
            return 1;
        }
    }
    if (p->d31 == 0.0) {                             /* SasaParams.__post_init__ */
        snprintf(msg, len, "invalid parameter d31 = 0.0: allowed a finite non-zero value");
        return 1;
    }
    for (int i = 0; i < p->n_patch; i++) order[i] = i;      /* stable sort by start */
    for (int i = 1; i < p->n_patch; i++)
        for (int j = i; j > 0 && p->patch_start[order[j]] < p->patch_start[order[j - 1]]; j--) {
            int t = order[j]; order[j] = order[j - 1]; order[j - 1] = t;
        }
    for (int k = 0; k + 1 < p->n_patch; k++) {
        const int a = order[k], b = order[k + 1];
        if (p->patch_start[b] < p->patch_end[a]) {
            snprintf(msg, len, "invalid parameter patch_start[%d] = (%.17g, %.17g): allowed no overlap "
                     "with patches[%d] = (%.17g, %.17g)", b + 1, p->patch_start[b], p->patch_end[b],
                     a + 1, p->patch_start[a], p->patch_end[a]);
            return 1;
        }
    }
    return 0;
}

/* Eq. 55: phi_j(x) = 1 - cos(k_j x) + (1/2) s_j (k_j x)^2, k_j = j pi / l, s_j = (-1)^(j+1) */
void sasa_phi(double x, int N, double l, double *out)
{
    for (int j = 1; j <= N; j++) {
        const double k = j * PI / l, s = (j % 2) ? 1.0 : -1.0, kx = x * k;
        out[j - 1] = 1.0 - cos(kx) + 0.5 * s * kx * kx;
    }
}

void sasa_dphi(double x, int N, double l, double *out)
{
    for (int j = 1; j <= N; j++) {
        const double k = j * PI / l, s = (j % 2) ? 1.0 : -1.0, kx = x * k;
        out[j - 1] = k * sin(kx) + s * k * kx;
    }
}

void sasa_ddphi(double x, int N, double l, double *out)
{
    for (int j = 1; j <= N; j++) {
        const double k = j * PI / l, s = (j % 2) ? 1.0 : -1.0, kx = x * k;
        out[j - 1] = k * k * (cos(kx) + s);
    }
}

double sasa_neutral_axis(const SasaParams *p)      /* Eq. 5 */
{
    const double Ep = p->E_p, tp = p->t_p, Eb = p->E_b, tb = p->t_b;
    return (Ep * tp * tp + Eb * tb * (tb + 2 * tp)) / (2 * (Ep * tp + Eb * tb));
}

static double rigidity_composite(const SasaParams *p)   /* EI_t = E_b I_b + E_p I_p, Eq. 6 */
{
    const double hn = sasa_neutral_axis(p), w = p->w, tb = p->t_b, tp = p->t_p;
    const double db = tp + tb / 2 - hn, dp = hn - tp / 2;
    const double Ib = w * tb * tb * tb / 12 + w * tb * db * db;
    const double Ip = w * tp * tp * tp / 12 + w * tp * dp * dp;
    return p->E_b * Ib + p->E_p * Ip;
}

static double rigidity_bare(const SasaParams *p)        /* EI_b = E_b w t_b^3 / 12, Eq. 7 */
{
    return p->E_b * p->w * p->t_b * p->t_b * p->t_b / 12.0;
}

static double denominator(const SasaParams *p)          /* D of Eqs. 9-10 */
{
    const double Eb = p->E_b, Ep = p->E_p, tb = p->t_b, tp = p->t_p;
    return Eb * Eb * pow(tb, 4) + 4 * Eb * Ep * pow(tb, 3) * tp + 6 * Eb * Ep * tb * tb * tp * tp
           + 4 * Eb * Ep * tb * pow(tp, 3) + Ep * Ep * pow(tp, 4);
}

double sasa_actuator_constant(const SasaParams *p)      /* Eq. 11, docs/model.md section 3 */
{
    if (!p->literal) {   /* composite: EI_t kappa per volt, kappa of Eq. 9 */
        const double eps = p->d31 * 1.0 / p->t_p;       /* Eq. 8 */
        const double kappa = 6 * p->E_b * p->E_p * eps * p->t_b * p->t_p * (p->t_b + p->t_p) / denominator(p);
        return rigidity_composite(p) * kappa;
    } else {             /* literal: 6 E_b^2 I_b E_p d31 t_b (t_b + t_p) / D, I_b = w t_b^3 / 12 */
        const double Ib = p->w * pow(p->t_b, 3) / 12;
        return 6 * p->E_b * p->E_b * Ib * p->E_p * p->d31 * p->t_b * (p->t_b + p->t_p) / denominator(p);
    }
}

static int on_patch(const SasaParams *p, double x)
{
    for (int i = 0; i < p->n_patch; i++)
        if (p->patch_start[i] <= x && x <= p->patch_end[i]) return 1;
    return 0;
}

double sasa_outer_fibre_distance(const SasaParams *p, double x)
{
    return on_patch(p, x) ? (p->t_b + p->t_p - sasa_neutral_axis(p)) : 0.5 * p->t_b;
}

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* sorted unique values of v[0..n) in place; returns the new count */
static int sort_unique(double *v, int n)
{
    int k = 0;
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    for (int i = 0; i < n; i++)
        if (k == 0 || v[i] != v[k - 1]) v[k++] = v[i];
    return k;
}

void sasa_gauss_legendre(int n, double *x, double *w)
{
    for (int i = 0; i < n; i++) {
        /* root i (descending from near 1) of P_n by Newton's method */
        double z = cos(PI * (i + 0.75) / (n + 0.5)), dp = 1.0;
        for (int it = 0; it < 100; it++) {
            double p0 = 1.0, p1 = z;
            for (int k = 2; k <= n; k++) {
                const double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
                p0 = p1; p1 = p2;
            }
            dp = n * (z * p1 - p0) / (z * z - 1.0);
            const double dz = p1 / dp;
            z -= dz;
            if (fabs(dz) < 1e-16) break;
        }
        {   /* the derivative at the converged root */
            double p0 = 1.0, p1 = z;
            for (int k = 2; k <= n; k++) {
                const double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
                p0 = p1; p1 = p2;
            }
            dp = n * (z * p1 - p0) / (z * z - 1.0);
        }
        x[n - 1 - i] = z;
        w[n - 1 - i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    for (int i = 0; i < n / 2; i++) {   /* exact symmetry, as leggauss */
        const double xs = 0.5 * (x[n - 1 - i] - x[i]), ws = 0.5 * (w[i] + w[n - 1 - i]);
        x[i] = -xs; x[n - 1 - i] = xs; w[i] = w[n - 1 - i] = ws;
    }
    if (n % 2) x[n / 2] = 0.0;
}

int sasa_galerkin(const SasaParams *p, GalerkinModel *g)
{
    const int N = g->N, np = p->n_patch;
    const double l = p->l, r = p->r;
    const double mb = p->m_b_override > 0 ? p->m_b_override : p->rho_b * p->w * p->t_b;  /* Eq. 3 */
    const double mp = p->rho_p * p->w * p->t_p;
    const double EIt = rigidity_composite(p), EIb = rigidity_bare(p);
    const int nq = 3 * N + 16 > 32 ? 3 * N + 16 : 32;
    double edges[2 * SASA_MAX_PATCHES + 2], qedges[2 * SASA_MAX_PATCHES + 2 + SASA_MAX_MASSES];
    double seg_mass[2 * SASA_MAX_PATCHES + 1], seg_EI[2 * SASA_MAX_PATCHES + 1];
    double beyond[2 * SASA_MAX_PATCHES + 1];
    double *gx, *gw, *phi, *dphi, *ddphi;
    int ne = 0, nqe;

    /* the layout: segments between patch ends (sasa.beam.beam_layout) */
    edges[ne++] = 0.0;
    edges[ne++] = l;
    for (int i = 0; i < np; i++) { edges[ne++] = p->patch_start[i]; edges[ne++] = p->patch_end[i]; }
    ne = sort_unique(edges, ne);
    for (int k = 0; k + 1 < ne; k++) {
        const int on = on_patch(p, 0.5 * (edges[k] + edges[k + 1]));
        seg_mass[k] = on ? mb + mp : mb;            /* Eq. 4 without point masses */
        seg_EI[k] = on ? EIt : EIb;                 /* Eqs. 6-7 */
    }
    /* tension carried by the whole segments after k (centrifugal_tension) */
    beyond[ne - 2] = 0.0;
    for (int k = ne - 3; k >= 0; k--) {
        const double a = edges[k + 1], b = edges[k + 2];
        beyond[k] = beyond[k + 1] + seg_mass[k + 1] * ((r * b + 0.5 * b * b) - (r * a + 0.5 * a * a));
    }
    /* quadrature edges: the layout's and the point masses' positions */
    nqe = 0;
    for (int k = 0; k < ne; k++) qedges[nqe++] = edges[k];
    for (int k = 0; k < p->n_mass; k++) qedges[nqe++] = p->mass_pos[k];
    nqe = sort_unique(qedges, nqe);

    gx = malloc(sizeof(double) * (size_t)nq * (2 + 3 * (size_t)N));
    if (gx == NULL) return 1;
    gw = gx + nq; phi = gw + nq; dphi = phi + N; ddphi = dphi + N;
    sasa_gauss_legendre(nq, gx, gw);

    memset(g->A, 0, sizeof(double) * N * N);
    memset(g->B, 0, sizeof(double) * N * N);
    memset(g->D_f, 0, sizeof(double) * N * N);
    memset(g->E, 0, sizeof(double) * N * N);
    memset(g->C, 0, sizeof(double) * N);
    {
        double j0 = 0.0;
        for (int q = 0; q + 1 < nqe; q++) {
            const double a = qedges[q], b = qedges[q + 1], half = 0.5 * (b - a), mid = 0.5 * (a + b);
            for (int i = 0; i < nq; i++) {
                const double x = mid + half * gx[i], w = half * gw[i];
                int s = 0;     /* the layout segment of x (searchsorted right - 1, clipped) */
                while (s + 1 < ne - 1 && edges[s + 1] <= x) s++;
                const double m = seg_mass[s], EI = seg_EI[s];
                /* p(x) = int_x^l m_R(s)(r + s) ds with point masses beyond x (Eq. 59) */
                double pt = m * ((r * edges[s + 1] + 0.5 * edges[s + 1] * edges[s + 1]) - (r * x + 0.5 * x * x))
                            + beyond[s];
                for (int k = 0; k < p->n_mass; k++)
                    if (x < p->mass_pos[k]) pt += p->mass[k] * (r + p->mass_pos[k]);
                sasa_phi(x, N, l, phi);
                sasa_dphi(x, N, l, dphi);
                sasa_ddphi(x, N, l, ddphi);
                for (int j = 0; j < N; j++) {
                    for (int k = 0; k < N; k++) {
                        g->A[j * N + k] += w * m * phi[j] * phi[k];          /* int m_R phi phi^T (Eq. 59) */
                        g->B[j * N + k] += w * pt * dphi[j] * dphi[k];       /* int p phi' phi'^T (Eq. 59) */
                        g->D_f[j * N + k] += w * phi[j] * phi[k];            /* int phi phi^T (Eq. 59) */
                        g->E[j * N + k] += w * EI * ddphi[j] * ddphi[k];     /* int EI phi'' phi''^T, weak form */
                    }
                    g->C[j] += w * m * (x + r) * phi[j];                     /* int m_R (x + r) phi^T (Eq. 59) */
                }
                j0 += w * m * (x + r) * (x + r);
            }
        }
        g->J0 = p->J_theta + 2.0 * j0;                                       /* J_theta + 2 int m_R (x + r)^2 */
    }
    for (int k = 0; k < p->n_mass; k++) {          /* point masses m_v delta(x - l_v) (Eq. 4) */
        const double pos = p->mass_pos[k], mv = p->mass[k];
        sasa_phi(pos, N, l, phi);
        for (int j = 0; j < N; j++) {
            for (int i = 0; i < N; i++) g->A[j * N + i] += mv * phi[j] * phi[i];
            g->C[j] += mv * (pos + r) * phi[j];
        }
        g->J0 += 2.0 * mv * (pos + r) * (pos + r);
    }
    {   /* symmetrise, as 0.5 (M + M^T) */
        double *mats[4] = {g->A, g->B, g->D_f, g->E};
        for (int q = 0; q < 4; q++)
            for (int j = 0; j < N; j++)
                for (int k = j + 1; k < N; k++) {
                    const double s = 0.5 * (mats[q][j * N + k] + mats[q][k * N + j]);
                    mats[q][j * N + k] = mats[q][k * N + j] = s;
                }
    }
    {   /* Phi[j, i] = phi_j'(l2i) - phi_j'(l1i) (Eq. 63), c per patch (Eq. 11) */
        const double c = sasa_actuator_constant(p);
        for (int i = 0; i < np; i++) {
            sasa_dphi(p->patch_end[i], N, l, dphi);
            sasa_dphi(p->patch_start[i], N, l, ddphi);
            for (int j = 0; j < N; j++) g->Phi[j * np + i] = dphi[j] - ddphi[j];
            g->c[i] = c;
        }
    }
    free(gx);
    return 0;
}
