/* Standalone driver of controllers/riccati_ipm.c for the sanitizer test (test_riccati_hardening.py).
 *
 * Reads QPs from stdin and solves each with every buffer in its own exact-size heap block, so
 * AddressSanitizer reports any access outside them. Record (native byte order):
 *   int32 N, max_iter, nx, nu, ns, ng, nbx, work_short   (dims as the caller claims them; work_short
 *                                                          doubles fewer than the solver needs)
 *   int32 warm, spoil   (warm 1 or 2: the QP is solved cold first, then again warm from the pairs that call left,
 *                        spoil 1: some of those pairs overwritten by NaN, inf, 0, negative and huge values)
 *   double tol, mu0, step_tol, dual_floor, warm_mu_min, warm_mu_max, warm_alpha_min
 *   int32 sidx[NG], idxbx[NBX]
 *   double A, B, b, Q, q, R, r, Z, z, C, D, d, lbu, ubu, lbx, ubx, x0  (sizes from max(N, 1) and NX..NBX)
 * Writes one line per QP (its last call): "status iterations finite", finite = 1 when x, u, s are all finite.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "riccati_ipm.c"

static void *block(long long n, size_t size) {
    void *p = malloc(n > 0 ? (size_t)n * size : 1);
    if (!p) { fprintf(stderr, "out of memory\n"); exit(2); }
    return p;
}

static double *read_doubles(long long n) {
    double *p = block(n, sizeof(double));
    if (n > 0 && fread(p, sizeof(double), (size_t)n, stdin) != (size_t)n) { fprintf(stderr, "short read\n"); exit(2); }
    return p;
}

int main(void) {
    int head[10];
    while (fread(head, sizeof(int), 10, stdin) == 10) {
        ipm_args args;
        args.N = head[0];
        args.max_iter = head[1];
        args.nx = head[2]; args.nu = head[3]; args.ns = head[4]; args.ng = head[5]; args.nbx = head[6];
        double set[7];
        if (fread(set, sizeof(double), 7, stdin) != 7) { fprintf(stderr, "short read\n"); return 2; }
        args.tol = set[0]; args.mu0 = set[1]; args.step_tol = set[2]; args.dual_floor = set[3];
        args.warm_mu_min = set[4]; args.warm_mu_max = set[5]; args.warm_alpha_min = set[6];
        int *sidx = block(NG, sizeof(int)), *idxbx = block(NBX, sizeof(int));
        if ((NG && fread(sidx, sizeof(int), NG, stdin) != NG) || (NBX && fread(idxbx, sizeof(int), NBX, stdin) != NBX)) {
            fprintf(stderr, "short read\n");
            return 2;
        }
        long long n = args.N >= 1 ? args.N : 1, n1 = n + 1, mrow = MROW;
        double *A = read_doubles(n * NX * NX), *B = read_doubles(n * NX * NU), *b = read_doubles(n * NX);
        double *Q = read_doubles(n1 * NX * NX), *q = read_doubles(n1 * NX), *R = read_doubles(n * NU);
        double *r = read_doubles(n * NU), *Z = read_doubles(n * NS), *z = read_doubles(n * NS);
        double *C = read_doubles(n * NG * NX), *D = read_doubles(n * NG * NU), *d = read_doubles(n * NG);
        double *lbu = read_doubles(n * NU), *ubu = read_doubles(n * NU), *lbx = read_doubles(n * NBX);
        double *ubx = read_doubles(n * NBX), *x0 = read_doubles(NX);
        double *x = block(n1 * NX, sizeof(double)), *u = block(n * NU, sizeof(double));
        double *s = block(n * NS, sizeof(double)), *lam = block(n1 * mrow, sizeof(double));
        double *t = block(n1 * mrow, sizeof(double)), info[8];
        for (long long i = 0; i < n1 * mrow; i++) lam[i] = t[i] = 0.0;
        long long need = riccati_ipm_work_size(args.N);
        args.work_len = (need > 0 ? need : 1) - head[7];
        double *work = block(args.work_len, sizeof(double));
        int warm = head[8];
        args.warm = 0;
        int status = 0;
        if (warm != 0) { /* the cold call whose pairs the warm one starts from */
            riccati_ipm(&args, A, B, b, Q, q, R, r, Z, z, C, D, sidx, d, lbu, ubu, idxbx, lbx, ubx, x0, x, u, s, lam, t,
                        work, info);
            if (head[9]) {
                const double bad[] = {NAN, INFINITY, -INFINITY, 0.0, -1.0, 1e300, 1e-300};
                for (long long i = 0; i < n1 * mrow; i += 3) {
                    lam[i] = bad[i % 7];
                    t[i] = bad[(i / 3 + 2) % 7];
                }
            }
        }
        args.warm = warm;
        status = riccati_ipm(&args, A, B, b, Q, q, R, r, Z, z, C, D, sidx, d, lbu, ubu, idxbx, lbx, ubx, x0, x, u, s,
                             lam, t, work, info);
        int finite = 1;
        if (status == RIP_SOLVED || status == RIP_MAX_ITER)
            finite = all_finite(x, n1 * NX) && all_finite(u, n * NU) && all_finite(s, n * NS);
        printf("%d %d %d\n", status, (int)info[1], finite);
        void *blocks[] = {sidx, idxbx, A, B, b, Q, q, R, r, Z, z, C, D, d, lbu, ubu, lbx, ubx, x0, x, u, s, lam, t, work};
        for (size_t i = 0; i < sizeof(blocks) / sizeof(blocks[0]); i++) free(blocks[i]);
    }
    return 0;
}
