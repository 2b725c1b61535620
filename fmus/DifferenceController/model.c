/* DifferenceController: the paper's steering law as an FMU (see README.md). No states: the gains are a
 * function of the inputs, computed at initialisation and at the end of every step. */
#include <math.h>

#include "cosim_framework.h"

#define P(name) (m->d.r[VR_##name])

static double clip(double g, double lo, double hi)
{
    return g < lo ? lo : g > hi ? hi : g;
}

void model_outputs(ModelInstance *m)
{
    double delta = P(O2_R) - P(O2_L);
    if (m->d.time < P(t_enable_s)) { /* before the steering starts: both arms at full force */
        P(gain_L) = 1.0;
        P(gain_R) = 1.0;
        return;
    }
    if (fabs(delta) < P(deadband)) {
        delta = 0.0;
    }
    P(gain_L) = clip(1.0 - P(k_p) * delta, P(gain_min), P(gain_max));
    P(gain_R) = clip(1.0 + P(k_p) * delta, P(gain_min), P(gain_max));
}

int model_validate(ModelInstance *m)
{
    int problems = 0;
    FW_CHECK(P(k_p) >= 0.0, k_p, "must be >= 0");
    FW_CHECK(P(deadband) >= 0.0, deadband, "must be >= 0");
    FW_CHECK(P(gain_min) >= 0.0, gain_min, "must be >= 0");
    FW_CHECK(P(gain_max) >= P(gain_min), gain_max, "must be >= gain_min");
    FW_CHECK(P(t_enable_s) >= 0.0, t_enable_s, "must be >= 0");
    return problems;
}

void model_initialize(ModelInstance *m)
{
    model_outputs(m);
}

FwStatus model_do_step(ModelInstance *m, double h)
{
    m->d.time += h;
    model_outputs(m);
    return FW_OK;
}

void model_derivatives(ModelInstance *m, double dx[])
{
    (void)m;
    (void)dx;
}

double model_next_event_time(const ModelInstance *m)
{
    (void)m;
    return INFINITY;
}
