/* SasaVoltage: V_i = a_i u(t - t0) (profile 0, step) or a_i sin(2 pi f (t - t0)) for t >= t0
 * (profile 1, sine), 0 V before t0; evaluated at the current communication time, in the order of
 * the operations of sasa.fmi.shells.VoltageLogic (bit-identical). */
#include <math.h>

#include "sasa_model.h"

void profile_evaluate(ModelInstance *inst, double t)
{
    ModelData *v = &inst->x.v;
    for (int i = 0; i < N_PATCH; i++) {
        if (t < v->start_time) v->V[i] = 0.0;
        else if (v->profile == 0) v->V[i] = v->amplitude[i];
        else v->V[i] = v->amplitude[i] * sin(inst->d.omega * (t - v->start_time));
    }
}
