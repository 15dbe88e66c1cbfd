/* What both FMI layers share: start values, the parameter range checks, get/set by value
 * reference, the doStep guards and the FMU-state restore (ShellLogic of sasa.fmi.shells). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "sasa_model.h"

int sasa_is_finite(double x) { return isfinite(x); }

double *sasa_real(ModelInstance *inst, int vr)
{
    return (double *)((char *)&inst->x.v + VARIABLES[vr].offset);
}

int *sasa_int(ModelInstance *inst, int vr)
{
    return (int *)((char *)&inst->x.v + VARIABLES[vr].offset);
}

void sasa_logf(ModelInstance *inst, int status, const char *fmt, ...)
{
    char msg[1024];
    int k;
    va_list ap;
    if (inst->log == NULL || (status < SASA_ERROR && !inst->logging_on)) return;
    k = snprintf(msg, sizeof msg, "%s '%s': ", MODEL_NAME, inst->instance_name);
    va_start(ap, fmt);
    vsnprintf(msg + k, sizeof msg - (size_t)k, fmt, ap);
    va_end(ap);
    inst->log(inst, status, status >= SASA_ERROR ? "logStatusError" :
              status == SASA_WARNING ? "logStatusWarning" : "logAll", msg);
}

int sasa_fixed_at_build(ModelInstance *inst, const char *fmt, ...)
{
    char what[768];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    sasa_logf(inst, SASA_ERROR, "%s: build the pythonfmu FMUs with `sasa build` (or python -m "
              "sasa.fmi.build) and use build/%s.fmu", what, MODEL_NAME);
    return 1;
}

void sasa_set_start_values(ModelInstance *inst)
{
    memset(&inst->x, 0, sizeof inst->x);
    for (int vr = 0; vr < N_VARIABLES; vr++) {
        if (VARIABLES[vr].type == 'R') *sasa_real(inst, vr) = VARIABLES[vr].start;
        else *sasa_int(inst, vr) = (int)VARIABLES[vr].start;
    }
}

void sasa_reset(ModelInstance *inst)
{
    sasa_set_start_values(inst);
}

/* interface.Range.contains */
static int in_range(const VarInfo *vi, double v)
{
    if (vi->n_choices > 0) {
        for (int k = 0; k < vi->n_choices; k++)
            if (v == vi->choices[k]) return 1;
        return 0;
    }
    if (!isfinite(v)) return 0;
    if (vi->has_lo && (v < vi->lo || (vi->lo_open && v == vi->lo))) return 0;
    if (vi->has_hi && (v > vi->hi || (vi->hi_open && v == vi->hi))) return 0;
    return 1;
}

int sasa_check_ranges(ModelInstance *inst)
{
    for (int vr = 0; vr < N_VARIABLES; vr++) {
        const VarInfo *vi = &VARIABLES[vr];
        double v;
        if (vi->causality != 'p') continue;
        v = vi->type == 'R' ? *sasa_real(inst, vr) : (double)*sasa_int(inst, vr);
        if (!in_range(vi, v)) {
            if (vi->type == 'R')
                sasa_logf(inst, SASA_ERROR, "invalid parameter %s = %.17g: allowed %s", vi->name, v,
                          vi->range_text);
            else
                sasa_logf(inst, SASA_ERROR, "invalid parameter %s = %d: allowed %s", vi->name,
                          (int)v, vi->range_text);
            return 1;
        }
    }
    return 0;
}

int sasa_exit_initialization(ModelInstance *inst)
{
    int status;
    if (sasa_check_ranges(inst)) return SASA_ERROR;
    status = model_build(inst);
    if (status != SASA_OK) return status;
    inst->x.ready = 1;
    inst->built = inst->x.v;
    inst->have_built = 1;
    return SASA_OK;
}

