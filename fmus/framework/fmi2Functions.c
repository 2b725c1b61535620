/* FMI 2.0 co-simulation and model-exchange wrapper shared by the project's cell models.
 * Owns the FMI 2.0 API surface and the importer's callbacks; the state machine
 * and value table are in value_access.c, the equations in each model.c. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "value_access.h"

#define INST ((ModelInstance *)c)
#define ANY_STATE (FW_MASK(FW_INSTANTIATED) | FW_MASK(FW_INITIALIZATION_MODE) | FW_MASK(FW_STEP_MODE) | \
                   FW_MASK(FW_EVENT_MODE) | FW_MASK(FW_CONTINUOUS_TIME_MODE) | FW_MASK(FW_TERMINATED) |  \
                   FW_MASK(FW_ERROR_STATE))

static fmi2Status to_fmi2(FwStatus s)
{
    switch (s) {
    case FW_OK: return fmi2OK;
    case FW_WARNING: return fmi2Warning;
    case FW_DISCARD: return fmi2Discard;
    case FW_ERROR: return fmi2Error;
    default: return fmi2Fatal;
    }
}

static void log_fmi2(ModelInstance *m, FwStatus status, const char *category, const char *message)
{
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)m->fmi_callbacks;
    if (cb && cb->logger) {
        /* the message goes as an argument: it may contain '%' */
        cb->logger(cb->componentEnvironment, m->instance_name, to_fmi2(status), category, "%s", message);
    }
}

