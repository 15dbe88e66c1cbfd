/*
 * sasa_host: a minimal FMI 2.0 co-simulation host in C (no Python of its own).
 *
 * It loads unzipped FMI 2.0 co-simulation FMUs with dlopen, sets parameters, connects outputs to
 * inputs and steps them with the Jacobi algorithm of sasa's master (sasa.cosim.master.Jacobi):
 * every FMU sets its inputs from the values exchanged at t_k, all step over [t_k, t_k+1], then
 * all outputs are read. The initialisation follows the master too (setupExperiment, parameters,
 * enterInitializationMode, input values, propagation, exitInitializationMode, propagation).
 * It writes a CSV: time, then one column per recorded variable, 17 significant digits.
 *
 * What it runs comes from a plan file (written by `python -m sasa.interop.chost`), one item a line:
 *
 *   start <t0>                  stop <t1>                   step <h>
 *   fmu <name> <unzip dir> <model identifier> <guid>        (instance index = order of fmu lines;
 *                                                            also the propagation order)
 *   set <instance> <R|I|B> <vr> <value>                     parameter, before initialisation
 *   input <instance> <R|I|B> <vr> <value>                   unconnected input, in initialisation mode
 *   conn <R|I|B> <src instance> <src vr> <dst instance> <dst vr>
 *   record <instance> <R|I|B> <vr> <column name>
 *
 * Build:  cc -O2 -I<dir with fmi2Functions.h> sasa_host.c -ldl -o sasa_host
 *         (FMPy ships the FMI 2.0 headers in fmpy/c-code/; they are the standard BSD-licensed ones)
 * Run:    sasa_host PLAN OUT.csv
 *
 * The sasa FMUs are pythonfmu FMUs: their binary runs Python inside this process, so the process
 * must have libpython loaded and find numpy/scipy:
 *   LD_PRELOAD=/path/to/libpython3.11.so.1.0 PYTHONPATH=/path/to/site-packages sasa_host PLAN OUT.csv
 * Exit status 0 on success, 1 on an FMI error (message on stderr), 2 on a usage or plan error.
 * Such a process may abort in free() at exit after the CSV is complete (numpy imported into an
 * embedded interpreter): the CSV is flushed and closed before fmi2FreeInstance, and the last line
 * on stderr is "sasa_host: done" once everything is written.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_FMUS 16
#define MAX_ITEMS 4096
#define MAX_LINE 4096

typedef struct {
    char name[256];
    char dir[2048];
    char id[256];
    char guid[256];
    void *lib;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInit;
    fmi2ExitInitializationModeTYPE *exitInit;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2GetIntegerTYPE *getInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2DoStepTYPE *doStep;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *freeInstance;
} Fmu;

typedef struct {   /* a value to set (parameter or input) */
    int inst;
    char type;
    fmi2ValueReference vr;
    double value;
} Setting;

typedef struct {   /* a connection: the source value is kept in `value` between exchanges */
    char type;
    int src, dst;
    fmi2ValueReference src_vr, dst_vr;
    double value;
} Conn;

typedef struct {
    int inst;
    char type;
    fmi2ValueReference vr;
    char name[256];
} Rec;

static Fmu fmus[MAX_FMUS];
static int n_fmus;
static Setting params[MAX_ITEMS], inputs[MAX_ITEMS];
static int n_params, n_inputs;
static Conn conns[MAX_ITEMS];
static int n_conns;
static Rec recs[MAX_ITEMS];
static int n_recs;
static double t_start = 0.0, t_stop = -1.0, h = -1.0;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    if (status == fmi2OK) return;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s] %s (status %d): ", instance ? instance : "?", category ? category : "", (int)status);
    vfprintf(stderr, message, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static int find_fmu(const char *name) {
    for (int i = 0; i < n_fmus; i++)
        if (strcmp(fmus[i].name, name) == 0) return i;
    fprintf(stderr, "sasa_host: plan names an unknown instance '%s'\n", name);
    exit(2);
}

static void *sym(Fmu *f, const char *name) {
    void *p = dlsym(f->lib, name);
    if (!p) {
        fprintf(stderr, "sasa_host: %s: no symbol %s\n", f->name, name);
        exit(1);
    }
    return p;
}

static void load(Fmu *f) {
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", f->dir, f->id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) {
        fprintf(stderr, "sasa_host: dlopen %s: %s\n", path, dlerror());
        exit(1);
    }
    f->instantiate = (fmi2InstantiateTYPE *)sym(f, "fmi2Instantiate");
    f->setupExperiment = (fmi2SetupExperimentTYPE *)sym(f, "fmi2SetupExperiment");
    f->enterInit = (fmi2EnterInitializationModeTYPE *)sym(f, "fmi2EnterInitializationMode");
    f->exitInit = (fmi2ExitInitializationModeTYPE *)sym(f, "fmi2ExitInitializationMode");
    f->setReal = (fmi2SetRealTYPE *)sym(f, "fmi2SetReal");
    f->getReal = (fmi2GetRealTYPE *)sym(f, "fmi2GetReal");
    f->setInteger = (fmi2SetIntegerTYPE *)sym(f, "fmi2SetInteger");
    f->getInteger = (fmi2GetIntegerTYPE *)sym(f, "fmi2GetInteger");
    f->setBoolean = (fmi2SetBooleanTYPE *)sym(f, "fmi2SetBoolean");
    f->getBoolean = (fmi2GetBooleanTYPE *)sym(f, "fmi2GetBoolean");
    f->doStep = (fmi2DoStepTYPE *)sym(f, "fmi2DoStep");
    f->terminate = (fmi2TerminateTYPE *)sym(f, "fmi2Terminate");
    f->freeInstance = (fmi2FreeInstanceTYPE *)sym(f, "fmi2FreeInstance");
}

