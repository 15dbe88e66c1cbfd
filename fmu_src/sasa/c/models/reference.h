/* SasaReference: desired attitude theta_d(t) and its first two derivatives (sasa.trajectory). */
#ifndef SASA_REFERENCE_H
#define SASA_REFERENCE_H

typedef struct {
    int evaluated;      /* outputs hold the profile at the current time (C has no empty struct) */
} State;

typedef struct {
    double omega;       /* 2 pi frequency [rad/s] */
} Derived;

#endif
