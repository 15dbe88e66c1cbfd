/* The FMI 3.0 co-simulation layer shared by every native SASA FMU (over sasa_common.c and the
 * model file, the same as the FMI 2.0 layer). Variables are sasa.fmi.interface.fmi3_variables:
 * each indexed group is one array (VARIABLES3), then the independent variable `time`.
 * Prototypes from the standard header fmi3Functions.h (FMPy's copy; no FMI3_FUNCTION_PREFIX). */
#include <stdbool.h>
#include <limits.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "sasa_model.h"

#define VR_TIME N_VARIABLES3     /* the independent variable, registered last */

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Fmi3Env;

static void fmi3_log(ModelInstance *inst, int status, const char *category, const char *msg)
{
    Fmi3Env *e = (Fmi3Env *)inst->fmi_env;
    if (e->log) e->log(e->env, (fmi3Status)status, category, msg);
}

#define INST ((ModelInstance *)instance)

static fmi3Status not_provided(fmi3Instance instance, const char *function)
{
    if (instance) sasa_logf(INST, SASA_ERROR, "%s is not provided by this co-simulation FMU", function);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    (void)nCategories; (void)categories;
    if (instance == NULL) return fmi3Error;
    INST->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
    fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    ModelInstance *inst;
    Fmi3Env *e;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (instantiationToken == NULL || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0 || eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError", eventModeUsed ?
                       MODEL_NAME ": event mode is not supported" :
                       MODEL_NAME ": the instantiation token does not match this FMU");
        return NULL;
    }
    inst = (ModelInstance *)calloc(1, sizeof *inst);
    e = (Fmi3Env *)calloc(1, sizeof *e);
    if (inst == NULL || e == NULL) { free(inst); free(e); return NULL; }
    e->env = instanceEnvironment;
    e->log = logMessage;
    inst->fmi_env = e;
    inst->log = fmi3_log;
    inst->fmi_version = 3;
    inst->logging_on = loggingOn;
    strncpy(inst->instance_name, instanceName ? instanceName : "", sizeof inst->instance_name - 1);
    sasa_set_start_values(inst);
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
    fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
    fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   MODEL_NAME ": only co-simulation is supported");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
    fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
    fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   MODEL_NAME ": only co-simulation is supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    if (instance == NULL) return;
    free(INST->fmi_env);
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
    fmi3Float64 tolerance, fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (instance == NULL) return fmi3Error;
    INST->x.time = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)sasa_exit_initialization(INST);
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }

fmi3Status fmi3Reset(fmi3Instance instance)
{
    if (instance == NULL) return fmi3Error;
    sasa_reset(INST);
    return fmi3OK;
}

/* the FMI 2.0 value references of FMI 3.0 variable vr3, checked for type */
static int elements(fmi3Instance instance, fmi3ValueReference vr3, char type, int *first, int *count)
{
    if (vr3 >= N_VARIABLES3 || VARIABLES[VARIABLES3[vr3].first].type != type) {
        sasa_logf(INST, SASA_ERROR, "value reference %u is not a %s variable", (unsigned)vr3,
                  type == 'R' ? "Float64" : type == 'I' ? "Int32" : type == 'E' ? "Enumeration (Int64)"
                  : "Boolean");
        return 0;
    }
    *first = VARIABLES3[vr3].first;
    *count = VARIABLES3[vr3].count;
    return 1;
}

/* ---- getters and setters: the signature of each type's pair (fmi3Functions.h) ---------------- */
#define FMI3_GETTER(T)                                                                             \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],      \
                          size_t nValueReferences, fmi3##T values[], size_t nValues)
#define FMI3_SETTER(T)                                                                             \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],      \
                          size_t nValueReferences, const fmi3##T values[], size_t nValues)

