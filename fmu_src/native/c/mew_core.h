/* mew native FMU: the FMI-version-independent core (included once by fmi2.c or fmi3.c).
 *
 * The model is the reduced wheel of mew (contact model, and with MEW_HAS_FLIGHT its flight model on
 * the same physical states), generated into model.h as constant matrices in block-modal coordinates
 * (fmu_src/native/modal.py): w = [cluster | real modes | complex pairs (a, b)].  Over a step the inputs
 * u are held (zero-order hold), so each block has a closed-form solution:
 *   real mode     w(t) = weq + exp(lam t) (w0 - weq)
 *   complex pair  zeta(t) = zeq + exp(mu t) (zeta0 - zeq),  zeta = a + i b
 *   cluster       [w; 1](t) = expm([[S, f], [0, 0]] t) [w0; 1]   (Jordan blocks at s = 0: the free hub,
 *                 the released tread's held compression, the road and force chains)
 * The road and force chains (fmu_src/wheel_pair.py): inside a step the road advances as the cubic
 * z + z' s + z'' s^2/2 + z3 s^3/6 (z3 = z_road_dddot) of the held inputs (states zeta, zeta_v, zeta_a),
 * the suspension force as F_susp + F_susp_dot s (state phi_F); a chain state is zeroed whenever an input
 * of its group is set (MEW_RS_GROUP: the road inputs, or F_susp; mew_set_real); so any step size is exact.  Contact events (take-off when the contact force falls to zero,
 * touch-down when the tread compression reaches zero) are located inside the step on this exact
 * solution (bound test, sampling, then a bracketing root finder), the model is switched there and the
 * step finished on the other model.  No allocation per step; no Python.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { MEW_OK = 0, MEW_WARNING = 1, MEW_DISCARD = 2, MEW_ERROR = 3, MEW_FATAL = 4 };
enum { ST_INSTANTIATED = 1, ST_INIT = 2, ST_STEP = 4, ST_TERMINATED = 8, ST_ERROR = 16 };
#define ST_ANY_LIVE (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)

#define MEW_MAX_EVENTS 64   /* events in one communication step before it is refused (chattering) */
#define MEW_MAX_SAMPLES 4096
#define MEW_SNAPSHOT_MAGIC 0x4d45574e41543031ULL /* "MEWNAT01" */

typedef struct {
    int k, r, q;           /* cluster size, real modes, complex pairs: N = k + r + 2 q */
    const double *S;       /* k x k */
    const double *lam;     /* r */
    const double *mu;      /* q x 2 (sigma, omega) */
    const double *B;       /* N x NU: modal input matrix (cluster rows used) */
    const double *b0;      /* N: constant forcing */
    const double *Keq;     /* NU x N (transposed): equilibrium of the non-cluster rows, weq = Keq u + keq0 */
    const double *keq0;    /* N */
    const double *C;       /* N x NY: the output matrix transposed (the output loop vectorises) */
    const double *D;       /* NY x NU */
    const double *y0;      /* NY */
    const double *g;       /* N: event function e = g.w + gd.u + g0 (leave the model when e <= 0) */
    const double *gd;      /* NU */
    double g0;
    const double *gabs;    /* N: |g| per real mode, |(g_a, g_b)| per pair (bound test) */
    const double *ge;      /* NU: e at the equilibrium = ge.u + ge0 (non-cluster part) */
    double ge0;
    double omega_max;      /* largest |eigenvalue|, 1/s: sampling density of the event search */
    int bound_ok;          /* the cluster does not enter e (then gS = 0) */
    const double *gS;      /* k: g_c^T S (cluster part of e: h = g_c.w_c, h'' = gS.(S w_c + fc)) */
    double norm_s;         /* Frobenius norm of S, 1/s */
} mew_model_t;

#include "model.h" /* generated per build: sizes, MEW_MODELS[], MEW_T[] (transitions), initial state, variables */

typedef struct {           /* closed-form factors of one model over one time span */
    double t;
    double f[MEW_N];       /* real: exp(lam t); pair: (exp(s t) cos(w t), exp(s t) sin(w t)) */
    double E[MEW_KMAX * MEW_KMAX], P[MEW_KMAX * MEW_KMAX]; /* cluster expm(S t) and int_0^t expm(S s) ds */
} mew_factors_t;

/* The event function over one whole communication step at its K sample instants, per model, as a table
 * (built once per step size): e(t_s) = E0 + row_s[0..N) . v + row_s[N..N+k) . fc with v = (w0 of the
 * cluster, w0 - weq of the other modes) and E0 the event function at the equilibrium, so a sample costs one
 * dot product of N + k instead of advancing all N states and evaluating e (the same numbers up to rounding).
 * Stored column-major (entry j of sample s at row[j K + s - 1]) so that all K samples are summed at once,
 * term j after term j in the same order as a row loop (the same numbers to the bit), with K independent
 * accumulators the compiler vectorises instead of one dependent chain per sample. */
#define MEW_ETAB_MAX 512
#define MEW_ETAB_W (MEW_N + (MEW_KMAX > 0 ? MEW_KMAX : 1))
typedef struct {
    double T;
    int K, valid;
    double row[MEW_ETAB_MAX * MEW_ETAB_W];
} mew_etab_t;

typedef void (*mew_log_fn)(void *inst, int status, const char *category, const char *message);

typedef struct {
    double time, t_last_ok;
    double u[MEW_NU];
    double w[MEW_N];
    int mode, armed;
    int state;
#ifdef MEW_ROLLING
    mew_roll_t roll;       /* discrete hinges (mew_rolling.h): [X; phase], mode, armed */
#endif
} mew_dyn_t;              /* everything that evolves: the FMU state */

