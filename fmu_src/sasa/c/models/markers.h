/* SasaMarkers: the sampled marker chain of Sec. V.B (Eq. 71 least squares, difference rates,
 * low-pass, latency), noise-free (the noise is fixed at build, see markers.c). */
#ifndef SASA_MARKERS_H
#define SASA_MARKERS_H

#define MARKERS_MAX_LATENCY 1000      /* the latency parameter's range (interface.py) */
#define MARKERS_Z (1 + N_FUN)         /* a raw sample [theta, eta] */
#define MARKERS_OUT (2 + 2 * N_FUN)   /* a published estimate [theta, theta_dot, eta, eta_dot] */

typedef struct {
    double t0;                        /* the start time: samples at t0 + k T_s */
    int stepped;                      /* a doStep happened (the start sample is then final) */
    int n_samples;
    int has_prev;
    double prev[MARKERS_Z];           /* last raw [theta, eta] */
    double rate[MARKERS_Z];           /* filtered [theta_dot, eta_dot] */
    int buf_start, buf_count;         /* ring buffer of the last latency + 1 estimates */
    double buffer[(MARKERS_MAX_LATENCY + 1) * MARKERS_OUT];
} State;

typedef struct {
    double H_pinv[N_FUN * (N_MARK > 0 ? N_MARK : 1)];   /* (H)^+, H[k, j] = phi_j(l_vk) (Eq. 71) */
    double a;                         /* low-pass coefficient exp(-omega_c T_s), 0: no filter */
} Derived;

#endif
