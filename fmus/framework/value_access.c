/* Value access and state transitions common to both FMI versions. */
#include <math.h>
#include <string.h>

#include "value_access.h"

static const char *state_name(FwState s)
{
    switch (s) {
    case FW_INSTANTIATED: return "Instantiated";
    case FW_INITIALIZATION_MODE: return "InitializationMode";
    case FW_STEP_MODE: return "StepMode";
    case FW_EVENT_MODE: return "EventMode";
    case FW_CONTINUOUS_TIME_MODE: return "ContinuousTimeMode";
    case FW_TERMINATED: return "Terminated";
    default: return "Error";
    }
}

int fw_allowed(ModelInstance *m, const char *fn, int mask)
{
    if (!m) {
        return 0;
    }
    if (mask & FW_MASK(m->state)) {
        return 1;
    }
    fw_log(m, FW_ERROR, "logStatusError", "%s must not be called in state %s", fn, state_name(m->state));
    m->state = FW_ERROR_STATE;
    return 0;
}

static int settable(ModelInstance *m, const char *fn, const char *name, unsigned char kind)
{
    int before_init = m->state == FW_INSTANTIATED || m->state == FW_INITIALIZATION_MODE;
    switch (kind) {
    case KIND_INPUT:
        if (m->state != FW_TERMINATED && m->state != FW_ERROR_STATE) {
            return 1;
        }
        break;
    case KIND_PARAMETER:
    case KIND_STATE:
        if (before_init) {
            return 1;
        }
        break;
    default:
        break;
    }
    fw_log(m, FW_ERROR, "logStatusError", "%s: variable %s (%s) cannot be set in state %s", fn, name,
           kind == KIND_OUTPUT ? "output" : kind == KIND_INDEPENDENT ? "independent" : "parameter/state",
           state_name(m->state));
    return 0;
}

/* Model exchange: recompute the outputs if time, states or inputs changed since. */
static void refresh_outputs(ModelInstance *m)
{
    if (m->model_exchange && m->outputs_stale) {
        model_outputs(m);
        m->outputs_stale = 0;
    }
}

/* Store der(x) in the value table, where fmiGetReal finds it. */
static void refresh_derivatives(ModelInstance *m)
{
    double dx[N_STATES > 0 ? N_STATES : 1];
    int j;
    model_derivatives(m, dx);
    for (j = 0; j < N_STATES; j++) {
        m->d.r[DERIVATIVE_VR[j]] = dx[j];
    }
}

FwStatus fw_get_reals(ModelInstance *m, const char *fn, const unsigned int vr[], size_t nvr, double value[])
{
    size_t k;
    int have_derivatives = 0;
    if (!fw_allowed(m, fn, FW_MASK(FW_INITIALIZATION_MODE) | FW_MASK(FW_STEP_MODE) | FW_MASK(FW_EVENT_MODE) |
                               FW_MASK(FW_CONTINUOUS_TIME_MODE) | FW_MASK(FW_TERMINATED) | FW_MASK(FW_ERROR_STATE))) {
        return FW_ERROR;
    }
    if (m->state == FW_INITIALIZATION_MODE) {
        model_initialize(m); /* outputs and calculated states follow the values set so far */
    }
    refresh_outputs(m);
    for (k = 0; k < nvr; k++) {
        if (vr[k] >= N_REALS) {
            fw_log(m, FW_ERROR, "logStatusError", "%s: unknown value reference %u", fn, vr[k]);
            return FW_ERROR;
        }
        if (REAL_KIND[vr[k]] == KIND_DERIVATIVE && !have_derivatives) {
            refresh_derivatives(m);
            have_derivatives = 1;
        }
        value[k] = vr[k] == VR_time ? m->d.time : m->d.r[vr[k]];
    }
    return FW_OK;
}

#define SETTABLE_STATES (FW_MASK(FW_INSTANTIATED) | FW_MASK(FW_INITIALIZATION_MODE) | FW_MASK(FW_STEP_MODE) | \
                         FW_MASK(FW_EVENT_MODE) | FW_MASK(FW_CONTINUOUS_TIME_MODE))

FwStatus fw_set_reals(ModelInstance *m, const char *fn, const unsigned int vr[], size_t nvr, const double value[])
{
    size_t k;
    if (!fw_allowed(m, fn, SETTABLE_STATES)) {
        return FW_ERROR;
    }
    for (k = 0; k < nvr; k++) {
        if (vr[k] >= N_REALS) {
            fw_log(m, FW_ERROR, "logStatusError", "%s: unknown value reference %u", fn, vr[k]);
            return FW_ERROR;
        }
        if (!settable(m, fn, REAL_NAMES[vr[k]], REAL_KIND[vr[k]])) {
            return FW_ERROR;
        }
        if (!isfinite(value[k])) {
            fw_log(m, FW_ERROR, "logStatusError", "%s: %s = %g is not finite", fn, REAL_NAMES[vr[k]], value[k]);
            return FW_ERROR;
        }
        m->d.r[vr[k]] = value[k];
        if (REAL_KIND[vr[k]] == KIND_STATE) {
            m->d.user_set[vr[k]] = 1;
        }
    }
    m->outputs_stale = 1;
    return FW_OK;
}

