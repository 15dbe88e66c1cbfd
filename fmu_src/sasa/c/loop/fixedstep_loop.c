/* The compiled inner loop of the fixed-step explicit algorithms (Gauss-Seidel and Jacobi) of
 * sasa.cosim.master; loaded with ctypes by sasa.cosim.fixedstep.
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
 *
 * Below them, the implicit algorithm (sasa.cosim.implicit) the same way: one pass
 * (sasa_implicit_pass), FMU-state calls (sasa_states), its end-of-step checks
 * (sasa_count_and_check) and its whole macro step (sasa_implicit_step).
 */
#include <math.h>
#include <stddef.h>
#include <time.h>

#include "fixedstep_loop.h"

typedef int (*set_real_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*set_int_fn)(void *, const unsigned int *, size_t, const int *);
typedef int (*get_real_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*get_int_fn)(void *, const unsigned int *, size_t, int *);
typedef int (*do_step_fn)(void *, double, double, int);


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

/* ---------------------------------------------------------------------------------------------
 * A whole macro step of the implicit algorithm (Implicit.step: _adaptive_step, _substep,
 * _predict, _interpolation_error, _jacobian's passes, the Newton iteration, the end-of-step
 * counts and checks), the same FMI calls in the same order and the same arithmetic as the
 * Python code. Two things stay in Python, called back through cb(what, h): the Newton update
 * zn = z - Jinv @ r (numpy's matrix product: BLAS's rounding) and the inverse of a new Jacobian
 * (LAPACK), with the interface Jacobians kept per substep size in Python.
 */

/* libm's pow and log called at run time, as CPython's ** and math.log do (the compiler may
 * otherwise rewrite pow(x, 2.0) into x * x or fold log(4.0), which can round differently) */
static double (*volatile libm_pow)(double, double) = pow;
static double (*volatile libm_log)(double) = log;


static int ifail(sasa_implicit *S, int kind, int what, int index, int status)
{
    S->fail_kind = kind;
    S->fail_what = what;
    S->fail_index = index;
    S->fail_status = status;
    return 1;
}

/* get (0), set (1) or free (2) the FMU states of a set; set counts a rollback */
static int states(sasa_implicit *S, sasa_state_set *B, int what)
{
    int status = 0;
    int i = sasa_states(what, B->n, B->fns[what], B->comps, B->states, &status);
    if (i >= 0) {
        S->fail_set = B == &S->all;
        return ifail(S, IF_STATES, what, i, status);
    }
    if (what == 1) S->rollbacks++;
    return 0;
}

static int ipass(sasa_implicit *S, double t, double h, const double *z, int first, double *r)
{
    if (sasa_implicit_pass(S->pass, t, h, z, first, r)) return ifail(S, IF_PASS, 0, 0, 0);
    S->passes++;
    return 0;
}

static int callback(sasa_implicit *S, int what, double h)
{
    int res = S->cb(what, h);
    if (res < 0) ifail(S, IF_CALLBACK, what, 0, 0);
    return res;
}

/* _absmax: max |v|, NaN if any element is NaN */
static double absmax(const double *v, int n)
{
    double m = fabs(v[0]);
    int nan = isnan(v[0]);
    for (int i = 1; i < n; i++) {
        double a = fabs(v[i]);
        if (a > m) m = a;
        nan |= isnan(v[i]);
    }
    return nan ? NAN : m;
}

/* _predict: the accepted tear values extrapolated to t */
static void predict(sasa_implicit *S, double t, double *z)
{
    int nz = S->nz, deg = S->n_hist - 1 < S->predictor ? S->n_hist - 1 : S->predictor;
    const double *last = S->hist_z + (size_t)(S->n_hist - 1) * nz;
    if (deg == 0) {
        for (int k = 0; k < nz; k++) z[k] = last[k];
        return;
    }
    if (!S->adaptive) {          /* equal steps: 2 a - b, 3 a - 3 b + c */
        const double *b = last - nz, *c = last - 2 * nz;
        for (int k = 0; k < nz; k++)
            z[k] = deg == 1 ? 2.0 * last[k] - b[k] : 3.0 * last[k] - 3.0 * b[k] + c[k];
        return;
    }
    int first = S->n_hist - 1 - deg;   /* Lagrange weights on the actual times */
    for (int k = 0; k < nz; k++) z[k] = 0.0;
    for (int i = first; i < S->n_hist; i++) {
        double w = 1.0;
        for (int j = first; j < S->n_hist; j++)
            if (j != i) w *= (t - S->hist_t[j]) / (S->hist_t[i] - S->hist_t[j]);
        const double *zi = S->hist_z + (size_t)i * nz;
        for (int k = 0; k < nz; k++) z[k] = z[k] + w * zi[k];
    }
}

