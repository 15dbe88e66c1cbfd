/* The data the master's compiled loop (fixedstep_loop.c) shares with Python: the structures and
 * entry points that sasa.cosim.fixedstep mirrors with ctypes (tests/test_ctypes_mirrors.py
 * compares them field by field and argument by argument). */
#ifndef SASA_FIXEDSTEP_LOOP_H
#define SASA_FIXEDSTEP_LOOP_H

#include <stddef.h>

/* ---- the explicit algorithms (Gauss-Seidel, Jacobi) ------------------------------------------ */
enum { T_REAL = 0, T_INT = 1 };             /* Integer and Boolean are both C int */
enum { FAIL_NONE = 0, FAIL_FMI = 1, FAIL_CHECK = 2 };
#define FID_DOSTEP (-1)

typedef struct {                 /* one set or get call: n variables of one type */
    int type;                    /* T_REAL or T_INT */
    int fid;                     /* which function (an index Python maps back to its name) */
    int n;
    const unsigned int *vrs;
    void *vals;
    void *fn;
    void **src;                  /* inputs only: the source arrays, vals[i] = src[i][src_j[i]] */
    const int *src_j;
} sasa_group;

typedef struct {                 /* a value checked after each step: a bound or a peak */
    void *arr;
    int j;
    int type;
    double lo, hi;               /* bounds */
    int slot;                    /* peaks: index into peak_values */
} sasa_watch;

typedef struct {
    void *component;
    void *do_step;
    int mult;
    int n_in;
    sasa_group *in;
    int n_fetch;
    sasa_group *fetch;
    const double *real_vals;     /* the Real values read (non-finite check) */
    int n_real;
    int n_bounds;
    sasa_watch *bounds;
    int n_peaks;
    sasa_watch *peaks;
    double time_spent;           /* s inside this instance's set/doStep/get calls */
    long long n_steps;
} sasa_inst;

typedef struct {
    int jacobi;                  /* 0: Gauss-Seidel, 1: Jacobi */
    int n_inst;
    sasa_inst *inst;             /* in the scenario's order (Jacobi) */
    const int *order;            /* Gauss-Seidel order: indices into inst */
    int n_order;
    double start, h, stop;
    long long n_steps;
    long long every;
    int n_rec;
    sasa_watch *rec;             /* the recorded values */
    double *peak_values;
    /* out: where it stopped */
    int fail_kind;
    int fail_inst;
    int fail_fid;
    int fail_status;
    long long fail_k;
} sasa_loop;

/* ---- one pass of the implicit algorithm -------------------------------------------------------- */
typedef struct {
    const double *src;           /* the source's Real values now */
    const double *prev;          /* the source's Real values at t_k */
    int j;
    int tz;                      /* tear index, or -1 */
    int ri;                      /* index into the ramped inputs, or -1 */
} sasa_item;

typedef struct {
    sasa_inst *r;                /* component, do_step, fetch groups, time_spent */
    int affected;
    int feedthrough;
    int deriv;
    int n, nr;
    sasa_item *items;
    const unsigned int *vrs;     /* the n held inputs */
    const unsigned int *vrs_all; /* not deriv: held then rate inputs (n + nr) */
    double *held;                /* n (deriv) or n + nr */
    double *end;
    const unsigned int *dvrs;    /* deriv: the ramped inputs, their orders (1) and rates */
    const int *orders;
    double *dvals;
    void *set_real;
    void *set_deriv;
    int n_other;
    sasa_group *other;           /* the non-Real input plans (RuntimeInstance.input_plan) */
} sasa_plan;

typedef struct {
    int n_plans;
    sasa_plan *plans;
    int nz;
    const double **tear_src;     /* tear values: tear_src[i][tear_j[i]] */
    const int *tear_j;
    double theta;
    int fail_plan, fail_fid, fail_status;
} sasa_pass;

/* ---- a whole macro step of the implicit algorithm ------------------------------------------------ */
enum { CB_HAS_JACOBIAN = 0, CB_NEWTON = 1, CB_INVERT = 2 };
enum { IF_PASS = 1, IF_STATES = 2, IF_NO_CONVERGENCE = 3, IF_CALLBACK = 4, IF_FETCH = 5,
       IF_CHECK = 6, IF_LEVEL = 7 };
typedef int (*sasa_callback)(int what, double h);

typedef struct {                 /* FMU-state calls of some instances (as sasa_states) */
    int n;
    void *const *fns[3];         /* fmi2GetFMUstate, fmi2SetFMUstate, fmi2FreeFMUstate */
    void *const *comps;
    void **states;               /* n slots */
} sasa_state_set;

typedef struct {
    sasa_pass *pass;
    sasa_loop *checks;           /* count_and_check; its instances fetched on a rejection */
    int nz, adaptive, predictor, max_iter, max_level;
    double tol, v_tol, fd_step;
    sasa_state_set rolled, all;  /* a substep's rollback; a macro step's (start) */
    double *z, *r, *zn, *J;      /* shared with the callback: z, r, zn = z - Jinv @ r, J (nz x nz) */
    double *rr, *zz, *rj;        /* scratch (nz each) */
    int n_hist;                  /* accepted (t, tear values), oldest first, at most 3 */
    double hist_t[3];
    double *hist_z;              /* 3 x nz */
    int saved_n_hist;            /* the history at the start of the macro step */
    double saved_hist_t[3];
    double *saved_hist_z;
    int n_prev;                  /* the values at t_k (Implicit.prev) and their sources */
    void *const *prev, *const *prev_src, *const *prev_saved;
    const size_t *prev_size;
    int level;
    sasa_callback cb;
    long long passes, newton, rollbacks, accepted_first, substeps, rejected;
    double max_residual;
    int finest_level;
    /* out: what failed */
    int fail_kind, fail_what, fail_set, fail_index, fail_status;
    double fail_t, fail_rn;
} sasa_implicit;

/* the entry points (sasa.cosim.fixedstep.SIGNATURES: their ctypes mirrors) */
int sasa_fixed_step_run(sasa_loop *L, long long k0, long long k_end, double *rows, int *n_rows);
int sasa_count_and_check(sasa_loop *L);
int sasa_states(int what, int n, void *const *fns, void *const *comps, void **states, int *status);
void sasa_copy_blocks(int n, void *const *dst, void *const *src, const size_t *size);
void sasa_record_row(const sasa_loop *L, double t, double *row);
int sasa_implicit_pass(sasa_pass *P, double t, double h, const double *z, int first, double *r);
int sasa_implicit_step(sasa_implicit *S, double t0, double t1);

#endif
