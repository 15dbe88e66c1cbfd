/* SasaIntegralController: sasa.baseline.IntegralBaseline behind the shell logic of
 * sasa.fmi.integral_shell.IntegralControllerLogic, the operations in the order of baseline.py
 * (bit-identical). At each sample k (period T = sample_period):
 *   u = x + ki T (f - theta),  V = polarity u + ff_gain theta_d,  Vc = clip(V, -V_max, V_max),
 *   x <- clip(polarity (Vc - ff) if Vc != V else u, -V_max, V_max),  f <- p f + (1 - p) theta_d,
 * p = exp(-prefilter T). doStep (h = T) takes the sample of the inputs as they are at that call
 * and holds its voltage; an output read returns that voltage while the inputs are those it was
 * taken from, else the law at the current inputs and states without changing them. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sasa_model.h"

/* Python's min(max(V, -m), m) */
static double clip(double V, double m)
{
    const double a = -m > V ? -m : V;
    return m < a ? m : a;
}

/* one sample (IntegralBaseline.step): the voltage; f and x move */
static double law_step(const ModelData *v, const Derived *d, double *f, double *x,
                       double theta_d, double theta)
{
    const double u = *x + d->k * (*f - theta);
    const double ff = v->ff_gain * theta_d;
    const double V = (double)v->polarity * u + ff;
    const double Vc = clip(V, v->V_max);
    *x = Vc != V ? (double)v->polarity * (Vc - ff) : u;
    *x = clip(*x, v->V_max);
    *f = d->p * *f + (1.0 - d->p) * theta_d;
    return Vc;
}

static void publish(ModelData *v, double V, int saturated)
{
    for (int i = 0; i < N_PATCH; i++) v->V[i] = v->drive[i] ? V : 0.0;
    v->saturated = saturated;
}

void model_refresh(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    const State *s = &inst->x.s;
    inst->x.dirty = 0;
    if (!inst->x.ready) return;
    if (!(isfinite(v->theta) && isfinite(v->theta_d))) {
        for (int i = 0; i < N_PATCH; i++) v->V[i] = NAN;
        return;
    }
    if (s->has_last && s->last_theta_d == v->theta_d && s->last_theta == v->theta) {
        publish(v, s->last_V, s->last_saturated);
    } else {                        /* the law at the current inputs, the states untouched */
        double f = s->f, x = s->x;
        const double V = law_step(v, &inst->d, &f, &x, v->theta_d, v->theta);
        publish(v, V, fabs(V) >= v->V_max);
    }
}

int model_build(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    int any = 0;
    for (int i = 0; i < N_PATCH; i++) any |= v->drive[i] != 0;
    if (!any) {
        char list[16 * N_PATCH + 2];
        size_t k = 0;
        list[k++] = '[';
        for (int i = 0; i < N_PATCH; i++)
            k += (size_t)snprintf(list + k, sizeof list - k, "%s%s", i ? ", " : "",
                                  v->drive[i] ? "True" : "False");
        snprintf(list + k, sizeof list - k, "]");
        sasa_logf(inst, SASA_ERROR, "invalid parameter drive = %s: allowed one boolean per patch, "
                  "at least one true", list);
        return SASA_ERROR;
    }
    inst->d.p = exp(-v->prefilter * v->sample_period);
    inst->d.k = v->ki * v->sample_period;
    memset(&inst->x.s, 0, sizeof inst->x.s);
    inst->x.ready = 1;      /* model_refresh needs it; exitInitializationMode sets it anyway */
    model_refresh(inst);
    return SASA_OK;
}

int model_step(ModelInstance *inst, double t, double h)
{
    const ModelData *v = &inst->x.v;
    State *s = &inst->x.s;
    const double T = v->sample_period;
    double V;
    if (fabs(h - T) > 1e-9 * T) {
        sasa_logf(inst, SASA_ERROR, "doStep(t = %.17g, h = %.17g): communication step %.17g s "
                  "differs from sample_period = %.17g s (the discrete-time law runs at its sample "
                  "period); state unchanged", t, h, h, T);
        return SASA_ERROR;
    }
    V = law_step(v, &inst->d, &s->f, &s->x, v->theta_d, v->theta);
    s->has_last = 1;
    s->last_theta_d = v->theta_d;
    s->last_theta = v->theta;
    s->last_V = V;
    s->last_saturated = fabs(V) >= v->V_max;
    inst->x.dirty = 1;
    return SASA_OK;
}