static int integer_index(ModelInstance *m, const char *fn, unsigned int vr)
{
    if (vr < INTEGER_VR_BASE || vr >= INTEGER_VR_BASE + N_INTEGERS) {
        fw_log(m, FW_ERROR, "logStatusError", "%s: unknown value reference %u", fn, vr);
        return -1;
    }
    return (int)(vr - INTEGER_VR_BASE);
}

FwStatus fw_get_integers(ModelInstance *m, const char *fn, const unsigned int vr[], size_t nvr, int32_t value[])
{
    size_t k;
    if (!fw_allowed(m, fn, FW_MASK(FW_INITIALIZATION_MODE) | FW_MASK(FW_STEP_MODE) | FW_MASK(FW_EVENT_MODE) |
                               FW_MASK(FW_CONTINUOUS_TIME_MODE) | FW_MASK(FW_TERMINATED) | FW_MASK(FW_ERROR_STATE))) {
        return FW_ERROR;
    }
    for (k = 0; k < nvr; k++) {
        int ix = integer_index(m, fn, vr[k]);
        if (ix < 0) {
            return FW_ERROR;
        }
        value[k] = m->d.i[ix];
    }
    return FW_OK;
}

FwStatus fw_set_integers(ModelInstance *m, const char *fn, const unsigned int vr[], size_t nvr, const int32_t value[])
{
    size_t k;
    if (!fw_allowed(m, fn, SETTABLE_STATES)) {
        return FW_ERROR;
    }
    for (k = 0; k < nvr; k++) {
        int ix = integer_index(m, fn, vr[k]);
        if (ix < 0 || !settable(m, fn, INTEGER_NAMES[ix], INTEGER_KIND[ix])) {
            return FW_ERROR;
        }
        m->d.i[ix] = value[k];
    }
    return FW_OK;
}

FwStatus fw_enter_initialization(ModelInstance *m, const char *fn, double start_time)
{
    if (!fw_allowed(m, fn, FW_MASK(FW_INSTANTIATED))) {
        return FW_ERROR;
    }
    m->start_time = start_time;
    m->d.time = start_time;
    m->state = FW_INITIALIZATION_MODE;
    return FW_OK;
}

FwStatus fw_exit_initialization(ModelInstance *m, const char *fn)
{
    int problems;
    if (!fw_allowed(m, fn, FW_MASK(FW_INITIALIZATION_MODE))) {
        return FW_ERROR;
    }
    problems = model_validate(m);
    if (problems > 0) {
        fw_log(m, FW_ERROR, "logStatusError", "%s: %d invalid parameter value(s), see the messages above", fn,
               problems);
        m->state = FW_ERROR_STATE;
        return FW_ERROR;
    }
    model_initialize(m);
    m->state = m->model_exchange ? FW_EVENT_MODE : FW_STEP_MODE;
    m->outputs_stale = 0;
    return FW_OK;
}

FwStatus fw_do_step(ModelInstance *m, const char *fn, double current_time, double h)
{
    FwStatus status;
    double tolerance = 1e-9 * fmax(1.0, fabs(m ? m->d.time : 0.0));
    if (!fw_allowed(m, fn, FW_MASK(FW_STEP_MODE))) {
        return FW_ERROR;
    }
    if (!(h > 0.0) || !isfinite(h)) {
        fw_log(m, FW_ERROR, "logStatusError", "%s: communicationStepSize = %g must be > 0", fn, h);
        return FW_ERROR;
    }
    if (fabs(current_time - m->d.time) > tolerance) {
        fw_log(m, FW_ERROR, "logStatusError",
               "%s: currentCommunicationPoint = %.17g does not match the FMU time %.17g", fn, current_time,
               m->d.time);
        return FW_ERROR;
    }
    m->d.time = current_time; /* the importer's integer-step time, not an accumulated sum */
    status = model_do_step(m, h);
    if (status == FW_ERROR || status == FW_FATAL) {
        m->state = FW_ERROR_STATE;
    }
    return status;
}

/* ---- model exchange: the importer integrates the states ---------------------------- */

#define ME_RUNNING (FW_MASK(FW_EVENT_MODE) | FW_MASK(FW_CONTINUOUS_TIME_MODE))
#define ME_READABLE (FW_MASK(FW_INITIALIZATION_MODE) | ME_RUNNING | FW_MASK(FW_TERMINATED) | FW_MASK(FW_ERROR_STATE))