typedef struct {
    unsigned long long magic;
    char token[48];
    mew_dyn_t dyn;
} mew_snapshot_t;

typedef struct {
    mew_dyn_t d;
    double y[MEW_NY];
    int y_stale, y_mode;   /* outputs, and the model they were computed on */
    int logging_on;
    char name[128];
    mew_log_fn log;
    void *host;            /* FMI-version wrapper data (callbacks, environment) */
    mew_factors_t cache[2];
    int cache_valid[2];
    mew_factors_t sub[2];  /* factors over one sub-sample of the event search, per model (cached like cache[]) */
    int sub_valid[2];
    mew_etab_t etab[2];    /* the event function at the samples of a whole step, per model */
    double weq[MEW_N], fc[MEW_KMAX];
#ifdef MEW_ROLLING
    mew_rwork_t rw;
#endif
} mew_inst_t;

/* ------------------------------------------------------------------ logging */
static void mew_logf(mew_inst_t *c, int status, const char *category, const char *fmt, ...)
#ifdef __GNUC__
    __attribute__((format(printf, 4, 5)))
#endif
    ;
#include <stdarg.h>
static void mew_logf(mew_inst_t *c, int status, const char *category, const char *fmt, ...) {
    char msg[512];
    va_list ap;
    if (!c || !c->log) return;
    if (status < MEW_DISCARD && !c->logging_on) return; /* errors and discards are always reported */
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    for (char *p = msg; *p; ++p)
        if (*p == '%') *p = ' '; /* hosts may treat the message as a format string */
    c->log(c, status, category, msg);
}

static int mew_allowed(mew_inst_t *c, int mask, const char *fn) {
    static const char *names[] = {"?", "Instantiated", "InitializationMode", "?", "StepMode", "?", "?", "?",
                                  "Terminated"};
    if (!c) return 0;
    if (c->d.state & mask) return 1;
    mew_logf(c, MEW_ERROR, "logStatusError", "%s must not be called in state %s", fn,
             c->d.state == ST_ERROR ? "Error" : (c->d.state <= 8 ? names[c->d.state] : "?"));
    c->d.state = ST_ERROR;
    return 0;
}

static int mew_fail(mew_inst_t *c, const char *what) {
    mew_logf(c, MEW_ERROR, "logStatusError", "%s", what);
    c->d.state = ST_ERROR;
    return MEW_ERROR;
}
#ifdef MEW_ROLLING
#include "mew_rolling.h" /* the discrete-hinge rolling wheel: its own stepping, hooked in below */
#endif

/* ------------------------------------------------------------------ small dense matrix exponential */
/* expm of an m x m matrix (m <= 2 MEW_KMAX) by scaling and squaring of a degree-18 Taylor series: a
 * library routine (e.g. LAPACK-based) is not available without shipping it; the cluster is tiny. */
static void mew_expm_small(int m, const double *A, double t, double *out) {
    double X[4 * MEW_KMAX * MEW_KMAX], T[4 * MEW_KMAX * MEW_KMAX], R[4 * MEW_KMAX * MEW_KMAX];
    double norm = 0.0;
    int s = 0;
    for (int j = 0; j < m; ++j) {
        double col = 0.0;
        for (int i = 0; i < m; ++i) col += fabs(A[i * m + j] * t);
        if (col > norm) norm = col;
    }
    while (norm > 0.25 && s < 60) { norm *= 0.5; ++s; }
    double scale = ldexp(t, -s);
    for (int i = 0; i < m * m; ++i) { X[i] = A[i] * scale; T[i] = X[i]; R[i] = (i % (m + 1) == 0) + X[i]; }
    for (int p = 2; p <= 18; ++p) {
        double N[4 * MEW_KMAX * MEW_KMAX];
        for (int i = 0; i < m; ++i)
            for (int j = 0; j < m; ++j) {
                double acc = 0.0;
                for (int l = 0; l < m; ++l) acc += T[i * m + l] * X[l * m + j];
                N[i * m + j] = acc / p;
            }
        memcpy(T, N, sizeof(double) * m * m);
        for (int i = 0; i < m * m; ++i) R[i] += T[i];
    }
    for (; s > 0; --s) {
        double N[4 * MEW_KMAX * MEW_KMAX];
        for (int i = 0; i < m; ++i)
            for (int j = 0; j < m; ++j) {
                double acc = 0.0;
                for (int l = 0; l < m; ++l) acc += R[i * m + l] * R[l * m + j];
                N[i * m + j] = acc;
            }
        memcpy(R, N, sizeof(double) * m * m);
    }
    memcpy(out, R, sizeof(double) * m * m);
}

