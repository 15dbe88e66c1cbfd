/* The FMI 2.0 co-simulation layer shared by every native SASA FMU (over sasa_common.c and the
 * model file). Prototypes from the standard header fmi2Functions.h (not shipped in the FMU:
 * FMPy and other importers provide it); with no FMI2_FUNCTION_PREFIX the names are unprefixed. */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "sasa_model.h"

typedef struct {
    fmi2CallbackFunctions cb;
} Fmi2Env;

static void fmi2_log(ModelInstance *inst, int status, const char *category, const char *msg)
{
    Fmi2Env *env = (Fmi2Env *)inst->fmi_env;
    char fmt[2048];
    size_t k = 0;
    if (env->cb.logger == NULL) return;
    /* the logger takes the message as a printf format (importers such as FMPy print the format
     * itself): escape '%' */
    for (const char *p = msg; *p && k + 2 < sizeof fmt; p++) {
        if (*p == '%') fmt[k++] = '%';
        fmt[k++] = *p;
    }
    fmt[k] = '\0';
    env->cb.logger(env->cb.componentEnvironment, inst->instance_name, (fmi2Status)status, category, fmt);
}

#define INST ((ModelInstance *)c)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories; (void)categories;
    if (c == NULL) return fmi2Error;
    INST->logging_on = loggingOn != 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    ModelInstance *inst;
    Fmi2Env *env;
    (void)fmuResourceLocation; (void)visible;
    if (functions == NULL) return NULL;
    if (fmuType != fmi2CoSimulation || fmuGUID == NULL || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "%s: %s", MODEL_NAME, fmuType != fmi2CoSimulation ?
                              "only co-simulation is supported" : "the GUID does not match this FMU");
        return NULL;
    }
    inst = (ModelInstance *)calloc(1, sizeof *inst);
    env = (Fmi2Env *)calloc(1, sizeof *env);
    if (inst == NULL || env == NULL) { free(inst); free(env); return NULL; }
    env->cb = *functions;
    inst->fmi_env = env;
    inst->log = fmi2_log;
    inst->fmi_version = 2;
    inst->logging_on = loggingOn != 0;
    strncpy(inst->instance_name, instanceName ? instanceName : "", sizeof inst->instance_name - 1);
    sasa_set_start_values(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (c == NULL) return;
    free(INST->fmi_env);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (c == NULL) return fmi2Error;
    INST->x.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    if (c == NULL) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    if (c == NULL) return fmi2Error;
    return (fmi2Status)sasa_exit_initialization(INST);
}

