/* The models whose outputs are functions of the communication time alone: SasaReference (the
 * desired attitude of sasa.trajectory, reference.c) and SasaVoltage (open-loop patch voltages,
 * voltage.c). Their model header (State, Derived) and the one function each model file defines;
 * profile.c is their model_build and model_step. */
#ifndef SASA_PROFILE_H
#define SASA_PROFILE_H

typedef struct {
    int evaluated;      /* outputs hold the profile at the current time (C has no empty struct) */
} State;

typedef struct {
    double omega;       /* 2 pi frequency [rad/s] */
} Derived;

struct ModelInstance;
/* the outputs at time t [s], from the parameters and inst->d (the model file) */
void profile_evaluate(struct ModelInstance *inst, double t);

#endif