/* ------------------------------------------------------------------ closed-form propagation */
static void mew_factors(const mew_model_t *M, double t, mew_factors_t *F) {
    const int k = M->k, r = M->r, q = M->q;
    F->t = t;
    for (int j = 0; j < r; ++j) F->f[k + j] = exp(M->lam[j] * t);
    for (int j = 0; j < q; ++j) {
        double e = exp(M->mu[2 * j] * t), wt = M->mu[2 * j + 1] * t;
        F->f[k + r + 2 * j] = e * cos(wt);
        F->f[k + r + 2 * j + 1] = e * sin(wt);
    }
    if (k > 0 && M->norm_s * t <= 4.0) {
        /* E = expm(S t) = sum (S t)^p / p!, P = int_0^t expm(S s) ds = t sum (S t)^p / (p + 1)!, summed until
         * the term is below 1e-17 of the sum (and at least k terms: the cluster is (nearly) nilpotent, its
         * eigenvalues below the cluster tolerance, so its series ends after ~k terms).  A k x k product per
         * term instead of the 2k x 2k scaling-and-squaring expm below: ~15x cheaper, and it is called at
         * every root-finder iteration of the event search (|S t| <= 4: no cancellation to speak of). */
        double T[MEW_KMAX * MEW_KMAX], N[MEW_KMAX * MEW_KMAX];
        for (int i = 0; i < k * k; ++i) {
            T[i] = (i % (k + 1) == 0) ? 1.0 : 0.0;
            F->E[i] = T[i];
            F->P[i] = T[i] * t;
        }
        for (int p = 1; p <= 60; ++p) {
            double tmax = 0.0, emax = 0.0, c = t / p, cp = t / (p + 1);
            for (int i = 0; i < k; ++i)
                for (int j = 0; j < k; ++j) {
                    double acc = 0.0;
                    for (int l = 0; l < k; ++l) acc += T[i * k + l] * M->S[l * k + j];
                    N[i * k + j] = acc * c;
                }
            for (int i = 0; i < k * k; ++i) {
                T[i] = N[i];
                F->E[i] += T[i];
                F->P[i] += T[i] * cp;
                if (fabs(T[i]) > tmax) tmax = fabs(T[i]);
                if (fabs(F->E[i]) > emax) emax = fabs(F->E[i]);
            }
            if (p >= k && tmax <= 1e-17 * emax) break;
        }
    } else if (k > 0) { /* expm([[S, I], [0, 0]] t) = [[E, P], [0, I]] */
        double A[4 * MEW_KMAX * MEW_KMAX], X[4 * MEW_KMAX * MEW_KMAX];
        const int m = 2 * k;
        memset(A, 0, sizeof A);
        for (int i = 0; i < k; ++i) {
            for (int j = 0; j < k; ++j) A[i * m + j] = M->S[i * k + j];
            A[i * m + k + i] = 1.0;
        }
        mew_expm_small(m, A, t, X);
        for (int i = 0; i < k; ++i)
            for (int j = 0; j < k; ++j) { F->E[i * k + j] = X[i * m + j]; F->P[i * k + j] = X[i * m + k + j]; }
    }
}

/* inputs held: equilibria of the non-cluster rows and the cluster forcing */
static void mew_forcing(const mew_model_t *M, const double *u, double *weq, double *fc) {
    const int k = M->k;
    for (int i = 0; i < k; ++i) {
        double acc = M->b0[i];
        for (int j = 0; j < MEW_NU; ++j) acc += M->B[i * MEW_NU + j] * u[j];
        fc[i] = acc;
    }
    /* weq_i = keq0_i + sum_j Keq_ij u_j, summed over j in order for every i (the loop over i vectorises) */
    for (int i = k; i < MEW_N; ++i) weq[i] = M->keq0[i];
    for (int j = 0; j < MEW_NU; ++j) {
        const double *Kj = M->Keq + j * MEW_N, uj = u[j];
        for (int i = k; i < MEW_N; ++i) weq[i] += Kj[i] * uj;
    }
}

static void mew_apply(const mew_model_t *M, const mew_factors_t *F, const double *weq, const double *fc,
                      const double *w0, double *w1) {
    const int k = M->k, r = M->r, q = M->q;
    double c[MEW_KMAX > 0 ? MEW_KMAX : 1];
    for (int i = 0; i < k; ++i) {
        double acc = 0.0;
        for (int j = 0; j < k; ++j) acc += F->E[i * k + j] * w0[j] + F->P[i * k + j] * fc[j];
        c[i] = acc;
    }
    for (int i = 0; i < k; ++i) w1[i] = c[i];
    for (int j = k; j < k + r; ++j) w1[j] = weq[j] + F->f[j] * (w0[j] - weq[j]);
    for (int j = k + r; j < k + r + 2 * q; j += 2) {
        double da = w0[j] - weq[j], db = w0[j + 1] - weq[j + 1], cs = F->f[j], sn = F->f[j + 1];
        w1[j] = weq[j] + da * cs - db * sn;
        w1[j + 1] = weq[j + 1] + da * sn + db * cs;
    }
}

static double mew_event(const mew_model_t *M, const double *w, const double *u) {
    double e = M->g0;
    for (int i = 0; i < MEW_N; ++i) e += M->g[i] * w[i];
    for (int j = 0; j < MEW_NU; ++j) e += M->gd[j] * u[j];
    return e;
}

/* exit reset of model `mode` into the other model: w <- T w + TU u + t0 (modal coordinates of each) */
static void mew_reset(int mode, const double *u, double *w) {
    double w1[MEW_N];
    if (MEW_RESET_IDENTITY) return; /* pinned/bilateral: one model twice in the same coordinates */
    const double *T = MEW_T[mode], *TU = MEW_TU[mode], *t0 = MEW_TT0[mode];
    for (int i = 0; i < MEW_N; ++i) {
        double acc = t0[i];
        for (int j = 0; j < MEW_N; ++j) acc += T[i * MEW_N + j] * w[j];
        for (int j = 0; j < MEW_NU; ++j) acc += TU[i * MEW_NU + j] * u[j];
        w1[i] = acc;
    }
    memcpy(w, w1, sizeof w1);
}

/* chain restart in model `mode` after the inputs `set` (bit j: input j) were set: x[rs] := 0 for the chain
 * states rs whose group (MEW_RS_GROUP) was set, w <- w - RSI (RSW w) (modal coordinates of the model) */