fmi2Status fmi2Terminate(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2Reset(fmi2Component c)
{
    if (c == NULL) return fmi2Error;
    sasa_reset(INST);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    if (c == NULL) return fmi2Error;
    for (size_t k = 0; k < nvr; k++)
        if (sasa_get_real(INST, (int)vr[k], &value[k]) != SASA_OK) return fmi2Error;
    return fmi2OK;
}

static fmi2Status get_ints(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, int value[], char type)
{
    if (c == NULL) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        /* FMI 2.0 reads and writes an Enumeration ('E') as an Integer */
        if (vr[k] >= N_VARIABLES || (VARIABLES[vr[k]].type != type
                                     && !(type == 'I' && VARIABLES[vr[k]].type == 'E'))) {
            sasa_logf(INST, SASA_ERROR, "value reference %u is not of type %s", (unsigned)vr[k],
                      type == 'B' ? "Boolean" : "Integer");
            return fmi2Error;
        }
        if (sasa_get_int(INST, (int)vr[k], &value[k]) != SASA_OK) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return get_ints(c, vr, nvr, value, 'I');
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return get_ints(c, vr, nvr, value, 'B');
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    (void)vr; (void)value;
    if (c == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    sasa_logf(INST, SASA_ERROR, "%s has no String variables", MODEL_NAME);
    return fmi2Error;
}

static fmi2Status set_values(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                             const double *reals, const int *ints, char type)
{
    if (c == NULL) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] >= N_VARIABLES || (VARIABLES[vr[k]].type != type
                                     && !(type == 'I' && VARIABLES[vr[k]].type == 'E'))) {
            sasa_logf(INST, SASA_ERROR, "value reference %u is not of type %s", (unsigned)vr[k],
                      type == 'R' ? "Real" : type == 'B' ? "Boolean" : "Integer");
            return fmi2Error;
        }
        if (sasa_set_value(INST, (int)vr[k], reals ? reals[k] : (double)ints[k]) != SASA_OK)
            return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return set_values(c, vr, nvr, value, NULL, 'R');
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    return set_values(c, vr, nvr, NULL, value, 'I');
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    return set_values(c, vr, nvr, NULL, value, 'B');
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    (void)vr; (void)value;
    if (c == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    sasa_logf(INST, SASA_ERROR, "%s has no String variables", MODEL_NAME);
    return fmi2Error;
}

/* ---- FMU state: a copy of the Snapshot; serialised as a header and its bytes ------------------ */
typedef struct {
    char token[40];       /* INSTANTIATION_TOKEN: the state belongs to this FMU */
    size_t size;          /* sizeof(Snapshot) */
} StateHeader;

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    Snapshot *s;
    if (c == NULL || state == NULL) return fmi2Error;
    s = (Snapshot *)(*state ? *state : malloc(sizeof *s));
    if (s == NULL) return fmi2Error;
    *s = INST->x;
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    if (c == NULL) return fmi2Error;
    if (state == NULL) {
        sasa_logf(INST, SASA_ERROR, "fmi2SetFMUstate failed: no state");
        return fmi2Error;
    }
    return (fmi2Status)sasa_restore(INST, (const Snapshot *)state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    if (c == NULL) return fmi2Error;
    if (state) { free(*state); *state = NULL; }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    (void)state;
    if (c == NULL) return fmi2Error;
    *size = sizeof(StateHeader) + sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    StateHeader h;
    if (c == NULL || state == NULL) return fmi2Error;
    if (size < sizeof h + sizeof(Snapshot)) {
        sasa_logf(INST, SASA_ERROR, "fmi2SerializeFMUstate: buffer of %zu bytes, need %zu", size,
                  sizeof h + sizeof(Snapshot));
        return fmi2Error;
    }
    memset(&h, 0, sizeof h);
    strncpy(h.token, INSTANTIATION_TOKEN, sizeof h.token - 1);
    h.size = sizeof(Snapshot);
    memcpy(bytes, &h, sizeof h);
    memcpy(bytes + sizeof h, state, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    StateHeader h;
    Snapshot *s;
    if (c == NULL || state == NULL) return fmi2Error;
    if (size != sizeof h + sizeof(Snapshot)) {
        sasa_logf(INST, SASA_ERROR, "cannot deserialise the FMU state: %zu bytes, expected %zu", size,
                  sizeof h + sizeof(Snapshot));
        return fmi2Error;
    }
    memcpy(&h, bytes, sizeof h);
    if (strncmp(h.token, INSTANTIATION_TOKEN, sizeof h.token - 1) != 0 || h.size != sizeof(Snapshot)) {
        sasa_logf(INST, SASA_ERROR, "cannot deserialise the FMU state: it belongs to another FMU");
        return fmi2Error;
    }
    s = (Snapshot *)(*state ? *state : malloc(sizeof *s));
    if (s == NULL) return fmi2Error;
    memcpy(s, bytes + sizeof h, sizeof *s);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (c) sasa_logf(INST, SASA_ERROR, "directional derivatives are not provided");
    return fmi2Error;
}

/* ---- co-simulation ---------------------------------------------------------------------------- */
/* The first derivative of an input with a rate input is written to it (SasaPlant: V[i] -> V_rate[i]) */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    if (c == NULL) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        int rate = vr[k] < N_VARIABLES ? VARIABLES[vr[k]].rate_vr : -1;
        if (order[k] != 1 || rate < 0) {
            sasa_logf(INST, SASA_ERROR, "fmi2SetRealInputDerivatives: order %d of value reference %u: "
                      "only the first derivative of an input with a rate input is supported",
                      (int)order[k], (unsigned)vr[k]);
            return fmi2Error;
        }
        if (sasa_set_value(INST, rate, value[k]) != SASA_OK) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)order; (void)value;
    if (c == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    sasa_logf(INST, SASA_ERROR, "output derivatives are not provided");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c == NULL) return fmi2Error;
    return (fmi2Status)sasa_do_step(INST, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    if (c) sasa_logf(INST, SASA_ERROR, "fmi2CancelStep: doStep never runs asynchronously");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    if (c) sasa_logf(INST, SASA_ERROR, "fmi2GetStatus: doStep never runs asynchronously");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (c == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *value = INST->x.time; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    return c ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (c == NULL) return fmi2Error;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    return c ? fmi2Discard : fmi2Error;
}

/* ---- model exchange: not provided (co-simulation FMUs); exported because importers resolve every
 * FMI 2.0 function ----------------------------------------------------------------------------- */
static fmi2Status no_model_exchange(fmi2Component c)
{
    if (c) sasa_logf(INST, SASA_ERROR, "%s is a co-simulation FMU: model exchange is not provided",
                     MODEL_NAME);
    return fmi2Error;
}

/* a model-exchange function of c and the given parameters */
#define FMI2_NO_ME(name, ...) fmi2Status name(fmi2Component c, __VA_ARGS__) { return no_model_exchange(c); }
#define FMI2_NO_ME0(name) fmi2Status name(fmi2Component c) { return no_model_exchange(c); }

FMI2_NO_ME0(fmi2EnterEventMode)
FMI2_NO_ME(fmi2NewDiscreteStates, fmi2EventInfo *eventInfo)
FMI2_NO_ME0(fmi2EnterContinuousTimeMode)
FMI2_NO_ME(fmi2CompletedIntegratorStep, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
           fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
FMI2_NO_ME(fmi2SetTime, fmi2Real time)
FMI2_NO_ME(fmi2SetContinuousStates, const fmi2Real x[], size_t nx)
FMI2_NO_ME(fmi2GetDerivatives, fmi2Real derivatives[], size_t nx)
FMI2_NO_ME(fmi2GetEventIndicators, fmi2Real eventIndicators[], size_t ni)
FMI2_NO_ME(fmi2GetContinuousStates, fmi2Real x[], size_t nx)
FMI2_NO_ME(fmi2GetNominalsOfContinuousStates, fmi2Real x_nominal[], size_t nx)
