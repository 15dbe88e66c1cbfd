/* SasaMarkers: sasa.sensing.MarkerEstimator behind sasa.fmi.shells.MarkersLogic.
 * Each sample: z = [theta, H^+ xi] (Eq. 71); rates (z - z_prev) / T_s through the first-order
 * low-pass y = a y + (1 - a) u; the published estimate is the one of `latency` samples ago.
 * The measurement noise (numpy's PCG64 and its normal sampler) is fixed at build to zero. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "galerkin.h"
#include "linalg.h"
#include "sasa_model.h"

#define NF N_FUN

int model_fixed_at_build(ModelInstance *inst, int vr, double value)
{
    if ((vr == vr_noise_std || vr == vr_theta_noise_std) && value != 0.0)
        return sasa_fixed_at_build(inst, "%s = %g: fixed at build to 0 in the native SasaMarkers; "
                                   "noisy markers need numpy's PCG64 noise generator",
                                   VARIABLES[vr].name, value);
    if (vr == vr_basis && value == 1)
        return sasa_fixed_at_build(inst, "basis = %g (fem): fixed at build in the native SasaMarkers "
                                   "(Galerkin, N = %d); the fit onto the finite-element clamped "
                                   "modes needs their eigen-analysis at initialisation", value, NF);
    return 0;
}

static void publish(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    const State *s = &inst->x.s;
    const double *o = s->buffer + (size_t)s->buf_start * MARKERS_OUT;
    if (s->buf_count == 0) {
        v->theta = v->theta_dot = 0.0;
        for (int j = 0; j < NF; j++) v->eta[j] = v->eta_dot[j] = 0.0;
        return;
    }
    v->theta = o[0];
    v->theta_dot = o[1];
    for (int j = 0; j < NF; j++) { v->eta[j] = o[2 + j]; v->eta_dot[j] = o[2 + NF + j]; }
}

static void sample(ModelInstance *inst)
{
    const ModelData *v = &inst->x.v;
    const Derived *d = &inst->d;
    State *s = &inst->x.s;
    const int cap = v->latency + 1;
    double z[MARKERS_Z], *slot;
    z[0] = v->theta_true;
    for (int j = 0; j < NF; j++) {                  /* eta = H^+ xi (Eq. 71) */
        double acc = 0.0;
        for (int k = 0; k < N_MARK; k++) acc += d->H_pinv[j * N_MARK + k] * v->marker_deflection[k];
        z[1 + j] = acc;
    }
    if (s->has_prev)
        for (int i = 0; i < MARKERS_Z; i++)
            s->rate[i] = d->a * s->rate[i] + (1.0 - d->a) * ((z[i] - s->prev[i]) / v->sample_period);
    memcpy(s->prev, z, sizeof z);
    s->has_prev = 1;
    if (s->buf_count == cap) {                      /* deque(maxlen = latency + 1): drop the oldest */
        s->buf_start = (s->buf_start + 1) % cap;
        s->buf_count--;
    }
    slot = s->buffer + (size_t)((s->buf_start + s->buf_count) % cap) * MARKERS_OUT;
    slot[0] = z[0];
    slot[1] = s->rate[0];
    for (int j = 0; j < NF; j++) { slot[2 + j] = z[1 + j]; slot[2 + NF + j] = s->rate[1 + j]; }
    s->buf_count++;
    s->n_samples++;
    publish(inst);
}

static void start_sample(ModelInstance *inst)
{
    State *s = &inst->x.s;
    s->n_samples = 0;
    s->has_prev = 0;
    memset(s->rate, 0, sizeof s->rate);
    s->buf_start = s->buf_count = 0;
    sample(inst);
    inst->x.dirty = 0;
}

/* the first sample, at a get after the inputs were set and before the first doStep */
void model_refresh(ModelInstance *inst)
{
    inst->x.dirty = 0;
    if (inst->x.ready && !inst->x.s.stepped) {
        for (int vr = 0; vr < N_VARIABLES; vr++)
            if (VARIABLES[vr].causality == 'i' && !sasa_is_finite(*sasa_real(inst, vr))) return;
        start_sample(inst);
    }
}

int model_build(ModelInstance *inst)
{
    ModelData *v = &inst->x.v;
    double H[(N_MARK > 0 ? N_MARK : 1) * NF];
    int distinct = 0;
    if (model_fixed_at_build(inst, vr_noise_std, v->noise_std) ||
        model_fixed_at_build(inst, vr_theta_noise_std, v->theta_noise_std) ||
        (v->basis == 1 && model_fixed_at_build(inst, vr_basis, v->basis)))
        return SASA_ERROR;
    for (int k = 0; k < N_MARK; k++) {
        const double x = v->marker_position[k];
        int seen = 0;
        if (!(0.0 < x && x <= v->l)) {
            sasa_logf(inst, SASA_ERROR, "invalid parameter marker_position[%d] = %.17g: allowed "
                      "(0, l = %g] m", k + 1, x, v->l);
            return SASA_ERROR;
        }
        for (int q = 0; q < k; q++) seen |= v->marker_position[q] == x;
        distinct += !seen;
    }
    if (N_MARK < NF || distinct < NF) {
        sasa_logf(inst, SASA_ERROR, "invalid parameter marker_position: allowed at least N = %d "
                  "distinct positions (Eq. 71 needs H of full rank)", NF);
        return SASA_ERROR;
    }
    for (int k = 0; k < N_MARK; k++) sasa_phi(v->marker_position[k], NF, v->l, H + k * NF);
    if (sasa_pinv_full_column_rank(N_MARK, NF, H, inst->d.H_pinv)) {
        sasa_logf(inst, SASA_ERROR, "invalid parameter marker_position: allowed positions giving H "
                  "full column rank");
        return SASA_ERROR;
    }
    inst->d.a = v->cutoff > 0 ? exp(-v->cutoff * v->sample_period) : 0.0;
    memset(&inst->x.s, 0, sizeof inst->x.s);
    inst->x.s.t0 = inst->x.time;
    start_sample(inst);
    return SASA_OK;
}

int model_step(ModelInstance *inst, double t, double h)
{
    State *s = &inst->x.s;
    const double Ts = inst->x.v.sample_period, end = t + h;
    inst->x.dirty = 0;
    s->stepped = 1;
    while (s->t0 + s->n_samples * Ts <= end + 1e-9 * Ts) sample(inst);
    return SASA_OK;
}
