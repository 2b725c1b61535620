/* HillTwitch: equations only (see README.md). The FMI state machine lives in ../framework. */
#include <math.h>

#include "cosim_framework.h"

#define P(name) (m->d.r[VR_##name])
#define PACE_SOURCE (m->d.i[VR_pace_source - INTEGER_VR_BASE])

/* The twitch u(t) = (t/t_peak) exp(1 - t/t_peak) of the current beat (peak 1 at t_peak). */
static double twitch(const ModelInstance *m, double t)
{
    /* the time since this beat's start: the joint's own clock, or the master's stimulus */
    double t_local = fw_beat_time(t, PACE_SOURCE, P(T_period), P(phase_offset), P(t_stim), P(t_stim_prev));
    return t_local / P(t_peak) * exp(1.0 - t_local / P(t_peak));
}

/* Hill force-velocity factor; v is the shortening strain rate (> 0 when the film shortens). */
static double force_velocity(const ModelInstance *m, double v)
{
    double x = v / P(v_max);
    if (x >= 1.0) {
        return 0.0;
    }
    if (x >= 0.0) {
        return (1.0 - x) / (1.0 + x / P(k_hill));
    }
    /* lengthening: the force rises towards 1.5 x isometric */
    return 1.0 + 0.5 * (-x) / (1.0 - x);
}

void model_outputs(ModelInstance *m)
{
    double dl = (P(lambda) - 1.0) / P(width_fl);
    double t_active = P(T_max) * P(a) * exp(-dl * dl) * force_velocity(m, P(v_f));
    P(T_active) = t_active;
    P(alpha) = P(a);
    P(tau) = P(tau_sign) * (1e3 * t_active) * P(A_film) * P(moment_arm) * P(gain);
}

int model_validate(ModelInstance *m)
{
    int problems = 0;
    FW_CHECK(P(T_max) >= 0.0, T_max, "must be >= 0");
    FW_CHECK(P(t_peak) > 0.0, t_peak, "must be > 0");
    FW_CHECK(P(tau_act) > 0.0, tau_act, "must be > 0");
    FW_CHECK(P(T_period) > P(t_peak), T_period, "must be > t_peak");
    FW_CHECK(P(width_fl) > 0.0, width_fl, "must be > 0");
    FW_CHECK(P(v_max) > 0.0, v_max, "must be > 0");
    FW_CHECK(P(k_hill) > 0.0, k_hill, "must be > 0");
    FW_CHECK(P(tau_fv) > 0.0, tau_fv, "must be > 0");
    FW_CHECK(P(dt_internal_max) > 0.0, dt_internal_max, "must be > 0");
    if (PACE_SOURCE != 0 && PACE_SOURCE != 1) {
        fw_log(m, FW_ERROR, "logStatusError", "invalid parameter pace_source = %d: must be 0 or 1", (int)PACE_SOURCE);
        problems++;
    }
    return problems;
}

void model_initialize(ModelInstance *m)
{
    if (!m->d.user_set[VR_a]) {
        P(a) = twitch(m, m->d.time); /* on the twitch at the start time */
    }
    if (!m->d.user_set[VR_v_f]) {
        P(v_f) = -P(dlambda_dt);
    }
    model_outputs(m);
}

FwStatus model_do_step(ModelInstance *m, double h)
{
    /* da/dt = (u(t) - a) / tau_act (classical RK4); dv_f/dt = (v - v_f) / tau_fv with the input
     * rate held over the step, integrated exactly */
    int n = (int)ceil(h / P(dt_internal_max) - 1e-9), k;
    double dt, a = P(a), t0 = m->d.time, v = -P(dlambda_dt);
    if (n < 1) {
        n = 1;
    }
    dt = h / n;
    for (k = 0; k < n; k++) {
        double t = t0 + k * dt, inv = 1.0 / P(tau_act);
        double k1 = (twitch(m, t) - a) * inv;
        double k2 = (twitch(m, t + 0.5 * dt) - (a + 0.5 * dt * k1)) * inv;
        double k3 = (twitch(m, t + 0.5 * dt) - (a + 0.5 * dt * k2)) * inv;
        double k4 = (twitch(m, t + dt) - (a + dt * k3)) * inv;
        a += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    P(v_f) = v + (P(v_f) - v) * exp(-h / P(tau_fv));
    if (!isfinite(a) || !isfinite(P(v_f))) {
        fw_log(m, FW_ERROR, "logStatusError", "state a became %g in the step from t = %.9g s to %.9g s", a, t0,
               t0 + h);
        return FW_ERROR;
    }
    P(a) = a;
    m->d.time = t0 + h;
    model_outputs(m);
    return FW_OK;
}

/* Model exchange: da/dt and dv_f/dt at d.time with the inputs as set (states a, v_f in table order). */
void model_derivatives(ModelInstance *m, double dx[])
{
    _Static_assert(N_STATES == 2 && VR_v_f == VR_a + 1, "states a, v_f in this order in variables.toml");
    dx[0] = (twitch(m, m->d.time) - P(a)) / P(tau_act);
    dx[1] = (-P(dlambda_dt) - P(v_f)) / P(tau_fv);
}

/* The twitch restarts from zero at each beat start: a time event. */
double model_next_event_time(const ModelInstance *m)
{
    const double t = m->d.time, T = P(T_period), eps = 1e-12 * fmax(1.0, fabs(t));
    double next;
    if (PACE_SOURCE == 1) { /* the master's stimulus */
        return fw_next_stimulus_event(t, P(t_stim), 0.0);
    }
    next = P(phase_offset) + (floor((t - P(phase_offset)) / T) + 1.0) * T;
    return next > t + eps ? next : next + T;
}
