/* FMI 3.0 lifecycle driver for the native SASA FMUs (run under valgrind memcheck by
 * tests/test_native_fmus.py): the FMI 3.0 counterpart of lifecycle.c.
 *
 * usage: lifecycle3 BINARY TOKEN INPUT_VR INPUT_COUNT BAD_PARAM_VR BAD_VALUE OUTPUT_VR OUTPUT_COUNT
 * (FMI 3.0 value references: a Float64 input (or -1) with its number of elements, a scalar Float64
 * parameter and an invalid value of it, a Float64 output with its number of elements) */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }
#define EXPECT(call, status) do { fmi3Status s_ = (call); if (s_ != (status)) { \
    fprintf(stderr, "line %d: %s returned %d, expected %d\n", __LINE__, #call, s_, status); \
    return 1; } } while (0)

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%d %s] %s\n", status, category, message);
}

int main(int argc, char **argv)
{
    void *lib;
    fmi3Instance c[2];
    fmi3ValueReference in_vr, bad_vr, out_vr;
    int have_input;
    size_t n_in, n_out;
    double bad, nan_values[64], ones[64], out0[64], out1[64];
    fmi3Boolean ev, term, early;
    fmi3Float64 last;
    fmi3FMUState state = NULL, state2 = NULL;
    size_t size;
    fmi3Byte *bytes;
    if (argc != 9) {
        fprintf(stderr, "usage: %s BINARY TOKEN INPUT_VR INPUT_COUNT BAD_PARAM_VR BAD_VALUE OUTPUT_VR "
                "OUTPUT_COUNT\n", argv[0]);
        return 2;
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    have_input = atoi(argv[3]) >= 0;
    in_vr = (fmi3ValueReference)(have_input ? atoi(argv[3]) : 0);
    n_in = (size_t)atoi(argv[4]);
    bad_vr = (fmi3ValueReference)atoi(argv[5]);
    bad = atof(argv[6]);
    out_vr = (fmi3ValueReference)atoi(argv[7]);
    n_out = (size_t)atoi(argv[8]);
    if (n_in > 64 || n_out > 64 || n_out < 1) return 2;
    for (int k = 0; k < 64; k++) { nan_values[k] = NAN; ones[k] = 1.0; }
    {
        LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3FreeInstance) LOAD(fmi3EnterInitializationMode)
        LOAD(fmi3ExitInitializationMode) LOAD(fmi3Terminate) LOAD(fmi3Reset) LOAD(fmi3SetFloat64)
        LOAD(fmi3GetFloat64) LOAD(fmi3DoStep) LOAD(fmi3GetFMUState) LOAD(fmi3SetFMUState)
        LOAD(fmi3FreeFMUState) LOAD(fmi3SerializedFMUStateSize) LOAD(fmi3SerializeFMUState)
        LOAD(fmi3DeserializeFMUState)
#define STEP(i, t) fmi3DoStep(c[i], (t), 0.01, fmi3False, &ev, &term, &early, &last)
        for (int i = 0; i < 2; i++) {
            c[i] = fmi3InstantiateCoSimulation(i ? "second" : "first", argv[2], NULL, fmi3False,
                                               fmi3True, fmi3False, fmi3False, NULL, 0, NULL, logger, NULL);
            if (!c[i]) { fprintf(stderr, "instantiate failed\n"); return 1; }
        }
        EXPECT(fmi3EnterInitializationMode(c[0], fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
        EXPECT(fmi3SetFloat64(c[0], &bad_vr, 1, &bad, 1), fmi3OK);
        EXPECT(fmi3ExitInitializationMode(c[0]), fmi3Error);
        EXPECT(STEP(0, 0.0), fmi3Error);
        EXPECT(fmi3Reset(c[0]), fmi3OK);
        for (int i = 0; i < 2; i++) {
            EXPECT(fmi3EnterInitializationMode(c[i], fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
            EXPECT(fmi3ExitInitializationMode(c[i]), fmi3OK);
        }
        for (int k = 0; k < 20; k++)
            for (int i = 0; i < 2; i++) {
                if (have_input) EXPECT(fmi3SetFloat64(c[i], &in_vr, 1, ones, n_in), fmi3OK);
                EXPECT(STEP(i, k * 0.01), fmi3OK);
            }
        if (have_input) {
            EXPECT(fmi3SetFloat64(c[0], &in_vr, 1, nan_values, n_in), fmi3OK);
            EXPECT(STEP(0, 0.2), fmi3Error);
            EXPECT(fmi3SetFloat64(c[0], &in_vr, 1, ones, n_in), fmi3OK);
        }
        EXPECT(fmi3GetFMUState(c[0], &state), fmi3OK);
        EXPECT(STEP(0, 0.2), fmi3OK);
        EXPECT(fmi3SetFMUState(c[0], state), fmi3OK);
        EXPECT(fmi3SerializedFMUStateSize(c[0], state, &size), fmi3OK);
        bytes = malloc(size);
        EXPECT(fmi3SerializeFMUState(c[0], state, bytes, size), fmi3OK);
        EXPECT(fmi3DeserializeFMUState(c[1], bytes, size, &state2), fmi3OK);
        EXPECT(fmi3SetFMUState(c[1], state2), fmi3OK);
        EXPECT(fmi3DeserializeFMUState(c[1], bytes, size - 1, &state2), fmi3Error);
        free(bytes);
        for (int i = 0; i < 2; i++) EXPECT(STEP(i, 0.2), fmi3OK);
        EXPECT(fmi3GetFloat64(c[0], &out_vr, 1, out0, n_out), fmi3OK);
        EXPECT(fmi3GetFloat64(c[1], &out_vr, 1, out1, n_out), fmi3OK);
        if (memcmp(out0, out1, n_out * sizeof out0[0]) != 0) { fprintf(stderr, "restored states differ\n"); return 1; }
        EXPECT(fmi3FreeFMUState(c[0], &state), fmi3OK);
        EXPECT(fmi3FreeFMUState(c[1], &state2), fmi3OK);
        EXPECT(fmi3Reset(c[1]), fmi3OK);
        for (int i = 0; i < 2; i++) {
            EXPECT(fmi3Terminate(c[i]), fmi3OK);
            fmi3FreeInstance(c[i]);
        }
    }
    dlclose(lib);
    printf("lifecycle ok\n");
    return 0;
}
