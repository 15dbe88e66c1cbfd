/* The model interface shared by every native SASA FMU and both FMI layers.
 *
 * Shape of the Modelica Reference-FMUs: per model a generated config.h (value-reference enum,
 * ModelData struct with one field per variable, sizes) and variables.c (the variable table with
 * start values and parameter ranges), a hand-written model file (build, step, outputs), and one
 * shared FMI 2.0 layer (fmi2_layer.c) and FMI 3.0 layer (fmi3_layer.c) over sasa_common.c.
 *
 * All instance data is in ModelInstance: there is no global mutable state. Everything an FMU
 * state must capture is in Snapshot, plain data with no pointers, so get/set/serialize FMU state
 * are byte copies (bit-identical rollback). Derived holds what is computed from the parameters
 * alone (matrices, step coefficients) and is rebuilt when a restored state's parameters differ.
 */
#ifndef SASA_MODEL_H
#define SASA_MODEL_H

#include <stddef.h>

/* FMI status values (the same numbers in FMI 2.0 and 3.0) */
#define SASA_PI 3.141592653589793238462643383279502884   /* math.pi as a double */

enum { SASA_OK = 0, SASA_WARNING = 1, SASA_DISCARD = 2, SASA_ERROR = 3, SASA_FATAL = 4 };

typedef struct {
    const char *name;
    char type;          /* 'R' Real (double), 'I' Integer (int), 'B' Boolean (int),
                           'E' Enumeration (int: FMI 2.0 Integer, FMI 3.0 Int64 access) */
    char causality;     /* 'p' parameter, 'i' input, 'o' output */
    size_t offset;      /* offsetof(ModelData, field) */
    double start;       /* start value (parameters and inputs; outputs: 0) */
    int has_lo, lo_open, has_hi, hi_open;
    double lo, hi;      /* the parameter's range (interface.Range) */
    int n_choices;      /* enumerations and Booleans: the allowed values */
    int choices[8];
    const char *range_text;   /* interface.Range.text(): "allowed ..." in error messages */
    int rate_vr;        /* the input holding this input's rate (fmi2SetRealInputDerivatives), or -1 */
} VarInfo;

/* FMI 3.0 variables: the indexed groups as arrays (interface.fmi3_variables) */
typedef struct {
    const char *name;
    int first;          /* FMI 2.0 value reference of the first element */
    int count;          /* number of elements (1 for a scalar) */
} Var3Info;

#include "config.h"     /* generated: ValueReference, ModelData, N_VARIABLES, model header */

extern const VarInfo VARIABLES[N_VARIABLES];
extern const Var3Info VARIABLES3[N_VARIABLES3];
extern const int REAL_INPUTS[N_REAL_INPUTS > 0 ? N_REAL_INPUTS : 1];   /* value references */
extern const char INSTANTIATION_TOKEN[];    /* variables.c: this FMU's guid / instantiationToken */

typedef struct {
    ModelData v;        /* every variable's value; VARIABLES[vr].offset locates it */
    State s;            /* the model's hidden state (plain data) */
    double time;        /* current communication time [s] */
    int ready;          /* initialised with valid parameters */
    int dirty;          /* feedthrough outputs stale: recompute before a get */
} Snapshot;

typedef struct ModelInstance ModelInstance;
typedef void (*sasa_logger)(ModelInstance *inst, int status, const char *category, const char *msg);

struct ModelInstance {
    Snapshot x;
    ModelData built;    /* parameter values Derived was built from */
    int have_built;
    Derived d;
    char instance_name[128];
    int logging_on;
    sasa_logger log;    /* the FMI layer's message sink */
    void *fmi_env;      /* the FMI layer's callbacks / environment */
    int fmi_version;
};

/* sasa_common.c */
void sasa_set_start_values(ModelInstance *inst);
void sasa_logf(ModelInstance *inst, int status, const char *fmt, ...);
/* a parameter value the native build does not implement: logs fmt (what and why) and how to get
 * an FMU that implements it (the pythonfmu one); returns 1 (model_fixed_at_build's rejection) */
int sasa_fixed_at_build(ModelInstance *inst, const char *fmt, ...);
double *sasa_real(ModelInstance *inst, int vr);
int *sasa_int(ModelInstance *inst, int vr);
int sasa_check_ranges(ModelInstance *inst);          /* 0 ok; else logged */
int sasa_exit_initialization(ModelInstance *inst);   /* ranges + model_build; status */
int sasa_do_step(ModelInstance *inst, double t, double h);   /* status */
int sasa_set_value(ModelInstance *inst, int vr, double value);  /* status */
int sasa_get_real(ModelInstance *inst, int vr, double *value);  /* status */
int sasa_get_int(ModelInstance *inst, int vr, int *value);      /* status (Integer, Boolean) */
int sasa_restore(ModelInstance *inst, const Snapshot *s);       /* status */
void sasa_reset(ModelInstance *inst);
int sasa_is_finite(double x);

/* the model file (one per component) */
int model_build(ModelInstance *inst);        /* cross checks, Derived, initial outputs: status */
int model_step(ModelInstance *inst, double t, double h);  /* status; state unchanged unless OK */

/* Optional hooks: a model file defines one only when its generated config.h sets the flag
 * (sasa.fmi.cbuild.MODEL_HOOKS), and sasa_common.c calls it only then. With the flag 0 the name is
 * declared with a parameter type no model uses, so a definition that would never be called does
 * not compile; with the flag 1 a missing definition fails the link (-Wl,--no-undefined). */
struct sasa_hook_not_enabled_in_config_h;
#if HAS_FIXED_AT_BUILD
/* a parameter value the native build does not implement: 1 rejected (logged), 0 accepted */
int model_fixed_at_build(ModelInstance *inst, int vr, double value);
#else
void model_fixed_at_build(struct sasa_hook_not_enabled_in_config_h *);
#endif
#if HAS_REFRESH
/* outputs that depend on the current inputs, recomputed before a get when a set marked them
 * stale (inst->x.dirty) */
void model_refresh(ModelInstance *inst);
#else
void model_refresh(struct sasa_hook_not_enabled_in_config_h *);
#endif
#if HAS_INPUTS_SET
void model_inputs_set(ModelInstance *inst);  /* a variable was set */
#else
void model_inputs_set(struct sasa_hook_not_enabled_in_config_h *);
#endif

#endif
