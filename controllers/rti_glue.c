/* The per-step glue of the RTI NMPC around its compiled linearisation and QP (controllers/glue.py).
 *
 * Each function does what a handful of numpy calls did in controllers/{prediction,rti,plan_check}.py,
 * with the same floating-point operations in the same order (compiled with -ffp-contract=off, so that
 * a*b + c stays two roundings as in numpy), so the closed loop is unchanged to the bit:
 *
 *   glue_observe     observation -> x0 (ObservationLayout.own_state) and the constant-velocity stage
 *                    parameters p_0..p_N (prediction.horizon_parameters)
 *   glue_apply       the QP solution's finiteness, max |z| and the full step on the guess (StageQP.deltas)
 *   glue_shift       the guess moved one interval, x_N propagated by the compiled model step (RTISolver.shift)
 *   glue_peaks       the largest |v_j|, |omega_j| and the smallest cos(tilt) of a run of states (Envelope)
 *   glue_action      u_0 = gamma_dot to the env's normalised action (policy.NMPCPolicy._action)
 *   glue_step        one RTI step's compiled part in one call: the linearisation, its finiteness and x0's, the x0
 *                    row, the QP, the acceptance and glue_apply (rti.RTISolver.prepare and feedback)
 *
 * No allocation, no global state: safe to call from several threads on different buffers.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

/* x = (p, q, v, omega, gamma): the offsets of controllers/state.py */
#define QUAT0 3
#define VEL0 7
#define RATE0 10
#define GAMMA0 13

/* np.add.reduce of a contiguous float64 array of n >= 1 entries, its pairwise summation in its order (numpy's
 * pairwise_sum: below 8 entries one by one from 0, up to 128 in 8 accumulators, above that halves rounded down to a
 * multiple of 8), so that "the sum is finite" is numpy's verdict to the bit (an overflow included). */
static double np_sum(const double *a, long long n)
{
    if (n < 8) {
        double res = 0.0;
        for (long long i = 0; i < n; i++)
            res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8];
        long long i;
        for (int j = 0; j < 8; j++)
            r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; j++)
                r[j] += a[i + j];
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++)
            res += a[i];
        return res;
    }
    long long n2 = n / 2;
    n2 -= n2 % 8;
    return np_sum(a, n2) + np_sum(a + n2, n - n2);
}

/* o: offsets of the observation's fields position, quaternion, velocity, body_rates, rotor_rates. */
static void glue_state(const double *obs, const long long *o, int num_rotors, double *x)
{
    const double *q = obs + o[1];
    /* np.linalg.norm of a 4-vector: sqrt of BLAS ddot, a fused multiply-add chain (OpenBLAS's order) */
    double sq = fma(q[3], q[3], fma(q[2], q[2], fma(q[1], q[1], q[0] * q[0])));
    double n = sqrt(sq);
    if (!(n >= 1e-12))
        n = (n != n) ? n : 1e-12; /* max(norm, 1e-12) keeps a NaN as Python's max(nan, c) does */
    for (int i = 0; i < 3; i++) {
        x[i] = obs[o[0] + i];
        x[VEL0 + i] = obs[o[2] + i];
        x[RATE0 + i] = obs[o[3] + i];
    }
    for (int i = 0; i < 4; i++)
        x[QUAT0 + i] = q[i] / n;
    for (int k = 0; k < num_rotors; k++) {
        double w = obs[o[4] + k];
        x[GAMMA0 + k] = w * w;
    }
}

/* The stage parameters ps (N + 1, np), row-major, at constant velocity: p_i = base + tau_i rate.
 * o: observation offsets of position, target_rel_position, target_velocity, obstacle_rel_positions,
 *    obstacle_velocities, obstacle_mask; L: the observation's obstacle slots.
 * lay: parameter columns of target_position, target_velocity, obstacles, reference_position,
 *    target_distance, d_min, model_error; J: the OCP's obstacle slots; nme: model-error entries.
 * scal: dt, d_target, d_min, the parked obstacles' distance; model_error: nme values or NULL (zeros);
 * base, rate: (np) scratch. */
