/*
 * Compiled reference for the stickslip_jax benchmarks (issue 3): the SAME algorithm,
 * tolerances and protocol as stickslip_jax.classify_grid, in plain C, one point at a
 * time (optionally OpenMP over points). Benchmark-only; never a dependency of the
 * library.
 *
 * What is reproduced (file / function of the library or of diffrax 0.7.2):
 *
 * - model: stickslip_jax/_model.py vector_field (smoothed kinetic friction
 *   T0 clip(w/band,-1,1) - a w + b w^3, static friction clip(-F,-T0,T0) while stuck);
 * - solver: diffrax Tsit5 (tableau and embedded error estimate of
 *   diffrax/_solver/tsit5.py, FSAL), wrapped as stickslip_jax/_solve.py
 *   ProjectedSolver: after every step the sticking projection `project`, FSAL cache
 *   invalidated when the projection changed the state (any copy);
 * - controller: diffrax PIDController defaults (pcoeff=0, icoeff=1, dcoeff=0,
 *   safety 0.9, factormin 0.2, factormax 10), error_order = Tsit5.order = 5 (diffrax's
 *   AbstractSolver.error_order returns order() for ODEs), scaled error
 *   RMS(y_err / (atol + rtol max(|y0|,|y1|))) over the C*4 continuous components, the
 *   y1 being the projected end of the step; step clipped to land on t_transient
 *   (ClipStepSizeController(step_ts=[t_transient])) and on t_end (diffrax
 *   _integrate.py _clip_to_end with its 100-ULP floor and the halving on rejection);
 * - initial step dt0 = 0.01: what diffrax 0.7.2's _select_initial_step returns for the
 *   WrapTerm that diffeqsolve hands it (the heuristic proper only runs on a bare ODETerm);
 * - escape event (|q| > 1e6 or non-finite), max_steps budget counting all steps;
 * - monitors: WindowMonitor (Hermite extrema of x_i, stick-interval statistics with
 *   interpolated entry and break-away times) on the nominal solve, DivergenceMonitor
 *   (Hermite extrema of x_i - x~_i) on the nominal+twin solve, and
 *   close_stick_statistics; indicators as stickslip_jax/_indicators.py classify_point.
 *
 * Build:  cc -O3 -march=native [-fopenmp] -o stickslip stickslip.c -lm
 * Run:    ./stickslip OUT.txt [--reps N] [--t-end 120] [--t-transient 60] [--T02 19.62]
 *                             [--points FILE]    (FILE: lines "v0 T01 T02")
 * Without --points it runs the paper's section T02 = 19.62, v0 = 0.1..4.0 (step 0.1)
 * x T01 = 0..50 (step 1), v0 varying slowest (C order, like classify_grid).
 * Prints "time_s <median wall> min <min wall> cpu_s <median CPU, all threads> reps <N>
 * threads <T> points <P>" on stdout. --stale-fsal reproduces a library bug (see README).
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#define CMAX 2 /* copies integrated together: 1 nominal, 2 nominal + twin */
#define NY (4 * CMAX)

/* ---------------------------------------------------------------- tableau (Tsit5) */
static const double A1[1] = {0.161};
static const double A2[2] = {-0.008480655492356989, 0.335480655492357};
static const double A3[3] = {2.8971530571054935, -6.359448489975075, 4.3622954328695815};
static const double A4[4] = {5.325864828439257, -11.748883564062828, 7.4955393428898365,
                             -0.09249506636175525};
static const double A5[5] = {5.86145544294642, -12.92096931784711, 8.159367898576159,
                             -0.071584973281401, -0.028269050394068383};
static const double A6[6] = {0.09646076681806523, 0.01, 0.4798896504144996,
                             1.379008574103742, -3.290069515436081, 2.324710524099774};
static const double *const AL[6] = {A1, A2, A3, A4, A5, A6};
static const double BERR[7] = {0.0017800110522257773, 0.0008164344596567463,
                               -0.007880878010261994, 0.1447110071732629,
                               -0.5823571654525552,   0.45808210592918686,
                               -0.015151515151515152};

