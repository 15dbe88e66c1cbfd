/* The symmetric and the generalized symmetric-definite eigenproblems in C (libm only): the
 * port of scipy.linalg.eigh(A, E) that sasa.fem.modal_truncation uses, for the native SasaPlant. */
#ifndef SASA_EIGEN_H
#define SASA_EIGEN_H

/* All eigenvalues d (ascending) and orthonormal eigenvectors of the symmetric n x n matrix V
 * (row-major; overwritten by the eigenvectors, column j for d[j]): Householder reduction to
 * tridiagonal form and the implicit QL iteration (tred2 and tql2 of EISPACK, Wilkinson &
 * Reinsch 1971, in the form of JAMA). e is workspace of n doubles. Returns 0, or 1 if the QL
 * iteration does not converge. */
int sasa_sym_eigen(int n, double *V, double *d, double *e);

/* The K largest eigenvalues lam (descending) of A u = lam E u, A symmetric and E symmetric
 * positive definite (n x n, row-major), and their eigenvectors as the columns of U (n x K,
 * row-major), normalised u^T E u = 1: the Cholesky reduction E = L L^T, the symmetric problem of
 * L^-1 A L^-T (sasa_sym_eigen) and u = L^-T v, as LAPACK's dsygv, with the reduction and the back
 * substitution in long double (extended precision where the compiler has it, x86-64: a 64-bit
 * mantissa). Returns 0, 1 if E is not positive definite, 2 if the iteration does not converge,
 * 3 if out of memory. */
int sasa_gen_eigen_largest(int n, const double *A, const double *E, int K, double *lam, double *U);

#endif