static void mew_road_restart(int mode, double *w, int set) {
    const double *RW = MEW_RSW[mode], *RI = MEW_RSI[mode];
    double a[MEW_NRS > 0 ? MEW_NRS : 1];
    for (int r = 0; r < MEW_NRS; ++r) {
        double acc = 0.0;
        if (MEW_RS_GROUP[r] & set)
            for (int j = 0; j < MEW_N; ++j) acc += RW[r * MEW_N + j] * w[j];
        a[r] = acc;
    }
    for (int i = 0; i < MEW_N; ++i)
        for (int r = 0; r < MEW_NRS; ++r) w[i] -= RI[i * MEW_NRS + r] * a[r];
}

/* leave *mode at the state w: reset, enter the other model disarmed; if its event function is below
 * -MEW_GUARD_TOL there (both models reject the state) switch straight back.  Returns 1 on a bounce. */
static int mew_switch(int *mode, int *armed, const double *u, double *w) {
    int from = *mode;
    mew_reset(from, u, w);
    double e = mew_event(&MEW_MODELS[1 - from], w, u);
    if (e < -MEW_GUARD_TOL) {
        mew_reset(1 - from, u, w);
        *armed = mew_event(&MEW_MODELS[from], w, u) > MEW_GUARD_TOL;
        return 1;
    }
    *mode = 1 - from;
    *armed = e > MEW_GUARD_TOL;
    return 0;
}

/* outputs of the present state and inputs; with a non-finite input they keep their last values (the
 * next step reports the input and returns Discard), so no NaN ever reaches the importer */
/* outputs y (and the model they are on) of state w in `mode` with inputs u at the present instant */
static int mew_outputs_of(int mode, int armed, const double *w, const double *u, double *y) {
    double ws[MEW_N], acc[MEW_NY];
    { /* a switch that the inputs just set cause included */
        double e = mew_event(&MEW_MODELS[mode], w, u);
        if (e <= 0.0 && (armed || e < -MEW_GUARD_TOL)) {
            memcpy(ws, w, sizeof ws);
            mew_switch(&mode, &armed, u, ws);
            w = ws;
        }
    }
    const mew_model_t *M = &MEW_MODELS[mode];
    /* y = y0 + C w + D u, each y_i summed over j in order (the same rounding as a row loop) */
    for (int i = 0; i < MEW_NY; ++i) acc[i] = M->y0[i];
    for (int j = 0; j < MEW_N; ++j) {
        const double *Cj = M->C + j * MEW_NY, wj = w[j];
        for (int i = 0; i < MEW_NY; ++i) acc[i] += Cj[i] * wj;
    }
    for (int i = 0; i < MEW_NY; ++i) {
        double a = acc[i];
        for (int j = 0; j < MEW_NU; ++j) a += M->D[i * MEW_NU + j] * u[j];
        y[i] = a;
    }
    return mode;
}

static void mew_outputs(mew_inst_t *c) {
    for (int j = 0; j < MEW_NU; ++j)
        if (!isfinite(c->d.u[j])) { c->y_stale = 0; return; }
#ifdef MEW_ROLLING
    c->y_mode = mew_roll_outputs(&c->d.roll, c->d.u, c->y); c->y_stale = 0; return;
#endif
    c->y_mode = mew_outputs_of(c->d.mode, c->d.armed, c->d.w, c->d.u, c->y);
    c->y_stale = 0;
}


static int mew_contact_lost(mew_inst_t *c) {
    if (c->y_stale) mew_outputs(c);
    return c->y_mode == 1 || c->y[MEW_Y_CONTACT_FORCE] < 0.0;
}

/* First event of model M in (0, T] from w0 with inputs u (weq, fc from mew_forcing).
 * Returns 1 and *tau when the event function e falls to <= 0 while armed; the model arms once e has
 * been > MEW_GUARD_TOL since it was entered (so an event at a switch instant cannot chatter); *armed
 * is updated either way.  check_start: test e at t = 0 with the inputs just set (start of a step):
 * an event there if e <= 0 and (armed or e < -MEW_GUARD_TOL). */
/* the event inside [ta, tb] (e(ta) = ea > 0 >= e(tb) = eb): Illinois false position on the exact solution from w0 */
static int mew_bracket(const mew_model_t *M, const double *w0, const double *u, const double *weq, const double *fc,
                       double ta, double tb, double ea, double eb, double *tau) {
    double lo = ta, hi = tb, flo = ea, fhi = eb, w[MEW_N];
    int side = 0;
    mew_factors_t G;
    for (int it = 0; it < 200 && hi - lo > 1e-15 * (hi > 1e-300 ? hi : 1e-300); ++it) {
        double tm = (flo * hi - fhi * lo) / (flo - fhi);
        if (!(tm > lo && tm < hi) || it % 8 == 7) tm = 0.5 * (lo + hi);
        mew_factors(M, tm, &G);
        mew_apply(M, &G, weq, fc, w0, w);
        double fm = mew_event(M, w, u);
        if (fm <= 0.0) {
            hi = tm; fhi = fm;
            if (side == -1) flo *= 0.5;
            side = -1;
        } else {
            lo = tm; flo = fm;
            if (side == 1) fhi *= 0.5;
            side = 1;
        }
    }
    *tau = hi;
    return 1;
}

