/* The Hermite cubic finite-element beam (port of sasa.fem.fem_model, the truth model of
 * docs/model.md section 4, paper Eq. 21 in the weak form) and its modal truncation
 * (sasa.fem.modal_truncation), for the native SasaPlant. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "eigen.h"
#include "fem.h"

#define GAUSS_POINTS 5     /* per element: exact for polynomials of degree <= 9 (sasa.fem) */

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static int sort_unique(double *v, int n)    /* numpy.unique: sorted, exact duplicates removed */
{
    int k = 0;
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    for (int i = 0; i < n; i++)
        if (k == 0 || v[i] != v[k - 1]) v[k++] = v[i];
    return k;
}

/* Hermite cubic shape functions (w_a, w'_a, w_b, w'_b) at s in [0, 1] on an element of length h,
 * or their x-derivative of order deriv (sasa.fem._hermite) */
static void hermite(double s, double h, int deriv, double N[4])
{
    const double s2 = s * s, s3 = s2 * s;
    if (deriv == 0) {
        N[0] = 1 - 3 * s2 + 2 * s3; N[1] = h * (s - 2 * s2 + s3); N[2] = 3 * s2 - 2 * s3; N[3] = h * (s3 - s2);
    } else if (deriv == 1) {
        N[0] = (-6 * s + 6 * s2) / h; N[1] = 1 - 4 * s + 3 * s2; N[2] = (6 * s - 6 * s2) / h; N[3] = 3 * s2 - 2 * s;
    } else {
        N[0] = (-6 + 12 * s) / (h * h); N[1] = (-4 + 6 * s) / h; N[2] = (6 - 12 * s) / (h * h); N[3] = (6 * s - 2) / h;
    }
}

/* the node positions of sasa.fem._mesh: every patch end and point mass is a node, the rest as
 * uniform as possible; returns the node count, nodes written to x (room for the caller's bound) */
static int mesh(const SasaParams *p, int n_elements, double *x)
{
    const double l = p->l, tol = 1e-12 * l, h_target = l / n_elements;
    double cuts[2 + 2 * SASA_MAX_PATCHES + SASA_MAX_MASSES], kept[2 + 2 * SASA_MAX_PATCHES + SASA_MAX_MASSES];
    int nc = 0, nk = 0, nx = 0;
    cuts[nc++] = 0.0;
    cuts[nc++] = l;
    for (int i = 0; i < p->n_patch; i++) { cuts[nc++] = p->patch_start[i]; cuts[nc++] = p->patch_end[i]; }
    for (int k = 0; k < p->n_mass; k++) cuts[nc++] = p->mass_pos[k];
    nc = sort_unique(cuts, nc);
    for (int i = 0; i < nc; i++)
        if (i == 0 || cuts[i] - cuts[i - 1] > tol) kept[nk++] = cuts[i];
    kept[nk - 1] = l;
    for (int q = 0; q + 1 < nk; q++) {
        const double a = kept[q], b = kept[q + 1];
        int cnt = (int)rint((b - a) / h_target);
        double step;
        if (cnt < 1) cnt = 1;
        step = (b - a) / cnt;                  /* numpy.linspace(a, b, cnt + 1)[:-1] */
        for (int i = 0; i < cnt; i++) x[nx++] = i * step + a;
    }
    x[nx++] = l;
    return nx;
}

/* the upper bound of mesh()'s node count */
static int mesh_bound(const SasaParams *p, int n_elements)
{
    return n_elements + 2 * (2 + 2 * p->n_patch + p->n_mass) + 2;
}

static int nearest_node(const double *x, int nn, double pos)    /* numpy.argmin(|x - pos|) */
{
    int best = 0;
    for (int i = 1; i < nn; i++)
        if (fabs(x[i] - pos) < fabs(x[best] - pos)) best = i;
    return best;
}

void sasa_fem_free(SasaFem *f)
{
    free(f->x);
    memset(f, 0, sizeof *f);
}

