/*
 * sasa status shim: the linux64 binary of the sasa FMI 2.0 co-simulation FMUs.
 *
 * pythonfmu 0.7.0's library (shipped in the FMU as binaries/linux64/<modelIdentifier>_pythonfmu.so)
 * cannot return fmi2Error for a recoverable error of the Python slave: it maps every Python
 * exception to fmi2Fatal (and its exception handler unbalances reference counts), ignores the
 * return values of exit_initialization_mode and of the setters, and maps a do_step returning
 * False to fmi2Discard.
 *
 * This library is the FMU's binary (binaries/linux64/<modelIdentifier>.so). It exports every
 * function of the FMI 2.0 co-simulation API and forwards each call to pythonfmu's library, which it
 * loads from its own directory (dladdr + dlopen(RTLD_LOCAL | RTLD_NOW)) at the first
 * fmi2GetTypesPlatform / fmi2GetVersion / fmi2Instantiate. Around each forwarded call it keeps a
 * thread-local "reported status", reset to fmi2OK before the call; the Python slave, running
 * inside that call on the same thread, raises it with sasa_shim_report_status() (through ctypes);
 * the shim returns the worse of the forwarded status and the reported one. So the slave logs its
 * message (pythonfmu delivers it when the Python method returns normally), reports fmi2Error and
 * returns normally: pythonfmu's exception path is never taken.
 *
 * sasa_shim_report_status() returns 1 only while a forwarded call of this very library is in
 * progress on the calling thread, and 0 otherwise (no call in progress, e.g. another copy of the
 * library than the one the host loaded): the slave then falls back to pythonfmu's own statuses.
 *
 * Prototypes: the FMI 2.0 standard headers (fmi2Functions.h, as shipped with FMPy).
 * Build: cc -O2 -shared -fPIC -fvisibility=hidden -I<fmi2 headers> status_shim.c -ldl -s
 * (sasa.fmi.native.compile_status_shim).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define SASA_SHIM_VERSION 1
#define TARGET_SUFFIX "_pythonfmu.so"

/* ---- the forwarded functions: name, and the FMI type of the function ------------------------ */
#define SASA_FMI2_FUNCTIONS(X)                                                                     \
    X(fmi2GetTypesPlatform) X(fmi2GetVersion) X(fmi2SetDebugLogging) X(fmi2Instantiate)             \
    X(fmi2FreeInstance) X(fmi2SetupExperiment) X(fmi2EnterInitializationMode)                      \
    X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) X(fmi2GetReal) X(fmi2GetInteger)  \
    X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean)          \
    X(fmi2SetString) X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate)                     \
    X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate)              \
    X(fmi2GetDirectionalDerivative) X(fmi2SetRealInputDerivatives)                                 \
    X(fmi2GetRealOutputDerivatives) X(fmi2DoStep) X(fmi2CancelStep) X(fmi2GetStatus)               \
    X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) X(fmi2GetBooleanStatus) X(fmi2GetStringStatus)

static struct {
#define X(name) name##TYPE *name;
    SASA_FMI2_FUNCTIONS(X)
#undef X
} target;

static pthread_once_t load_once = PTHREAD_ONCE_INIT;
static void *target_lib;
static char target_path[PATH_MAX + sizeof TARGET_SUFFIX];
static char load_error[PATH_MAX + 512];

/* Forwarded calls in progress on this thread, and the worst status reported during the
 * innermost one. */
static __thread int call_depth;
static __thread int reported_status;

/* The path of this library, made absolute when it is loaded (the host may chdir later). */
__attribute__((constructor)) static void find_target(void) {
    Dl_info info;
    char self[PATH_MAX];
    size_t n;
    if (!dladdr((void *)&find_target, &info) || info.dli_fname == NULL) {
        snprintf(load_error, sizeof load_error, "dladdr found no path for the status shim");
        return;
    }
    if (realpath(info.dli_fname, self) == NULL) {
        snprintf(self, sizeof self, "%s", info.dli_fname);
    }
    n = strlen(self);
    if (n > 3 && strcmp(self + n - 3, ".so") == 0) {
        n -= 3;
    }
    snprintf(target_path, sizeof target_path, "%.*s%s", (int)n, self, TARGET_SUFFIX);
}

