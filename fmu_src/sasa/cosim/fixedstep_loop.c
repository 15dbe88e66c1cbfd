/* The compiled inner loop of the fixed-step explicit algorithms (Gauss-Seidel and Jacobi) of
 * sasa.cosim.master (issue 14); loaded with ctypes by sasa.cosim.fixedstep.
 *
 * It repeats sasa.cosim.algorithm.GaussSeidel.step / Jacobi.step, RuntimeInstance.set_inputs /
 * fetch and the checks of Cosimulation.check (non-finite Real values, bounds, peaks) call for call
 * and operation for operation: the same FMI 2 functions (fmi2SetReal/Integer/Boolean, fmi2DoStep,
 * fmi2GetReal/Integer/Boolean, the pointers of FMPy's function table) with the same arguments, in
 * the same order, so the FMUs see exactly what they see from the Python loop. The communication
 * points are t_k = start + k h (t_K = stop), an instance of step m h steps at k % m == 0 with
 * doStep(t_k, t_min(k+m,K) - t_k).
 *
 * sasa_fixed_step_run runs macro steps k0..k_end-1 and writes the rows to record (those after
 * step k with (k+1) % every == 0 or k+1 == K). It stops at the first FMI status above fmi2Warning
 * or failed check and says where (fail_*): Python then raises what the Python loop raises.
 * Compiled with -ffp-contract=off: no fused multiply-add, the same rounding as CPython.
 */
#include <math.h>
#include <stddef.h>
#include <time.h>

typedef int (*set_real_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*set_int_fn)(void *, const unsigned int *, size_t, const int *);
typedef int (*get_real_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*get_int_fn)(void *, const unsigned int *, size_t, int *);
typedef int (*do_step_fn)(void *, double, double, int);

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

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double t_of(const sasa_loop *L, long long k)
{
    return k < L->n_steps ? L->start + (double)k * L->h : L->stop;
}

static double value(const void *arr, int j, int type)
{
    return type == T_REAL ? ((const double *)arr)[j] : (double)((const int *)arr)[j];
}

static int fail(sasa_loop *L, int kind, int i, int fid, int status, long long k)
{
    L->fail_kind = kind;
    L->fail_inst = i;
    L->fail_fid = fid;
    L->fail_status = status;
    L->fail_k = k;
    return 1;
}

/* RuntimeInstance.set_inputs: gather from the sources' arrays, one set call per type */
static int set_inputs(sasa_inst *r, int *fid, int *status)
{
    for (int g = 0; g < r->n_in; g++) {
        sasa_group *G = &r->in[g];
        int s;
        if (G->type == T_REAL) {
            double *v = (double *)G->vals;
            for (int i = 0; i < G->n; i++) v[i] = ((const double *)G->src[i])[G->src_j[i]];
            s = ((set_real_fn)G->fn)(r->component, G->vrs, (size_t)G->n, v);
        } else {
            int *v = (int *)G->vals;
            for (int i = 0; i < G->n; i++) v[i] = ((const int *)G->src[i])[G->src_j[i]];
            s = ((set_int_fn)G->fn)(r->component, G->vrs, (size_t)G->n, v);
        }
        if (s > 1) { *fid = G->fid; *status = s; return 1; }
    }
    return 0;
}

/* RuntimeInstance.fetch: one get call per type */
static int fetch(sasa_inst *r, int *fid, int *status)
{
    for (int g = 0; g < r->n_fetch; g++) {
        sasa_group *G = &r->fetch[g];
        int s = G->type == T_REAL
            ? ((get_real_fn)G->fn)(r->component, G->vrs, (size_t)G->n, (double *)G->vals)
            : ((get_int_fn)G->fn)(r->component, G->vrs, (size_t)G->n, (int *)G->vals);
        if (s > 1) { *fid = G->fid; *status = s; return 1; }
    }
    return 0;
}

/* Cosimulation.check: 1 if a value is non-finite or out of its bounds (Python makes the
 * message); else the peaks are updated */
static int check(sasa_loop *L, sasa_inst *r)
{
    for (int i = 0; i < r->n_real; i++)
        if (!isfinite(r->real_vals[i])) return 1;
    for (int b = 0; b < r->n_bounds; b++) {
        sasa_watch *w = &r->bounds[b];
        double v = value(w->arr, w->j, w->type);
        if (v < w->lo || v > w->hi) return 1;
    }
    for (int p = 0; p < r->n_peaks; p++) {
        sasa_watch *w = &r->peaks[p];
        double v = fabs(value(w->arr, w->j, w->type));
        if (v > L->peak_values[w->slot]) L->peak_values[w->slot] = v;
    }
    return 0;
}