static void parameters(const double *obs, const long long *o, int L, const long long *lay, int J, int nme, int np_,
                       int N, const double *scal, const double *model_error, double *base, double *rate, double *ps)
{
    const double *own = obs + o[0];
    memset(base, 0, sizeof(double) * np_);
    memset(rate, 0, sizeof(double) * np_);
    for (int i = 0; i < 3; i++) {
        double vel = obs[o[2] + i];
        base[lay[0] + i] = own[i] + obs[o[1] + i];
        rate[lay[0] + i] = vel;
        base[lay[1] + i] = vel;
    }
    for (int j = 0; j < J; j++) {
        double *b = base + lay[2] + 3 * j, *r = rate + lay[2] + 3 * j;
        if (j < L && obs[o[5] + j] > 0.5) {
            for (int i = 0; i < 3; i++) {
                b[i] = own[i] + obs[o[3] + 3 * j + i];
                r[i] = obs[o[4] + 3 * j + i];
            }
        } else {
            double c = scal[3] * (1.0 + (double)j);
            for (int i = 0; i < 3; i++)
                b[i] = own[i] + c;
        }
    }
    for (int i = 0; i < 3; i++)
        base[lay[3] + i] = own[i];
    base[lay[4]] = scal[1];
    base[lay[5]] = scal[2];
    if (model_error)
        for (int i = 0; i < nme; i++)
            base[lay[6] + i] = model_error[i];
    for (int k = 0; k <= N; k++) {
        double tau = scal[0] * (double)k;
        double *p = ps + (long long)k * np_;
        for (int c = 0; c < np_; c++)
            p[c] = base[c] + tau * rate[c];
    }
}

/* glue_state, then (where n[1], with_parameters) the parameters: one call per control step.
 * p: obs, o_state, x, o, lay, scal, model_error (or NULL), base, rate, ps; n: num_rotors, with_parameters, L, J, nme,
 * np, N (one table per variant, bound once: a call converts three arguments, not seventeen). */
void glue_observe(void *const *p, const long long *n)
{
    glue_state(p[0], p[1], (int)n[0], p[2]);
    if (n[1])
        parameters(p[0], p[3], (int)n[2], p[4], (int)n[3], (int)n[4], (int)n[5], (int)n[6], p[5], p[6], p[7], p[8],
                   p[9]);
}

/* The observation (n entries, float64) is finite by np.add.reduce's verdict (bit 0) and carries a reference preview
 * (its entry r > 0.5, bit 1). */
int glue_load(const double *obs, long long n, long long r) { return isfinite(np_sum(obs, n)) | (obs[r] > 0.5) << 1; }

/* The QP solution in the Riccati solver's buffers x (N+1, nx), u (N, nu), s (N, ns): returns 0 and leaves xs, ws
 * untouched if an entry is not finite; else *norm = max(|x|, |u|, |s|), and where apply, xs += x * scale_x,
 * ws[:, :nu] += u * scale_u, ws[:, nu:] += s * scale_s; returns 1. */
static int all_finite_max(long long n, const double *a, double *m)
{
    for (long long i = 0; i < n; i++) {
        double v = fabs(a[i]);
        if (!isfinite(v))
            return 0;
        if (v > *m)
            *m = v;
    }
    return 1;
}

