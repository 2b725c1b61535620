/* Shared co-simulation framework for the project's cell-model FMUs.
 *
 * Owns the model instance layout and the services the FMI 2.0 / 3.0 wrappers
 * (fmi2Functions.c, fmi3Functions.c) and a model's equations (model.c) share:
 * logging and the value table. It holds no equations and no FMI state machine.
 *
 * Each model provides model_variables.h (generated from its variables.toml by
 * biobot_cosim/fmi/build.py) and implements the model_* functions below. Every FMU
 * offers co-simulation (the model integrates itself, model_do_step) and model
 * exchange (the importer integrates the states from model_derivatives and handles
 * the time events of model_next_event_time).
 */
#ifndef COSIM_FRAMEWORK_H
#define COSIM_FRAMEWORK_H

#include <stddef.h>
#include <stdint.h>

#include "model_variables.h"

typedef enum {
    FW_OK = 0,
    FW_WARNING = 1,
    FW_DISCARD = 2,
    FW_ERROR = 3,
    FW_FATAL = 4
} FwStatus;

typedef enum {
    FW_INSTANTIATED,
    FW_INITIALIZATION_MODE,
    FW_STEP_MODE,            /* co-simulation */
    FW_EVENT_MODE,           /* model exchange */
    FW_CONTINUOUS_TIME_MODE, /* model exchange */
    FW_TERMINATED,
    FW_ERROR_STATE
} FwState;

/* Everything that makes up a restorable FMU state; copied by Get/SetFMUState. */
typedef struct {
    double time;
    double r[N_REALS];
    int32_t i[N_INTEGERS > 0 ? N_INTEGERS : 1];
    unsigned char user_set[N_REALS]; /* states set by the importer before init */
} ModelData;

typedef struct ModelInstance ModelInstance;
typedef void (*FwLogFunction)(ModelInstance *m, FwStatus status, const char *category, const char *message);

struct ModelInstance {
    char instance_name[128];
    FwState state;
    int model_exchange;  /* instantiated for model exchange */
    int outputs_stale;   /* model exchange: time, states or inputs changed since the outputs were computed */
    int logging_on;
    double start_time;
    ModelData d;
    FwLogFunction log;         /* set by the FMI wrapper */
    void *fmi_env;             /* wrapper-specific callback data */
    const void *fmi_callbacks; /* wrapper-specific callback struct */
};

/* printf-style logging through the importer's callback. */
void fw_log(ModelInstance *m, FwStatus status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* For model_validate: log and count a parameter that breaks its condition. Expects the model's
 * P(name) accessor and an int `problems` in scope; the message names the variable and value. */
#define FW_CHECK(cond, name, why)                                                                       \
    do {                                                                                                \
        if (!(cond)) {                                                                                  \
            fw_log(m, FW_ERROR, "logStatusError", "invalid parameter %s = %g: %s", #name, P(name), why); \
            problems++;                                                                                 \
        }                                                                                               \
    } while (0)

/* The master's pacing (the cell-model interface's pace_source, t_stim, t_stim_prev; docs/cell-model-interface.md).
 * The time since the beat that holds at t began: with pace_source 0 the joint's own clock (beats at
 * phase_offset + k T_period), with 1 the master's stimuli (t_stim the latest it fired, which may fall inside
 * the step, t_stim_prev the one before). FW_NO_BEAT where no stimulus has come yet. */
#define FW_NO_BEAT 1e30
double fw_beat_time(double t, int pace_source, double T_period, double phase_offset, double t_stim,
                    double t_stim_prev);
/* The next time event of the master's stimuli after t: t_stim, or t_stim + kink (a kink of the transient at
 * that time after the stimulus, 0 for none), or INFINITY. */
double fw_next_stimulus_event(double t, double t_stim, double kink);

/* Start values of all variables into m->d. */
void fw_set_start_values(ModelInstance *m);

/* Implemented by each model (model.c). */
/* Check parameters; log every problem; return the number of problems. */
int model_validate(ModelInstance *m);
/* Compute the initial state (unless set by the importer) and the outputs at d.time. */
void model_initialize(ModelInstance *m);
/* Advance from d.time by h seconds; FW_OK, or FW_ERROR/FW_DISCARD with a log message. */
FwStatus model_do_step(ModelInstance *m, double h);
/* Outputs from d.time, the states and the inputs. */
void model_outputs(ModelInstance *m);
/* Time derivatives of the states (in STATE_VR order) at d.time. */
void model_derivatives(ModelInstance *m, double dx[]);
/* The first time event after d.time (a kink or jump of a prescribed input), or INFINITY. */
double model_next_event_time(const ModelInstance *m);

#endif