int sasa_fem_model(const SasaParams *p, int n_elements, SasaFem *f)
{
    const double l = p->l, r = p->r;
    const double mb = p->m_b_override > 0 ? p->m_b_override : p->rho_b * p->w * p->t_b;  /* Eq. 3 */
    const double mp = p->rho_p * p->w * p->t_p;
    const double c_act = sasa_actuator_constant(p);
    double edges[2 * SASA_MAX_PATCHES + 2], seg_mass[2 * SASA_MAX_PATCHES + 1], seg_EI[2 * SASA_MAX_PATCHES + 1];
    double gs[GAUSS_POINTS], gw[GAUSS_POINTS];
    double *x, *Pb, *seg_int;
    int nn, ne, n, nedge = 0, pm_node[SASA_MAX_MASSES];
    size_t nsq;
    memset(f, 0, sizeof *f);
    x = malloc(sizeof(double) * (size_t)mesh_bound(p, n_elements));
    if (x == NULL) return 1;
    nn = mesh(p, n_elements, x);
    ne = nn - 1;
    n = 2 * nn - 2;
    nsq = (size_t)n * n;
    {   /* one block: x, then the matrices, then the element work arrays */
        double *blk = realloc(x, sizeof(double) * ((size_t)nn + 4 * nsq + n + (size_t)n * p->n_patch + 2 * (size_t)ne));
        if (blk == NULL) { free(x); return 1; }
        x = blk;
    }
    f->x = x; f->n_nodes = nn; f->n = n;
    f->A = x + nn; f->B = f->A + nsq; f->D_f = f->B + nsq; f->E = f->D_f + nsq;
    f->C = f->E + nsq; f->Phi = f->C + n;
    Pb = f->Phi + (size_t)n * p->n_patch; seg_int = Pb + ne;
    memset(f->A, 0, sizeof(double) * (4 * nsq + n + (size_t)n * p->n_patch));

    /* the layout (sasa.beam.beam_layout): segments between patch ends, mass and rigidity */
    edges[nedge++] = 0.0;
    edges[nedge++] = l;
    for (int i = 0; i < p->n_patch; i++) { edges[nedge++] = p->patch_start[i]; edges[nedge++] = p->patch_end[i]; }
    nedge = sort_unique(edges, nedge);
    {
        const double hn = sasa_neutral_axis(p), w = p->w, tb = p->t_b, tp = p->t_p;
        const double db = tp + tb / 2 - hn, dp = hn - tp / 2;
        const double Ib = w * tb * tb * tb / 12 + w * tb * db * db, Ip = w * tp * tp * tp / 12 + w * tp * dp * dp;
        const double EI_t = p->E_b * Ib + p->E_p * Ip;                      /* Eq. 6 */
        const double EI_b = p->E_b * p->w * p->t_b * p->t_b * p->t_b / 12.0;  /* Eq. 7 */
        for (int k = 0; k + 1 < nedge; k++) {
            const double mid = 0.5 * (edges[k] + edges[k + 1]);
            int on = 0;
            for (int i = 0; i < p->n_patch; i++) on |= p->patch_start[i] <= mid && mid <= p->patch_end[i];
            seg_mass[k] = on ? mb + mp : mb;        /* Eq. 4 without point masses */
            seg_EI[k] = on ? EI_t : EI_b;
        }
    }
    for (int k = 0; k < p->n_mass; k++) pm_node[k] = nearest_node(x, nn, p->mass_pos[k]);

    /* centrifugal tension p(x) = int_x^l m_R(s)(r + s) ds (B of Eq. 59): P_b[e] just left of x_b */
#define F_(z) (r * (z) + 0.5 * (z) * (z))
    for (int e = 0; e < ne; e++) {
        const double xm = 0.5 * (x[e] + x[e + 1]);
        int s = 0;
        while (s + 1 < nedge - 1 && edges[s + 1] <= xm) s++;
        seg_int[e] = seg_mass[s] * (F_(x[e + 1]) - F_(x[e]));
    }
    {
        double acc = 0.0;
        Pb[ne - 1] = 0.0;
        for (int e = ne - 1; e > 0; e--) { acc += seg_int[e]; Pb[e - 1] = acc; }
    }
    for (int k = 0; k < p->n_mass; k++)
        for (int e = 0; e < pm_node[k]; e++) Pb[e] += p->mass[k] * (r + p->mass_pos[k]);

    sasa_gauss_legendre(GAUSS_POINTS, gs, gw);
    {
        double jb = 0.0;
        for (int e = 0; e < ne; e++) {
            const double xa = x[e], xb = x[e + 1], h = xb - xa, xm = 0.5 * (xa + xb);
            double Me[16] = {0}, De[16] = {0}, Be[16] = {0}, Ke[16], Ce[4] = {0}, sc[4];
            static const double K0[16] = {12, 6, -12, 6, 6, 4, -6, 2, -12, -6, 12, -6, 6, 2, -6, 4};
            int s = 0, dof[4];
            while (s + 1 < nedge - 1 && edges[s + 1] <= xm) s++;
            const double m_e = seg_mass[s], EI_e = seg_EI[s];
            for (int g = 0; g < GAUSS_POINTS; g++) {
                const double sg = 0.5 * (gs[g] + 1.0), wq = 0.5 * gw[g] * h, xq = xa + h * sg;
                const double pq = Pb[e] + m_e * (F_(xb) - F_(xq));
                double N0[4], N1[4];
                hermite(sg, h, 0, N0);
                hermite(sg, h, 1, N1);
                for (int i = 0; i < 4; i++) {
                    for (int j = 0; j < 4; j++) {
                        Me[i * 4 + j] += wq * m_e * N0[i] * N0[j];       /* int m_R N N^T (Eq. 59, A) */
                        De[i * 4 + j] += wq * N0[i] * N0[j];             /* int N N^T (Eq. 59, D_f) */
                        Be[i * 4 + j] += wq * pq * N1[i] * N1[j];        /* int p N' N'^T (Eq. 59, B) */
                    }
                    Ce[i] += wq * m_e * (xq + r) * N0[i];                /* int m_R (x + r) N (Eq. 59, C) */
                }
                jb += wq * m_e * (xq + r) * (xq + r);
            }
            /* int EI N'' N''^T (Eq. 59, E) in closed form: EI is constant per element */
            sc[0] = 1.0; sc[1] = h; sc[2] = 1.0; sc[3] = h;
            for (int i = 0; i < 4; i++)
                for (int j = 0; j < 4; j++) Ke[i * 4 + j] = EI_e / (h * h * h) * K0[i * 4 + j] * sc[i] * sc[j];
            for (int i = 0; i < 4; i++)         /* exactly symmetric */
                for (int j = i + 1; j < 4; j++) {
                    double *mats[4] = {Me, De, Ke, Be};
                    for (int q = 0; q < 4; q++) {
                        const double v = 0.5 * (mats[q][i * 4 + j] + mats[q][j * 4 + i]);
                        mats[q][i * 4 + j] = mats[q][j * 4 + i] = v;
                    }
                }
            /* assembly into the reduced coordinates: the root node is clamped (w_0 = w'_0 = 0) */
            for (int i = 0; i < 4; i++) dof[i] = 2 * e + i - 2;
            for (int i = 0; i < 4; i++) {
                if (dof[i] < 0) continue;
                for (int j = 0; j < 4; j++) {
                    const size_t at = (size_t)dof[i] * n + dof[j];
                    if (dof[j] < 0) continue;
                    f->A[at] += Me[i * 4 + j];
                    f->D_f[at] += De[i * 4 + j];
                    f->E[at] += Ke[i * 4 + j];
                    f->B[at] += Be[i * 4 + j];
                }
                f->C[dof[i]] += Ce[i];
            }
        }
        for (int k = 0; k < p->n_mass; k++) {       /* m_v N(x_v) N(x_v)^T (Eq. 4 point terms) */
            const int dw = 2 * pm_node[k] - 2;
            const double xv = p->mass_pos[k], mv = p->mass[k];
            if (dw >= 0) {
                f->A[(size_t)dw * n + dw] += mv;
                f->C[dw] += mv * (xv + r);
            }
            jb += mv * (xv + r) * (xv + r);
        }
        f->J0 = p->J_theta + 2.0 * jb;              /* J_0 = J_theta + 2 int m_R (x + r)^2 (Eq. 59) */
    }
#undef F_
    /* Phi[:, i] = psi'(l2_i) - psi'(l1_i): patch ends are nodes, slope unit vectors (Eq. 63) */
    for (int i = 0; i < p->n_patch; i++) {
        const double pos[2] = {p->patch_end[i], p->patch_start[i]}, sign[2] = {1.0, -1.0};
        for (int q = 0; q < 2; q++) {
            const int node = nearest_node(x, nn, pos[q]);
            if (node > 0) f->Phi[(size_t)(2 * node - 1) * p->n_patch + i] += sign[q];
        }
        f->c[i] = c_act;
    }
    return 0;
}