static void check(fmi2Status s, const Fmu *f, const char *what, double t) {
    if (s > fmi2Warning) {
        fprintf(stderr, "sasa_host: %s: %s failed at t = %.17g (status %d)\n", f->name, what, t, (int)s);
        exit(1);
    }
}

static void set_value(Fmu *f, char type, fmi2ValueReference vr, double v, double t) {
    if (type == 'R') {
        fmi2Real x = v;
        check(f->setReal(f->c, &vr, 1, &x), f, "fmi2SetReal", t);
    } else if (type == 'I') {
        fmi2Integer x = (fmi2Integer)v;
        check(f->setInteger(f->c, &vr, 1, &x), f, "fmi2SetInteger", t);
    } else {
        fmi2Boolean x = v != 0.0 ? fmi2True : fmi2False;
        check(f->setBoolean(f->c, &vr, 1, &x), f, "fmi2SetBoolean", t);
    }
}

static double get_value(Fmu *f, char type, fmi2ValueReference vr, double t) {
    if (type == 'R') {
        fmi2Real x;
        check(f->getReal(f->c, &vr, 1, &x), f, "fmi2GetReal", t);
        return x;
    } else if (type == 'I') {
        fmi2Integer x;
        check(f->getInteger(f->c, &vr, 1, &x), f, "fmi2GetInteger", t);
        return x;
    } else {
        fmi2Boolean x;
        check(f->getBoolean(f->c, &vr, 1, &x), f, "fmi2GetBoolean", t);
        return x ? 1.0 : 0.0;
    }
}

/* read the outputs feeding connections from instance i */
static void fetch(int i, double t) {
    for (int k = 0; k < n_conns; k++)
        if (conns[k].src == i) conns[k].value = get_value(&fmus[i], conns[k].type, conns[k].src_vr, t);
}

/* set the connected inputs of instance i from the exchanged values */
static void set_inputs(int i, double t) {
    for (int k = 0; k < n_conns; k++)
        if (conns[k].dst == i) set_value(&fmus[i], conns[k].type, conns[k].dst_vr, conns[k].value, t);
}

static void propagate(double t) {
    for (int i = 0; i < n_fmus; i++) fetch(i, t);
    for (int i = 0; i < n_fmus; i++) {
        set_inputs(i, t);
        fetch(i, t);
    }
}

static void write_row(FILE *out, double t) {
    fprintf(out, "%.17g", t);
    for (int r = 0; r < n_recs; r++)
        fprintf(out, ",%.17g", get_value(&fmus[recs[r].inst], recs[r].type, recs[r].vr, t));
    fprintf(out, "\n");
}

