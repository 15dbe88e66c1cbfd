/* SasaController: the SASA control law (paper Eqs. 34-35, 63-67) with its states eta_r, eta_r_dot,
 * and its sampled-data realisation (sample_period != 0, sasa.sampled, controller.c). */
#ifndef SASA_CONTROLLER_H
#define SASA_CONTROLLER_H

#define CTRL_NIN (2 * N_FUN + 5)    /* theta, theta_dot, eta, eta_dot, theta_d, theta_d_dot, theta_d_ddot */
#define CTRL_NY (2 * N_FUN + 2)     /* the model's state y = [theta, eta, theta_dot, eta_dot] */
/* the sampled prediction's state x = [y, eta_r_dot, eta_r, d (3), int V, int tau] and the
 * open-loop propagation's state z = [y, d (3), V held] (sasa.sampled.SampledController) */
#define SAMPLED_NX (CTRL_NY + 3 * N_FUN + 3 + N_PATCH)
#define SAMPLED_NZ (CTRL_NY + 3 + N_PATCH)

/* one sample of the sampled-data realisation (sasa.sampled.SampledOutput without eta_r,
 * eta_r_dot, which become the states) */
typedef struct {
    double V[N_PATCH], V_ls[N_PATCH], tau[N_FUN];
    double theta_r_dot, s_theta, lyapunov;
    int saturated;
} Sample;

typedef struct {
    double eta_r[N_FUN], eta_r_dot[N_FUN];   /* reference beam motion (Eq. 66), start at 0 */
    int has_last;                            /* inputs held for advance() */
    int held_current;                        /* the held inputs are the current input values */
    double last[CTRL_NIN];                   /* the held inputs, in the order above */
    /* sample_period > 0 (SampledController state; its eta_r, eta_r_dot are the two above) */
    int has_V_held;                          /* a voltage is held (a sample was taken) */
    double V_held[N_PATCH];                  /* the last sample's V, held by the plant */
    int has_sample;                          /* the last sample and its inputs are valid */
    double sample_inputs[CTRL_NIN];          /* the inputs the last sample was taken from */
    Sample sample;
    int has_y_model;                         /* the internal model's state is set (a sample) */
    double y_model[CTRL_NY];                 /* the internal model's plant state (hold "model") */
    double period;                           /* the realisation's period T (0: the continuous law;
                                                sample_period < 0: the step, from the first doStep) */
    int delay;                               /* periods of delay of the next sample (0 or 1) */
    int has_V_before;                        /* sample_delay = 2: the output before the last */
    double V_before[N_PATCH];
} State;

typedef struct {
    double S[N_FUN * N_FUN];                 /* A - B */
    double twoC[N_FUN], C_pinv[N_FUN];       /* 2C and its Moore-Penrose inverse */
    double twoA[N_FUN * N_FUN], twoE[N_FUN * N_FUN], KxiDf[N_FUN * N_FUN];
    double twoA_Cpinv[N_FUN];                /* 2A (2C)^+ */
    double allocation[N_PATCH * N_FUN];      /* (2 Phi_a diag(c_a))^+ on the driven rows (Eqs. 63-65) */
    double J0, l, mu;
    /* sample_period > 0: the controller's model's equations of motion (sasa.dynamics.
     * EquationsOfMotion) and the exponential-Euler matrices of sasa.sampled */
    double M0inv[(N_FUN + 1) * (N_FUN + 1)]; /* M(0)^-1 (Eq. 56) */
    double w[N_FUN + 1];                     /* M(0)^-1 e1 (Sherman-Morrison vector) */
    double G[N_FUN * N_PATCH];               /* 2 Phi diag(c), force per volt (Eq. 63) */
    double b;                                /* bearing friction */
    double Mcl[SAMPLED_NX * SAMPLED_NX];     /* Jacobian at rest of the closed-loop prediction */
    double Ecl[SAMPLED_NX * SAMPLED_NX], Pcl[SAMPLED_NX * SAMPLED_NX];   /* e^{Mh}, h phi1(Mh) */
    double Mol[SAMPLED_NZ * SAMPLED_NZ];     /* Jacobian at rest of the open-loop propagation */
    double Eol[SAMPLED_NZ * SAMPLED_NZ], Pol[SAMPLED_NZ * SAMPLED_NZ];
    double cB_pinv[N_PATCH];                 /* (c Bd)^+ on the driven patches (theta landing) */
    double matrices_period;                  /* the period of Ecl, Pcl, Eol, Pol, cB_pinv (0: none) */
} Derived;

#endif
