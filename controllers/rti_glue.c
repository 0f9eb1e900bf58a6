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
 *
 * No allocation, no global state: safe to call from several threads on different buffers.
 */
#include <math.h>
#include <string.h>

/* x = (p, q, v, omega, gamma): the offsets of controllers/state.py */
#define QUAT0 3
#define VEL0 7
#define RATE0 10
#define GAMMA0 13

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

/* glue_state, then (where with_parameters) the parameters: one call per control step. */
void glue_observe(const double *obs, const long long *o_state, int num_rotors, double *x, int with_parameters,
                  const long long *o, int L, const long long *lay, int J, int nme, int np_, int N, const double *scal,
                  const double *model_error, double *base, double *rate, double *ps)
{
    glue_state(obs, o_state, num_rotors, x);
    if (with_parameters)
        parameters(obs, o, L, lay, J, nme, np_, N, scal, model_error, base, rate, ps);
}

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
int glue_shift(int N, int nx, int nw, int np_, double *xs, double *ws, const double *ps, casadi_fn F,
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
