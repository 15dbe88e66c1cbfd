/* SasaIntegralController: the sampled integral baseline of sasa.baseline.IntegralBaseline behind
 * the shell logic of sasa.fmi.integral_shell.IntegralControllerLogic (integral.c). */
#ifndef SASA_INTEGRAL_H
#define SASA_INTEGRAL_H

typedef struct {
    double f;               /* prefilter output [rad] */
    double x;               /* integrator [V] (before polarity) */
    int has_last;           /* a sample was taken (doStep) */
    double last_theta_d, last_theta;   /* the inputs of the last sample [rad] */
    double last_V;          /* its voltage [V] */
    int last_saturated;
} State;

typedef struct {
    double p;               /* exp(-prefilter sample_period) */
    double k;               /* ki sample_period [V/rad] */
} Derived;

#endif