static void mew_etab_build(const mew_model_t *M, double T, int K, mew_etab_t *tb) {
    const int k = M->k, r = M->r, q = M->q;
    const double dt = T / K;
    for (int s = 1; s <= K; ++s) {
        mew_factors_t F;
        double *row = tb->row + (s - 1); /* entry j at row[j K] */
        mew_factors(M, (s == K) ? T : s * dt, &F);
        for (int j = 0; j < k; ++j) { /* cluster: g_c . (E w0_c + P fc) */
            double a = 0.0, b = 0.0;
            for (int i = 0; i < k; ++i) { a += M->g[i] * F.E[i * k + j]; b += M->g[i] * F.P[i * k + j]; }
            row[(size_t)j * K] = a;
            row[(size_t)(MEW_N + j) * K] = b;
        }
        for (int j = k; j < k + r; ++j) row[(size_t)j * K] = M->g[j] * F.f[j];
        for (int j = k + r; j < k + r + 2 * q; j += 2) {
            double cs = F.f[j], sn = F.f[j + 1], ga = M->g[j], gb = M->g[j + 1];
            row[(size_t)j * K] = ga * cs + gb * sn;
            row[(size_t)(j + 1) * K] = -ga * sn + gb * cs;
        }
    }
    tb->T = T;
    tb->K = K;
    tb->valid = 1;
}

static int mew_find_event(const mew_model_t *M, const double *w0, const double *u, const double *weq,
                          const double *fc, double T, int check_start, int *armed, double *tau,
                          mew_factors_t *sub, int *sub_valid, mew_etab_t *tab) {
    if (check_start) {
        double e0 = mew_event(M, w0, u);
        if (e0 <= 0.0 && (*armed || e0 < -MEW_GUARD_TOL)) { *tau = 0.0; return 1; }
        if (e0 > MEW_GUARD_TOL) *armed = 1;
    }
    { /* bound: e(t) >= e_eq - sum |g_j| |w0_j - weq_j| max(1, exp(sigma_j T)) + min h over [0, T] */
        const int k = M->k;
        double e = M->ge0, bound = 0.0;
        if (k > 0 && !M->bound_ok) {
            /* cluster part h(t) = g_c.w_c(t), w_c' = S w_c + fc: Taylor with the remainder bounded,
             * h >= h(0) + min(0, h'(0) T) - T^2/2 max|h''|, |h''| <= |gS| (|S| |w_c| + |fc|),
             * |w_c(t)| <= exp(|S| T) (|w0_c| + T |fc|) */
            double h0 = 0.0, h1 = 0.0, nw = 0.0, nf = 0.0, ngs = 0.0;
            for (int i = 0; i < k; ++i) {
                double sw = fc[i];
                for (int j = 0; j < k; ++j) sw += M->S[i * k + j] * w0[j];
                h0 += M->g[i] * w0[i];
                h1 += M->g[i] * sw;
                nw += w0[i] * w0[i];
                nf += fc[i] * fc[i];
                ngs += M->gS[i] * M->gS[i];
            }
            nw = sqrt(nw); nf = sqrt(nf); ngs = sqrt(ngs);
            double m2 = ngs * (M->norm_s * exp(M->norm_s * T) * (nw + T * nf) + nf);
            e += h0 + (h1 < 0.0 ? h1 * T : 0.0) - 0.5 * T * T * m2;
        }
        for (int j = 0; j < MEW_NU; ++j) e += M->ge[j] * u[j];
        for (int j = 0; j < M->r; ++j) {
            double lam = M->lam[j];
            bound += M->gabs[k + j] * fabs(w0[k + j] - weq[k + j]) * (lam > 0.0 ? exp(lam * T) : 1.0);
        }
        for (int j = 0; j < M->q; ++j) {
            int i = k + M->r + 2 * j;
            double s = M->mu[2 * j];
            bound += M->gabs[i] * (fabs(w0[i] - weq[i]) + fabs(w0[i + 1] - weq[i + 1])) * (s > 0.0 ? exp(s * T) : 1.0);
        }
        if (e - bound > MEW_GUARD_TOL) { *armed = 1; return 0; }
    }
    /* sample: 8 points per period of the fastest mode, at least 4 */
    int K = (int)ceil(T * M->omega_max * 4.0 / 3.141592653589793);
    if (K < 4) K = 4;
    if (K > MEW_MAX_SAMPLES) K = MEW_MAX_SAMPLES;
    double dt = T / K, wa[MEW_N], wb[MEW_N], ta = 0.0, ea = mew_event(M, w0, u);
    if (tab && K <= MEW_ETAB_MAX) { /* a whole step: the tabulated event function (mew_etab_t) */
        const int k = M->k;
        double v[MEW_N], e0 = M->g0;
        if (!tab->valid || tab->T != T || tab->K != K) mew_etab_build(M, T, K, tab);
        for (int j = 0; j < MEW_NU; ++j) e0 += M->gd[j] * u[j];
        for (int j = 0; j < k; ++j) v[j] = w0[j];
        for (int j = k; j < MEW_N; ++j) { v[j] = w0[j] - weq[j]; e0 += M->g[j] * weq[j]; }
        double acc[MEW_ETAB_MAX];
        for (int s = 0; s < K; ++s) acc[s] = e0;
        for (int j = 0; j < MEW_N + k; ++j) { /* all samples at once, term after term (see mew_etab_t) */
            const double *col = tab->row + (size_t)j * K, vj = j < MEW_N ? v[j] : fc[j - MEW_N];
            for (int s = 0; s < K; ++s) acc[s] += col[s] * vj;
        }
        for (int s = 1; s <= K; ++s) {
            double tb = (s == K) ? T : s * dt, eb = acc[s - 1];
            if (*armed && eb <= 0.0 && ea > 0.0) return mew_bracket(M, w0, u, weq, fc, ta, tb, ea, eb, tau);
            if (eb > MEW_GUARD_TOL) *armed = 1;
            ta = tb;
            ea = eb;
        }
        return 0;
    }
    /* the sub-sample factors depend on the model and dt only: computed once per step size (every step of
     * a run has the same dt) instead of every step -- the same numbers, so the same result to the bit */
    if (!*sub_valid || sub->t != dt) {
        mew_factors(M, dt, sub);
        *sub_valid = 1;
    }
    const mew_factors_t *F = sub;
    memcpy(wa, w0, sizeof wa);
    for (int s = 1; s <= K; ++s) {
        double tb = (s == K) ? T : s * dt, eb;
        mew_apply(M, F, weq, fc, wa, wb);
        eb = mew_event(M, wb, u);
        if (*armed && eb <= 0.0 && ea > 0.0) return mew_bracket(M, w0, u, weq, fc, ta, tb, ea, eb, tau);
        if (eb > MEW_GUARD_TOL) *armed = 1;
        memcpy(wa, wb, sizeof wa);
        ta = tb;
        ea = eb;
    }
    return 0;
}