int glue_apply(int N, int nx, int nu, int ns, const double *zx, const double *zu, const double *zs,
               const double *scale_x, const double *scale_u, const double *scale_s, double *xs, double *ws,
               double *norm, int apply)
{
    double m = 0.0;
    if (!all_finite_max((long long)(N + 1) * nx, zx, &m) || !all_finite_max((long long)N * nu, zu, &m) ||
        !all_finite_max((long long)N * ns, zs, &m))
        return 0;
    *norm = m;
    if (!apply)
        return 1;
    for (int k = 0; k <= N; k++)
        for (int i = 0; i < nx; i++)
            xs[k * nx + i] += zx[k * nx + i] * scale_x[i];
    int nw = nu + ns;
    for (int k = 0; k < N; k++) {
        for (int i = 0; i < nu; i++)
            ws[k * nw + i] += zu[k * nu + i] * scale_u[i];
        for (int i = 0; i < ns; i++)
            ws[k * nw + nu + i] += zs[k * ns + i] * scale_s[i];
    }
    return 1;
}

/* The compiled model step x+ = F(x, w, p) (CasADi's generated entry point and its bound buffers). */
typedef int (*casadi_fn)(const double **arg, double **res, long long *iw, double *w, int mem);

/* xs[:-1] = xs[1:], ws[:-1] = ws[1:], xs[N] = F(xs[N-1], ws[N-1], ps[N-1]) where that is finite, else xs[N-1].
 * fin: F's three bound input buffers (nx, nw, np), fout its output (nx). Returns F's flag. */
static int shift(int N, int nx, int nw, int np_, double *xs, double *ws, const double *ps, casadi_fn F,
                 const double **arg, double **res, long long *iw, double *w, double *fx, double *fw, double *fp,
                 const double *fout)
{
    memmove(xs, xs + nx, sizeof(double) * (size_t)N * nx);
    memmove(ws, ws + nw, sizeof(double) * (size_t)(N - 1) * nw);
    memcpy(fx, xs + (size_t)(N - 1) * nx, sizeof(double) * nx);
    memcpy(fw, ws + (size_t)(N - 1) * nw, sizeof(double) * nw);
    memcpy(fp, ps + (size_t)(N - 1) * np_, sizeof(double) * np_);
    int flag = F(arg, res, iw, w, 0);
    int finite = flag == 0;
    for (int i = 0; i < nx && finite; i++)
        finite = isfinite(fout[i]);
    memcpy(xs + (size_t)N * nx, finite ? fout : xs + (size_t)(N - 1) * nx, sizeof(double) * nx);
    return flag;
}

/* shift() from a table bound once. p: xs, ws, ps, F, arg, res, iw, w, fx, fw, fp, fout; n: N, nx, nw, np. */
int glue_shift(void *const *p, const long long *n)
{
    return shift((int)n[0], (int)n[1], (int)n[2], (int)n[3], p[0], p[1], p[2], (casadi_fn)p[3], p[4], p[5], p[6], p[7],
                 p[8], p[9], p[10], p[11]);
}

/* Over the states x (M, nx), row-major: out[0] = max |v_j|, out[1] = max |omega_j|, out[2] = min cos(tilt)
 * (plan_check.cos_tilt's operations). Returns 0 if an entry of x is not finite (out untouched), else 1. */
int glue_peaks(int M, int nx, const double *x, double *out)
{
    double speed = 0.0, rate = 0.0, c = INFINITY;
    for (int k = 0; k < M; k++) {
        const double *s = x + (long long)k * nx;
        for (int i = 0; i < nx; i++)
            if (!isfinite(s[i]))
                return 0;
        for (int i = 0; i < 3; i++) {
            double a = fabs(s[VEL0 + i]), b = fabs(s[RATE0 + i]);
            speed = a > speed ? a : speed;
            rate = b > rate ? b : rate;
        }
        double q0 = s[QUAT0] * s[QUAT0], q1 = s[QUAT0 + 1] * s[QUAT0 + 1];
        double q2 = s[QUAT0 + 2] * s[QUAT0 + 2], q3 = s[QUAT0 + 3] * s[QUAT0 + 3];
        double den = ((q0 + q1) + q2) + q3;
        double ct = 1.0 - 2.0 * (q1 + q2) / (den > 1e-12 ? den : 1e-12);
        c = ct < c ? ct : c;
    }
    out[0] = speed;
    out[1] = rate;
    out[2] = c;
    return 1;
}

