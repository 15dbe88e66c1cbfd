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