static int me_allowed(ModelInstance *m, const char *fn, int mask)
{
    if (m && !m->model_exchange) {
        fw_log(m, FW_ERROR, "logStatusError", "%s: this instance was instantiated for co-simulation", fn);
        return 0;
    }
    return fw_allowed(m, fn, mask);
}

static int state_count_ok(ModelInstance *m, const char *fn, size_t nx)
{
    if (nx != N_STATES) {
        fw_log(m, FW_ERROR, "logStatusError", "%s: %zu states passed, the model has %d", fn, nx, N_STATES);
        return 0;
    }
    return 1;
}

FwStatus fw_set_time(ModelInstance *m, const char *fn, double time)
{
    if (!me_allowed(m, fn, ME_RUNNING)) {
        return FW_ERROR;
    }
    if (!isfinite(time)) {
        fw_log(m, FW_ERROR, "logStatusError", "%s: time = %g is not finite", fn, time);
        return FW_ERROR;
    }
    m->d.time = time;
    m->outputs_stale = 1;
    return FW_OK;
}

FwStatus fw_set_states(ModelInstance *m, const char *fn, const double x[], size_t nx)
{
    size_t j;
    if (!me_allowed(m, fn, ME_RUNNING) || !state_count_ok(m, fn, nx)) {
        return FW_ERROR;
    }
    for (j = 0; j < nx; j++) {
        if (!isfinite(x[j])) {
            fw_log(m, FW_ERROR, "logStatusError", "%s: state %s = %g at t = %.9g s is not finite", fn,
                   REAL_NAMES[STATE_VR[j]], x[j], m->d.time);
            return FW_ERROR;
        }
        m->d.r[STATE_VR[j]] = x[j];
    }
    m->outputs_stale = 1;
    return FW_OK;
}

FwStatus fw_get_states(ModelInstance *m, const char *fn, double x[], size_t nx)
{
    size_t j;
    if (!me_allowed(m, fn, ME_READABLE) || !state_count_ok(m, fn, nx)) {
        return FW_ERROR;
    }
    if (m->state == FW_INITIALIZATION_MODE) {
        model_initialize(m);
    }
    for (j = 0; j < nx; j++) {
        x[j] = m->d.r[STATE_VR[j]];
    }
    return FW_OK;
}

FwStatus fw_get_derivatives(ModelInstance *m, const char *fn, double dx[], size_t nx)
{
    if (!me_allowed(m, fn, ME_READABLE) || !state_count_ok(m, fn, nx)) {
        return FW_ERROR;
    }
    if (m->state == FW_INITIALIZATION_MODE) {
        model_initialize(m);
    }
    model_derivatives(m, dx);
    return FW_OK;
}

FwStatus fw_get_nominals(ModelInstance *m, const char *fn, double nominals[], size_t nx)
{
    size_t j;
    if (!me_allowed(m, fn, ME_READABLE | FW_MASK(FW_INSTANTIATED)) || !state_count_ok(m, fn, nx)) {
        return FW_ERROR;
    }
    for (j = 0; j < nx; j++) {
        nominals[j] = 1.0; /* the states are fractions or strains of order one */
    }
    return FW_OK;
}

FwStatus fw_get_event_indicators(ModelInstance *m, const char *fn, size_t ni)
{
    if (!me_allowed(m, fn, ME_READABLE)) {
        return FW_ERROR;
    }
    if (ni != 0) {
        fw_log(m, FW_ERROR, "logStatusError", "%s: %zu event indicators asked for, the model has none", fn, ni);
        return FW_ERROR;
    }
    return FW_OK;
}

FwStatus fw_enter_event_mode(ModelInstance *m, const char *fn)
{
    if (!me_allowed(m, fn, ME_RUNNING)) {
        return FW_ERROR;
    }
    m->state = FW_EVENT_MODE;
    return FW_OK;
}

FwStatus fw_enter_continuous_time_mode(ModelInstance *m, const char *fn)
{
    if (!me_allowed(m, fn, FW_MASK(FW_EVENT_MODE))) {
        return FW_ERROR;
    }
    m->state = FW_CONTINUOUS_TIME_MODE;
    return FW_OK;
}

FwStatus fw_update_discrete_states(ModelInstance *m, const char *fn, int *next_event_defined, double *next_event_time)
{
    double t;
    if (!me_allowed(m, fn, FW_MASK(FW_EVENT_MODE))) {
        return FW_ERROR;
    }
    /* no discrete states: an event only restarts the integration past the kink of the input */
    t = model_next_event_time(m);
    *next_event_defined = isfinite(t);
    *next_event_time = isfinite(t) ? t : 0.0;
    return FW_OK;
}

FwStatus fw_completed_integrator_step(ModelInstance *m, const char *fn, int *enter_event_mode)
{
    if (!me_allowed(m, fn, FW_MASK(FW_CONTINUOUS_TIME_MODE))) {
        return FW_ERROR;
    }
    *enter_event_mode = 0;
    return FW_OK;
}
