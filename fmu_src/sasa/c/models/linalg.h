/* Small dense linear algebra for the native FMUs (row-major, no BLAS/LAPACK: libm only). */
#ifndef SASA_LINALG_H
#define SASA_LINALG_H

/* C = A B, all n x n (C must not alias A or B) */
void sasa_matmul(int n, const double *A, const double *B, double *C);
/* solve A X = B in place by LU with partial pivoting: A (n x n) is overwritten by its factors,
 * B (n x nrhs) by X. Returns 0, or 1 if A is singular. */
int sasa_lu_solve(int n, double *A, double *B, int nrhs);
/* Ainv = A^-1 (n x n); returns 0, or 1 if A is singular */
int sasa_inverse(int n, const double *A, double *Ainv);
/* E = exp(A), n x n: scaling and squaring with a Pade approximant of degree 3, 5, 7, 9 or 13,
 * the choice of degree and scaling of Al-Mohy & Higham 2009 (Algorithm 5.1, with exact 1-norms of
 * the powers, as scipy.linalg.expm since scipy 1.9), which avoids the overscaling of Higham
 * 2005's choice for a badly scaled or non-normal A (the plant's step matrices, the sampled
 * controller's prediction). Returns 0, 1 if A is not finite, 2 if out of memory. */
int sasa_expm_ah2009(int n, const double *A, double *E);



/* P = A^+ (n x m) of A (m x n, m >= n) of full column rank, by Householder QR: A = Q R,
 * A^+ = R^-1 Q^T. Returns 0, or 1 if A is rank deficient (|R_ii| <= m eps max|R_jj|). */
int sasa_pinv_full_column_rank(int m, int n, const double *A, double *P);
#endif
