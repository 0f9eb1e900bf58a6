/* Primal-dual interior-point QP solver for the OCP-structured QP of the RTI (Mehrotra
 * predictor-corrector), one Riccati recursion per iteration, soft-constraint slacks
 * eliminated stage by stage (they never enter the recursion).
 *
 *   min  sum_k 1/2 x_k'Q_k x_k + q_k'x_k + 1/2 u_k'R_k u_k + r_k'u_k + 1/2 s_k'Z_k s_k + z_k's_k
 *        + 1/2 x_N'Q_N x_N + q_N'x_N
 *   s.t. x_0 = x0,  x_{k+1} = A_k x_k + B_k u_k + b_k,
 *        C_k x_k + D_k u_k - s_k[sidx] <= d_k   (rows with sidx < 0 have no slack),
 *        lbu_k <= u_k <= ubu_k,  lbx_k <= x_k[idxbx] <= ubx_k (k = 1..N).
 *
 * R_k, Z_k diagonal. Bounds with |value| >= BIG (or +-inf) are absent. Dimensions are
 * compile-time constants (-DNX=.. -DNU=.. -DNS=.. -DNG=.. -DNBX=..) so the small loops unroll;
 * the caller repeats them in ipm_args with the length of its work buffer, and every call is
 * checked against them before any buffer is touched (status RIP_INVALID_ARGS).
 *
 * A slack with Z = 0 and z = 0 costs nothing: its rows are dropped (the slack takes the smallest
 * nonnegative value that satisfies them). Statuses: see rip_status.
 *
 * ipm_args.warm != 0 starts the inequality pairs from the lam and t that the previous call left (optionally
 * shifted one stage), row by row, with a cold restart where the first step is blocked; 0 is the cold start.
 * info: status, iterations, mu, inequality residual, last step length, start (0 cold, 1 warm, 2 warm restarted).
 */
#include <limits.h>
#include <math.h>
#include <string.h>

#ifndef NX
#error "define NX NU NS NG NBX"
#endif
#if NX < 1 || NU < 1 || NS < 0 || NG < 0 || NBX < 0 || NBX > NX
#error "need NX >= 1, NU >= 1, NS >= 0, NG >= 0, 0 <= NBX <= NX"
#endif
#define NZ (NX + NU)
/* rows of the stage matrices padded to a multiple of 4 doubles (zeros), so the inner loops have a
 * fixed length the compiler vectorises without remainder */
#define NXP ((NX + 3) / 4 * 4)
#define NZP ((NZ + 3) / 4 * 4)
/* stack arrays of one Riccati step (PA, PB, Quu, Y, rows): keep them far below any thread's stack */
#if NX * NXP + NX * NU + NU * NU + NU * NXP + 4 * NZP > 65536
#error "dimensions too large for the stack workspace (NX*NXP + NX*NU + NU*NU + NU*NXP + 4*NZP <= 65536)"
#endif
#define BIG 1e9
#define MROW (NG + 2 * NU + 2 * NBX)
/* mu above this factor of its first value while the inequality residual has not fallen to 1e-3 of
 * its first value (a feasible QP drives mu down): the iterates diverge, the QP is infeasible */
#define DIVERGE_MU 1e8

typedef enum {
    RIP_SOLVED = 0,
    RIP_MAX_ITER = 1,
    RIP_NON_FINITE = 2,      /* an iterate became NaN/inf */
    RIP_INVALID_ARGS = 3,    /* N, dimensions, work length, index arrays or settings out of range */
    RIP_NON_FINITE_DATA = 4, /* NaN anywhere, or inf anywhere but a bound */
    RIP_INFEASIBLE = 5,      /* a lower bound above its upper bound, or diverging iterates */
    RIP_UNBOUNDED = 6,       /* a slack with a linear cost and no weight, in no active row */
    RIP_FACTORIZATION = 7,   /* the Riccati Cholesky (or a slack pivot) failed */
    RIP_NON_CONVEX = 8,      /* a negative R or slack weight */
} rip_status;

typedef struct {
    int N, max_iter;
    double tol, mu0, step_tol;
    int nx, nu, ns, ng, nbx;
    long long work_len; /* doubles in work */
    double dual_floor;  /* initial multipliers lam = max(mu0 / t, dual_floor); 0: each pair starts at lam t = mu0 */
    /* warm start of the inequality pairs from lam and t as the previous call left them: 0 cold, 1 the same stages,
     * 2 shifted one stage (stage k from the previous stage k + 1, as the RTI shifts its guess) */
    int warm;
    double warm_mu_min, warm_mu_max; /* the warm start's target complementarity is clipped to this range */
    double warm_alpha_min;           /* the warm start's first step shorter than this: restart cold */
} ipm_args;

/* per-stage workspace */
typedef struct {
    double p[NX];
    double m[NZ];          /* stage linear term (RHS) */
    double L[NU][NU];      /* Cholesky of Quu */
    double K[NU][NXP];
    double kff[NU];
    double Qux[NU][NXP];
    double hs[NS];         /* slack diagonal after adding barrier terms */
    double cs[NS][NZP];    /* slack-to-(x,u) coupling */
    double rs[NS];         /* slack RHS */
} stage_ws;