void sasa_fem_basis(const SasaFem *f, double x, int deriv, double *out)
{
    const int ne = f->n_nodes - 1;
    const double l = f->x[ne];
    int e = 0;
    double N[4], h;
    if (x < 0.0) x = 0.0;
    if (x > l) x = l;
    while (e + 1 < ne && f->x[e + 1] <= x) e++;     /* searchsorted(right) - 1, clipped */
    h = f->x[e + 1] - f->x[e];
    hermite((x - f->x[e]) / h, h, deriv, N);
    memset(out, 0, sizeof(double) * f->n);
    for (int i = 0; i < 4; i++) {
        const int g = 2 * e + i - 2;
        if (g >= 0) out[g] = N[i];
    }
}

int sasa_fem_modes(const SasaFem *f, int K, double *U, double *omega)
{
    const int n = f->n;
    double *lam = malloc(sizeof(double) * (size_t)K);
    int status;
    if (lam == NULL) return 3;
    /* the K lowest of E u = omega^2 A u as the K largest of A u = omega^-2 E u: the inverse form
     * is far better conditioned for the low modes (sasa.fem._clamped_modes) */
    status = sasa_gen_eigen_largest(n, f->A, f->E, K, lam, U);
    if (status == 0)
        for (int q = 0; q < K; q++) {
            const double sl = sqrt(lam[q]);
            /* U^T E U = diag(1/lam), so U^T A U = I; the tip deflection is the coordinate n - 2 */
            const double sign = U[(size_t)(n - 2) * K + q] / sl < 0 ? -1.0 : 1.0;
            omega[q] = 1.0 / sl;
            for (int i = 0; i < n; i++) U[(size_t)i * K + q] = U[(size_t)i * K + q] / sl * sign;
        }
    free(lam);
    return status;
}
