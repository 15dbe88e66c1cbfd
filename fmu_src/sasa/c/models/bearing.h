/* Coulomb friction with stiction in the bus bearing, the stick/slip switching model of
 * sasa.friction (line for line): a stuck bus (theta_dot = 0) takes the held bus's substep (the
 * clamped model's) while the holding torque at its end is at most the breakaway torque; otherwise
 * the frictionless substep plus the response r tau to the Coulomb torque held over it,
 * r = hs phi_1(hs L) [0; M0^-1 e1], tau solved implicitly on the rate at the substep's end (the
 * stopping torque -theta_dot_free / r_bus if it is at most the Coulomb torque in size: theta_dot
 * = 0 exactly; else the Coulomb torque against theta_dot_free, and the invariant z1 + b theta,
 * Eq. 30, at its frictionless value plus tau hs). Included by modal_plant.c. */
#ifndef SASA_BEARING_H
#define SASA_BEARING_H

#include <math.h>

/* I = m11 theta_dot + 2 C . eta_dot + b theta, m11 = J0 + 2 eta^T S eta
 * (sasa.dynamics.momentum_invariant); sets *m11 */
static double sasa_bearing_invariant(int n, const double *S, const double *twoC, double J0, double b,
                                     const double *y, double *m11)
{
    const double *eta = y + 1, *etad = y + n + 2;
    double q = 0.0, c = 0.0;
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        for (int j = 0; j < n; j++) s += S[i * n + j] * eta[j];
        q += eta[i] * s;
    }
    for (int i = 0; i < n; i++) c += twoC[i] * etad[i];
    *m11 = J0 + 2.0 * q;
    return *m11 * y[n + 1] + c + b * y[0];
}

/* r = P1[:, n + 1:] Minv_t (sasa.friction.torque_response; P1 row-major m x m, m = 2 n + 2) */
static void sasa_bearing_response(int n, const double *P1, const double *Minv_t, double *r)
{
    const int m = 2 * n + 2, n1 = n + 1;
    for (int i = 0; i < m; i++) {
        double s = 0.0;
        for (int j = 0; j < n1; j++) s += P1[i * m + n1 + j] * Minv_t[j];
        r[i] = s;
    }
}

/* tau_h = 2 C . eta_ddot, the torque holding the bus at rest in y (theta_dot = 0) under V, with
 * eta_ddot = (L_held y) + Bacc_held V, the held bus's linear part and forcing (row-major, m x m
 * and (n + 1) x p; sasa.friction.holding_torque) */
static double sasa_bearing_holding(int n, int p, const double *L_held, const double *Bacc_held,
                                   const double *twoC, const double *y, const double *V)
{
    const int m = 2 * n + 2, n1 = n + 1;
    double tau = 0.0;
    for (int i = 1; i < n1; i++) {
        double a = 0.0;
        for (int j = 0; j < m; j++) a += L_held[(n1 + i) * m + j] * y[j];
        for (int q = 0; q < p; q++) a += Bacc_held[i * p + q] * V[q];
        tau += twoC[i - 1] * a;
    }
    return tau;
}

/* the end u of a slipping substep (in: the frictionless substep) with the Coulomb torque's
 * response r tau (sasa.friction.slip_torque and slip) */
static void sasa_bearing_slip(int n, const double *S, const double *twoC, double J0, double b,
                              const double *r, double hs, double coulomb, double *u)
{
    const int m = 2 * n + 2;
    const double stop = -u[n + 1] / r[n + 1];
    const int stops = fabs(stop) <= coulomb;
    const double tau = stops ? stop : -copysign(coulomb, u[n + 1]);
    double m11, target = 0.0;
    if (!stops) target = sasa_bearing_invariant(n, S, twoC, J0, b, u, &m11) + tau * hs;
    for (int i = 0; i < m; i++) u[i] += r[i] * tau;
    if (stops) {
        u[n + 1] = 0.0;
    } else {
        const double I = sasa_bearing_invariant(n, S, twoC, J0, b, u, &m11);
        u[n + 1] += (target - I) / m11;
    }
}

#endif
