/* The Hermite cubic finite-element beam and its modal truncation in C: the port of sasa.fem
 * (fem_model, modal_truncation) used by the native SasaPlant with discretisation = fem. */
#ifndef SASA_FEM_H
#define SASA_FEM_H

#include "galerkin.h"

#define SASA_FEM_MAX_ELEMENTS 500   /* fem_elements of the native plant: 2 .. this */

/* sasa.fem.fem_model of one beam: n = 2 n_nodes - 2 coordinates (nodal w, w' of the non-root
 * nodes), matrices row-major n x n; Phi n x n_patch */
typedef struct {
    int n_nodes, n;
    double *x;                  /* node positions [m], n_nodes */
    double *A, *B, *D_f, *E;    /* Eq. 59 */
    double *C;                  /* n */
    double *Phi;                /* n x n_patch, Eq. 63 */
    double c[SASA_MAX_PATCHES]; /* actuator constant per patch [N m/V] (Eq. 11) */
    double J0;                  /* J_theta + 2 int m_R (x + r)^2 [kg m^2] */
} SasaFem;

/* Assemble the model of p with about n_elements elements (1 <= n_elements <= SASA_FEM_MAX_ELEMENTS);
 * nodes at every patch end and point mass. Returns 0, or 1 if out of memory (f then holds nothing
 * to free). */
int sasa_fem_model(const SasaParams *p, int n_elements, SasaFem *f);
void sasa_fem_free(SasaFem *f);

/* Row of the global Hermite basis (derivative deriv = 0, 1, 2) at x [m], root coordinates removed:
 * out[0..n) (sasa.fem._evaluate; at a node the element to the right is used) */
void sasa_fem_basis(const SasaFem *f, double x, int deriv, double *out);

/* sasa.fem.modal_truncation: the K lowest clamped modes U (n x K, row-major; U^T A U = I, each
 * column's tip deflection >= 0) and omega [rad/s] (ascending). Returns 0, 1 if E is not positive
 * definite, 2 if the eigen-iteration does not converge, 3 if out of memory. */
int sasa_fem_modes(const SasaFem *f, int K, double *U, double *omega);

#endif