static fmi2Status unsupported(fmi2Component c, const char *fn)
{
    if (c) {
        fw_log(INST, FW_ERROR, "logStatusError", "%s is not supported by this FMU", fn);
    }
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[])
{
    (void)nCategories;
    (void)categories;
    if (!c) {
        return fmi2Error;
    }
    INST->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    ModelInstance *m;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) {
        return NULL;
    }
    if (!instanceName || !instanceName[0]) {
        functions->logger(functions->componentEnvironment, "?", fmi2Error, "logStatusError",
                          "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: unknown fmuType %d", (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: GUID %s does not match this binary's %s", fmuGUID ? fmuGUID : "(null)",
                          INSTANTIATION_TOKEN);
        return NULL;
    }
    m = (ModelInstance *)calloc(1, sizeof(ModelInstance));
    if (!m) {
        return NULL;
    }
    snprintf(m->instance_name, sizeof(m->instance_name), "%s", instanceName);
    m->logging_on = loggingOn;
    m->model_exchange = fmuType == fmi2ModelExchange;
    m->log = log_fmi2;
    m->fmi_callbacks = functions;
    m->state = FW_INSTANTIATED;
    fw_set_start_values(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c)
{
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!fw_allowed(INST, "fmi2SetupExperiment", FW_MASK(FW_INSTANTIATED))) {
        return fmi2Error;
    }
    INST->start_time = startTime;
    INST->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return c ? to_fmi2(fw_enter_initialization(INST, "fmi2EnterInitializationMode", INST->start_time)) : fmi2Error;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return to_fmi2(fw_exit_initialization(INST, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    if (!fw_allowed(INST, "fmi2Terminate", FW_MASK(FW_STEP_MODE) | FW_MASK(FW_EVENT_MODE) |
                                               FW_MASK(FW_CONTINUOUS_TIME_MODE) | FW_MASK(FW_ERROR_STATE))) {
        return fmi2Error;
    }
    INST->state = FW_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    if (!fw_allowed(INST, "fmi2Reset", ANY_STATE)) {
        return fmi2Error;
    }
    INST->state = FW_INSTANTIATED;
    INST->start_time = 0.0;
    fw_set_start_values(INST);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return to_fmi2(fw_get_reals(INST, "fmi2GetReal", vr, nvr, value));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    int32_t buffer[N_INTEGERS > 0 ? N_INTEGERS : 1];
    size_t k;
    FwStatus s;
    if (nvr > sizeof(buffer) / sizeof(buffer[0])) {
        return unsupported(c, "fmi2GetInteger with more value references than integers");
    }
    s = fw_get_integers(INST, "fmi2GetInteger", vr, nvr, buffer);
    for (k = 0; s == FW_OK && k < nvr; k++) {
        value[k] = buffer[k];
    }
    return to_fmi2(s);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : unsupported(c, "fmi2GetBoolean (the model has no Boolean variables)");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : unsupported(c, "fmi2GetString (the model has no String variables)");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return to_fmi2(fw_set_reals(INST, "fmi2SetReal", vr, nvr, value));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    int32_t buffer[N_INTEGERS > 0 ? N_INTEGERS : 1];
    size_t k;
    if (nvr > sizeof(buffer) / sizeof(buffer[0])) {
        return unsupported(c, "fmi2SetInteger with more value references than integers");
    }
    for (k = 0; k < nvr; k++) {
        buffer[k] = value[k];
    }
    return to_fmi2(fw_set_integers(INST, "fmi2SetInteger", vr, nvr, buffer));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : unsupported(c, "fmi2SetBoolean (the model has no Boolean variables)");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : unsupported(c, "fmi2SetString (the model has no String variables)");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ModelData *copy;
    if (!fw_allowed(INST, "fmi2GetFMUstate", ANY_STATE)) {
        return fmi2Error;
    }
    copy = (ModelData *)(*FMUstate ? *FMUstate : malloc(sizeof(ModelData)));
    if (!copy) {
        return fmi2Error;
    }
    memcpy(copy, &INST->d, sizeof(ModelData));
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    if (!fw_allowed(INST, "fmi2SetFMUstate", ANY_STATE) || !FMUstate) {
        return fmi2Error;
    }
    memcpy(&INST->d, FMUstate, sizeof(ModelData));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)c;
    if (FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)c;
    (void)FMUstate;
    *size = sizeof(ModelData);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    if (size != sizeof(ModelData) || !FMUstate) {
        return unsupported(c, "fmi2SerializeFMUstate with a buffer of the wrong size");
    }
    memcpy(serializedState, FMUstate, sizeof(ModelData));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    if (size != sizeof(ModelData)) {
        return unsupported(c, "fmi2DeSerializeFMUstate with a state of the wrong size");
    }
    *FMUstate = malloc(sizeof(ModelData));
    if (!*FMUstate) {
        return fmi2Error;
    }
    memcpy(*FMUstate, serializedState, sizeof(ModelData));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* Co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    return to_fmi2(fw_do_step(INST, "fmi2DoStep", currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (s == fmi2LastSuccessfulTime && c) {
        *value = INST->d.time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus for this status kind");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}

/* Model exchange: the importer integrates the states (value_access.c holds the rules). */
fmi2Status fmi2EnterEventMode(fmi2Component c) { return to_fmi2(fw_enter_event_mode(INST, "fmi2EnterEventMode")); }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    int defined = 0;
    double next = 0.0;
    FwStatus s;
    if (!eventInfo) {
        return unsupported(c, "fmi2NewDiscreteStates without an eventInfo");
    }
    s = fw_update_discrete_states(INST, "fmi2NewDiscreteStates", &defined, &next);
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = next;
    return to_fmi2(s);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    return to_fmi2(fw_enter_continuous_time_mode(INST, "fmi2EnterContinuousTimeMode"));
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    int enter = 0;
    FwStatus s;
    (void)noSetFMUStatePriorToCurrentPoint;
    s = fw_completed_integrator_step(INST, "fmi2CompletedIntegratorStep", &enter);
    if (enterEventMode) {
        *enterEventMode = enter ? fmi2True : fmi2False;
    }
    if (terminateSimulation) {
        *terminateSimulation = fmi2False;
    }
    return to_fmi2(s);
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) { return to_fmi2(fw_set_time(INST, "fmi2SetTime", time)); }

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    return to_fmi2(fw_set_states(INST, "fmi2SetContinuousStates", x, nx));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    return to_fmi2(fw_get_derivatives(INST, "fmi2GetDerivatives", derivatives, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators;
    return to_fmi2(fw_get_event_indicators(INST, "fmi2GetEventIndicators", ni));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    return to_fmi2(fw_get_states(INST, "fmi2GetContinuousStates", x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    return to_fmi2(fw_get_nominals(INST, "fmi2GetNominalsOfContinuousStates", x_nominal, nx));
}
