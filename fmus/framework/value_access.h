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

#define FW_MASK(s) (1 << (s))
#endif