static int gauss_seidel_step(sasa_loop *L, long long k)
{
    double t = t_of(L, k);
    int fid = 0, status = 0;
    for (int o = 0; o < L->n_order; o++) {
        int i = L->order[o];
        sasa_inst *r = &L->inst[i];
        if (k % r->mult != 0) continue;
        long long kn = k + r->mult < L->n_steps ? k + r->mult : L->n_steps;
        double t0 = now();
        if (set_inputs(r, &fid, &status)) return fail(L, FAIL_FMI, i, fid, status, k);
        status = ((do_step_fn)r->do_step)(r->component, t, t_of(L, kn) - t, 1);
        if (status > 1) return fail(L, FAIL_FMI, i, FID_DOSTEP, status, k);
        if (fetch(r, &fid, &status)) return fail(L, FAIL_FMI, i, fid, status, k);
        r->time_spent += now() - t0;
        r->n_steps++;
        if (check(L, r)) return fail(L, FAIL_CHECK, i, 0, 0, k);
    }
    return 0;
}

static int jacobi_step(sasa_loop *L, long long k)
{
    double t = t_of(L, k);
    int fid = 0, status = 0;
    for (int i = 0; i < L->n_inst; i++) {
        sasa_inst *r = &L->inst[i];
        if (k % r->mult != 0) continue;
        double t0 = now();
        if (set_inputs(r, &fid, &status)) return fail(L, FAIL_FMI, i, fid, status, k);
        r->time_spent += now() - t0;
    }
    for (int i = 0; i < L->n_inst; i++) {
        sasa_inst *r = &L->inst[i];
        if (k % r->mult != 0) continue;
        long long kn = k + r->mult < L->n_steps ? k + r->mult : L->n_steps;
        double t0 = now();
        status = ((do_step_fn)r->do_step)(r->component, t, t_of(L, kn) - t, 1);
        if (status > 1) return fail(L, FAIL_FMI, i, FID_DOSTEP, status, k);
        r->time_spent += now() - t0;
        r->n_steps++;
    }
    long long k1 = k + 1;
    int last = k1 == L->n_steps;
    for (int i = 0; i < L->n_inst; i++) {
        sasa_inst *r = &L->inst[i];
        if (!(k1 % r->mult == 0 || last)) continue;
        double t0 = now();
        if (fetch(r, &fid, &status)) return fail(L, FAIL_FMI, i, fid, status, k);
        r->time_spent += now() - t0;
        if (check(L, r)) return fail(L, FAIL_CHECK, i, 0, 0, k);
    }
    return 0;
}

/* Macro steps k0..k_end-1; rows recorded into rows (n_rec + 1 columns), their number in
 * *n_rows. Returns 0, or 1 at a failure (L->fail_*; the failing step is not completed). */
int sasa_fixed_step_run(sasa_loop *L, long long k0, long long k_end, double *rows, int *n_rows)
{
    int m = 0;
    L->fail_kind = FAIL_NONE;
    for (long long k = k0; k < k_end; k++) {
        int bad = L->jacobi ? jacobi_step(L, k) : gauss_seidel_step(L, k);
        if (bad) { *n_rows = m; return 1; }
        long long k1 = k + 1;
        if (k1 % L->every == 0 || k1 == L->n_steps) {
            double *row = rows + (size_t)m * (size_t)(L->n_rec + 1);
            row[0] = t_of(L, k1);
            for (int c = 0; c < L->n_rec; c++)
                row[c + 1] = value(L->rec[c].arr, L->rec[c].j, L->rec[c].type);
            m++;
        }
    }
    *n_rows = m;
    return 0;
}

/* ---------------------------------------------------------------------------------------------
 * One pass of the implicit algorithm (sasa.cosim.implicit.Implicit._pass), the same calls and
 * arithmetic: per instance, its Real inputs held or ramped from prev (the values at t_k) to cur
 * (the tear value z or the source's current value), the non-Real inputs, doStep(t, h), the end
 * values for a feedthrough FMU, the outputs read; then r = z - source(t + h).
 */
typedef int (*set_deriv_fn)(void *, const unsigned int *, size_t, const int *, const double *);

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

#define FID_SET_DERIV 6

