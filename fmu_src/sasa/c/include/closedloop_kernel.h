/* The one declaration of the continuous closed loop's right-hand side (kernel/closedloop_kernel.c,
 * compiled by sasa.closedloop_kernel; the ctypes mirrors are sasa.closedloop_kernel's ClosedLoop
 * and SIGNATURES, which tests/test_ctypes_mirrors.py compares with this file). Every matrix is
 * row-major, as sasa.closedloop.ClosedLoopODE holds it. */
#ifndef SASA_CLOSEDLOOP_KERNEL_H
#define SASA_CLOSEDLOOP_KERNEL_H

typedef struct {
    int n;                 /* plant beam coordinates */
    int N;                 /* controller coordinates */
    int p;                 /* patch voltages */
    int identity;          /* 1: the controller measures eta itself (P unused) */
    const double *P;       /* N x n: plant coordinates to the controller's */
    double lam;            /* lambda_theta [1/s] (Eqs. 34-35) */
    double Kl;             /* K_theta l */
    double J0c;            /* the controller model's J0 [kg m^2] */
    double V_max;          /* patch voltage limit [V] */
    double b;              /* bearing friction [N m s/rad] */
    double w0;             /* w[0] of the Sherman-Morrison update */
    const double *Sc;      /* N x N, the controller model's S */
    const double *Cp;      /* N, Eq. 66's right inverse */
    const double *aC;      /* p, allocation x 2C */
    const double *aT;      /* p, allocation x 2A C^+ */
    const double *aS;      /* p x N, allocation x S */
    const double *Kz;      /* p x m, the linear part of V_ls over z */
    const double *Sp;      /* n x n, the plant model's S */
    const double *G;       /* n x p, beam forces per volt */
    const double *Ez;      /* n x m, 2E (eta + mu eta_dot) over z */
    const double *m0col;   /* n + 1, M0^-1 e1 */
    const double *m0rest;  /* (n + 1) x n, M0^-1 on the beam forces */
    const double *w;       /* n + 1, the Sherman-Morrison vector */
} sasa_closed_loop;

/* dz/dt (m = 2 n + 2 + 2 N) at the command (theta_d, theta_d_dot, theta_d_ddot) = (d, dd, ddd) */
int sasa_closed_loop_rhs(const sasa_closed_loop *c, double d, double dd, double ddd,
                         const double *z, double *out);

#endif