static void load_target(void) {
    if (target_path[0] == '\0') {
        return; /* load_error set by find_target */
    }
    target_lib = dlopen(target_path, RTLD_LOCAL | RTLD_NOW);
    if (target_lib == NULL) {
        const char *e = dlerror();
        snprintf(load_error, sizeof load_error, "cannot load %s: %s", target_path, e ? e : "?");
        return;
    }
#define X(name)                                                                                    \
    target.name = (name##TYPE *)dlsym(target_lib, #name);                                          \
    if (target.name == NULL) {                                                                     \
        snprintf(load_error, sizeof load_error, "%s has no %s", target_path, #name);               \
        target_lib = NULL;                                                                         \
        return;                                                                                    \
    }
    SASA_FMI2_FUNCTIONS(X)
#undef X
}

static int loaded(void) {
    pthread_once(&load_once, load_target);
    return target_lib != NULL;
}

/* ---- the status channel -------------------------------------------------------------------- */

/* Raise the status the current forwarded call returns (on this thread) to at least `status`
 * (fmi2OK .. fmi2Fatal). Returns 1 if a forwarded call of this library is in progress on this
 * thread (the status will be returned), 0 otherwise (nothing recorded). */
FMI2_Export int sasa_shim_report_status(int status) {
    if (call_depth <= 0 || status < fmi2OK || status > fmi2Fatal) {
        return 0;
    }
    if (status > reported_status) {
        reported_status = status;
    }
    return 1;
}

/* The interface version of this shim (1). */
FMI2_Export int sasa_shim_version(void) { return SASA_SHIM_VERSION; }

#define ENTER                                                                                      \
    const int saved_status = reported_status;                                                      \
    reported_status = fmi2OK;                                                                      \
    ++call_depth;

#define LEAVE(status)                                                                              \
    --call_depth;                                                                                  \
    if (reported_status > (int)(status) && (status) != fmi2Pending) {                              \
        (status) = (fmi2Status)reported_status;                                                    \
    }                                                                                              \
    reported_status = saved_status;

/* A function of an instance returning fmi2Status: forward, then merge the reported status. */
#define FORWARD(name, params, args)                                                                \
    fmi2Status name params {                                                                       \
        fmi2Status status;                                                                         \
        ENTER                                                                                      \
        status = target.name args;                                                                 \
        LEAVE(status)                                                                              \
        return status;                                                                             \
    }

/* ---- FMI 2.0: common functions ------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) {
    return loaded() ? target.fmi2GetTypesPlatform() : fmi2TypesPlatform;
}

const char *fmi2GetVersion(void) { return loaded() ? target.fmi2GetVersion() : fmi2Version; }

FORWARD(fmi2SetDebugLogging,
        (fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]),
        (c, loggingOn, nCategories, categories))

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    fmi2Component c;
    if (!loaded()) {
        if (functions != NULL && functions->logger != NULL) {
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                              "logStatusFatal", "sasa status shim: %s", load_error);
        }
        return NULL;
    }
    {
        /* a status reported while the slave is created is not returned: there is no status */
        ENTER
        c = target.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation,
                                   functions, visible, loggingOn);
        --call_depth;
        reported_status = saved_status;
    }
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    ENTER
    target.fmi2FreeInstance(c);
    --call_depth;
    reported_status = saved_status;
}

FORWARD(fmi2SetupExperiment,
        (fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
         fmi2Boolean stopTimeDefined, fmi2Real stopTime),
        (c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Terminate, (fmi2Component c), (c))
FORWARD(fmi2Reset, (fmi2Component c), (c))

FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]),
        (c, vr, nvr, value))
FORWARD(fmi2GetInteger,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]),
        (c, vr, nvr, value))
FORWARD(fmi2GetBoolean,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]),
        (c, vr, nvr, value))
FORWARD(fmi2GetString,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]),
        (c, vr, nvr, value))
FORWARD(fmi2SetReal,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]),
        (c, vr, nvr, value))
FORWARD(fmi2SetInteger,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]),
        (c, vr, nvr, value))
FORWARD(fmi2SetBoolean,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]),
        (c, vr, nvr, value))
FORWARD(fmi2SetString,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]),
        (c, vr, nvr, value))

FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *FMUstate), (c, FMUstate))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate FMUstate), (c, FMUstate))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *FMUstate), (c, FMUstate))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate FMUstate, size_t *size),
        (c, FMUstate, size))
FORWARD(fmi2SerializeFMUstate,
        (fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size),
        (c, FMUstate, serializedState, size))
FORWARD(fmi2DeSerializeFMUstate,
        (fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate),
        (c, serializedState, size, FMUstate))

FORWARD(fmi2GetDirectionalDerivative,
        (fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
         const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
         fmi2Real dvUnknown[]),
        (c, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown))

/* ---- FMI 2.0: co-simulation ------------------------------------------------------------------ */

FORWARD(fmi2SetRealInputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
         const fmi2Real value[]),
        (c, vr, nvr, order, value))
FORWARD(fmi2GetRealOutputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
         fmi2Real value[]),
        (c, vr, nvr, order, value))
FORWARD(fmi2DoStep,
        (fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
         fmi2Boolean noSetFMUStatePriorToCurrentPoint),
        (c, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint))
FORWARD(fmi2CancelStep, (fmi2Component c), (c))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status *value), (c, s, value))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Real *value), (c, s, value))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer *value),
        (c, s, value))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value),
        (c, s, value))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String *value),
        (c, s, value))
