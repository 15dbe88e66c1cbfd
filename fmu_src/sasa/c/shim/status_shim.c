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
 * Instantiation failures: pythonfmu 0.7.0 gives the reason why its slave could not be created (for
 * example a module the host's Python lacks) to the host's logger only when debug logging is on.
 * The slave script reports its reason with sasa_shim_report_instantiate_error() (through ctypes)
 * during the forwarded fmi2Instantiate; when pythonfmu then returns NULL, the shim logs the reason
 * (or, with none reported, that pythonfmu could not create the slave) at fmi2Error.
 *
 * Input derivatives: fmi2SetRealInputDerivatives (order 1) is mapped onto the FMU's rate inputs
 * (SasaPlant: the derivative of V[i] is written to V_rate[i]), read at the first fmi2Instantiate
 * from <resources>/sasa_input_rates.txt (lines "<valueReference of the input> <valueReference of
 * its rate input>", written by sasa.fmi.build; the modelDescription then says
 * canInterpolateInputs="true"). A derivative holds, like any input, until it is set again. Other
 * orders, or an input without a rate input, give fmi2Error with a logged message.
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

#define SASA_SHIM_VERSION 2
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

/* The reason reported by the slave during the fmi2Instantiate in progress on this thread. */
static __thread int instantiating;
static __thread char instantiate_error[1024];

/* Record why the slave being created cannot be (a text, copied; at most 1023 bytes are kept).
 * Returns 1 if an fmi2Instantiate of this library is in progress on this thread (the text is
 * logged at fmi2Error if pythonfmu returns no instance), 0 otherwise (nothing recorded). */
FMI2_Export int sasa_shim_report_instantiate_error(const char *message) {
    if (!instantiating || message == NULL) {
        return 0;
    }
    snprintf(instantiate_error, sizeof instantiate_error, "%s", message);
    return 1;
}

/* The interface version of this shim (2: with sasa_shim_report_instantiate_error). */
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

/* ---- instances: the host's logger, for the shim's own messages -------------------------------- */

typedef struct instance_entry {
    fmi2Component c;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char name[128];
    struct instance_entry *next;
} instance_entry;

static instance_entry *instances;
static pthread_mutex_t instances_lock = PTHREAD_MUTEX_INITIALIZER;

static void remember_instance(fmi2Component c, fmi2String name, const fmi2CallbackFunctions *f) {
    instance_entry *e;
    if (c == NULL || f == NULL || f->logger == NULL || (e = calloc(1, sizeof *e)) == NULL) {
        return;
    }
    e->c = c;
    e->logger = f->logger;
    e->env = f->componentEnvironment;
    snprintf(e->name, sizeof e->name, "%s", name ? name : "");
    pthread_mutex_lock(&instances_lock);
    e->next = instances;
    instances = e;
    pthread_mutex_unlock(&instances_lock);
}

static void forget_instance(fmi2Component c) {
    instance_entry **p, *e;
    pthread_mutex_lock(&instances_lock);
    for (p = &instances; *p != NULL; p = &(*p)->next) {
        if ((*p)->c == c) {
            e = *p;
            *p = e->next;
            free(e);
            break;
        }
    }
    pthread_mutex_unlock(&instances_lock);
}

/* Log message at fmi2Error through a host's logger (if any). */
static void log_with(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
                     const char *message) {
    /* the message is the format itself (hosts such as FMPy do not expand varargs): '%' -> '%%' */
    char text[2048];
    size_t k = 0;
    if (logger == NULL) {
        return;
    }
    for (; *message != '\0' && k + 2 < sizeof text; ++message) {
        if (*message == '%') {
            text[k++] = '%';
        }
        text[k++] = *message;
    }
    text[k] = '\0';
    logger(env, name ? name : "", fmi2Error, "logStatusError", text);
}

static void log_error(fmi2Component c, const char *message) {
    instance_entry *e;
    fmi2CallbackLogger logger = NULL;
    fmi2ComponentEnvironment env = NULL;
    char name[128] = "";
    pthread_mutex_lock(&instances_lock);
    for (e = instances; e != NULL; e = e->next) {
        if (e->c == c) {
            logger = e->logger;
            env = e->env;
            snprintf(name, sizeof name, "%s", e->name);
            break;
        }
    }
    pthread_mutex_unlock(&instances_lock);
    log_with(logger, env, name, message);
}

/* ---- input derivatives -> rate inputs ------------------------------------------------------- */

#define MAX_RATE_PAIRS 1024
static fmi2ValueReference rate_of_input[MAX_RATE_PAIRS][2]; /* (input, its rate input) */
static int n_rate_pairs = -1;                                /* -1: table not read yet */
static pthread_mutex_t rates_lock = PTHREAD_MUTEX_INITIALIZER;

/* The path of a file:// URI (RFC 8089: file:///p, file:/p, file://localhost/p), %XX decoded. */
static int uri_to_path(const char *uri, char *out, size_t size) {
    const char *p = uri;
    size_t k = 0;
    if (strncmp(p, "file://localhost/", 17) == 0) {
        p += 16;
    } else if (strncmp(p, "file:///", 8) == 0) {
        p += 7;
    } else if (strncmp(p, "file:/", 6) == 0) {
        p += 5;
    } else {
        return 0;
    }
    while (*p != '\0' && k + 1 < size) {
        if (p[0] == '%' && p[1] != '\0' && p[2] != '\0') {
            char hex[3] = {p[1], p[2], '\0'};
            out[k++] = (char)strtol(hex, NULL, 16);
            p += 3;
        } else {
            out[k++] = *p++;
        }
    }
    out[k] = '\0';
    return *p == '\0';
}

static void read_rate_table(fmi2String resource_uri) {
    char dir[PATH_MAX], path[PATH_MAX + 32];
    FILE *f;
    unsigned long a, b;
    size_t n;
    pthread_mutex_lock(&rates_lock);
    if (n_rate_pairs >= 0 || resource_uri == NULL || !uri_to_path(resource_uri, dir, sizeof dir)) {
        pthread_mutex_unlock(&rates_lock);
        return;
    }
    n = strlen(dir);
    while (n > 0 && dir[n - 1] == '/') {
        dir[--n] = '\0';
    }
    snprintf(path, sizeof path, "%s/sasa_input_rates.txt", dir);
    n_rate_pairs = 0;
    if ((f = fopen(path, "r")) != NULL) {
        while (n_rate_pairs < MAX_RATE_PAIRS && fscanf(f, "%lu %lu", &a, &b) == 2) {
            rate_of_input[n_rate_pairs][0] = (fmi2ValueReference)a;
            rate_of_input[n_rate_pairs][1] = (fmi2ValueReference)b;
            ++n_rate_pairs;
        }
        fclose(f);
    }
    pthread_mutex_unlock(&rates_lock);
}

static int rate_input(fmi2ValueReference vr, fmi2ValueReference *rate) {
    int i;
    for (i = 0; i < n_rate_pairs; ++i) {
        if (rate_of_input[i][0] == vr) {
            *rate = rate_of_input[i][1];
            return 1;
        }
    }
    return 0;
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
        instantiating = 1;
        instantiate_error[0] = '\0';
        c = target.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation,
                                   functions, visible, loggingOn);
        instantiating = 0;
        --call_depth;
        reported_status = saved_status;
    }
    if (c == NULL && functions != NULL) {
        log_with(functions->logger, functions->componentEnvironment, instanceName,
                 instantiate_error[0] != '\0' ? instantiate_error
                 : "pythonfmu could not create the slave (fmi2Instantiate with loggingOn = "
                   "fmi2True shows pythonfmu's reason)");
    }
    if (c != NULL) {
        read_rate_table(fmuResourceLocation);
        remember_instance(c, instanceName, functions);
    }
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    forget_instance(c);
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