/* ------------------------------------------------------------------ variables */
static int mew_vr_kind(unsigned int vr) { return vr < MEW_NVR ? MEW_VR_KIND[vr] : 0; }

static const char *mew_vr_name(unsigned int vr) { return vr < MEW_NVR ? MEW_VR_NAME[vr] : "?"; }

/* input and output validity bands; returns 0 when fine, else writes a message */
static int mew_check_inputs(const double *u, char *msg, size_t n) {
    for (int j = 0; j < MEW_NU; ++j) {
        if (!isfinite(u[j])) {
            snprintf(msg, n, "input '%s' is not finite", MEW_U_NAME[j]);
            return 1;
        }
        if (u[j] < MEW_U_MIN[j] || u[j] > MEW_U_MAX[j]) {
            snprintf(msg, n, "input '%s' = %g %s is outside its valid range [%g, %g] %s", MEW_U_NAME[j], u[j],
                     MEW_U_UNIT[j], MEW_U_MIN[j], MEW_U_MAX[j], MEW_U_UNIT[j]);
            return 1;
        }
    }
    return 0;
}

static int mew_check_outputs(const double *y, char *msg, size_t n) {
    for (int i = 0; i < MEW_NY; ++i) {
        if (!isfinite(y[i])) {
            snprintf(msg, n, "output '%s' would not be finite", MEW_Y_NAME[i]);
            return 1;
        }
        if (y[i] < MEW_Y_MIN[i] || y[i] > MEW_Y_MAX[i]) {
            snprintf(msg, n, "output '%s' would reach %g %s, outside its validity band [%g, %g] %s", MEW_Y_NAME[i],
                     y[i], MEW_Y_UNIT[i], MEW_Y_MIN[i], MEW_Y_MAX[i], MEW_Y_UNIT[i]);
            return 1;
        }
    }
    return 0;
}

/* ------------------------------------------------------------------ life cycle */
static void mew_reset_dyn(mew_inst_t *c) {
    memset(&c->d, 0, sizeof c->d);
    for (int j = 0; j < MEW_NU; ++j) c->d.u[j] = MEW_U_START[j];
    for (int i = 0; i < MEW_N; ++i) c->d.w[i] = MEW_W0[i];
    c->d.mode = 0;
    c->d.armed = 0;
    c->d.state = ST_INSTANTIATED;
    c->y_stale = 1;
    c->cache_valid[0] = c->cache_valid[1] = 0;
    c->sub_valid[0] = c->sub_valid[1] = 0;
    c->etab[0].valid = c->etab[1].valid = 0;
#ifdef MEW_ROLLING
    mew_roll_init(&c->d.roll);
#endif
}

static mew_inst_t *mew_new(const char *name, int logging_on, mew_log_fn log, void *host) {
    mew_inst_t *c = (mew_inst_t *)calloc(1, sizeof(mew_inst_t));
    if (!c) return NULL;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "");
    c->logging_on = logging_on;
    c->log = log;
    c->host = host;
    mew_reset_dyn(c);
    return c;
}

static int mew_setup(mew_inst_t *c, double start_time) {
    if (!isfinite(start_time)) return mew_fail(c, "start time is not finite");
    c->d.time = c->d.t_last_ok = start_time;
    return MEW_OK;
}

static int mew_exit_init(mew_inst_t *c) {
    char msg[400];
    if (mew_check_inputs(c->d.u, msg, sizeof msg)) {
        char full[480];
        snprintf(full, sizeof full, "initialisation failed: %s", msg);
        return mew_fail(c, full);
    }
    mew_outputs(c);
    if (mew_check_outputs(c->y, msg, sizeof msg)) {
        char full[480];
        snprintf(full, sizeof full, "initialisation failed: %s", msg);
        return mew_fail(c, full);
    }
    c->d.armed = mew_event(&MEW_MODELS[0], c->d.w, c->d.u) > MEW_GUARD_TOL;
    c->d.state = ST_STEP;
    return MEW_OK;
}