FMI3_GETTER(Float64)
{
    size_t k = 0;
    if (instance == NULL) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        int first, count;
        if (valueReferences[i] == VR_TIME) {
            if (k >= nValues) goto short_buffer;
            values[k++] = INST->x.time;
            continue;
        }
        if (!elements(instance, valueReferences[i], 'R', &first, &count)) return fmi3Error;
        if (k + (size_t)count > nValues) goto short_buffer;
        for (int j = 0; j < count; j++)
            if (sasa_get_real(INST, first + j, &values[k++]) != SASA_OK) return fmi3Error;
    }
    return fmi3OK;
short_buffer:
    sasa_logf(INST, SASA_ERROR, "fmi3GetFloat64: nValues = %zu is too small", nValues);
    return fmi3Error;
}

static fmi3Status get_ints(fmi3Instance instance, const fmi3ValueReference vrs[], size_t nvr,
                           int32_t *ints, int64_t *longs, bool *bools, size_t nValues, char type)
{
    size_t k = 0;
    if (instance == NULL) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        int first, count;
        if (!elements(instance, vrs[i], type, &first, &count)) return fmi3Error;
        if (k + (size_t)count > nValues) {
            sasa_logf(INST, SASA_ERROR, "nValues = %zu is too small", nValues);
            return fmi3Error;
        }
        for (int j = 0; j < count; j++, k++) {
            int v;
            if (sasa_get_int(INST, first + j, &v) != SASA_OK) return fmi3Error;
            if (ints) ints[k] = v; else if (longs) longs[k] = v; else bools[k] = v != 0;
        }
    }
    return fmi3OK;
}

FMI3_GETTER(Int32)
{
    return get_ints(instance, valueReferences, nValueReferences, values, NULL, NULL, nValues, 'I');
}

FMI3_GETTER(Boolean)
{
    return get_ints(instance, valueReferences, nValueReferences, NULL, NULL, values, nValues, 'B');
}

static fmi3Status set_values(fmi3Instance instance, const fmi3ValueReference vrs[], size_t nvr,
                             const double *reals, const int32_t *ints, const int64_t *longs,
                             const bool *bools, size_t nValues, char type)
{
    size_t k = 0;
    if (instance == NULL) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        int first, count;
        if (type == 'R' && vrs[i] == VR_TIME) {
            sasa_logf(INST, SASA_ERROR, "time (independent) cannot be set");
            return fmi3Error;
        }
        if (!elements(instance, vrs[i], type, &first, &count)) return fmi3Error;
        if (k + (size_t)count > nValues) {
            sasa_logf(INST, SASA_ERROR, "nValues = %zu is too small", nValues);
            return fmi3Error;
        }
        for (int j = 0; j < count; j++, k++) {
            if (longs && (longs[k] < INT_MIN || longs[k] > INT_MAX)) {
                sasa_logf(INST, SASA_ERROR, "%s = %lld: out of range", VARIABLES[first + j].name,
                          (long long)longs[k]);
                return fmi3Error;
            }
            const double v = reals ? reals[k] : ints ? (double)ints[k] : longs ? (double)longs[k]
                                                                             : (double)bools[k];
            if (sasa_set_value(INST, first + j, v) != SASA_OK) return fmi3Error;
        }
    }
    return fmi3OK;
}

FMI3_SETTER(Float64)
{
    return set_values(instance, valueReferences, nValueReferences, values, NULL, NULL, NULL, nValues, 'R');
}

FMI3_SETTER(Int32)
{
    return set_values(instance, valueReferences, nValueReferences, NULL, values, NULL, NULL, nValues, 'I');
}

FMI3_SETTER(Boolean)
{
    return set_values(instance, valueReferences, nValueReferences, NULL, NULL, NULL, values, nValues, 'B');
}

