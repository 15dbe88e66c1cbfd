/* FMI 2.0 lifecycle driver for the native SASA FMUs (tests/test_native_fmus.py runs it under
 * valgrind memcheck): two instances; an invalid parameter (fmi2Error), reset, initialisation;
 * steps; a non-finite input (fmi2Error); FMU state get / set / serialize / deserialize / free;
 * reset again; terminate and free. Exit status 0 only if every call returned what it should.
 *
 * usage: lifecycle BINARY GUID INPUT_VR BAD_PARAM_VR BAD_VALUE
 * (INPUT_VR < 0: no Real input; BAD_PARAM_VR a Real parameter set to BAD_VALUE) */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }
#define EXPECT(call, status) do { fmi2Status s_ = (call); if (s_ != (status)) { \
    fprintf(stderr, "line %d: %s returned %d, expected %d\n", __LINE__, #call, s_, status); \
    return 1; } } while (0)

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env; (void)category;
    fprintf(stderr, "[%s %d] %s\n", name, status, message);
}

int main(int argc, char **argv)
{
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c[2];
    fmi2ValueReference in_vr, bad_vr;
    int have_input;
    double bad, nan_value = NAN, one = 1.0, out0[1], out1[1];
    fmi2FMUstate state = NULL, state2 = NULL;
    size_t size;
    fmi2Byte *bytes;
    if (argc != 6) { fprintf(stderr, "usage: %s BINARY GUID INPUT_VR BAD_PARAM_VR BAD_VALUE\n", argv[0]); return 2; }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    have_input = atoi(argv[3]) >= 0;
    in_vr = (fmi2ValueReference)(have_input ? atoi(argv[3]) : 0);
    bad_vr = (fmi2ValueReference)atoi(argv[4]);
    bad = atof(argv[5]);
    {
        LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment)
        LOAD(fmi2EnterInitializationMode) LOAD(fmi2ExitInitializationMode) LOAD(fmi2Terminate)
        LOAD(fmi2Reset) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep) LOAD(fmi2GetFMUstate)
        LOAD(fmi2SetFMUstate) LOAD(fmi2FreeFMUstate) LOAD(fmi2SerializedFMUstateSize)
        LOAD(fmi2SerializeFMUstate) LOAD(fmi2DeSerializeFMUstate)
        for (int i = 0; i < 2; i++) {
            c[i] = fmi2Instantiate(i ? "second" : "first", fmi2CoSimulation, argv[2], "file:///tmp",
                                   &cb, fmi2False, fmi2True);
            if (!c[i]) { fprintf(stderr, "instantiate failed\n"); return 1; }
        }
        /* invalid parameter: fmi2Error, then reset and a valid initialisation */
        EXPECT(fmi2SetupExperiment(c[0], fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
        EXPECT(fmi2EnterInitializationMode(c[0]), fmi2OK);
        EXPECT(fmi2SetReal(c[0], &bad_vr, 1, &bad), fmi2OK);
        EXPECT(fmi2ExitInitializationMode(c[0]), fmi2Error);
        EXPECT(fmi2DoStep(c[0], 0.0, 0.01, fmi2True), fmi2Error);
        EXPECT(fmi2Reset(c[0]), fmi2OK);
        for (int i = 0; i < 2; i++) {
            EXPECT(fmi2SetupExperiment(c[i], fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
            EXPECT(fmi2EnterInitializationMode(c[i]), fmi2OK);
            EXPECT(fmi2ExitInitializationMode(c[i]), fmi2OK);
        }
        for (int k = 0; k < 20; k++)
            for (int i = 0; i < 2; i++) {
                if (have_input) EXPECT(fmi2SetReal(c[i], &in_vr, 1, &one), fmi2OK);
                EXPECT(fmi2DoStep(c[i], k * 0.01, 0.01, fmi2False), fmi2OK);
            }
        if (have_input) {   /* non-finite input: fmi2Error, state unchanged */
            EXPECT(fmi2SetReal(c[0], &in_vr, 1, &nan_value), fmi2OK);
            EXPECT(fmi2DoStep(c[0], 0.2, 0.01, fmi2False), fmi2Error);
            EXPECT(fmi2SetReal(c[0], &in_vr, 1, &one), fmi2OK);
        }
        /* FMU state: get, step, set, serialize, deserialize into the other instance */
        EXPECT(fmi2GetFMUstate(c[0], &state), fmi2OK);
        EXPECT(fmi2DoStep(c[0], 0.2, 0.01, fmi2False), fmi2OK);
        EXPECT(fmi2SetFMUstate(c[0], state), fmi2OK);
        EXPECT(fmi2SerializedFMUstateSize(c[0], state, &size), fmi2OK);
        bytes = malloc(size);
        EXPECT(fmi2SerializeFMUstate(c[0], state, bytes, size), fmi2OK);
        EXPECT(fmi2DeSerializeFMUstate(c[1], bytes, size, &state2), fmi2OK);
        EXPECT(fmi2SetFMUstate(c[1], state2), fmi2OK);
        EXPECT(fmi2DeSerializeFMUstate(c[1], bytes, size - 1, &state2), fmi2Error);
        free(bytes);
        for (int i = 0; i < 2; i++) EXPECT(fmi2DoStep(c[i], 0.2, 0.01, fmi2False), fmi2OK);
        {
            fmi2ValueReference first = 0;
            EXPECT(fmi2GetReal(c[0], &first, 1, out0), fmi2OK);
            EXPECT(fmi2GetReal(c[1], &first, 1, out1), fmi2OK);
            if (memcmp(out0, out1, sizeof out0) != 0) { fprintf(stderr, "restored states differ\n"); return 1; }
        }
        EXPECT(fmi2FreeFMUstate(c[0], &state), fmi2OK);
        EXPECT(fmi2FreeFMUstate(c[1], &state2), fmi2OK);
        EXPECT(fmi2Reset(c[1]), fmi2OK);
        for (int i = 0; i < 2; i++) {
            EXPECT(fmi2Terminate(c[i]), fmi2OK);
            fmi2FreeInstance(c[i]);
        }
    }
    dlclose(lib);
    printf("lifecycle ok\n");
    return 0;
}