/* _interpolation_error: h^2 |z''| / 8 over the last substep (0 before three values) */
static double interpolation_error(const sasa_implicit *S)
{
    if (S->n_hist < 3) return 0.0;
    int nz = S->nz;
    double t0 = S->hist_t[0], t1 = S->hist_t[1], t2 = S->hist_t[2];
    double a = t2 - t1, b = t1 - t0, c = t2 - t0;
    const double *z0 = S->hist_z, *z1 = z0 + nz, *z2 = z1 + nz;
    for (int k = 0; k < nz; k++) S->rj[k] = 2.0 * ((z2[k] - z1[k]) / a - (z1[k] - z0[k]) / b) / c;
    return absmax(S->rj, nz) * libm_pow(fabs(t2 - t1), 2.0) / 8.0;
}

/* _jacobian's passes: the columns (r(z + d e_j) - r) / d into J, then Python inverts it */
static int jacobian(sasa_implicit *S, double t, double h, const double *z, const double *r)
{
    int nz = S->nz;
    for (int j = 0; j < nz; j++) {
        double a = fabs(z[j]);
        double d = S->fd_step * (a > 1.0 ? a : 1.0);
        for (int k = 0; k < nz; k++) S->zz[k] = z[k];
        S->zz[j] += d;
        if (states(S, &S->rolled, 1) || ipass(S, t, h, S->zz, 0, S->rj)) return 1;
        for (int i = 0; i < nz; i++) S->J[(size_t)i * nz + j] = (S->rj[i] - r[i]) / d;
    }
    return callback(S, CB_INVERT, h) != 0;
}

/* _substep's coupling solve from the saved states: prediction, first pass, Newton */
static int solve(sasa_implicit *S, double t, double h)
{
    int nz = S->nz;
    double *z = S->z, *r = S->r, *rr = S->rr;
    predict(S, t + h, z);
    if (ipass(S, t, h, z, 1, r)) return 1;
    double rn = absmax(r, nz);
    if (rn <= S->tol) {
        S->accepted_first++;
    } else {
        int has = callback(S, CB_HAS_JACOBIAN, h);
        if (has < 0 || (!has && jacobian(S, t, h, z, r))) return 1;
        for (int it = 0; rn > S->tol; it++) {
            if (it >= S->max_iter) {
                S->fail_t = t + h;
                S->fail_rn = rn;
                return ifail(S, IF_NO_CONVERGENCE, 0, 0, 0);
            }
            if (callback(S, CB_NEWTON, h)) return 1;
            for (int k = 0; k < nz; k++) z[k] = S->zn[k];
            if (states(S, &S->rolled, 1) || ipass(S, t, h, z, 0, rr)) return 1;
            S->newton++;
            double rn_new = absmax(rr, nz);
            if (rn_new > S->tol && rn_new > 0.5 * rn) {    /* poor contraction: fresh Jacobian */
                if (states(S, &S->rolled, 1) || ipass(S, t, h, z, 0, rr)
                    || jacobian(S, t, h, z, rr)
                    || states(S, &S->rolled, 1) || ipass(S, t, h, z, 0, rr)) return 1;
                rn_new = absmax(rr, nz);
            }
            for (int k = 0; k < nz; k++) r[k] = rr[k];
            rn = rn_new;
        }
    }
    if (rn > S->max_residual) S->max_residual = rn;
    return 0;
}

/* _substep: save, solve, free (also after a failure: the last failure is reported), then the
 * accepted tear values into the history and the values at t_k updated */
