/* SasaReference: the profiles of sasa.trajectory, evaluated at the current communication time.
 * 0 sine: amplitude sin(omega (t - t0)) for t >= t0, else 0;
 * 1 step: 0 before t0, amplitude from t0 on, derivatives 0;
 * 2 smooth: rest-to-rest septic p(s) = 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7 over [t0, t0 + duration].
 * The operations are in the order of trajectory.py, so the results are bit-identical. */
#include <math.h>

#include "sasa_model.h"

void profile_evaluate(ModelInstance *inst, double t)
{
    ModelData *v = &inst->x.v;
    const double a = v->amplitude, t0 = v->start_time;
    if (v->profile == 0) {                  /* sine */
        const double w = inst->d.omega, tau = t - t0;
        if (tau < 0.0) {
            v->theta_d = v->theta_d_dot = v->theta_d_ddot = 0.0;
        } else {
            const double s = sin(w * tau), c = cos(w * tau);
            v->theta_d = a * s;
            v->theta_d_dot = a * w * c;
            v->theta_d_ddot = -a * w * w * s;
        }
    } else if (v->profile == 1) {           /* step */
        v->theta_d = t >= t0 ? a : 0.0;
        v->theta_d_dot = v->theta_d_ddot = 0.0;
    } else {                                /* smooth rest-to-rest slew */
        const double T = v->duration;
        double s = (t - t0) / T;
        s = s < 0.0 ? 0.0 : s > 1.0 ? 1.0 : s;
        const double s2 = s * s, s3 = s * s * s;
        const double p = s2 * s2 * (35.0 - 84.0 * s + 70.0 * s2 - 20.0 * s3);
        const double dp = s3 * (140.0 - 420.0 * s + 420.0 * s2 - 140.0 * s3);
        const double ddp = s2 * (420.0 - 1680.0 * s + 2100.0 * s2 - 840.0 * s3);
        v->theta_d = a * p;
        v->theta_d_dot = a * dp / T;
        v->theta_d_ddot = a * ddp / (T * T);
    }
}