/* one communication step: MEW_OK, or MEW_DISCARD (nothing committed), or MEW_ERROR */
static int mew_do_step(mew_inst_t *c, double t, double h) {
    char msg[400];
    double tol = 1e-9 * (fabs(c->d.time) > 1.0 ? fabs(c->d.time) : 1.0);
    if (!(isfinite(h) && h > 0.0)) {
        snprintf(msg, sizeof msg, "doStep: communication step size %g s is not positive and finite", h);
        return mew_fail(c, msg);
    }
    if (!(fabs(t - c->d.time) <= tol)) {
        snprintf(msg, sizeof msg, "doStep: currentCommunicationPoint %.17g s differs from the FMU time %.17g s", t,
                 c->d.time);
        return mew_fail(c, msg);
    }
#ifdef MEW_EMPTY
    c->d.time = c->d.t_last_ok = t + h;
    return MEW_OK;
#else
    if (mew_check_inputs(c->d.u, msg, sizeof msg)) {
        mew_logf(c, MEW_DISCARD, "logStatusDiscard", "doStep at t=%g s discarded: %s", t, msg);
        return MEW_DISCARD;
    }
#ifdef MEW_ROLLING
    return mew_roll_do_step(c, t, h);
#endif
    double w[MEW_N], w1[MEW_N], done = 0.0;
    int mode = c->d.mode, armed = c->d.armed, events = 0, check_start = 1;
    memcpy(w, c->d.w, sizeof w);
#if MEW_BILATERAL && !MEW_DISCARD_ON_LOSS
    /* pinned or bilateral without Discard: the model is the same on both sides of the "event" (mode 1 only
     * tracks a negative contact force), so the located instant changes no state; it serves only the logEvents
     * messages.  Without logging, step the whole interval on the present model and take the mode from the
     * end-of-step sign of the contact force (what contact_lost reports), skipping the event search (its
     * samples cost 5-50x the step itself).  With logging on, the search below keeps the located messages. */
    if (!c->logging_on) {
        const mew_model_t *M = &MEW_MODELS[mode];
        mew_forcing(M, c->d.u, c->weq, c->fc);
        if (!c->cache_valid[mode] || c->cache[mode].t != h) {
            mew_factors(M, h, &c->cache[mode]);
            c->cache_valid[mode] = 1;
        }
        mew_apply(M, &c->cache[mode], c->weq, c->fc, w, w1);
        memcpy(w, w1, sizeof w);
        double e = mew_event(M, w, c->d.u);
        if (e <= 0.0) mew_switch(&mode, &armed, c->d.u, w); /* the contact force changed sign over the step */
        else armed = e > MEW_GUARD_TOL;
        goto commit;
    }
#endif
    for (;;) {
        const mew_model_t *M = &MEW_MODELS[mode];
        double rest = h - done, tau = 0.0;
        mew_forcing(M, c->d.u, c->weq, c->fc);
        int hit = mew_find_event(M, w, c->d.u, c->weq, c->fc, rest, check_start, &armed, &tau, &c->sub[mode],
                                 &c->sub_valid[mode], done == 0.0 ? &c->etab[mode] : NULL);
        if (!hit) {
            const mew_factors_t *F;
            mew_factors_t G;
            if (done == 0.0) { /* the whole step on one model: cached factors for this step size */
                if (!c->cache_valid[mode] || c->cache[mode].t != h) {
                    mew_factors(M, h, &c->cache[mode]);
                    c->cache_valid[mode] = 1;
                }
                F = &c->cache[mode];
            } else {
                mew_factors(M, rest, &G);
                F = &G;
            }
            mew_apply(M, F, c->weq, c->fc, w, w1);
            memcpy(w, w1, sizeof w);
            break;
        }
        if (tau > 0.0) {
            mew_factors_t G;
            mew_factors(M, tau, &G);
            mew_apply(M, &G, c->weq, c->fc, w, w1);
            memcpy(w, w1, sizeof w);
        }
        done += tau;
        if (MEW_BILATERAL && MEW_DISCARD_ON_LOSS) {
            mew_logf(c, MEW_DISCARD, "logStatusDiscard",
                     "doStep at t=%g s discarded: output 'contact_force' falls to zero at t=%.9g s: contact lost, "
                     "the linear contact model no longer holds (build with unilateral contact to let the wheel fly)",
                     t, t + done);
            return MEW_DISCARD;
        }
        if (++events > MEW_MAX_EVENTS) {
            mew_logf(c, MEW_DISCARD, "logStatusDiscard",
                     "doStep at t=%g s discarded: more than %d contact events in one step (chattering)", t,
                     MEW_MAX_EVENTS);
            return MEW_DISCARD;
        }
        if (MEW_BILATERAL)
            mew_logf(c, MEW_OK, "logEvents", "contact force %s at t=%.12g s", mode == 0 ? "negative" : "positive again",
                     t + done);
        else
            mew_logf(c, MEW_OK, "logEvents", "%s at t=%.12g s", mode == 0 ? "take-off" : "touch-down", t + done);
        if (mew_switch(&mode, &armed, c->d.u, w))
            mew_logf(c, MEW_OK, "logEvents", "bounce back at t=%.12g s", t + done);
        check_start = 0;
        if (done >= h) break;
    }
    /* outputs at the end of the step, checked before anything is committed */
#if MEW_BILATERAL && !MEW_DISCARD_ON_LOSS
commit:
#endif
    {
        double y[MEW_NY];
        int y_mode = mew_outputs_of(mode, armed, w, c->d.u, y);
        if (mew_check_outputs(y, msg, sizeof msg)) {
            mew_logf(c, MEW_DISCARD, "logStatusDiscard", "doStep at t=%g s discarded: %s", t, msg);
            return MEW_DISCARD;
        }
        if (MEW_BILATERAL && mode == 1 && c->d.mode != 1) /* once per episode, as the pythonfmu FMU */
            mew_logf(c, MEW_WARNING, "logEvents",
                     "t=%g s: output 'contact_force' is negative (%g N): the linear contact pulls on the road "
                     "(contact_lost = true); build with discard_on_contact_loss to get a Discard instead", t + h,
                     y[MEW_Y_CONTACT_FORCE]);
        memcpy(c->d.w, w, sizeof w);
        memcpy(c->y, y, sizeof y);
        c->d.mode = mode;
        c->y_mode = y_mode;
        c->y_stale = 0;
    }
    c->d.armed = armed;
    c->d.time = c->d.t_last_ok = t + h;
    return MEW_OK;
#endif
}