/* ---- FMU state: a copy of the Snapshot (as in fmi2_layer.c) ----------------------------------- */
typedef struct {
    char token[40];
    size_t size;
} StateHeader;

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    Snapshot *s;
    if (instance == NULL || FMUState == NULL) return fmi3Error;
    s = (Snapshot *)(*FMUState ? *FMUState : malloc(sizeof *s));
    if (s == NULL) return fmi3Error;
    *s = INST->x;
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    if (instance == NULL) return fmi3Error;
    if (FMUState == NULL) {
        sasa_logf(INST, SASA_ERROR, "fmi3SetFMUState failed: no state");
        return fmi3Error;
    }
    return (fmi3Status)sasa_restore(INST, (const Snapshot *)FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    if (instance == NULL) return fmi3Error;
    if (FMUState) { free(*FMUState); *FMUState = NULL; }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    (void)FMUState;
    if (instance == NULL) return fmi3Error;
    *size = sizeof(StateHeader) + sizeof(Snapshot);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    StateHeader h;
    if (instance == NULL || FMUState == NULL) return fmi3Error;
    if (size < sizeof h + sizeof(Snapshot)) {
        sasa_logf(INST, SASA_ERROR, "fmi3SerializeFMUState: buffer of %zu bytes, need %zu", size,
                  sizeof h + sizeof(Snapshot));
        return fmi3Error;
    }
    memset(&h, 0, sizeof h);
    strncpy(h.token, INSTANTIATION_TOKEN, sizeof h.token - 1);
    h.size = sizeof(Snapshot);
    memcpy(serializedState, &h, sizeof h);
    memcpy(serializedState + sizeof h, FMUState, sizeof(Snapshot));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    StateHeader h;
    Snapshot *s;
    if (instance == NULL || FMUState == NULL) return fmi3Error;
    if (size != sizeof h + sizeof(Snapshot)) {
        sasa_logf(INST, SASA_ERROR, "cannot deserialise the FMU state: %zu bytes, expected %zu",
                  size, sizeof h + sizeof(Snapshot));
        return fmi3Error;
    }
    memcpy(&h, serializedState, sizeof h);
    if (strncmp(h.token, INSTANTIATION_TOKEN, sizeof h.token - 1) != 0 || h.size != sizeof(Snapshot)) {
        sasa_logf(INST, SASA_ERROR, "cannot deserialise the FMU state: it belongs to another FMU");
        return fmi3Error;
    }
    s = (Snapshot *)(*FMUState ? *FMUState : malloc(sizeof *s));
    if (s == NULL) return fmi3Error;
    memcpy(s, serializedState + sizeof h, sizeof *s);
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
    fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
    fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
    fmi3Float64 *lastSuccessfulTime)
{
    int status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (instance == NULL) return fmi3Error;
    status = sasa_do_step(INST, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = false;
    if (terminateSimulation) *terminateSimulation = false;
    if (earlyReturn) *earlyReturn = false;
    if (lastSuccessfulTime) *lastSuccessfulTime = INST->x.time;
    return (fmi3Status)status;
}

/* Int64: the Enumeration variables (FMI 3.0 reads and writes enumerations as Int64) */
FMI3_GETTER(Int64)
{
    return get_ints(instance, valueReferences, nValueReferences, NULL, values, NULL, nValues, 'E');
}

FMI3_SETTER(Int64)
{
    return set_values(instance, valueReferences, nValueReferences, NULL, NULL, values, NULL, nValues,
                      'E');
}

/* ---- not provided (co-simulation without events, clocks or derivatives; no variable of these
 * types); exported because importers resolve every FMI 3.0 function ----------------------------- */
#define FMI3_NO_ACCESS(T)                                                                          \
    FMI3_GETTER(T) { return not_provided(instance, "fmi3Get" #T); }                                \
    FMI3_SETTER(T) { return not_provided(instance, "fmi3Set" #T); }

FMI3_NO_ACCESS(Float32)
FMI3_NO_ACCESS(Int8)
FMI3_NO_ACCESS(UInt8)
FMI3_NO_ACCESS(Int16)
FMI3_NO_ACCESS(UInt16)
FMI3_NO_ACCESS(UInt32)
FMI3_NO_ACCESS(UInt64)
FMI3_NO_ACCESS(String)

/* a function of instance and the given parameters that is not provided */
#define FMI3_STUB(name, ...)                                                                        \
    fmi3Status name(fmi3Instance instance, __VA_ARGS__) { return not_provided(instance, #name); }
#define FMI3_STUB0(name)                                                                           \
    fmi3Status name(fmi3Instance instance) { return not_provided(instance, #name); }
#define VRS const fmi3ValueReference valueReferences[], size_t nValueReferences
#define DERIVATIVE_ARGS const fmi3ValueReference unknowns[], size_t nUnknowns,                      \
    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,     \
    fmi3Float64 sensitivity[], size_t nSensitivity

FMI3_STUB(fmi3GetBinary, VRS, size_t valueSizes[], fmi3Binary values[], size_t nValues)
FMI3_STUB(fmi3SetBinary, VRS, const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
FMI3_STUB(fmi3GetClock, VRS, fmi3Clock values[])
FMI3_STUB(fmi3SetClock, VRS, const fmi3Clock values[])
FMI3_STUB(fmi3GetNumberOfVariableDependencies, fmi3ValueReference valueReference,
          size_t *nDependencies)
FMI3_STUB(fmi3GetVariableDependencies, fmi3ValueReference dependent,
          size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
          size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
          size_t nDependencies)
FMI3_STUB(fmi3GetDirectionalDerivative, DERIVATIVE_ARGS)
FMI3_STUB(fmi3GetAdjointDerivative, DERIVATIVE_ARGS)
FMI3_STUB(fmi3GetOutputDerivatives, VRS, const fmi3Int32 orders[], fmi3Float64 values[],
          size_t nValues)
FMI3_STUB0(fmi3EnterConfigurationMode)
FMI3_STUB0(fmi3ExitConfigurationMode)
FMI3_STUB0(fmi3EnterEventMode)
FMI3_STUB0(fmi3EvaluateDiscreteStates)
FMI3_STUB(fmi3UpdateDiscreteStates, fmi3Boolean *discreteStatesNeedUpdate,
          fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
          fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
          fmi3Float64 *nextEventTime)
/* clocks (scheduled execution) */
FMI3_STUB(fmi3GetIntervalDecimal, VRS, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
FMI3_STUB(fmi3GetIntervalFraction, VRS, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
          fmi3IntervalQualifier qualifiers[])
FMI3_STUB(fmi3GetShiftDecimal, VRS, fmi3Float64 shifts[])
FMI3_STUB(fmi3GetShiftFraction, VRS, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
FMI3_STUB(fmi3SetIntervalDecimal, VRS, const fmi3Float64 intervals[])
FMI3_STUB(fmi3SetIntervalFraction, VRS, const fmi3UInt64 counters[],
          const fmi3UInt64 resolutions[])
FMI3_STUB(fmi3SetShiftDecimal, VRS, const fmi3Float64 shifts[])
FMI3_STUB(fmi3SetShiftFraction, VRS, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
FMI3_STUB(fmi3ActivateModelPartition, fmi3ValueReference clockReference, fmi3Float64 activationTime)
/* model exchange */
FMI3_STUB0(fmi3EnterContinuousTimeMode)
FMI3_STUB(fmi3CompletedIntegratorStep, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
          fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
FMI3_STUB(fmi3SetTime, fmi3Float64 time)
FMI3_STUB(fmi3SetContinuousStates, const fmi3Float64 continuousStates[], size_t nContinuousStates)
FMI3_STUB(fmi3GetContinuousStateDerivatives, fmi3Float64 derivatives[], size_t nContinuousStates)
FMI3_STUB(fmi3GetEventIndicators, fmi3Float64 eventIndicators[], size_t nEventIndicators)
FMI3_STUB(fmi3GetContinuousStates, fmi3Float64 continuousStates[], size_t nContinuousStates)
FMI3_STUB(fmi3GetNominalsOfContinuousStates, fmi3Float64 nominals[], size_t nContinuousStates)
FMI3_STUB(fmi3GetNumberOfEventIndicators, size_t *nEventIndicators)
FMI3_STUB(fmi3GetNumberOfContinuousStates, size_t *nContinuousStates)