/* numpy's maximum and minimum: the first argument where it is NaN (NaN propagates) */
static double np_max(double a, double b) { return (a >= b || a != a) ? a : b; }
static double np_min(double a, double b) { return (a <= b || a != a) ? a : b; }

/* NMPCPolicy._action's numpy operations: u (K) = gamma_dot, g (K) = the rotor part of x_0 (gamma).
 * c: control period, omega_min^2, omega_max^2, omega_min, omega_max - omega_min, omega_dot_max, omega_dot_min.
 * rate mode (acceleration 0): sqrt(clip(max(g, 0) + u dt, omega_min^2, omega_max^2)) mapped by spaces.rate_action;
 * acceleration mode: u / (2 sqrt(max(max(g, 0), omega_min^2))) by spaces.acceleration_action; clipped to [-1, 1]
 * into out (float32). Returns 0 (out untouched) where the sum of u is not finite (the caller's hover case). */
int glue_action(int K, int acceleration, const double *u, const double *g, const double *c, float *out)
{
    double sum = 0.0;
    for (int i = 0; i < K; i++)
        sum += u[i];
    if (!isfinite(sum))
        return 0;
    for (int i = 0; i < K; i++) {
        double gamma = np_max(g[i], 0.0), a;
        if (!acceleration) {
            double gamma_next = gamma + u[i] * c[0];
            double cmd = sqrt(np_min(np_max(gamma_next, c[1]), c[2]));
            a = 2.0 * (cmd - c[3]) / c[4] - 1.0;
        } else {
            double od = u[i] / (2.0 * sqrt(np_max(gamma, c[1])));
            a = od >= 0 ? od / c[5] : -od / c[6];
        }
        out[i] = (float)np_min(np_max(a, -1.0), 1.0);
    }
    return 1;
}

/* For the tests (controllers/glue.py's numpy_sum): np_sum itself. */
double glue_np_sum(const double *a, long long n) { return np_sum(a, n); }

/* Python's f"{v:.2e}" into text (32 bytes): printf's %.2e (both correctly rounded, round half to even, the exponent
 * with at least two digits, "inf" and "-inf"), and "nan" for every NaN (printf writes "-nan" for a negative one). */
void glue_format_e2(double v, char *text)
{
    if (v != v)
        strcpy(text, "nan");
    else
        snprintf(text, 32, "%.2e", v);
}

/* The Riccati solver's entry point (controllers/riccati_ipm.c: its settings, then 26 buffers). */
typedef int (*qp_fn)(const void *, void *, void *, void *, void *, void *, void *, void *, void *, void *, void *,
                     void *, void *, void *, void *, void *, void *, void *, void *, void *, void *, void *, void *,
                     void *, void *, void *, void *);

static double seconds(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t); /* Python's time.perf_counter on Linux */
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* The policy's reads of a step (StepGlue.bind_outputs), where n[6] (the plan's first node) >= 0: out[9..11] the peaks of
 * the plan xs[n[6]:] and out[12] whether it is finite (glue_peaks), out[13..16] the same for x0, and where n[7] (K) > 0,
 * the action of u_0 = ws[0, :K] at x0 into p[23] (float32) with out[17] its flag (glue_action; constants p[22]). */
static void outputs(void *const *p, const long long *n, const double *x0, const double *xs, const double *ws,
                    double *out)
{
    int N = (int)n[0], nx = (int)n[1], from = (int)n[6], K = (int)n[7];
    if (from < 0)
        return;
    out[12] = (double)glue_peaks(N + 1 - from, nx, xs + (long long)from * nx, out + 9);
    out[16] = (double)glue_peaks(1, nx, x0, out + 13);
    if (K > 0)
        out[17] = (double)glue_action(K, (int)n[8], ws, x0 + GAMMA0, p[22], p[23]);
}