static int chol(double a[NU][NU], double l[NU][NU]) {
    for (int i = 0; i < NU; i++) {
        for (int j = 0; j <= i; j++) {
            double s = a[i][j];
            for (int k = 0; k < j; k++) s -= l[i][k] * l[j][k];
            if (i == j) {
                if (!(s > 1e-14)) return -1;
                l[i][i] = sqrt(s);
            } else {
                l[i][j] = s / l[j][j];
            }
        }
        for (int j = i + 1; j < NU; j++) l[i][j] = 0.0;
    }
    return 0;
}

static void chol_solve(double l[NU][NU], double *b) { /* in place: (L L') x = b */
    for (int i = 0; i < NU; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++) s -= l[i][k] * b[k];
        b[i] = s / l[i][i];
    }
    for (int i = NU - 1; i >= 0; i--) {
        double s = b[i];
        for (int k = i + 1; k < NU; k++) s -= l[k][i] * b[k];
        b[i] = s / l[i][i];
    }
}

/* Structural nonzeros over all stages: each row's loops run over the column span [lo, hi) that
 * holds every nonzero of that row in any stage (entries outside it are exact zeros, skipped). */
typedef struct {
    int a_lo[NX], a_hi[NX];                          /* row l of A_k */
    int b_lo[NX], b_hi[NX];                          /* row l of B_k */
    int g_lo[NG > 0 ? NG : 1], g_hi[NG > 0 ? NG : 1]; /* general row i of [C_k D_k] over z = (x, u) */
    int s_lo[NS > 0 ? NS : 1], s_hi[NS > 0 ? NS : 1]; /* union of the spans of the rows of slack j */
} spans;

/* [lo, hi) of row r's nonzeros over the n blocks (rows x cols, row-major); lo = cols, hi = 0 for none */
static void row_spans(const double *M, long long n, int rows, int cols, int *lo, int *hi) {
    for (int r = 0; r < rows; r++) {
        int l = cols, h = 0;
        for (long long k = 0; k < n; k++) {
            const double *row = M + (k * rows + r) * cols;
            for (int c = 0; c < l; c++)
                if (row[c] != 0.0) { l = c; break; }
            for (int c = cols - 1; c >= h; c--)
                if (row[c] != 0.0) { h = c + 1; break; }
        }
        lo[r] = l;
        hi[r] = h;
    }
}

static void find_spans(int N, const double *A, const double *B, const double *C, const double *D, const int *sidx,
                       spans *sp) {
    row_spans(A, N, NX, NX, sp->a_lo, sp->a_hi);
    row_spans(B, N, NX, NU, sp->b_lo, sp->b_hi);
    int clo[NG > 0 ? NG : 1], chi[NG > 0 ? NG : 1], dlo[NG > 0 ? NG : 1], dhi[NG > 0 ? NG : 1];
    row_spans(C, N, NG, NX, clo, chi);
    row_spans(D, N, NG, NU, dlo, dhi);
    for (int j = 0; j < NS; j++) { sp->s_lo[j] = NZ; sp->s_hi[j] = 0; }
    for (int i = 0; i < NG; i++) {
        int lo = clo[i] < chi[i] ? clo[i] : (dlo[i] < dhi[i] ? NX + dlo[i] : NZ);
        int hi = dlo[i] < dhi[i] ? NX + dhi[i] : (clo[i] < chi[i] ? chi[i] : 0);
        sp->g_lo[i] = lo;
        sp->g_hi[i] = hi;
        int j = sidx[i];
        if (j >= 0 && lo < hi) {
            if (lo < sp->s_lo[j]) sp->s_lo[j] = lo;
            if (hi > sp->s_hi[j]) sp->s_hi[j] = hi;
        }
    }
}

/* rows of stage k: 0..NG-1 general, then u upper, u lower, then x upper, x lower (k >= 1);
 * row r: g_r(z) = a_r . (x,u) - s[sidx_r]. All MROW values of stage k into g (stage N: x rows only). */
static inline void stage_rows(int k, int N, const double *xk, const double *uk, const double *sk, const double *Ck,
                              const double *Dk, const int *sidx, const int *idxbx, const spans *sp, double *g) {
    if (k < N) {
        for (int r = 0; r < NG; r++) {
            const double *cr = Ck + r * NX, *dr = Dk + r * NU;
            int lo = sp->g_lo[r], hi = sp->g_hi[r], mid = hi < NX ? hi : NX;
            double v = 0.0;
            for (int j = lo; j < mid; j++) v += cr[j] * xk[j];
            for (int j = lo > NX ? lo : NX; j < hi; j++) v += dr[j - NX] * uk[j - NX];
            if (sidx[r] >= 0) v -= sk[sidx[r]];
            g[r] = v;
        }
        for (int i = 0; i < NU; i++) { g[NG + i] = uk[i]; g[NG + NU + i] = -uk[i]; }
    } else {
        for (int i = 0; i < NG + 2 * NU; i++) g[i] = 0.0;
    }
    for (int i = 0; i < NBX; i++) {
        g[NG + 2 * NU + i] = xk[idxbx[i]];
        g[NG + 2 * NU + NBX + i] = -xk[idxbx[i]];
    }
}

#define STAGE_DOUBLES (sizeof(stage_ws) / sizeof(double) + 1)

/* doubles of work for horizon N, or -1 where N < 1 or an index would overflow an int */
long long riccati_ipm_work_size(int N) {
    if (N < 1) return -1;
    long long n1 = (long long)N + 1;
    long long need = n1 * (long long)STAGE_DOUBLES + n1 * MROW * 9 + n1 * NX + (long long)N * (NU + 2 * NS + NX * NXP) + MROW +
                     NZ * NZP + 2 * NX * NXP + 16;
    long long widest = NX * NX > NG * NZ ? NX * NX : NG * NZ;
    if (widest < MROW) widest = MROW;
    if (need > INT_MAX / 2 || n1 * widest > INT_MAX / 2) return -1;
    return need;
}

