/* model_build and model_step of the models whose outputs are functions of time alone
 * (profile.h): the outputs at the initial time, then at the end of each communication step. */
#include "sasa_model.h"

static void evaluate(ModelInstance *inst, double t)
{
    profile_evaluate(inst, t);
    inst->x.s.evaluated = 1;
}

int model_build(ModelInstance *inst)
{
    inst->d.omega = 2.0 * SASA_PI * inst->x.v.frequency;
    evaluate(inst, inst->x.time);
    return SASA_OK;
}

int model_step(ModelInstance *inst, double t, double h)
{
    evaluate(inst, t + h);
    return SASA_OK;
}
