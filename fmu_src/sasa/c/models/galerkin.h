/* The composite beam (paper Eqs. 3-12) and its Galerkin discretisation (Eqs. 55, 59, 63) in C:
 * the port of sasa.beam and sasa.galerkin used by the native SasaPlant and SasaController. */
#ifndef SASA_GALERKIN_H
#define SASA_GALERKIN_H

#include <stddef.h>

#define SASA_MAX_PATCHES 16
#define SASA_MAX_MASSES 64

/* sasa.params.SasaParams (SI units) */
typedef struct {
    double l, w, t_b, t_p, E_b, E_p, rho_b, rho_p, d31, r, J_theta, mu, V_max;
    int n_patch;
    double patch_start[SASA_MAX_PATCHES], patch_end[SASA_MAX_PATCHES];
    int n_mass;                 /* point masses with mass > 0 */
    double mass_pos[SASA_MAX_MASSES], mass[SASA_MAX_MASSES];
    double m_b_override;        /* 0: rho_b w t_b */
    int literal;                /* actuator reading: 0 composite, 1 literal */
    double bearing_friction;
} SasaParams;

/* The matrices of sasa.model.StructuralModel for N functions and n_patch patches (row-major) */
typedef struct {
    int N, n_patch;
    double *A, *B, *D_f, *E;    /* N x N */
    double *C;                  /* N */
    double *Phi;                /* N x n_patch, Eq. 63 */
    double *c;                  /* n_patch, actuator constant per patch [N m/V] */
    double J0;
} GalerkinModel;

/* Fill p from the model-parameter variables of a ModelData v (plant and controller share them;
 * markers with mass 0 are no point masses, as in sasa.fmi.shells.model_params_from) */
#define SASA_PARAMS_FROM(p, v) do {                                                        \
        (p).l = (v).l; (p).w = (v).w; (p).t_b = (v).t_b; (p).t_p = (v).t_p;                \
        (p).E_b = (v).E_b; (p).E_p = (v).E_p; (p).rho_b = (v).rho_b; (p).rho_p = (v).rho_p; \
        (p).d31 = (v).d31; (p).r = (v).r; (p).J_theta = (v).J_theta; (p).mu = (v).mu;      \
        (p).V_max = (v).V_max; (p).n_patch = N_PATCH;                                       \
        for (int i_ = 0; i_ < N_PATCH; i_++) {                                              \
            (p).patch_start[i_] = (v).patch_start[i_]; (p).patch_end[i_] = (v).patch_end[i_]; \
        }                                                                                   \
        (p).n_mass = 0;                                                                     \
        for (int k_ = 0; k_ < N_MARK; k_++)                                                 \
            if ((v).marker_mass[k_] > 0) {                                                  \
                (p).mass_pos[(p).n_mass] = (v).marker_position[k_];                         \
                (p).mass[(p).n_mass++] = (v).marker_mass[k_];                               \
            }                                                                               \
        (p).m_b_override = (v).m_b; (p).literal = (v).actuator_reading == 1;                \
        (p).bearing_friction = (v).bearing_friction;                                        \
    } while (0)

/* The cross-field checks of model_params_from and SasaParams.__post_init__ (the per-variable
 * ranges are checked before): 0 and msg untouched, or 1 and "invalid parameter ...: allowed ..."
 * in msg. marker_position holds all M marker positions. */
int sasa_params_check(const SasaParams *p, const double *marker_position, int M, char *msg, size_t len);

/* phi_j(x), phi_j'(x), phi_j''(x), j = 1..N (Eq. 55 and its derivatives) */
void sasa_phi(double x, int N, double l, double *out);
void sasa_dphi(double x, int N, double l, double *out);
void sasa_ddphi(double x, int N, double l, double *out);

double sasa_neutral_axis(const SasaParams *p);               /* h_n, Eq. 5 */
double sasa_actuator_constant(const SasaParams *p);          /* c, Eq. 11 (docs/model.md section 3) */
double sasa_outer_fibre_distance(const SasaParams *p, double x);

/* Assemble the Galerkin matrices (sasa.galerkin.galerkin_model); the arrays of g must hold their
 * sizes. Returns 0, or 1 if out of memory. */
int sasa_galerkin(const SasaParams *p, GalerkinModel *g);

/* Gauss-Legendre nodes and weights on [-1, 1], ascending (numpy.polynomial.legendre.leggauss) */
void sasa_gauss_legendre(int n, double *x, double *w);

#endif