static int all_finite(const double *a, long long n) {
    int bad = 0;
    for (long long i = 0; i < n; i++) bad |= !isfinite(a[i]);
    return !bad;
}

static int no_nan(const double *a, long long n) {
    int bad = 0;
    for (long long i = 0; i < n; i++) bad |= isnan(a[i]);
    return !bad;
}

static int check_args(const ipm_args *args, const int *sidx, const int *idxbx) {
    if (args->nx != NX || args->nu != NU || args->ns != NS || args->ng != NG || args->nbx != NBX) return 0;
    long long need = riccati_ipm_work_size(args->N);
    if (need < 0 || args->work_len < need || args->max_iter < 0) return 0;
    if (!(args->tol > 0 && args->mu0 > 0 && args->step_tol > 0 && isfinite(args->mu0))) return 0;
    if (!(args->dual_floor >= 0 && isfinite(args->dual_floor))) return 0;
    if (args->warm < 0 || args->warm > 2) return 0;
    if (args->warm && !(args->warm_mu_min > 0 && args->warm_mu_min <= args->warm_mu_max && isfinite(args->warm_mu_max) &&
                        args->warm_alpha_min >= 0 && args->warm_alpha_min <= 1))
        return 0;
    for (int i = 0; i < NG; i++)
        if (sidx[i] < -1 || sidx[i] >= NS) return 0;
    for (int i = 0; i < NBX; i++)
        if (idxbx[i] < 0 || idxbx[i] >= NX) return 0;
    return 1;
}

/* non-finite data, convexity (R, Z >= 0), bounds in order; RIP_SOLVED when the data are fine */
static int check_data(int N, const double *A, const double *B, const double *b, const double *Q, const double *q,
                      const double *R, const double *r, const double *Zs, const double *zs, const double *C,
                      const double *D, const double *d, const double *lbu, const double *ubu, const double *lbx,
                      const double *ubx, const double *x0) {
    long long n = N, n1 = n + 1;
    int ok = all_finite(A, n * NX * NX) & all_finite(B, n * NX * NU) & all_finite(b, n * NX) &
             all_finite(Q, n1 * NX * NX) & all_finite(q, n1 * NX) & all_finite(R, n * NU) & all_finite(r, n * NU) &
             all_finite(Zs, n * NS) & all_finite(zs, n * NS) & all_finite(C, n * NG * NX) &
             all_finite(D, n * NG * NU) & all_finite(x0, NX) & no_nan(d, n * NG) & no_nan(lbu, n * NU) &
             no_nan(ubu, n * NU) & no_nan(lbx, n * NBX) & no_nan(ubx, n * NBX);
    if (!ok) return RIP_NON_FINITE_DATA;
    for (long long i = 0; i < n * NU; i++)
        if (R[i] < 0) return RIP_NON_CONVEX;
    for (long long i = 0; i < n * NS; i++)
        if (Zs[i] < 0) return RIP_NON_CONVEX;
    for (long long i = 0; i < n * NU; i++)
        if (lbu[i] > ubu[i]) return RIP_INFEASIBLE;
    for (long long i = 0; i < n * NBX; i++)
        if (lbx[i] > ubx[i]) return RIP_INFEASIBLE;
    return RIP_SOLVED;
}

static double finite_or_big(double v) { return isfinite(v) ? v : (v > 0 ? 2 * BIG : -2 * BIG); }