static void read_plan(const char *path) {
    FILE *fp = fopen(path, "r");
    if (!fp) {
        perror(path);
        exit(2);
    }
    char line[MAX_LINE], c[256], d[256], e[256];
    int lineno = 0;
    while (fgets(line, sizeof line, fp)) {
        lineno++;
        char *s = line;
        while (*s == ' ' || *s == '\t') s++;
        if (*s == '#' || *s == '\n' || *s == '\0') continue;
        char kw[32];
        if (sscanf(s, "%31s", kw) != 1) continue;
        int ok = 1;
        if (!strcmp(kw, "start")) ok = sscanf(s, "%*s %lf", &t_start) == 1;
        else if (!strcmp(kw, "stop")) ok = sscanf(s, "%*s %lf", &t_stop) == 1;
        else if (!strcmp(kw, "step")) ok = sscanf(s, "%*s %lf", &h) == 1;
        else if (!strcmp(kw, "fmu")) {
            Fmu *f = &fmus[n_fmus];
            ok = n_fmus < MAX_FMUS && sscanf(s, "%*s %255s %2047s %255s %255s", f->name, f->dir, f->id, f->guid) == 4;
            if (ok) n_fmus++;
        } else if (!strcmp(kw, "set") || !strcmp(kw, "input")) {
            Setting *st = !strcmp(kw, "set") ? &params[n_params] : &inputs[n_inputs];
            unsigned vr;
            ok = sscanf(s, "%*s %255s %1s %u %lf", c, d, &vr, &st->value) == 4;
            if (ok) {
                st->inst = find_fmu(c);
                st->type = d[0];
                st->vr = vr;
                if (!strcmp(kw, "set")) n_params++; else n_inputs++;
            }
        } else if (!strcmp(kw, "conn")) {
            Conn *cn = &conns[n_conns];
            unsigned svr, dvr;
            ok = n_conns < MAX_ITEMS && sscanf(s, "%*s %1s %255s %u %255s %u", c, d, &svr, e, &dvr) == 5;
            if (ok) {
                cn->type = c[0];
                cn->src = find_fmu(d);
                cn->src_vr = svr;
                cn->dst = find_fmu(e);
                cn->dst_vr = dvr;
                cn->value = 0.0;
                n_conns++;
            }
        } else if (!strcmp(kw, "record")) {
            Rec *r = &recs[n_recs];
            unsigned vr;
            ok = n_recs < MAX_ITEMS && sscanf(s, "%*s %255s %1s %u %255s", c, d, &vr, r->name) == 4;
            if (ok) {
                r->inst = find_fmu(c);
                r->type = d[0];
                r->vr = vr;
                n_recs++;
            }
        } else ok = 0;
        if (!ok) {
            fprintf(stderr, "sasa_host: %s:%d: cannot read: %s", path, lineno, line);
            exit(2);
        }
    }
    fclose(fp);
    if (n_fmus == 0 || h <= 0.0 || t_stop <= t_start) {
        fprintf(stderr, "sasa_host: %s: need fmu lines, step > 0 and stop > start\n", path);
        exit(2);
    }
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s PLAN OUT.csv\n", argv[0]);
        return 2;
    }
    read_plan(argv[1]);
    long n_steps = (long)((t_stop - t_start) / h + 0.5);

    for (int i = 0; i < n_fmus; i++) {
        Fmu *f = &fmus[i];
        load(f);
        char uri[4096];
        snprintf(uri, sizeof uri, "file://%s/resources", f->dir);
        f->c = f->instantiate(f->name, fmi2CoSimulation, f->guid, uri, &callbacks, fmi2False, fmi2True);
        if (!f->c) {
            fprintf(stderr, "sasa_host: %s: fmi2Instantiate failed\n", f->name);
            return 1;
        }
        check(f->setupExperiment(f->c, fmi2False, 0.0, t_start, fmi2True, t_stop), f, "fmi2SetupExperiment", t_start);
    }
    for (int k = 0; k < n_params; k++)
        set_value(&fmus[params[k].inst], params[k].type, params[k].vr, params[k].value, t_start);
    for (int i = 0; i < n_fmus; i++) {
        check(fmus[i].enterInit(fmus[i].c), &fmus[i], "fmi2EnterInitializationMode", t_start);
        for (int k = 0; k < n_inputs; k++)
            if (inputs[k].inst == i) set_value(&fmus[i], inputs[k].type, inputs[k].vr, inputs[k].value, t_start);
    }
    propagate(t_start);
    for (int i = 0; i < n_fmus; i++)
        check(fmus[i].exitInit(fmus[i].c), &fmus[i], "fmi2ExitInitializationMode", t_start);
    propagate(t_start);

    FILE *out = fopen(argv[2], "w");
    if (!out) {
        perror(argv[2]);
        return 2;
    }
    fprintf(out, "time");
    for (int r = 0; r < n_recs; r++) fprintf(out, ",%s", recs[r].name);
    fprintf(out, "\n");
    write_row(out, t_start);

    for (long k = 0; k < n_steps; k++) {   /* Jacobi, as sasa.cosim.master.Jacobi */
        double t = t_start + k * h;
        double t1 = k + 1 < n_steps ? t_start + (k + 1) * h : t_stop;
        for (int i = 0; i < n_fmus; i++) set_inputs(i, t);
        for (int i = 0; i < n_fmus; i++)
            check(fmus[i].doStep(fmus[i].c, t, t1 - t, fmi2True), &fmus[i], "fmi2DoStep", t);
        for (int i = 0; i < n_fmus; i++) fetch(i, t1);
        write_row(out, t1);
    }
    if (fclose(out) != 0) {
        perror(argv[2]);
        return 1;
    }
    fprintf(stderr, "sasa_host: wrote %ld rows to %s\n", n_steps + 1, argv[2]);
    for (int i = 0; i < n_fmus; i++) {
        fmus[i].terminate(fmus[i].c);
        fmus[i].freeInstance(fmus[i].c);
    }
    fprintf(stderr, "sasa_host: done\n");
    fflush(stderr);
    return 0;
}
