/* Logging and start values shared by the FMI 2.0 and 3.0 wrappers. */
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
