/* SasaController: the SASA control law (paper Eqs. 34-35, 63-67) with its states eta_r, eta_r_dot. */
#ifndef SASA_CONTROLLER_H
#define SASA_CONTROLLER_H

#define CTRL_NIN (2 * N_FUN + 5)    /* theta, theta_dot, eta, eta_dot, theta_d, theta_d_dot, theta_d_ddot */

typedef struct {
    double eta_r[N_FUN], eta_r_dot[N_FUN];   /* reference beam motion (Eq. 66), start at 0 */
    int has_last;                            /* inputs held for advance() */
    int held_current;                        /* the held inputs are the current input values */
    double last[CTRL_NIN];                   /* the held inputs, in the order above */
} State;

typedef struct {
    double S[N_FUN * N_FUN];                 /* A - B */
    double twoC[N_FUN], C_pinv[N_FUN];       /* 2C and its Moore-Penrose inverse */
    double twoA[N_FUN * N_FUN], twoE[N_FUN * N_FUN], KxiDf[N_FUN * N_FUN];
    double twoA_Cpinv[N_FUN];                /* 2A (2C)^+ */
    double allocation[N_PATCH * N_FUN];      /* (2 Phi_a diag(c_a))^+ on the driven rows (Eqs. 63-65) */
    double J0, l, mu;
} Derived;

#endif