int riccati_ipm(const ipm_args *args, const double *A, const double *B, const double *b, const double *Q,
                const double *q, const double *R, const double *r, const double *Zs, const double *zs,
                const double *C, const double *D, const int *sidx, const double *d, const double *lbu,
                const double *ubu, const int *idxbx, const double *lbx, const double *ubx, const double *x0,
                double *x, double *u, double *s, double *lam, double *t, double *work, double *info) {
    for (int i = 0; i < 6; i++) info[i] = 0.0;
    if (!check_args(args, sidx, idxbx)) {
        info[0] = RIP_INVALID_ARGS;
        return RIP_INVALID_ARGS;
    }
    const int N = args->N;
    int status = check_data(N, A, B, b, Q, q, R, r, Zs, zs, C, D, d, lbu, ubu, lbx, ubx, x0);
    if (status != RIP_SOLVED) {
        info[0] = status;
        return status;
    }
    stage_ws *ws = (stage_ws *)work;
    /* work layout after stages: hh[(N+1)*MROW], act[(N+1)*MROW], dz buffers, relaxed-slack flags */
    double *hh = work + (size_t)(N + 1) * STAGE_DOUBLES;
    double *act = hh + (size_t)(N + 1) * MROW;
    double *dx = act + (size_t)(N + 1) * MROW;
    double *du = dx + (size_t)(N + 1) * NX;
    double *ds = du + (size_t)N * NU;
    double *dl = ds + (size_t)N * NS;
    double *dt = dl + (size_t)(N + 1) * MROW;
    double *rin = dt + (size_t)(N + 1) * MROW;  /* G z + t - hh */
    double *wv = rin + (size_t)(N + 1) * MROW;  /* (lam * rin - rc) / t */
    double *rc = wv + (size_t)(N + 1) * MROW;
    double *dla = rc + (size_t)(N + 1) * MROW;  /* affine steps */
    double *dta = dla + (size_t)(N + 1) * MROW;
    double *srel = dta + (size_t)(N + 1) * MROW; /* 1: slack with Z = z = 0, its rows dropped */
    double *apad = srel + (size_t)N * NS;          /* A_k with rows padded to NXP */
    double *g = apad + (size_t)N * NX * NXP;       /* the MROW row values of one stage */
    /* the augmented stage Hessian M = H + G'DG of the stage being factorised, and the cost-to-go Hessians
     * P_k, P_{k+1} (symmetric, full): each is read by its own and the next stage only, so one scratch and
     * two alternating buffers instead of one per stage keep the solver's working set in the caches */
    double(*Ms)[NZP] = (double(*)[NZP])(g + MROW);
    double(*Pbuf)[NX][NXP] = (double(*)[NX][NXP])(g + MROW + NZ * NZP);

    /* bounds and masks */
    for (int k = 0; k <= N; k++) {
        double *h = hh + k * MROW, *a = act + k * MROW;
        for (int i = 0; i < MROW; i++) { h[i] = 0.0; a[i] = 0.0; }
        if (k < N) {
            for (int i = 0; i < NG; i++) { h[i] = finite_or_big(d[k * NG + i]); a[i] = fabs(h[i]) < BIG; }
            for (int i = 0; i < NU; i++) {
                h[NG + i] = finite_or_big(ubu[k * NU + i]); a[NG + i] = fabs(h[NG + i]) < BIG;
                h[NG + NU + i] = -finite_or_big(lbu[k * NU + i]); a[NG + NU + i] = fabs(h[NG + NU + i]) < BIG;
            }
            for (int j = 0; j < NS; j++) srel[k * NS + j] = Zs[k * NS + j] == 0.0 && zs[k * NS + j] == 0.0;
            for (int i = 0; i < NG; i++)
                if (sidx[i] >= 0 && srel[k * NS + sidx[i]] > 0.5) a[i] = 0.0;
            for (int j = 0; j < NS; j++) {
                if (Zs[k * NS + j] != 0.0 || srel[k * NS + j] > 0.5) continue;
                int used = 0;
                for (int i = 0; i < NG; i++) used |= sidx[i] == j && a[i] > 0.5;
                if (!used) { info[0] = RIP_UNBOUNDED; return RIP_UNBOUNDED; }
            }
        }
        if (k >= 1) {
            for (int i = 0; i < NBX; i++) {
                int o = NG + 2 * NU;
                h[o + i] = finite_or_big(ubx[(k - 1) * NBX + i]); a[o + i] = fabs(h[o + i]) < BIG;
                h[o + NBX + i] = -finite_or_big(lbx[(k - 1) * NBX + i]); a[o + NBX + i] = fabs(h[o + NBX + i]) < BIG;
            }
        }
    }
    spans sp;
    find_spans(N, A, B, C, D, sidx, &sp);
    for (int k = 0; k < N; k++)
        for (int l = 0; l < NX; l++)
            for (int j = 0; j < NXP; j++) apad[((size_t)k * NX + l) * NXP + j] = j < NX ? A[((size_t)k * NX + l) * NX + j] : 0.0;
#define STAGE_ROWS(k, xv, uv, sv)                                                                              \
    stage_rows(k, N, xv + (k) * NX, (k) < N ? uv + (k) * NU : uv, (k) < N ? sv + (k) * NS : sv,              \
               C + (size_t)((k) < N ? (k) : 0) * NG * NX, D + (size_t)((k) < N ? (k) : 0) * NG * NU, sidx, idxbx, \
               &sp, g)
    /* the warm start reads the pairs the previous call left in lam and t; shifted, stage k takes stage k + 1's
     * (the general and u rows of stage N - 1 keep their own: stage N has none) */
    int warm = args->warm;
    if (warm == 2)
        for (int k = 0; k < N; k++)
            for (int i = 0; i < MROW; i++) {
                int src = (k + 1 < N || i >= NG + 2 * NU) ? k + 1 : k;
                lam[k * MROW + i] = lam[src * MROW + i];
                t[k * MROW + i] = t[src * MROW + i];
            }
    int iter = 0, iter0 = 0, n_active = 0;
    double mu = 0.0, res_in = 0.0, alpha = 0.0, step_inf = INFINITY, mu_first = 0.0, res_first = 0.0;
    info[5] = warm ? 1.0 : 0.0;
restart:
    /* initial point: u = 0, s = 0, x from the dynamics (kept feasible by every step) */
    memcpy(x, x0, sizeof(double) * NX);
    for (int k = 0; k < N; k++) {
        for (int i = 0; i < NU; i++) u[k * NU + i] = 0.0;
        for (int i = 0; i < NS; i++) s[k * NS + i] = 0.0;
        for (int i = 0; i < NX; i++) {
            double v = b[k * NX + i];
            for (int j = 0; j < NX; j++) v += A[(k * NX + i) * NX + j] * x[k * NX + j];
            x[(k + 1) * NX + i] = v;
        }
    }
    /* each row's slack at the start, h - g(z_0), into rin (scratch until the first residual); stage N's general
     * and u rows do not exist. Warm: the target complementarity mu_w is the previous pairs' multipliers against
     * these slacks, mean of lam |h - g|, clipped to [warm_mu_min, warm_mu_max] (the rows the previous QP found
     * active and that still hold give ~0: a small mu_w; a changed active set a larger one) */
    double warm_sum = 0.0;
    int warm_rows = 0;
    for (int k = 0; k <= N; k++) {
        STAGE_ROWS(k, x, u, s);
        for (int i = 0; i < MROW; i++) {
            int id = k * MROW + i;
            if (act[id] < 0.5 || (k == N && i < NG + 2 * NU)) { act[id] = 0.0; rin[id] = 0.0; continue; }
            rin[id] = hh[id] - g[i];
            if (warm && lam[id] > 0.0 && lam[id] < BIG && t[id] > 0.0 && t[id] < BIG) {
                warm_sum += lam[id] * fabs(rin[id]);
                warm_rows++;
            }
        }
    }
    /* cold: t = max(h - g, mu0), lam = max(mu0 / t, dual_floor) (with the floor at 0 every pair starts on the central
     * path, lam t = mu0). Warm: a row with a previous pair keeps its multiplier where that is larger than the centred
     * one, lam = max(lam_prev, mu_w / max(h - g, mu_w)), t = max(h - g, mu_w / lam): a row active before starts
     * near its bound with its multiplier, an inactive one centred at mu_w; a row without one (new, or a non-finite
     * pair) starts cold at mu0 = mu_w with the floor scaled alike */
    double m0 = args->mu0, floor0 = args->dual_floor;
    if (warm) {
        double mw = warm_rows > 0 ? warm_sum / warm_rows : args->warm_mu_max;
        m0 = mw < args->warm_mu_min ? args->warm_mu_min : (mw > args->warm_mu_max ? args->warm_mu_max : mw);
        floor0 = args->dual_floor * m0 / args->mu0;
    }
    for (int id = 0; id < (N + 1) * MROW; id++) {
        if (act[id] < 0.5) { lam[id] = 0.0; t[id] = 1.0; continue; }
        double slack = rin[id], lp = lam[id];
        if (warm && lp > 0.0 && lp < BIG && t[id] > 0.0 && t[id] < BIG) {
            double tc = slack > m0 ? slack : m0;
            lam[id] = lp > m0 / tc ? lp : m0 / tc;
            t[id] = slack > m0 / lam[id] ? slack : m0 / lam[id];
        } else {
            t[id] = slack > m0 ? slack : m0;
            lam[id] = m0 / t[id] > floor0 ? m0 / t[id] : floor0;
        }
    }
    n_active = 0;
    for (int i = 0; i < (N + 1) * MROW; i++) n_active += act[i] > 0.5;

    status = RIP_MAX_ITER;
    step_inf = INFINITY;
    for (iter = iter0; iter < args->max_iter; iter++) {
        /* residuals of the inequalities and the complementarity */
        mu = 0.0;
        res_in = 0.0;
        for (int k = 0; k <= N; k++) {
            STAGE_ROWS(k, x, u, s);
            for (int i = 0; i < MROW; i++) {
                int id = k * MROW + i;
                if (act[id] < 0.5) { rin[id] = 0.0; continue; }
                rin[id] = g[i] + t[id] - hh[id];
                double ar = fabs(rin[id]);
                if (ar > res_in || ar != ar) res_in = ar; /* a NaN sticks */
                mu += lam[id] * t[id];
            }
        }
        mu = n_active > 0 ? mu / n_active : 0.0;
        if (!isfinite(mu) || !isfinite(res_in)) { status = RIP_NON_FINITE; break; }
        if (iter == iter0) { mu_first = mu; res_first = res_in; }
        else if (mu > DIVERGE_MU * (mu_first > 1.0 ? mu_first : 1.0) &&
                 res_in > 1e-3 * (res_first > args->tol ? res_first : args->tol)) { status = RIP_INFEASIBLE; break; }
        /* stationarity check uses the step size: converged when mu and the residuals are small */
        if (iter > iter0 && mu < args->tol && res_in < args->tol && step_inf < args->step_tol) { status = RIP_SOLVED; break; }

        for (int pass = 0; pass < 2; pass++) {
            /* pass 0: affine (rc = lam t); pass 1: corrector (rc = lam t + dla dta - sigma mu) */
            double sigma = 0.0;
            if (pass == 1) {
                /* step length of the affine direction */
                double a_aff = 1.0;
                for (int id = 0; id < (N + 1) * MROW; id++) {
                    if (act[id] < 0.5) continue;
                    if (dla[id] < 0 && -lam[id] / dla[id] < a_aff) a_aff = -lam[id] / dla[id];
                    if (dta[id] < 0 && -t[id] / dta[id] < a_aff) a_aff = -t[id] / dta[id];
                }
                double mu_aff = 0.0;
                for (int id = 0; id < (N + 1) * MROW; id++)
                    if (act[id] > 0.5) mu_aff += (lam[id] + a_aff * dla[id]) * (t[id] + a_aff * dta[id]);
                mu_aff = n_active > 0 ? mu_aff / n_active : 0.0;
                double ratio = mu > 0 ? mu_aff / mu : 0.0;
                sigma = ratio * ratio * ratio;
            }
            for (int id = 0; id < (N + 1) * MROW; id++) {
                if (act[id] < 0.5) { rc[id] = 0.0; wv[id] = 0.0; continue; }
                rc[id] = lam[id] * t[id] + (pass == 1 ? dla[id] * dta[id] - sigma * mu : 0.0);
                wv[id] = (lam[id] * rin[id] - rc[id]) / t[id];
            }
            /* stage matrices: M = H + G' D G, m = H z + h + G'(lam + w); slacks eliminated. The rank-one
             * updates skip the exact zeros of a row (a's outside its column span, zero entries) */
            for (int k = N; k >= 0; k--) {
                stage_ws *W = ws + k;
                double(*Pk)[NXP] = Pbuf[k & 1];
                const double(*Pn)[NXP] = (const double(*)[NXP])Pbuf[(k + 1) & 1];
                const double *xk = x + k * NX;
                const double *Qk = Q + (size_t)k * NX * NX, *qk = q + k * NX;
                const double *Ck = C + (size_t)(k < N ? k : 0) * NG * NX, *Dk = D + (size_t)(k < N ? k : 0) * NG * NU;
                if (pass == 0) {
                    memset(Ms, 0, sizeof(double) * NZ * NZP);
                    for (int i = 0; i < NX; i++)
                        for (int j = 0; j < NX; j++) Ms[i][j] = Qk[i * NX + j];
                }
                for (int i = 0; i < NX; i++) {
                    double v = qk[i];
                    for (int j = 0; j < NX; j++) v += Qk[i * NX + j] * xk[j];
                    W->m[i] = v;
                }
                double zsv[NS > 0 ? NS : 1];
                if (k < N) {
                    const double *uk = u + k * NU, *sk = s + k * NS;
                    for (int i = 0; i < NU; i++) {
                        if (pass == 0) Ms[NX + i][NX + i] += R[k * NU + i];
                        W->m[NX + i] = R[k * NU + i] * uk[i] + r[k * NU + i];
                    }
                    for (int j = 0; j < NS; j++) {
                        if (pass == 0) {
                            W->hs[j] = Zs[k * NS + j];
                            for (int i = 0; i < NZP; i++) W->cs[j][i] = 0.0;
                        }
                        zsv[j] = Zs[k * NS + j] * sk[j] + zs[k * NS + j];
                    }
                    const double *lk = lam + k * MROW, *tk = t + k * MROW, *wk = wv + k * MROW, *ak = act + k * MROW;
                    for (int i = 0; i < NG; i++) {
                        if (ak[i] < 0.5) continue;
                        int lo = sp.g_lo[i], hi = sp.g_hi[i];
                        double Dr = lk[i] / tk[i], y = lk[i] + wk[i];
                        const double *cr = Ck + i * NX, *dr = Dk + i * NU;
                        double row[NZP];
                        for (int j = 0; j < NX; j++) row[j] = cr[j];
                        for (int j = 0; j < NU; j++) row[NX + j] = dr[j];
                        for (int j = NZ; j < NZP; j++) row[j] = 0.0;
                        if (pass == 0)
                            for (int a = lo; a < hi; a++) {
                                double ra = Dr * row[a];
                                if (ra == 0.0) continue;
                                for (int c = 0; c < NZP; c++) Ms[a][c] += ra * row[c];
                            }
                        for (int a = lo; a < hi; a++) W->m[a] += y * row[a];
                        int j = sidx[i];
                        if (j >= 0) {
                            if (pass == 0) {
                                W->hs[j] += Dr;
                                for (int a = 0; a < NZP; a++) W->cs[j][a] -= Dr * row[a];
                            }
                            zsv[j] -= y;
                        }
                    }
                    for (int i = 0; i < NU; i++) {
                        int iu = NG + i, il = NG + NU + i;
                        if (ak[iu] > 0.5) {
                            if (pass == 0) Ms[NX + i][NX + i] += lk[iu] / tk[iu];
                            W->m[NX + i] += lk[iu] + wk[iu];
                        }
                        if (ak[il] > 0.5) {
                            if (pass == 0) Ms[NX + i][NX + i] += lk[il] / tk[il];
                            W->m[NX + i] -= lk[il] + wk[il];
                        }
                    }
                    /* eliminate the slacks: M -= cs' cs / hs, m -= cs' zsv / hs (cs_j is zero outside its span) */
                    for (int j = 0; j < NS; j++) {
                        W->rs[j] = zsv[j];
                        if (srel[k * NS + j] > 0.5) { W->hs[j] = 1.0; continue; } /* no rows, no cost: ds = 0 */
                        if (!(W->hs[j] > 0.0)) { status = RIP_FACTORIZATION; goto done; }
                        double inv = 1.0 / W->hs[j];
                        int lo = sp.s_lo[j], hi = sp.s_hi[j];
                        if (pass == 0)
                            for (int a = lo; a < hi; a++) {
                                double ca = W->cs[j][a] * inv;
                                if (ca == 0.0) continue;
                                for (int c = 0; c < NZP; c++) Ms[a][c] -= ca * W->cs[j][c];
                            }
                        for (int a = lo; a < hi; a++) W->m[a] -= W->cs[j][a] * inv * zsv[j];
                    }
                }
                if (k >= 1) {
                    const double *lk = lam + k * MROW, *tk = t + k * MROW, *wk = wv + k * MROW, *ak = act + k * MROW;
                    int o = NG + 2 * NU;
                    for (int i = 0; i < NBX; i++) {
                        int iu = o + i, il = o + NBX + i, j = idxbx[i];
                        if (ak[iu] > 0.5) {
                            if (pass == 0) Ms[j][j] += lk[iu] / tk[iu];
                            W->m[j] += lk[iu] + wk[iu];
                        }
                        if (ak[il] > 0.5) {
                            if (pass == 0) Ms[j][j] += lk[il] / tk[il];
                            W->m[j] -= lk[il] + wk[il];
                        }
                    }
                }
                /* Riccati step (dynamics feasible: no offset in the Newton step) */
                if (k == N) {
                    if (pass == 0)
                        for (int i = 0; i < NX; i++)
                            for (int j = 0; j < NXP; j++) Pk[i][j] = j < i ? Ms[j][i] : (j < NX ? Ms[i][j] : 0.0);
                    for (int i = 0; i < NX; i++) W->p[i] = W->m[i];
                    continue;
                }
                stage_ws *Wn = ws + k + 1;
                const double *Bk = B + (size_t)k * NX * NU;
                const double(*Ap)[NXP] = (const double(*)[NXP])(apad + (size_t)k * NX * NXP); /* A_k, padded */
                if (pass == 0) {
                    double PA[NX][NXP], PB[NX][NU];
                    for (int i = 0; i < NX; i++) { /* PA = P A, PB = P B, row by row */
                        double acc[NXP], accb[NU];
                        for (int j = 0; j < NXP; j++) acc[j] = 0.0;
                        for (int j = 0; j < NU; j++) accb[j] = 0.0;
                        for (int l = 0; l < NX; l++) {
                            double pil = Pn[i][l];
                            for (int j = 0; j < NXP; j++) acc[j] += pil * Ap[l][j];
                            for (int j = 0; j < NU; j++) accb[j] += pil * Bk[l * NU + j];
                        }
                        for (int j = 0; j < NXP; j++) PA[i][j] = acc[j];
                        for (int j = 0; j < NU; j++) PB[i][j] = accb[j];
                    }
                    double Quu[NU][NU];
                    for (int i = 0; i < NU; i++) {
                        for (int j = 0; j < NU; j++) Quu[i][j] = Ms[NX + i][NX + j];
                        for (int j = 0; j < NXP; j++) W->Qux[i][j] = j < NX ? Ms[NX + i][j] : 0.0;
                    }
                    for (int l = 0; l < NX; l++) /* Quu += B' P B, Qux += B' P A */
                        for (int i = 0; i < NU; i++) {
                            double bli = Bk[l * NU + i];
                            if (bli == 0.0) continue;
                            for (int j = 0; j < NU; j++) Quu[i][j] += bli * PB[l][j];
                            for (int j = 0; j < NXP; j++) W->Qux[i][j] += bli * PA[l][j];
                        }
                    if (chol(Quu, W->L) != 0) {
                        /* barrier terms at round-off scale: the current iterate is the answer if it is accurate */
                        status = (mu < 1e-9 && res_in < 1e-9) ? RIP_SOLVED : RIP_FACTORIZATION;
                        goto done;
                    }
                    /* K = -Quu^-1 Qux: forward then backward substitution, all columns at once */
                    double Y[NU][NXP];
                    for (int i = 0; i < NU; i++) {
                        for (int j = 0; j < NXP; j++) Y[i][j] = W->Qux[i][j];
                        for (int c = 0; c < i; c++)
                            for (int j = 0; j < NXP; j++) Y[i][j] -= W->L[i][c] * Y[c][j];
                        for (int j = 0; j < NXP; j++) Y[i][j] /= W->L[i][i];
                    }
                    for (int i = NU - 1; i >= 0; i--) {
                        for (int c = i + 1; c < NU; c++)
                            for (int j = 0; j < NXP; j++) Y[i][j] -= W->L[c][i] * Y[c][j];
                        for (int j = 0; j < NXP; j++) Y[i][j] /= W->L[i][i];
                    }
                    for (int i = 0; i < NU; i++)
                        for (int j = 0; j < NXP; j++) W->K[i][j] = -Y[i][j];
                    if (k > 0) { /* P = M_xx + A' P A + Qux' K, row by row, then its upper triangle mirrored */
                        for (int i = 0; i < NX; i++) {
                            double acc[NXP];
                            for (int j = 0; j < NXP; j++) acc[j] = j < NX ? Ms[i][j] : 0.0;
                            for (int l = 0; l < NX; l++) {
                                double ali = Ap[l][i];
                                if (ali == 0.0) continue;
                                for (int j = 0; j < NXP; j++) acc[j] += ali * PA[l][j];
                            }
                            for (int l = 0; l < NU; l++) {
                                double qi = W->Qux[l][i];
                                for (int j = 0; j < NXP; j++) acc[j] += qi * W->K[l][j];
                            }
                            for (int j = 0; j < NXP; j++) Pk[i][j] = acc[j];
                        }
                        for (int i = 0; i < NX; i++)
                            for (int j = i + 1; j < NX; j++) Pk[j][i] = Pk[i][j];
                    }
                }
                /* linear terms */
                double kf[NU];
                for (int i = 0; i < NU; i++) kf[i] = W->m[NX + i];
                for (int l = 0; l < NX; l++)
                    for (int i = 0; i < NU; i++) kf[i] += Bk[l * NU + i] * Wn->p[l];
                chol_solve(W->L, kf);
                for (int i = 0; i < NU; i++) W->kff[i] = -kf[i];
                if (k > 0) {
                    double acc[NXP];
                    for (int j = 0; j < NXP; j++) acc[j] = j < NX ? W->m[j] : 0.0;
                    for (int l = 0; l < NX; l++) {
                        double pl = Wn->p[l];
                        for (int j = 0; j < NXP; j++) acc[j] += Ap[l][j] * pl;
                    }
                    for (int l = 0; l < NU; l++)
                        for (int j = 0; j < NXP; j++) acc[j] += W->Qux[l][j] * W->kff[l];
                    for (int i = 0; i < NX; i++) W->p[i] = acc[i];
                }
            }
            /* forward: dx_0 = 0 */
            for (int i = 0; i < NX; i++) dx[i] = 0.0;
            for (int k = 0; k < N; k++) {
                stage_ws *W = ws + k;
                const double *Ak = apad + (size_t)k * NX * NXP, *Bk = B + (size_t)k * NX * NU; /* A_k, padded */
                double *dxk = dx + k * NX, *duk = du + k * NU;
                for (int i = 0; i < NU; i++) {
                    double v = W->kff[i];
                    for (int j = 0; j < NX; j++) v += W->K[i][j] * dxk[j];
                    duk[i] = v;
                }
                for (int i = 0; i < NX; i++) {
                    double v = 0.0;
                    for (int j = sp.a_lo[i]; j < sp.a_hi[i]; j++) v += Ak[i * NXP + j] * dxk[j];
                    for (int j = sp.b_lo[i]; j < sp.b_hi[i]; j++) v += Bk[i * NU + j] * duk[j];
                    dx[(k + 1) * NX + i] = v;
                }
                for (int j = 0; j < NS; j++) {
                    double v = -W->rs[j];
                    for (int a = sp.s_lo[j]; a < sp.s_hi[j] && a < NX; a++) v -= W->cs[j][a] * dxk[a];
                    for (int a = sp.s_lo[j] > NX ? sp.s_lo[j] : NX; a < sp.s_hi[j]; a++) v -= W->cs[j][a] * duk[a - NX];
                    ds[k * NS + j] = v / W->hs[j];
                }
            }
            /* inequality steps: dt = -(rin + G dz), dlam = (lam (rin + G dz) - rc) / t = D G dz + w */
            for (int k = 0; k <= N; k++) {
                STAGE_ROWS(k, dx, du, ds);
                for (int i = 0; i < MROW; i++) {
                    int id = k * MROW + i;
                    if (act[id] < 0.5) { dl[id] = 0.0; dt[id] = 0.0; continue; }
                    double gd = g[i];
                    dt[id] = -(rin[id] + gd);
                    dl[id] = (lam[id] / t[id]) * gd + wv[id];
                }
            }
            if (pass == 0) {
                memcpy(dla, dl, sizeof(double) * (N + 1) * MROW);
                memcpy(dta, dt, sizeof(double) * (N + 1) * MROW);
            }
        }
        /* fraction to the boundary */
        alpha = 1.0;
        for (int id = 0; id < (N + 1) * MROW; id++) {
            if (act[id] < 0.5) continue;
            if (dl[id] < 0 && -0.995 * lam[id] / dl[id] < alpha) alpha = -0.995 * lam[id] / dl[id];
            if (dt[id] < 0 && -0.995 * t[id] / dt[id] < alpha) alpha = -0.995 * t[id] / dt[id];
        }
        step_inf = 0.0;
        for (int i = 0; i < (N + 1) * NX; i++) { x[i] += alpha * dx[i]; if (fabs(alpha * dx[i]) > step_inf) step_inf = fabs(alpha * dx[i]); }
        for (int i = 0; i < N * NU; i++) { u[i] += alpha * du[i]; if (fabs(alpha * du[i]) > step_inf) step_inf = fabs(alpha * du[i]); }
        for (int i = 0; i < N * NS; i++) { s[i] += alpha * ds[i]; if (fabs(alpha * ds[i]) > step_inf) step_inf = fabs(alpha * ds[i]); }
        for (int id = 0; id < (N + 1) * MROW; id++) {
            if (act[id] < 0.5) continue;
            lam[id] += alpha * dl[id];
            t[id] += alpha * dt[id];
        }
        if (!(all_finite(x, (long long)(N + 1) * NX) && all_finite(u, (long long)N * NU) &&
              all_finite(s, (long long)N * NS) && all_finite(lam, (long long)(N + 1) * MROW) &&
              all_finite(t, (long long)(N + 1) * MROW))) { status = RIP_NON_FINITE; break; }
        /* the warm start's first step blocked early: its pairs do not fit this QP, start again cold (the iteration
         * spent counts) */
        if (warm && iter == iter0 && alpha < args->warm_alpha_min) {
            warm = 0;
            iter0 = iter + 1;
            info[5] = 2.0;
            goto restart;
        }
    }
    /* slacks of weight 0: the smallest nonnegative value that satisfies their (dropped) rows */
    for (int k = 0; k < N && status != RIP_NON_FINITE; k++)
        for (int j = 0; j < NS; j++) {
            if (srel[k * NS + j] < 0.5) continue;
            double v = 0.0;
            for (int i = 0; i < NG; i++) {
                if (sidx[i] != j || fabs(hh[k * MROW + i]) >= BIG) continue;
                double g = 0.0;
                for (int c = 0; c < NX; c++) g += C[((size_t)k * NG + i) * NX + c] * x[k * NX + c];
                for (int c = 0; c < NU; c++) g += D[((size_t)k * NG + i) * NU + c] * u[k * NU + c];
                if (g - hh[k * MROW + i] > v) v = g - hh[k * MROW + i];
            }
            s[k * NS + j] = v;
        }
done:
    info[0] = status;
    info[1] = iter;
    info[2] = mu;
    info[3] = res_in;
    info[4] = alpha;
    return status;
}
