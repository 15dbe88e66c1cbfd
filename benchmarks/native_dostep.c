/* fmi2DoStep of native FMU binaries called from C, without Python: the C side of a doStep.
 *
 * native_dostep H SO1 TOKEN1 [SO2 TOKEN2 ...]: instantiates each binary (FMI 2.0 co-simulation),
 * sets value reference 0 (the plant's V[1]) to 20 V, then times blocks of 200 doSteps of H s
 * per binary, interleaved (300 blocks each: the binaries see the same machine), and prints per
 * binary the fastest block, the 10th percentile and the median [us per doStep], by
 * clock_gettime(CLOCK_MONOTONIC). Built and run by bench_plant_dostep.py --c. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi2Functions.h"

enum { BLOCK = 200, NBLOCKS = 300, MAXV = 8 };

static void logger(fmi2ComponentEnvironment e, fmi2String name, fmi2Status s, fmi2String cat,
                   fmi2String msg, ...)
{
    (void)e; (void)name; (void)s; (void)cat;
    fprintf(stderr, "%s\n", msg);
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2DoStepTYPE *step[MAXV];
    fmi2Component comp[MAXV];
    double t[MAXV], *us[MAXV], h;
    int nv = (argc - 2) / 2;
    if (argc < 4 || nv > MAXV) {
        fprintf(stderr, "usage: %s H SO TOKEN [SO TOKEN ...] (at most %d)\n", argv[0], MAXV);
        return 2;
    }
    h = atof(argv[1]);
    for (int v = 0; v < nv; v++) {
        void *dl = dlopen(argv[2 + 2 * v], RTLD_NOW | RTLD_LOCAL);
        fmi2ValueReference vr = 0;
        fmi2Real V = 20.0;
        if (dl == NULL) { fprintf(stderr, "%s\n", dlerror()); return 1; }
        fmi2InstantiateTYPE *inst = (fmi2InstantiateTYPE *)dlsym(dl, "fmi2Instantiate");
        fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)dlsym(dl, "fmi2SetupExperiment");
        fmi2EnterInitializationModeTYPE *enter =
            (fmi2EnterInitializationModeTYPE *)dlsym(dl, "fmi2EnterInitializationMode");
        fmi2ExitInitializationModeTYPE *leave =
            (fmi2ExitInitializationModeTYPE *)dlsym(dl, "fmi2ExitInitializationMode");
        fmi2SetRealTYPE *set = (fmi2SetRealTYPE *)dlsym(dl, "fmi2SetReal");
        step[v] = (fmi2DoStepTYPE *)dlsym(dl, "fmi2DoStep");
        comp[v] = inst("bench", fmi2CoSimulation, argv[3 + 2 * v], "file:///tmp", &cb, fmi2False,
                       fmi2False);
        if (comp[v] == NULL || setup(comp[v], fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning
            || enter(comp[v]) > fmi2Warning || leave(comp[v]) > fmi2Warning
            || set(comp[v], &vr, 1, &V) > fmi2Warning) {
            fprintf(stderr, "%s: initialisation failed\n", argv[2 + 2 * v]);
            return 1;
        }
        t[v] = 0.0;
        us[v] = malloc(sizeof(double) * NBLOCKS);
        for (int i = 0; i < 1000; i++, t[v] += h) step[v](comp[v], t[v], h, fmi2True);
    }
    for (int b = 0; b < NBLOCKS; b++)
        for (int v = 0; v < nv; v++) {
            const double t0 = now();
            for (int i = 0; i < BLOCK; i++, t[v] += h) step[v](comp[v], t[v], h, fmi2True);
            us[v][b] = (now() - t0) / BLOCK * 1e6;
        }
    for (int v = 0; v < nv; v++) {
        qsort(us[v], NBLOCKS, sizeof(double), cmp);
        printf("%.3f %.3f %.3f %s\n", us[v][0], us[v][NBLOCKS / 10], us[v][NBLOCKS / 2],
               argv[2 + 2 * v]);
    }
    return 0;
}