/* the typed getters and setters: fmi2Get<T> / fmi2Set<T> (vr, nvr, value) of each type */
#define FORWARD_GET(T)                                                                             \
    FORWARD(fmi2Get##T, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,              \
                         fmi2##T value[]), (c, vr, nvr, value))
#define FORWARD_SET(T)                                                                             \
    FORWARD(fmi2Set##T, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,              \
                         const fmi2##T value[]), (c, vr, nvr, value))
FORWARD_GET(Real)
FORWARD_GET(Integer)
FORWARD_GET(Boolean)
FORWARD_GET(String)
FORWARD_SET(Real)
FORWARD_SET(Integer)
FORWARD_SET(Boolean)
FORWARD_SET(String)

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

/* The first derivative of input vr[i] is written to its rate input (see the top of this file). */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    fmi2ValueReference stack_vrs[64], *rates = stack_vrs;
    fmi2Status status;
    char msg[256];
    size_t i;
    if (nvr == 0) {
        return fmi2OK;
    }
    if (nvr > sizeof stack_vrs / sizeof stack_vrs[0] &&
        (rates = malloc(nvr * sizeof *rates)) == NULL) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; ++i) {
        if (order[i] != 1 || !rate_input(vr[i], &rates[i])) {
            if (order[i] != 1) {
                snprintf(msg, sizeof msg, "fmi2SetRealInputDerivatives: order %d of value reference "
                         "%u: allowed order 1 (first-order hold)", (int)order[i], (unsigned)vr[i]);
            } else {
                snprintf(msg, sizeof msg, "fmi2SetRealInputDerivatives: value reference %u is not "
                         "an input that can be interpolated (allowed: the inputs with a rate input, "
                         "e.g. V[i] of SasaPlant)", (unsigned)vr[i]);
            }
            log_error(c, msg);
            if (rates != stack_vrs) {
                free(rates);
            }
            return fmi2Error;
        }
    }
    {
        ENTER
        status = target.fmi2SetReal(c, rates, nvr, value);
        LEAVE(status)
    }
    if (rates != stack_vrs) {
        free(rates);
    }
    return status;
}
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
/* fmi2Get<T>Status of each type */
#define FORWARD_STATUS(T)                                                                          \
    FORWARD(fmi2Get##T##Status, (fmi2Component c, const fmi2StatusKind s, fmi2##T *value),        \
            (c, s, value))
FORWARD_STATUS(Real)
FORWARD_STATUS(Integer)
FORWARD_STATUS(Boolean)
FORWARD_STATUS(String)
