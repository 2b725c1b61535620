/* Logging and start values shared by the FMI 2.0 and 3.0 wrappers. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "cosim_framework.h"

void fw_log(ModelInstance *m, FwStatus status, const char *category, const char *fmt, ...)
{
    char message[1024];
    va_list args;

    if (!m || !m->log) {
        return;
    }
    /* Errors and warnings always reach the importer; debug chatter only when asked for. */
    if (status == FW_OK && !m->logging_on) {
        return;
    }
    va_start(args, fmt);
    vsnprintf(message, sizeof(message), fmt, args);
    va_end(args);
    m->log(m, status, category, message);
}

void fw_set_start_values(ModelInstance *m)
{
    memset(&m->d, 0, sizeof(m->d));
    memcpy(m->d.r, REAL_START, sizeof(REAL_START));
#if N_INTEGERS > 0
    memcpy(m->d.i, INTEGER_START, sizeof(INTEGER_START));
#endif
    m->d.time = m->start_time;
}

double fw_beat_time(double t, int pace_source, double T_period, double phase_offset, double t_stim,
                    double t_stim_prev)
{
    double t_local, start;
    if (pace_source == 1) {
        start = t >= t_stim ? t_stim : t_stim_prev;
        return t >= start ? t - start : FW_NO_BEAT;
    }
    t_local = fmod(t - phase_offset, T_period);
    if (t_local < 0.0) {
        t_local += T_period;
    }
    return t_local;
}

double fw_next_stimulus_event(double t, double t_stim, double kink)
{
    const double eps = 1e-12 * fmax(1.0, fabs(t));
    if (t_stim > t + eps) {
        return t_stim;
    }
    if (kink > 0.0 && t_stim + kink > t + eps) {
        return t_stim + kink;
    }
    return INFINITY;
}