/* ---------------------------------------------------------------- configuration */
typedef struct {
    double v0, T0[2], m[2], k1, k2, vstar[2];
    double a[2], b[2]; /* a_i = 0.75 T0i / v*i, b_i = 0.25 T0i / v*i^3 */
} Params;

typedef struct {
    double y0[4], t_end, t_window, alpha, delta, perturbation;
    double rtol, atol, band, escape_radius;
    long max_steps;
} Config;

enum { RES_OK = 0, RES_MAX_STEPS = 1, RES_EVENT = 2 };

static double clipd(double x, double lo, double hi) {
    /* jnp.clip(x, lo, hi) = minimum(maximum(x, lo), hi) */
    double y = x > lo ? x : lo;
    if (isnan(x)) y = x;
    return y < hi ? y : (isnan(y) ? y : hi);
}
static double maxd(double a, double b) { return (isnan(a) || isnan(b)) ? NAN : (a > b ? a : b); }
static double mind(double a, double b) { return (isnan(a) || isnan(b)) ? NAN : (a < b ? a : b); }

static void spring_forces(const Params *p, double x1, double x2, double *f1, double *f2) {
    *f1 = -(p->k1 + p->k2) * x1 + p->k2 * x2;
    *f2 = p->k2 * (x1 - x2);
}

/* Vector field for C copies: q[4c..4c+3] = (x1, x1', x2, x2'), stuck[2c..2c+1]. */
static void vf(const Params *p, double band, int C, const double *q, const double *stuck,
               double *dq) {
    for (int c = 0; c < C; c++) {
        const double *qc = q + 4 * c;
        double F[2];
        spring_forces(p, qc[0], qc[2], &F[0], &F[1]);
        for (int i = 0; i < 2; i++) {
            double v = qc[2 * i + 1];
            double w = p->v0 - v;
            double fr;
            if (stuck[2 * c + i] > 0.5) {
                fr = clipd(-F[i], -p->T0[i], p->T0[i]);
            } else {
                fr = p->T0[i] * clipd(w / band, -1.0, 1.0) - p->a[i] * w + p->b[i] * (w * w * w);
            }
            dq[4 * c + 2 * i] = v;
            dq[4 * c + 2 * i + 1] = (F[i] + fr) / p->m[i];
        }
    }
}

/* ---------------------------------------------------------------- projection */
/* stickslip_jax/_solve.py project(args, y0, y1): returns 1 when q or stuck changed. */
static int project(const Params *p, double band, int C, const double *q0, const double *s0,
                   const double *q1raw, double *q1, double *s1) {
    int changed = 0;
    for (int k = 0; k < 4 * C; k++) q1[k] = q1raw[k];
    for (int c = 0; c < C; c++) {
        double F[2];
        spring_forces(p, q1raw[4 * c], q1raw[4 * c + 2], &F[0], &F[1]);
        for (int i = 0; i < 2; i++) {
            double w0 = p->v0 - q0[4 * c + 2 * i + 1];
            double v1 = q1raw[4 * c + 2 * i + 1];
            double w1 = p->v0 - v1;
            int hold = (fabs(F[i]) <= p->T0[i]) && (p->T0[i] > 0);
            int in_band = fabs(w1) <= band;
            int crossed = w0 * w1 < 0;
            int was = s0[2 * c + i] > 0.5;
            int new_stick = !was && (in_band || crossed) && hold;
            int stay = was && in_band;
            int st = new_stick || stay;
            int snap = new_stick || (stay && hold);
            double v = snap ? p->v0 : v1;
            q1[4 * c + 2 * i + 1] = v;
            s1[2 * c + i] = st ? 1.0 : 0.0;
            /* y1_raw["stuck"] equals y0["stuck"] (zero derivative) */
            if (v != v1 || s1[2 * c + i] != s0[2 * c + i]) changed = 1;
        }
    }
    return changed;
}