/* One RTI step's compiled part (RTISolver.prepare, then feedback on the Riccati solver's buffers), the same
 * operations in the same order:
 *   1. L(larg, lres, liw, lw): the stage QP along the guess; its flag != 0 ends the call (status -1, the caller raises);
 *   2. finite = np_sum(check) is finite, and np_sum(x0) too; otherwise status -2 (NON_FINITE, nothing solved);
 *   3. qx0 = (x0 - xs_0) / scale_x (StageQP.set_initial_state); Q(qa...) the QP: its code;
 *   4. accepted = solved[code] or (usable[code] and info[3] <= accept) (rti._SOLVED, QPStatus.usable), then
 *      glue_apply(accepted): finite solution -> max |z| and, where accepted, the step on the guess;
 *   5. the QP's mu as text for its message (RiccatiBackend.report); after 2 or 4, outputs(): the policy's envelope
 *      peaks and action candidate.
 * p: pointers L, larg, lres, liw, lw, check, x0, xs, scale_x, qx0, Q, qa (27 pointers), info, solved (int, one per
 *    code), usable (int), zx, zu, zs, scale_u, scale_s, ws, norm, the action's constants, the action (float32), the
 *    QP's final mu as text (glue_format_e2, char[32]).
 * n: N, nx, nu, ns, number of QP codes, the check's length, the plan's first node (-1: no outputs), K, acceleration.
 * out: accept threshold (in); then the status (-1, -2 or the QP code), finite (glue_apply's result), accepted, the
 *    times t_start, t_linearised, t_qp, t_solved, t_end (seconds, CLOCK_MONOTONIC), outputs() (9-17). Returns L's
 *    flag. */
int glue_step(void *const *p, const long long *n, double *out)
{
    casadi_fn L = (casadi_fn)p[0];
    const double *check = p[5], *x0 = p[6], *scale_x = p[8];
    double *xs = p[7], *qx0 = p[9], *ws = p[20];
    void *const *qa = p[11];
    const double *info = p[12];
    const int *solved = p[13], *usable = p[14];
    int N = (int)n[0], nx = (int)n[1], nu = (int)n[2], ns = (int)n[3], codes = (int)n[4];
    double accept = out[0];
    out[4] = seconds();
    int flag = L((const double **)p[1], (double **)p[2], (long long *)p[3], (double *)p[4], 0);
    out[5] = seconds();
    out[2] = 0.0;
    out[3] = 0.0;
    out[6] = out[7] = out[8] = out[5];
    if (flag != 0) {
        out[1] = -1.0;
        return flag;
    }
    if (!(isfinite(np_sum(check, n[5])) && isfinite(np_sum(x0, nx)))) {
        out[1] = -2.0;
        outputs(p, n, x0, xs, ws, out);
        out[8] = seconds();
        return 0;
    }
    for (int i = 0; i < nx; i++) {
        qx0[i] = x0[i] - xs[i];
        qx0[i] /= scale_x[i];
    }
    out[6] = seconds();
    int code = ((qp_fn)p[10])(qa[0], qa[1], qa[2], qa[3], qa[4], qa[5], qa[6], qa[7], qa[8], qa[9], qa[10], qa[11],
                              qa[12], qa[13], qa[14], qa[15], qa[16], qa[17], qa[18], qa[19], qa[20], qa[21], qa[22],
                              qa[23], qa[24], qa[25], qa[26]);
    out[7] = seconds();
    int known = code >= 0 && code < codes;
    int accepted = known && (solved[code] || (usable[code] && info[3] <= accept));
    out[1] = (double)code;
    out[3] = (double)accepted;
    out[2] = (double)glue_apply(N, nx, nu, ns, p[15], p[16], p[17], scale_x, p[18], p[19], xs, ws, p[21], accepted);
    glue_format_e2(info[2], p[24]);
    outputs(p, n, x0, xs, ws, out);
    out[8] = seconds();
    return 0;
}