/* ------------------------------------------------------------------ FMU state */
static void mew_snapshot(const mew_inst_t *c, mew_snapshot_t *s) {
    memset(s, 0, sizeof *s);
    s->magic = MEW_SNAPSHOT_MAGIC;
    snprintf(s->token, sizeof s->token, "%s", MEW_TOKEN);
    s->dyn = c->d;
}

static int mew_restore(mew_inst_t *c, const mew_snapshot_t *s) {
    if (s->magic != MEW_SNAPSHOT_MAGIC || strncmp(s->token, MEW_TOKEN, sizeof s->token) != 0)
        return mew_fail(c, "FMU state: not a state of this FMU build");
    if (!(s->dyn.state & (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED)))
        return mew_fail(c, "FMU state: corrupt (state machine)");
    c->d = s->dyn;
    c->y_stale = 1;
    return MEW_OK;
}

/* ------------------------------------------------------------------ get / set */
static int mew_get_real(mew_inst_t *c, const unsigned int *vr, size_t n, double *v) {
    for (size_t i = 0; i < n; ++i) {
        int kind = mew_vr_kind(vr[i]), idx = vr[i] < MEW_NVR ? MEW_VR_INDEX[vr[i]] : 0;
        if (kind == MEW_K_OUT_REAL) {
            if (c->y_stale) mew_outputs(c);
            v[i] = c->y[idx];
            if (!MEW_BILATERAL && c->y_mode == 1 && idx == MEW_Y_CONTACT_FORCE) v[i] = 0.0;
        } else if (kind == MEW_K_INPUT) {
            v[i] = c->d.u[idx];
        } else if (kind == MEW_K_CONST_REAL) {
            v[i] = MEW_CONST_REAL[idx];
        } else if (kind == MEW_K_TIME) {
            v[i] = c->d.time;
        } else {
            char m[160];
            snprintf(m, sizeof m, "get Real/Float64: value reference %u is not a Real variable%s", vr[i],
                     kind ? "" : " of this FMU");
            return mew_fail(c, m);
        }
    }
    return MEW_OK;
}

static int mew_set_real(mew_inst_t *c, const unsigned int *vr, size_t n, const double *v) {
    for (size_t i = 0; i < n; ++i) {
        int kind = mew_vr_kind(vr[i]);
        if (kind != MEW_K_INPUT) {
            char m[200];
            snprintf(m, sizeof m, "set Real/Float64: value reference %u (%s) %s", vr[i], mew_vr_name(vr[i]),
                     kind == 0 ? "does not exist" : "is not an input: it cannot be set");
            return mew_fail(c, m);
        }
    }
    int set = 0;
    for (size_t i = 0; i < n; ++i) {
        int j = MEW_VR_INDEX[vr[i]];
        c->d.u[j] = v[i];
        set |= 1 << j;
    }
#ifndef MEW_EMPTY
    /* new road data / a new F_susp: the road / force chain restarts from it */
    if (set & (MEW_RS_INPUT_MASK | MEW_FS_INPUT_MASK)) mew_road_restart(c->d.mode, c->d.w, set);
#ifdef MEW_ROLLING
    if (set & MEW_RS_INPUT_MASK) mew_roll_road_restart(&c->d.roll); /* the discrete wheel's road chain */
#endif
    c->y_stale = 1; /* outputs with feedthrough are recomputed on the next get */
#endif
    return MEW_OK;
}

static int mew_get_int(mew_inst_t *c, const unsigned int *vr, size_t n, int *v) {
    for (size_t i = 0; i < n; ++i) {
        if (mew_vr_kind(vr[i]) != MEW_K_CONST_INT) {
            char m[160];
            snprintf(m, sizeof m, "get Integer/Int32: value reference %u is not an Integer variable", vr[i]);
            return mew_fail(c, m);
        }
        v[i] = MEW_CONST_INT[MEW_VR_INDEX[vr[i]]];
    }
    return MEW_OK;
}

static int mew_get_bool(mew_inst_t *c, const unsigned int *vr, size_t n, int *v) {
    for (size_t i = 0; i < n; ++i) {
        int kind = mew_vr_kind(vr[i]);
        if (kind == MEW_K_CONST_BOOL) v[i] = MEW_CONST_BOOL[MEW_VR_INDEX[vr[i]]];
        else if (kind == MEW_K_OUT_BOOL) v[i] = mew_contact_lost(c);
        else {
            char m[160];
            snprintf(m, sizeof m, "get Boolean: value reference %u is not a Boolean variable", vr[i]);
            return mew_fail(c, m);
        }
    }
    return MEW_OK;
}

static int mew_set_refused(mew_inst_t *c, const char *type, const unsigned int *vr, size_t n) {
    char m[200];
    if (n == 0) return MEW_OK;
    snprintf(m, sizeof m, "set %s: value reference %u (%s) %s", type, vr[0], mew_vr_name(vr[0]),
             mew_vr_kind(vr[0]) ? "is a constant of this build or not of that type: it cannot be set"
                                : "does not exist");
    return mew_fail(c, m);
}