/* ---------------------------------------------------------------- Hermite extrema */
static double herm_value(double s, double p0, double p1, double hm0, double hm1) {
    double s2 = s * s, s3 = s2 * s;
    return (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * hm0 + (-2 * s3 + 3 * s2) * p1 +
           (s3 - s2) * hm1;
}

static void hermite_extrema(double p0, double p1, double m0, double m1, double h, double *lo,
                            double *hi) {
    double a = 6 * p0 + 3 * h * m0 - 6 * p1 + 3 * h * m1;
    double b = -6 * p0 - 4 * h * m0 + 6 * p1 - 2 * h * m1;
    double c = h * m0;
    double disc = b * b - 4 * a * c;
    double sq = sqrt(disc > 0 ? disc : 0);
    double qq = -0.5 * (b + (b >= 0 ? sq : -sq));
    double r[2];
    if (a == 0)
        r[0] = (b == 0) ? -1 : -c / b;
    else
        r[0] = qq / a;
    r[1] = (qq == 0) ? -1 : c / qq;
    double l = mind(p0, p1), u = maxd(p0, p1);
    for (int k = 0; k < 2; k++) {
        int inside = (disc >= 0) && (r[k] > 0) && (r[k] < 1);
        if (inside) {
            double val = herm_value(clipd(r[k], 0, 1), p0, p1, h * m0, h * m1);
            l = mind(l, val);
            u = maxd(u, val);
        }
    }
    *lo = l;
    *hi = u;
}

/* ---------------------------------------------------------------- monitors */
typedef struct {
    double xmin[2], xmax[2], start[2], pending[2], longest[2], total[2];
    int count[2];
} WindowAcc;

static double window_overlap(double start, double end, double tw, double te) {
    double lo = maxd(start, tw), hi = mind(end, te);
    return isfinite(start) ? maxd(hi - lo, 0) : 0;
}

static void window_init(WindowAcc *a, double t0, const double *stuck) {
    for (int i = 0; i < 2; i++) {
        a->xmin[i] = INFINITY;
        a->xmax[i] = -INFINITY;
        a->start[i] = stuck[i] > 0.5 ? t0 : INFINITY;
        a->pending[i] = INFINITY;
        a->longest[i] = 0;
        a->total[i] = 0;
        a->count[i] = 0;
    }
}

static void window_update(WindowAcc *a, const Params *p, const Config *cf, double t0, double t1,
                          const double *q0, const double *s0, const double *q1raw,
                          const double *q1, const double *s1) {
    double h = t1 - t0;
    int in_window = t0 >= cf->t_window;
    double F0[2], F1[2];
    spring_forces(p, q0[0], q0[2], &F0[0], &F0[1]);
    spring_forces(p, q1[0], q1[2], &F1[0], &F1[1]);
    for (int i = 0; i < 2; i++) {
        double x0 = q0[2 * i], x1 = q1[2 * i], u0 = q0[2 * i + 1], u1 = q1[2 * i + 1];
        double lo, hi;
        hermite_extrema(x0, x1, u0, u1, h, &lo, &hi);
        if (in_window) {
            a->xmin[i] = mind(a->xmin[i], lo);
            a->xmax[i] = maxd(a->xmax[i], hi);
        }
        double T0 = p->T0[i];
        double g0 = fabs(F0[i]) - T0, g1 = fabs(F1[i]) - T0;
        int st0 = s0[i] > 0.5, st1 = s1[i] > 0.5;
        double frac_g = clipd(-g0 / (g1 == g0 ? 1 : g1 - g0), 0, 1);
        double pending = a->pending[i];
        if (st0 && g0 <= 0 && g1 > 0) pending = t0 + h * frac_g;
        if (st0 && g0 > 0 && !isfinite(pending)) pending = t0;
        if (st1 && g1 <= 0) pending = INFINITY;
        double w0 = p->v0 - u0, w1 = p->v0 - q1raw[2 * i + 1];
        double frac_w = clipd(w0 / (w0 == w1 ? 1 : w0 - w1), 0, 1);
        double t_enter = (w0 * w1 < 0) ? t0 + h * frac_w : t1;
        double start = a->start[i];
        if (!st0 && st1) start = t_enter;
        if (st0 && !st1) {
            double t_exit = isfinite(pending) ? pending : t0;
            double length = window_overlap(start, t_exit, cf->t_window, cf->t_end);
            a->longest[i] = maxd(a->longest[i], length);
            a->count[i] += length > 0;
            a->total[i] += length;
            start = INFINITY;
            pending = INFINITY;
        }
        a->start[i] = start;
        a->pending[i] = pending;
    }
}

static void close_sticks(WindowAcc *a, const double *stuck_final, const Config *cf) {
    for (int i = 0; i < 2; i++) {
        int open = stuck_final[i] > 0.5;
        double end = isfinite(a->pending[i]) ? a->pending[i] : cf->t_end;
        double length = window_overlap(a->start[i], end, cf->t_window, cf->t_end);
        if (!open) length = 0;
        a->longest[i] = maxd(a->longest[i], length);
        a->count[i] += length > 0;
        a->total[i] += length;
    }
}

static void divergence_update(double *acc, const Config *cf, double t0, double t1,
                              const double *q0, const double *q1) {
    if (!(t0 >= cf->t_window)) return;
    for (int i = 0; i < 2; i++) {
        double d0 = q0[2 * i] - q0[4 + 2 * i], d1 = q1[2 * i] - q1[4 + 2 * i];
        double e0 = q0[2 * i + 1] - q0[4 + 2 * i + 1], e1 = q1[2 * i + 1] - q1[4 + 2 * i + 1];
        double lo, hi;
        hermite_extrema(d0, d1, e0, e1, t1 - t0, &lo, &hi);
        double big = maxd(fabs(lo), fabs(hi));
        acc[i] = maxd(acc[i], big);
    }
}

/* ---------------------------------------------------------------- one solve */
static int emulate_stale_fsal = 0; /* --stale-fsal: never re-evaluate f after projection */
static FILE *debug_ts = NULL; /* --debug-ts FILE: every attempted step (one point) */

typedef struct {
    double q[NY], stuck[2 * CMAX];
    long n_accepted, n_steps;
    int result;
    WindowAcc win;
    double div[2];
} SolveOut;

static double rms_scaled(int n, const double *num, const double *scale) {
    double s = 0;
    for (int k = 0; k < n; k++) {
        double z = num[k] / scale[k];
        s += z * z;
    }
    return sqrt(s / n);
}

static double nextafter_up(double x) { return nextafter(x, INFINITY); }

/* monitor: 0 = WindowMonitor (copy 0), 1 = DivergenceMonitor (copies 0, 1). */
static void solve(const Params *p, const Config *cf, int C, const double *qinit, int monitor,
                  SolveOut *out) {
    const int n = 4 * C;
    const double band = cf->band, rtol = cf->rtol, atol = cf->atol;
    const double tend = cf->t_end, tw = cf->t_window;
    double q[NY], st[2 * CMAX], q1raw[NY], q1[NY], st1[2 * CMAX];
    double f0[NY], k[7][NY], ys[NY], err[NY], scale[NY], tmp[NY];

    /* initial projection: project(args, y0, y0) with stuck = 0 */
    double zero_st[2 * CMAX] = {0};
    project(p, band, C, qinit, zero_st, qinit, q, st);

    /* the time where steps are rounded to t_end: t_end - 100 ULP */
    double floor_t = tend;
    for (int i = 0; i < 100; i++) floor_t = nextafter(floor_t, -INFINITY);

    /* Initial step: diffrax 0.7.2's _select_initial_step returns 0.01 unless the term
     * is a bare ODETerm, and diffeqsolve always passes it a WrapTerm, so the library's
     * first step is dt0 = 0.01 (checked against diffeqsolve's accepted step times). */
    double t0 = 0.0, dt0 = 0.01;
    double tnext = t0 + dt0;
    if (t0 < tw) tnext = mind(tnext, tw); /* ClipStepSizeController.init */
    tnext = mind(tnext, tend);
    double tprev = t0;

    int first_step = 1; /* FSAL: f0 holds f(tprev, q) unless first_step */
    if (monitor == 0)
        window_init(&out->win, t0, st);
    else
        out->div[0] = out->div[1] = 0;

    long nsteps = 0, nacc = 0;
    int result = RES_OK;
    while (tprev < tend) {
        if (nsteps >= cf->max_steps) {
            result = RES_MAX_STEPS;
            break;
        }
        double h = tnext - tprev;
        if (first_step) vf(p, band, C, q, st, f0);
        for (int kk = 0; kk < n; kk++) k[0][kk] = f0[kk] * h;
        for (int s = 1; s < 7; s++) {
            const double *a = AL[s - 1];
            for (int kk = 0; kk < n; kk++) {
                double acc = 0;
                for (int j = 0; j < s; j++) acc += a[j] * k[j][kk];
                ys[kk] = q[kk] + acc;
            }
            vf(p, band, C, ys, st, tmp);
            for (int kk = 0; kk < n; kk++) k[s][kk] = tmp[kk] * h;
        }
        /* ssal: y1 is the last stage's y; tmp = f(t1, y1) for FSAL */
        for (int kk = 0; kk < n; kk++) {
            q1raw[kk] = ys[kk];
            double e = 0;
            for (int j = 0; j < 7; j++) e += BERR[j] * k[j][kk];
            err[kk] = isnan(e) ? INFINITY : e;
        }
        int changed = project(p, band, C, q, st, q1raw, q1, st1);

        /* PIDController.adapt_step_size (integral controller) */
        int y1nan = 0;
        for (int kk = 0; kk < n; kk++) y1nan |= isnan(q1[kk]);
        for (int kk = 0; kk < n; kk++) {
            double yy = y1nan ? q[kk] : q1[kk];
            scale[kk] = atol + maxd(fabs(q[kk]), fabs(yy)) * rtol;
        }
        double serr = rms_scaled(n, err, scale);
        int keep = serr < 1;
        double inv = 1.0 / serr;
        double factor = clipd(0.9 * pow(inv, 0.2), keep ? 1.0 : 0.2, keep ? 10.0 : 0.9);
        double dt = h * factor;
        double nt0 = keep ? tnext : tprev;
        double nt1 = nt0 + dt;
        /* ClipStepSizeController: bump past t_window, then clip to it if ahead */
        double bumped = nt0, na = nextafter_up(nt0);
        if (na == tw) bumped = nextafter_up(na);
        if (nt0 == tw) bumped = na;
        if (bumped < tw) nt1 = mind(nt1, tw);
        /* _integrate.py: tprev = min(tprev, t1); _clip_to_end */
        nt0 = mind(nt0, tend);
        if (nt1 > floor_t) nt1 = keep ? tend : nt0 + 0.5 * (tend - nt0);

        if (debug_ts) fprintf(debug_ts, "%d %d %.17g %.17g %d\n", C, keep, tnext, serr, changed);
        if (keep) {
            if (monitor == 0)
                window_update(&out->win, p, cf, tprev, tnext, q, st, q1raw, q1, st1);
            else
                divergence_update(out->div, cf, tprev, tnext, q, q1);
            memcpy(q, q1, sizeof(double) * n);
            memcpy(st, st1, sizeof(double) * 2 * C);
            memcpy(f0, tmp, sizeof(double) * n);
            first_step = changed && !emulate_stale_fsal;
            nacc++;
        }
        tprev = nt0;
        tnext = nt1;
        nsteps++;
        /* escape event on the (kept) state */
        int esc = 0;
        for (int kk = 0; kk < n; kk++) esc |= !isfinite(q[kk]) || fabs(q[kk]) > cf->escape_radius;
        if (esc) {
            result = RES_EVENT;
            break;
        }
    }
    memcpy(out->q, q, sizeof(double) * n);
    memcpy(out->stuck, st, sizeof(double) * 2 * C);
    out->n_accepted = nacc;
    out->n_steps = nsteps;
    out->result = result;
}

/* ---------------------------------------------------------------- one point */
typedef struct {
    double amplitude[2], divergence[2], longest[2], fraction[2];
    int chaotic[2], count[2], stick_class[2], brief[2], status;
    long n_steps, n_nominal, n_twin, n_att_nominal, n_att_twin;
} PointOut;

static int status_of(const SolveOut *o, int C) {
    int finite = 1;
    for (int kk = 0; kk < 4 * C; kk++) finite &= isfinite(o->q[kk]);
    if (o->result == RES_OK) return finite ? 0 : 2;
    if (o->result == RES_MAX_STEPS) return 1;
    return finite ? 3 : 2;
}

static double safe_ratio(double num, double den) {
    if (den > 0) return num / den;
    return num > 0 ? INFINITY : 0;
}

static void make_params(Params *p, double v0, double T01, double T02) {
    p->v0 = v0;
    p->T0[0] = T01;
    p->T0[1] = T02;
    p->m[0] = 4.0;
    p->m[1] = 3.0;
    p->k1 = 11.77;
    p->k2 = 7.85;
    p->vstar[0] = 4.0;
    p->vstar[1] = 3.0;
    for (int i = 0; i < 2; i++) {
        double vs = p->vstar[i];
        p->a[i] = 0.75 * p->T0[i] / vs;
        p->b[i] = 0.25 * p->T0[i] / (vs * vs * vs);
    }
}

static void classify_point(const Params *p, const Config *cf, PointOut *r) {
    SolveOut nom, twin;
    solve(p, cf, 1, cf->y0, 0, &nom);
    double amp[2];
    for (int i = 0; i < 2; i++) amp[i] = 0.5 * (nom.win.xmax[i] - nom.win.xmin[i]);
    close_sticks(&nom.win, nom.stuck, cf);
    double pair[8];
    for (int kk = 0; kk < 4; kk++) pair[kk] = pair[4 + kk] = cf->y0[kk];
    for (int i = 0; i < 2; i++) { /* twin_components = (x1, x2) */
        double s = cf->perturbation * amp[i];
        pair[4 + 2 * i] += isfinite(s) ? s : 0;
    }
    solve(p, cf, 2, pair, 1, &twin);
    int s1 = status_of(&nom, 1), s2 = status_of(&twin, 2);
    int status = s1 != 0 ? s1 : s2;
    int failed = status != 0;
    double window = cf->t_end - cf->t_window;
    for (int i = 0; i < 2; i++) {
        double D = safe_ratio(twin.div[i], amp[i]);
        double L = nom.win.longest[i];
        int cnt = nom.win.count[i];
        int cls = cnt > 0 ? 1 + (L >= 0.5) + (L >= 2.0) + (L >= 5.0) : 0;
        r->amplitude[i] = failed ? NAN : amp[i];
        r->divergence[i] = failed ? NAN : D;
        r->chaotic[i] = failed ? 0 : D > cf->alpha;
        r->longest[i] = failed ? NAN : L;
        r->count[i] = failed ? 0 : cnt;
        r->fraction[i] = failed ? NAN : nom.win.total[i] / window;
        r->stick_class[i] = failed ? 0 : cls;
        r->brief[i] = failed ? 0 : (cnt > 0) && (p->v0 * L > cf->delta * amp[i]);
    }
    r->status = status;
    r->n_nominal = nom.n_accepted;
    r->n_twin = twin.n_accepted;
    r->n_steps = nom.n_accepted + twin.n_accepted;
    r->n_att_nominal = nom.n_steps;
    r->n_att_twin = twin.n_steps;
}

/* ---------------------------------------------------------------- driver */
static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double cpu_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s OUT.txt [--reps N] [--t-end T] [--t-transient T] "
                        "[--T02 X] [--points FILE]\n", argv[0]);
        return 2;
    }
    const char *outpath = argv[1];
    Config cf = {{0.01, 0.5, 0.01, 0.5}, 120.0, 60.0, 1.0 / 3.0, 0.1, 0.005,
                 1e-8, 1e-8, 1e-5, 1e6, 200000};
    int reps = 1;
    double T02 = 19.62;
    const char *points_path = NULL;
    for (int i = 2; i < argc; i++) {
        if (!strcmp(argv[i], "--reps") && i + 1 < argc) reps = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--t-end") && i + 1 < argc) cf.t_end = atof(argv[++i]);
        else if (!strcmp(argv[i], "--t-transient") && i + 1 < argc) cf.t_window = atof(argv[++i]);
        else if (!strcmp(argv[i], "--T02") && i + 1 < argc) T02 = atof(argv[++i]);
        else if (!strcmp(argv[i], "--points") && i + 1 < argc) points_path = argv[++i];
        else if (!strcmp(argv[i], "--stale-fsal")) emulate_stale_fsal = 1;
        else if (!strcmp(argv[i], "--debug-ts") && i + 1 < argc) debug_ts = fopen(argv[++i], "w");
        else {
            fprintf(stderr, "unknown argument %s\n", argv[i]);
            return 2;
        }
    }
    int np = 0, cap = 4096;
    double *pts = malloc(sizeof(double) * 3 * cap);
    if (points_path) {
        FILE *fp = fopen(points_path, "r");
        if (!fp) { perror(points_path); return 1; }
        double a, b, c;
        while (fscanf(fp, "%lf %lf %lf", &a, &b, &c) == 3) {
            if (np == cap) { cap *= 2; pts = realloc(pts, sizeof(double) * 3 * cap); }
            pts[3 * np] = a; pts[3 * np + 1] = b; pts[3 * np + 2] = c; np++;
        }
        fclose(fp);
    } else {
        for (int iv = 1; iv <= 40; iv++)
            for (int it = 0; it <= 50; it++) {
                /* np.round(np.arange(1, 41) * 0.1, 10) */
                double v0 = round(iv * 0.1 * 1e10) / 1e10;
                pts[3 * np] = v0; pts[3 * np + 1] = (double)it; pts[3 * np + 2] = T02; np++;
            }
    }
    PointOut *res = malloc(sizeof(PointOut) * np);
    double *times = malloc(sizeof(double) * reps);
    double *cpus = malloc(sizeof(double) * reps);
    int threads = 1;
