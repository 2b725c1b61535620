/* Get/set of variables by value reference with the causality rules of the FMI
 * state machine. Shared by fmi2Functions.c and fmi3Functions.c so both versions
 * behave identically. */
#ifndef VALUE_ACCESS_H
#define VALUE_ACCESS_H

#include "cosim_framework.h"

FwStatus fw_get_reals(ModelInstance *m, const char *fn, const unsigned int vr[], size_t nvr, double value[]);
FwStatus fw_set_reals(ModelInstance *m, const char *fn, const unsigned int vr[], size_t nvr, const double value[]);
FwStatus fw_get_integers(ModelInstance *m, const char *fn, const unsigned int vr[], size_t nvr, int32_t value[]);
FwStatus fw_set_integers(ModelInstance *m, const char *fn, const unsigned int vr[], size_t nvr, const int32_t value[]);

/* Shared state-machine transitions; fn names the calling FMI function for messages. */
FwStatus fw_enter_initialization(ModelInstance *m, const char *fn, double start_time);
FwStatus fw_exit_initialization(ModelInstance *m, const char *fn);
FwStatus fw_do_step(ModelInstance *m, const char *fn, double current_time, double h);
int fw_allowed(ModelInstance *m, const char *fn, int mask);

/* Model exchange (both FMI versions); nx must be N_STATES. */
FwStatus fw_set_time(ModelInstance *m, const char *fn, double time);
FwStatus fw_set_states(ModelInstance *m, const char *fn, const double x[], size_t nx);
FwStatus fw_get_states(ModelInstance *m, const char *fn, double x[], size_t nx);
FwStatus fw_get_derivatives(ModelInstance *m, const char *fn, double dx[], size_t nx);
FwStatus fw_get_nominals(ModelInstance *m, const char *fn, double nominals[], size_t nx);
FwStatus fw_get_event_indicators(ModelInstance *m, const char *fn, size_t ni);
FwStatus fw_enter_event_mode(ModelInstance *m, const char *fn);
FwStatus fw_enter_continuous_time_mode(ModelInstance *m, const char *fn);
FwStatus fw_update_discrete_states(ModelInstance *m, const char *fn, int *next_event_defined, double *next_event_time);
FwStatus fw_completed_integrator_step(ModelInstance *m, const char *fn, int *enter_event_mode);

#define FW_MASK(s) (1 << (s))
#endif