/* Returns 0 and r (nz values), or 1 at a status above fmi2Warning (fail_*). */
int sasa_implicit_pass(sasa_pass *P, double t, double h, const double *z, int first, double *r)
{
    double th = P->theta;
    for (int q = 0; q < P->n_plans; q++) {
        sasa_plan *p = &P->plans[q];
        if (!(first || p->affected)) continue;
        sasa_inst *R = p->r;
        void *c = R->component;
        int fid = 0, s;
        double t0 = now();
        if (p->n) {
            double *rates = p->deriv ? p->dvals : p->held;
            int off = p->deriv ? 0 : p->n;
            for (int i = 0; i < p->n; i++) {
                sasa_item *it = &p->items[i];
                double cur = it->tz >= 0 ? z[it->tz] : it->src[it->j];
                double a = it->prev[it->j];
                if (it->ri >= 0) {
                    p->held[i] = a;
                    rates[off + it->ri] = (cur - a) / h;
                } else {
                    p->held[i] = a + th * (cur - a);
                }
                p->end[i] = cur;
            }
            if (p->deriv) {
                s = ((set_real_fn)p->set_real)(c, p->vrs, (size_t)p->n, p->held);
                if (s > 1) { fid = 0; goto failed; }
                s = ((set_deriv_fn)p->set_deriv)(c, p->dvrs, (size_t)p->nr, p->orders, p->dvals);
                if (s > 1) { fid = FID_SET_DERIV; goto failed; }
            } else {
                s = ((set_real_fn)p->set_real)(c, p->vrs_all, (size_t)(p->n + p->nr), p->held);
                if (s > 1) { fid = 0; goto failed; }
            }
        }
        {
            sasa_inst other = *R;            /* the non-Real input plans, as set_inputs */
            other.n_in = p->n_other;
            other.in = p->other;
            if (set_inputs(&other, &fid, &s)) goto failed;
        }
        s = ((do_step_fn)R->do_step)(c, t, h, 1);
        if (s > 1) { fid = FID_DOSTEP; goto failed; }
        if (p->n && p->feedthrough) {
            s = ((set_real_fn)p->set_real)(c, p->vrs, (size_t)p->n, p->end);
            if (s > 1) { fid = 0; goto failed; }
        }
        if (fetch(R, &fid, &s)) goto failed;
        R->time_spent += now() - t0;
        continue;
    failed:
        P->fail_plan = q;
        P->fail_fid = fid;
        P->fail_status = s;
        return 1;
    }
    for (int i = 0; i < P->nz; i++) r[i] = z[i] - P->tear_src[i][P->tear_j[i]];
    return 0;
}

/* The implicit algorithm's end of a macro step (Implicit.step): for each instance in the
 * Gauss-Seidel order one more step counted and Cosimulation.check. Returns the index of the
 * first instance whose check fails (Python raises its message), or -1. */
int sasa_count_and_check(sasa_loop *L)
{
    for (int o = 0; o < L->n_order; o++) {
        int i = L->order[o];
        L->inst[i].n_steps++;
        if (check(L, &L->inst[i])) return i;
    }
    return -1;
}

/* fmi2GetFMUstate / fmi2SetFMUstate / fmi2FreeFMUstate of n instances, in order (what=0, 1, 2).
 * Returns the index of the first call with a status above fmi2Warning (its status in *status),
 * or -1. */
typedef int (*state_ptr_fn)(void *, void **);
typedef int (*state_set_fn)(void *, void *);

int sasa_states(int what, int n, void *const *fns, void *const *comps, void **states, int *status)
{
    for (int i = 0; i < n; i++) {
        int s = what == 1 ? ((state_set_fn)fns[i])(comps[i], states[i])
                          : ((state_ptr_fn)fns[i])(comps[i], &states[i]);
        if (s > 1) { *status = s; return i; }
    }
    return -1;
}

/* Copy n blocks (the implicit algorithm's values at t_k). */
void sasa_copy_blocks(int n, void *const *dst, void *const *src, const size_t *size)
{
    for (int i = 0; i < n; i++) {
        char *d = (char *)dst[i];
        const char *s = (const char *)src[i];
        for (size_t b = 0; b < size[i]; b++) d[b] = s[b];
    }
}

/* One row of the results: t, then the recorded values (Cosimulation._row). */
void sasa_record_row(const sasa_loop *L, double t, double *row)
{
    row[0] = t;
    for (int c = 0; c < L->n_rec; c++)
        row[c + 1] = value(L->rec[c].arr, L->rec[c].j, L->rec[c].type);
}