#ifdef _OPENMP
    threads = omp_get_max_threads();
#endif
    for (int r = 0; r < reps; r++) {
        double t = now(), c = cpu_now();
#pragma omp parallel for schedule(dynamic, 4)
        for (int i = 0; i < np; i++) {
            Params p;
            make_params(&p, pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
            classify_point(&p, &cf, &res[i]);
        }
        times[r] = now() - t;
        cpus[r] = cpu_now() - c;
    }
    double tmin = times[0];
    for (int r = 1; r < reps; r++) tmin = times[r] < tmin ? times[r] : tmin;
    qsort(times, reps, sizeof(double), cmp_double);
    qsort(cpus, reps, sizeof(double), cmp_double);
    double med = reps % 2 ? times[reps / 2] : 0.5 * (times[reps / 2 - 1] + times[reps / 2]);
    double cmed = reps % 2 ? cpus[reps / 2] : 0.5 * (cpus[reps / 2 - 1] + cpus[reps / 2]);

    FILE *fo = fopen(outpath, "w");
    if (!fo) { perror(outpath); return 1; }
    fprintf(fo, "# v0 T01 T02 status n_steps n_nominal n_twin A1 A2 D1 D2 chaotic1 chaotic2 "
                "max_stick1 max_stick2 count1 count2 fraction1 fraction2 class1 class2 "
                "brief1 brief2 attempts_nominal attempts_twin\n");
    for (int i = 0; i < np; i++) {
        PointOut *o = &res[i];
        fprintf(fo, "%.10g %.10g %.10g %d %ld %ld %ld %.17g %.17g %.17g %.17g %d %d %.17g %.17g "
                    "%d %d %.17g %.17g %d %d %d %d %ld %ld\n",
                pts[3 * i], pts[3 * i + 1], pts[3 * i + 2], o->status, o->n_steps, o->n_nominal,
                o->n_twin, o->amplitude[0], o->amplitude[1], o->divergence[0],
                o->divergence[1], o->chaotic[0], o->chaotic[1], o->longest[0], o->longest[1],
                o->count[0], o->count[1], o->fraction[0], o->fraction[1], o->stick_class[0],
                o->stick_class[1], o->brief[0], o->brief[1], o->n_att_nominal, o->n_att_twin);
    }
    fclose(fo);
    printf("time_s %.6f min %.6f cpu_s %.6f reps %d threads %d points %d\n", med, tmin, cmed,
           reps, threads, np);
    free(pts); free(res); free(times); free(cpus);
    return 0;
}