static int substep(sasa_implicit *S, double t, double h)
{
    int nz = S->nz;
    S->substeps++;
    if (states(S, &S->rolled, 0)) return 1;
    int bad = solve(S, t, h);
    if (states(S, &S->rolled, 2) || bad) return 1;
    if (S->n_hist == 3) {        /* keep the last three */
        S->hist_t[0] = S->hist_t[1];
        S->hist_t[1] = S->hist_t[2];
        for (int k = 0; k < 2 * nz; k++) S->hist_z[k] = S->hist_z[k + nz];
        S->n_hist = 2;
    }
    S->hist_t[S->n_hist] = t + h;
    double *zh = S->hist_z + (size_t)S->n_hist * nz;
    for (int k = 0; k < nz; k++) zh[k] = S->pass->tear_src[k][S->pass->tear_j[k]];
    S->n_hist++;
    sasa_copy_blocks(S->n_prev, S->prev, S->prev_src, S->prev_size);
    return 0;
}

/* the history and the values at t_k saved (0) or put back (1) around a macro step */
static void keep_start(sasa_implicit *S, int back)
{
    int nz = S->nz;
    if (!back) {
        S->saved_n_hist = S->n_hist;
        for (int i = 0; i < 3; i++) S->saved_hist_t[i] = S->hist_t[i];
        for (int k = 0; k < 3 * nz; k++) S->saved_hist_z[k] = S->hist_z[k];
        sasa_copy_blocks(S->n_prev, S->prev_saved, S->prev, S->prev_size);
    } else {
        S->n_hist = S->saved_n_hist;
        for (int i = 0; i < 3; i++) S->hist_t[i] = S->saved_hist_t[i];
        for (int k = 0; k < 3 * nz; k++) S->hist_z[k] = S->saved_hist_z[k];
        sasa_copy_blocks(S->n_prev, S->prev, S->prev_saved, S->prev_size);
    }
}

/* a rejected macro step: every instance back to the start, its outputs read again, the level
 * raised by ceil(log4(err / v_tol)) (at least 1) */
static int reject(sasa_implicit *S, double err)
{
    if (states(S, &S->all, 1)) return 1;
    keep_start(S, 1);
    sasa_loop *L = S->checks;
    for (int o = 0; o < L->n_order; o++) {
        int fid = 0, status = 0;
        if (fetch(&L->inst[L->order[o]], &fid, &status)) return ifail(S, IF_FETCH, fid, o, status);
    }
    S->rejected++;
    double up = ceil(libm_log(err / S->v_tol) / libm_log(4.0));
    if (!isfinite(up)) return ifail(S, IF_LEVEL, 0, 0, 0);
    if (up < 1.0) up = 1.0;
    S->level = (double)S->level + up < (double)S->max_level ? S->level + (int)up : S->max_level;
    return 0;
}

/* _adaptive_step: 2**level equal substeps, redone finer while the interpolation error exceeds
 * v_tol, one level coarser next time when it stayed 8 times below */
static int adaptive_step(sasa_implicit *S, double t0, double t1)
{
    if (S->n_hist < 3) S->level = S->max_level;
    for (;;) {
        long long m = 1LL << S->level;
        int redo = S->level < S->max_level;
        if (redo) {
            if (states(S, &S->all, 0)) return 1;
            keep_start(S, 0);
        }
        double err = 0.0;
        int bad = 0;
        for (long long i = 0; i < m; i++) {
            double ts = t0 + (t1 - t0) * (double)i / (double)m;
            double te = i == m - 1 ? t1 : t0 + (t1 - t0) * (double)(i + 1) / (double)m;
            if (substep(S, ts, te - ts)) { bad = 1; break; }
            double e = interpolation_error(S);
            if (e > err) err = e;
            if (redo && err > S->v_tol) break;
        }
        int again = !bad && redo && err > S->v_tol;
        if (again) {
            bad = reject(S, err);
        } else if (!bad) {
            if (err < S->v_tol / 8 && S->level > 0) S->level--;
            if (S->level > S->finest_level) S->finest_level = S->level;
        }
        if (redo && states(S, &S->all, 2)) bad = 1;     /* Python's finally */
        if (bad) return 1;
        if (!again) return 0;
    }
}

/* Implicit.step: the macro step [t0, t1], then each instance's step counted and checked.
 * Returns 0, or 1 (fail_*; IF_CHECK: the instance index in fail_index). */
int sasa_implicit_step(sasa_implicit *S, double t0, double t1)
{
    S->fail_kind = 0;
    int bad = S->adaptive ? adaptive_step(S, t0, t1) : substep(S, t0, t1 - t0);
    if (bad) return 1;
    int i = sasa_count_and_check(S->checks);
    return i >= 0 ? ifail(S, IF_CHECK, 0, i, 0) : 0;
}
