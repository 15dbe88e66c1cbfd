/* SasaRobustController: the robust law of sasa.robust.RobustLaw behind the shell logic of
 * sasa.fmi.robust_shell.RobustControllerLogic (robust.c). */
#ifndef SASA_ROBUST_H
#define SASA_ROBUST_H

/* The law discretised at one sample period T (RobustLaw.at_period), row-major: the reference
 * model z+ = Ar z + Gr (q0, q1, q2) (the exponential of the augmented 5 x 5 matrix), the
 * roll-off w+ = Af w + Bf e, e_f = Cf w + Df e, and the damping filter d+ = Ad d + Bd y,
 * Cd d + Dd y (Tustin, prewarped) */
typedef struct {
    double Ar[4], Gr[6];
    double Af[4], Bf[2], Cf[2], Df;
    double Ad[16], Bd[4], Cd[4], Dd;
} RobustDiscrete;

typedef struct {
    double z[2];            /* reference model r [rad], r' [rad/s] */
    double w[2];            /* roll-off */
    double x;               /* integrator [V] */
    double d[4];            /* damping filter */
    double period;          /* the period of m [s] (0: not discretised yet) */
    RobustDiscrete m;
    /* the sample held since the previous doStep, which the next doStep advances the states
     * with: theta [rad], eta [m], theta_d [rad], theta_d_dot [rad/s], theta_d_ddot
     * [rad/s^2]; held = 0 before the first doStep (nothing held: it takes the inputs then) */
    double held_theta, held_eta[N_FUN], held_ref[3];
    int held;
} State;

typedef struct {
    double g[N_PATCH];      /* static gains [rad/V] (sasa.robust.static_gains) */
    double signs[N_PATCH];  /* sign(g_i) on the driven patches, 0 elsewhere */
    double g_u;             /* sum over the driven patches of |g_i| [rad/V] */
    double ki;              /* bandwidth / g_u [V/(rad s)] */
    double slope_row[N_FUN]; /* Phi signs: y = slope_row eta [rad] (Galerkin slopes) */
    double first_mode;      /* the design model's first beam mode [rad/s] */
    double w_b;             /* damping_frequency, or first_mode for 0 [rad/s] */
} Derived;

/* RobustLaw.at_period's matrices at period T from the reference bandwidth wr, the roll-off
 * wf, zf (wf = 0: none), the damping band-pass wb, zb, phase ph and low-pass multiple mult
 * (0: none). Returns 0, 1 if an exponential or an inversion failed. */
int sasa_robust_discretise(double wr, double wf, double zf, double wb, double zb, double ph,
                           double mult, double T, RobustDiscrete *out);

/* Tustin (bilinear) discretisation s = alpha (z - 1)/(z + 1) of x' = A x + B u, y = C x (one
 * input, one output, no feedthrough; sasa.robust._tustin): Ad = M^-1 (alpha I + A),
 * Bd = 2 alpha M^-1 M^-1 B, Dd = C M^-1 B with M = alpha I - A (n x n, row-major; Cd = C).
 * Returns 0, or 1 if M is singular or n > 4. */
int sasa_tustin(int n, const double *A, const double *B, const double *C, double alpha,
                double *Ad, double *Bd, double *Dd);

#endif
