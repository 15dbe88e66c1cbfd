/* SasaVoltage: open-loop patch voltages (step or sine). */
#ifndef SASA_VOLTAGE_H
#define SASA_VOLTAGE_H

typedef struct {
    int evaluated;      /* outputs hold the profile at the current time (C has no empty struct) */
} State;

typedef struct {
    double omega;       /* 2 pi frequency [rad/s] */
} Derived;

#endif