int sasa_do_step(ModelInstance *inst, double t, double h)
{
    int status;
    if (!inst->x.ready) {
        sasa_logf(inst, SASA_ERROR, "doStep before a successful initialisation: call fmi2Reset and "
                  "initialise with valid parameters");
        return SASA_ERROR;
    }
    if (!(h > 0 && isfinite(h))) {
        sasa_logf(inst, SASA_ERROR, "communication step size %.17g: allowed a finite value > 0 s", h);
        return SASA_ERROR;
    }
    for (int k = 0; k < N_REAL_INPUTS; k++) {
        const int vr = REAL_INPUTS[k];
        if (!isfinite(*sasa_real(inst, vr))) {
            sasa_logf(inst, SASA_ERROR, "non-finite input %s = %g at t = %.17g s: step rejected, "
                      "state unchanged", VARIABLES[vr].name, *sasa_real(inst, vr), t);
            return SASA_ERROR;
        }
    }
    status = model_step(inst, t, h);
    if (status != SASA_OK) return status;
    inst->x.time = t + h;
    return SASA_OK;
}

/* setting a variable: inputs always, parameters before initialisation (ShellLogic._set) */
int sasa_set_value(ModelInstance *inst, int vr, double value)
{
    const VarInfo *vi;
    if (vr < 0 || vr >= N_VARIABLES) {
        sasa_logf(inst, SASA_ERROR, "no variable with value reference %d", vr);
        return SASA_ERROR;
    }
    vi = &VARIABLES[vr];
    if (vi->causality == 'i' || (vi->causality == 'p' && !inst->x.ready)) {
#if HAS_FIXED_AT_BUILD
        if (vi->causality == 'p' && model_fixed_at_build(inst, vr, value)) return SASA_ERROR;
#endif
        if (vi->type == 'R') *sasa_real(inst, vr) = value;
        else if (vi->type == 'B') *sasa_int(inst, vr) = value != 0;
        else *sasa_int(inst, vr) = (int)value;
    } else {
        sasa_logf(inst, SASA_WARNING, "%s (%s) cannot be set now; value ignored", vi->name,
                  vi->causality == 'p' ? "parameter" : "output");
    }
#if HAS_REFRESH
    inst->x.dirty = 1;
#endif
#if HAS_INPUTS_SET
    model_inputs_set(inst);
#endif
    return SASA_OK;
}

int sasa_get_real(ModelInstance *inst, int vr, double *value)
{
    if (vr < 0 || vr >= N_VARIABLES || VARIABLES[vr].type != 'R') {
        sasa_logf(inst, SASA_ERROR, "value reference %d is not a Real variable", vr);
        return SASA_ERROR;
    }
#if HAS_REFRESH
    if (inst->x.dirty) model_refresh(inst);
#endif
    *value = *sasa_real(inst, vr);
    return SASA_OK;
}

int sasa_get_int(ModelInstance *inst, int vr, int *value)
{
    if (vr < 0 || vr >= N_VARIABLES || VARIABLES[vr].type == 'R') {
        sasa_logf(inst, SASA_ERROR, "value reference %d is not an Integer or Boolean variable", vr);
        return SASA_ERROR;
    }
#if HAS_REFRESH
    if (inst->x.dirty && VARIABLES[vr].type == 'B') model_refresh(inst);
#endif
    *value = *sasa_int(inst, vr);
    return SASA_OK;
}

static int same_parameters(const ModelData *a, const ModelData *b)
{
    for (int vr = 0; vr < N_VARIABLES; vr++) {
        const VarInfo *vi = &VARIABLES[vr];
        size_t size = vi->type == 'R' ? sizeof(double) : sizeof(int);
        if (vi->causality == 'p' && memcmp((const char *)a + vi->offset, (const char *)b + vi->offset, size))
            return 0;
    }
    return 1;
}

/* fmi2SetFMUstate: rebuild Derived only if the state's parameters differ from those it was built
 * with, then restore every byte of the snapshot */
int sasa_restore(ModelInstance *inst, const Snapshot *s)
{
    if (s->ready && (!inst->have_built || !same_parameters(&s->v, &inst->built))) {
        int status;
        inst->x.v = s->v;
        status = model_build(inst);
        if (status != SASA_OK) return status;
        inst->built = s->v;
        inst->have_built = 1;
    }
    inst->x = *s;
    return SASA_OK;
}
