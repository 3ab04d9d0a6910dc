/* Compiled stepping kernels of the slab track (see fmu_track/kernels.py and docs/model.md,
 * "Compiled stepping kernels"), plain C on plain arrays: included by fmu_track/_kernels.c (their
 * Python bindings) and by orchestrator/coupling/_monolithic.c (the compiled monolithic loop), so that
 * both run the same code and give the same bits.
 *
 *   free_increment: d = K_eff^-1 (B Y + r f_n) - s   (the history product B Y = sum_m A_m
 *                   (c_u u + c_v v + c_a a) over the symmetric banded K, M, C, an optional
 *                   scatter of the previous loads, one banded Cholesky solve, an optional
 *                   subtraction), eqs. 18-20 of the paper and Chung & Hulbert (1993);
 *   advance:        Y1 = G [u0; v0; a0; d] with the scheme's 3 x 4 update matrix G;
 *   track_predict, track_commit, track_response: one whole step of the track on its moving
 *                   window (fmu_track/model.py SlabTrack): the contacts' elements and Hermite
 *                   shape functions, the free increment, the free rail response and the
 *                   compliance at the contacts; the load response K_eff^-1 sum_j F_j S_j^T and
 *                   the update; the rail and layer response for given end-of-step forces;
 *
 * Beside it, contact_core.h (the Hertz contact Newton) and interp.h (numpy.interp of the rail in
 * sampled blocks), which use its index_t.
 *
 * The banded solve is LAPACK dpbtrs's (A = U^T U, U upper banded) with the factor kept twice,
 * by columns and by rows, so that both substitutions are dot products over contiguous memory;
 * for the common half-bandwidths the loops are unrolled (constant trip counts) and the sums
 * split so that only the latest unknowns are on the critical path. Each A_m is kept as its
 * kd + 1 upper diagonals; one pass per diagonal adds its upper and lower parts. The loops that
 * stream over the window are compiled twice (AVX2 and baseline x86-64, chosen at load time);
 * floating-point contraction is off, so both give the same bits.
 */
#ifndef VTIM_TRACK_CORE_H
#define VTIM_TRACK_CORE_H
#include <math.h>
#include <stddef.h>
#include <string.h>

typedef ptrdiff_t index_t; /* sizes and DOF indices: numpy's intp (and Py_ssize_t) on every platform (C long is 32 bits on Windows) */

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define STREAMING __attribute__((target_clones("avx2", "default")))
#else
#define STREAMING
#endif

typedef struct {
    index_t n;               /* size of the system */
    index_t kd;              /* half-bandwidth of the factor and of every history matrix */
    const double *band;   /* 3 x (kd + 1) x n: band[(m (kd + 1) + k) n + i] = A_m[i, i + k], A = K, M, C */
    const index_t *dense;    /* kd + 1: bit m set where diagonal k of A_m is streamed from band */
    index_t n_sparse;        /* entries of the other diagonals (those with few nonzeros) */
    const index_t *sparse_at;      /* 2 x n_sparse: row i, diagonal k */
    const double *sparse_value; /* n_sparse x 3: A_m[i, i + k] for K, M, C (0 where streamed) */
    const double *cols;   /* n x kd: cols[j kd + i] = U[j - kd + i, j] / U[j - kd + i, j - kd + i] (0 above the matrix) */
    const double *rows;   /* n x kd: rows[j kd + k] = U[j, j + 1 + k] / U[j, j] (0 past its end) */
    const double *rdiag;  /* 1 / U[j, j]^2 */
    double *work;         /* 3 n doubles of scratch */
} stepper_t;

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define HAVE_FMA_BUILDS 1
#include <stdlib.h>

/* Whether the solve and the history product run their FMA builds: where the processor has FMA
 * (x86-64 since 2013), unless $VTIM_FMA is "0" (the plain builds' bits, as on a machine without
 * FMA); decided once per library. The FMA builds round otherwise (at round-off), so a machine
 * with FMA gives other bits than one without; every module on one machine (the FMUs', the
 * monolithic loop) decides alike, so co-simulation and monolithic still agree bit for bit. */
static int use_fma(void)
{
    static int fused = -1;
    if (fused < 0) {
        const char *choice = getenv("VTIM_FMA");
        fused = __builtin_cpu_supports("fma") && !(choice && strcmp(choice, "0") == 0);
    }
    return fused;
}
#endif

/* a x + y, in one rounding where `fused` (a constant where inlined, in an FMA build), else two */
#define MULTIPLY_ADD(fused, a, x, y) ((fused) ? __builtin_fma((a), (x), (y)) : (y) + (a) * (x))

/* -- banded Cholesky solve ------------------------------------------------------------------ */

/* U^T y = b then U x = y (A = U^T U) in place, on the factor scaled to a unit diagonal so that
 * no division or multiplication by a diagonal is on the critical path: forward z_j = b_j -
 * sum_k (U[k, j] / U[k, k]) z_k (z = diag(U) y), x = z / diag(U)^2 in one independent pass,
 * backward x_j -= sum_k (U[j, k] / U[j, j]) x_k. KD is the half-bandwidth (a constant where
 * inlined); the oldest terms go to four partial sums, the two newest last, so that each row
 * waits on the one before for one multiply and one subtraction only. */
static inline __attribute__((always_inline)) void solve_kd(const stepper_t *s, const index_t KD, double *restrict x)
{
    const index_t n = s->n;
    const double *restrict cols = s->cols, *restrict rows = s->rows, *restrict rd2 = s->rdiag;
    index_t j = 0;
    for (; j < n && j < KD; ++j) { /* the first rows: fewer terms */
        double acc = x[j];
        for (index_t i = KD - j; i < KD; ++i)
            acc -= cols[j * KD + i] * x[j - KD + i];
        x[j] = acc;
    }
    for (; j < n; ++j) {
        const double *c = cols + j * KD, *xx = x + j - KD;
        double a[4] = {0.0, 0.0, 0.0, 0.0};
#pragma GCC unroll 16
        for (index_t i = 0; i < KD - 2; ++i)
            a[i & 3] += c[i] * xx[i];
        double acc = x[j] - ((a[0] + a[1]) + (a[2] + a[3]));
        if (KD >= 2)
            acc -= c[KD - 2] * xx[KD - 2];
        x[j] = KD >= 1 ? acc - c[KD - 1] * xx[KD - 1] : acc;
    }
    for (j = 0; j < n; ++j)
        x[j] *= rd2[j];
    j = n - 1;
    for (; j >= 0 && j >= n - KD; --j) { /* the last rows: fewer terms */
        double acc = x[j];
        for (index_t k = 0; j + 1 + k < n; ++k)
            acc -= rows[j * KD + k] * x[j + 1 + k];
        x[j] = acc;
    }
    for (; j >= 0; --j) {
        const double *r = rows + j * KD, *xx = x + j + 1;
        double a[4] = {0.0, 0.0, 0.0, 0.0};
#pragma GCC unroll 16
        for (index_t k = KD - 1; k >= 2; --k)
            a[k & 3] += r[k] * xx[k];
        double acc = x[j] - ((a[0] + a[1]) + (a[2] + a[3]));
        if (KD >= 2)
            acc -= r[1] * xx[1];
        x[j] = KD >= 1 ? acc - r[0] * xx[0] : acc;
    }
}

/* the half-bandwidths of the track variants, unrolled; any other generic */
#define SOLVE_CASES(solve)                                                                                           \
    switch (s->kd) {                                                                                                 \
    case 11: solve(s, 11, x); break;                                                                                 \
    case 9: solve(s, 9, x); break;                                                                                   \
    case 7: solve(s, 7, x); break;                                                                                   \
    case 5: solve(s, 5, x); break;                                                                                   \
    case 3: solve(s, 3, x); break;                                                                                   \
    default: solve(s, s->kd, x); break;                                                                              \
    }

static void banded_solve_plain(const stepper_t *s, double *x) { SOLVE_CASES(solve_kd) }

#ifdef HAVE_FMA_BUILDS
/* solve_kd with FMA, column by column: once z_j (x_j) is final, the KD rows
 * below (above) it take their term z_j U[j, k] / U[j, j] in one fused multiply-add each, and the
 * KD pending right-hand sides stay in registers (w, indexed modulo KD, so that a block of KD
 * rows unrolled names them by constants). A row waits on the one before for one FMA and loads
 * only its KD coefficients (sums ordered and rounded otherwise than solve_kd's: see use_fma).
 * 1 <= KD <= 11. */
static inline __attribute__((always_inline, target("fma"))) void solve_kd_fused(const stepper_t *s, const index_t KD,
                                                                                double *restrict x)
{
    const index_t n = s->n;
    const double *restrict cols = s->cols, *restrict rows = s->rows, *restrict rd2 = s->rdiag;
    double w[11];
    index_t j0 = 0;
    if (n >= 2 * KD) {
        for (index_t i = 0; i < KD; ++i) /* forward: w[i] = pending b_(j0 + i) */
            w[i] = x[i];
        for (; j0 + 2 * KD <= n; j0 += KD)
#pragma GCC unroll 16
            for (index_t r = 0; r < KD; ++r) {
                const index_t j = j0 + r;
                const double z = w[r], *c = rows + j * KD;
                x[j] = z;
#pragma GCC unroll 16
                for (index_t k = 0; k < KD - 1; ++k)
                    w[(r + 1 + k) % KD] = __builtin_fma(-c[k], z, w[(r + 1 + k) % KD]);
                w[r] = __builtin_fma(-c[KD - 1], z, x[j + KD]); /* b_(j + KD) enters */
            }
        for (index_t i = 0; i < KD; ++i)
            x[j0 + i] = w[i];
    }
    for (index_t j = j0; j < n; ++j) /* the last rows, in memory */
        for (index_t k = 0; k < KD && j + 1 + k < n; ++k)
            x[j + 1 + k] = __builtin_fma(-rows[j * KD + k], x[j], x[j + 1 + k]);
    for (index_t j = 0; j < n; ++j)
        x[j] *= rd2[j];
    index_t j1 = n - 1;
    if (n >= 2 * KD) {
        for (index_t i = 0; i < KD; ++i) /* backward: w[i] = pending y_(j1 - i) */
            w[i] = x[j1 - i];
        for (; j1 - 2 * KD + 1 >= 0; j1 -= KD)
#pragma GCC unroll 16
            for (index_t r = 0; r < KD; ++r) {
                const index_t j = j1 - r;
                const double z = w[r], *c = cols + j * KD;
                x[j] = z;
#pragma GCC unroll 16
                for (index_t i = 1; i < KD; ++i) /* row j - KD + i */
                    w[(r + KD - i) % KD] = __builtin_fma(-c[i], z, w[(r + KD - i) % KD]);
                w[r] = __builtin_fma(-c[0], z, x[j - KD]); /* y_(j - KD) enters */
            }
        for (index_t i = 0; i < KD; ++i)
            x[j1 - i] = w[i];
    }
    for (index_t j = j1; j >= 0; --j) /* the first rows, in memory */
        for (index_t i = 0; i < KD; ++i)
            if (j - KD + i >= 0)
                x[j - KD + i] = __builtin_fma(-cols[j * KD + i], x[j], x[j - KD + i]);
}

__attribute__((target("fma"))) static void banded_solve_fused(const stepper_t *s, double *x)
{
    if (s->kd > 11 || s->kd < 1) { /* (a diagonal system: nothing to fuse) */
        solve_kd(s, s->kd, x);
        return;
    }
    SOLVE_CASES(solve_kd_fused)
}

static void banded_solve(const stepper_t *s, double *x)
{
    if (use_fma())
        banded_solve_fused(s, x);
    else
        banded_solve_plain(s, x);
}
#else
static void banded_solve(const stepper_t *s, double *x) { banded_solve_plain(s, x); }
#endif

/* -- history product ------------------------------------------------------------------------ */

/* out += sum_t A_t z_t over diagonal k (and its mirror) of T terms (a constant where inlined),
 * b[t][i] = A_t[i, i + k]: one pass over out adds the upper and the lower part */
static inline __attribute__((always_inline)) void diagonal_t(index_t n, index_t k, const double *const *b,
                                                             const double *const *z, const int T, const int fused,
                                                             double *restrict out)
{
    if (k == 0) {
        for (index_t i = 0; i < n; ++i) {
            double acc = 0.0;
            for (int t = 0; t < T; ++t)
                acc = MULTIPLY_ADD(fused, b[t][i], z[t][i], acc);
            out[i] += acc;
        }
        return;
    }
    for (index_t i = 0; i < k && i < n - k; ++i) { /* upper part only */
        double acc = 0.0;
        for (int t = 0; t < T; ++t)
            acc = MULTIPLY_ADD(fused, b[t][i], z[t][i + k], acc);
        out[i] += acc;
    }
    for (index_t i = k; i < n - k; ++i) { /* both */
        double up = 0.0, low = 0.0;
        for (int t = 0; t < T; ++t) {
            up = MULTIPLY_ADD(fused, b[t][i], z[t][i + k], up);
            low = MULTIPLY_ADD(fused, b[t][i - k], z[t][i - k], low);
        }
        out[i] += up + low;
    }
    for (index_t i = n - k > k ? n - k : k; i < n; ++i) { /* lower part only */
        double acc = 0.0;
        for (int t = 0; t < T; ++t)
            acc = MULTIPLY_ADD(fused, b[t][i - k], z[t][i - k], acc);
        out[i] += acc;
    }
}

/* out = sum of A_m z_m over the terms m with used[m] (of K, M, C): the streamed diagonals, then
 * the few entries of the others */
static inline __attribute__((always_inline)) void symmetric_products_body(const stepper_t *s, const double *z,
                                                                          const int *used, const int fused,
                                                                          double *restrict out)
{
    const index_t n = s->n, kd = s->kd;
    memset(out, 0, n * sizeof(double));
    for (index_t k = 0; k <= kd && k < n; ++k) {
        const double *b[3], *zz[3];
        int t = 0;
        for (int m = 0; m < 3; ++m)
            if (used[m] && (s->dense[k] >> m & 1)) {
                b[t] = s->band + (m * (kd + 1) + k) * n;
                zz[t++] = z + m * n;
            }
        if (t == 3)
            diagonal_t(n, k, b, zz, 3, fused, out);
        else if (t == 2)
            diagonal_t(n, k, b, zz, 2, fused, out);
        else if (t == 1)
            diagonal_t(n, k, b, zz, 1, fused, out);
    }
    for (int m = 0; m < 3; ++m) {
        if (!used[m])
            continue;
        const double *zm = z + m * n;
        for (index_t p = 0; p < s->n_sparse; ++p) {
            const index_t i = s->sparse_at[p], k = s->sparse_at[s->n_sparse + p];
            const double v = s->sparse_value[3 * p + m];
            out[i] += v * zm[i + k];
            if (k)
                out[i + k] += v * zm[i];
        }
    }
}

STREAMING static void symmetric_products_plain(const stepper_t *s, const double *z, const int *used, double *out)
{
    symmetric_products_body(s, z, used, 0, out);
}

#ifdef HAVE_FMA_BUILDS
/* (AVX2 with FMA: two multiply-adds per row and term where the plain build takes four operations) */
__attribute__((target("avx2,fma"))) static void symmetric_products_fused(const stepper_t *s, const double *z,
                                                                          const int *used, double *out)
{
    symmetric_products_body(s, z, used, 1, out);
}

static void symmetric_products(const stepper_t *s, const double *z, const int *used, double *out)
{
    if (use_fma())
        symmetric_products_fused(s, z, used, out);
    else
        symmetric_products_plain(s, z, used, out);
}
#else
static void symmetric_products(const stepper_t *s, const double *z, const int *used, double *out)
{
    symmetric_products_plain(s, z, used, out);
}
#endif

/* d = K_eff^-1 (sum_m A_m (c_u u + c_v v + c_a a) + r f_n) - sub, coef[3 m + (0, 1, 2)] = the
 * c_u, c_v, c_a of A_m (K, M, C); a term with no coefficient is skipped; f_n = values at dofs */
STREAMING static void free_increment_c(const stepper_t *s, const double *coef, const double *Y, double *restrict out,
                                       index_t n_load, const index_t *load_dofs, const double *load_values, double r,
                                       const double *sub)
{
    const index_t n = s->n;
    const double *u = Y, *v = Y + n, *a = Y + 2 * n;
    int used[3];
    for (index_t m = 0; m < 3; ++m) {
        const double cu = coef[3 * m], cv = coef[3 * m + 1], ca = coef[3 * m + 2];
        double *restrict z = s->work + m * n;
        used[m] = cu != 0.0 || cv != 0.0 || ca != 0.0;
        if (used[m])
            for (index_t i = 0; i < n; ++i)
                z[i] = cu * u[i] + cv * v[i] + ca * a[i];
    }
    symmetric_products(s, s->work, used, out);
    for (index_t k = 0; k < n_load; ++k)
        out[load_dofs[k]] += r * load_values[k];
    banded_solve(s, out);
    if (sub)
        for (index_t i = 0; i < n; ++i)
            out[i] -= sub[i];
}

/* advance_c in place for d (+ lr where given): u, v, a distinct (restrict), so that the loop is
 * vectorised */
static inline __attribute__((always_inline)) void advance_in_place(index_t n, const double *G, double *restrict u,
                                                                   double *restrict v, double *restrict a,
                                                                   const double *restrict d,
                                                                   const double *restrict lr)
{
    const double g5 = G[5], g6 = G[6], g7 = G[7], g9 = G[9], g10 = G[10], g11 = G[11];
    for (index_t i = 0; i < n; ++i) {
        const double vi = v[i], ai = a[i], di = lr ? d[i] + lr[i] : d[i];
        u[i] += di;
        v[i] = g5 * vi + g6 * ai + g7 * di;
        a[i] = g9 * vi + g10 * ai + g11 * di;
    }
}

/* out = [u + d, G1 (v, a, d), G2 (v, a, d)] (out may be Y itself) */
__attribute__((unused)) STREAMING static void advance_c(index_t n, const double *G, const double *Y, const double *d, double *out)
{
    if (out == Y) {
        advance_in_place(n, G, out, out + n, out + 2 * n, d, NULL);
        return;
    }
    const double *u = Y, *v = Y + n, *a = Y + 2 * n;
    double *u1 = out, *v1 = out + n, *a1 = out + 2 * n;
    const double g5 = G[5], g6 = G[6], g7 = G[7], g9 = G[9], g10 = G[10], g11 = G[11];
    for (index_t i = 0; i < n; ++i) {
        const double vi = v[i], ai = a[i], di = d[i];
        u1[i] = u[i] + di;
        v1[i] = g5 * vi + g6 * ai + g7 * di;
        a1[i] = g9 * vi + g10 * ai + g11 * di;
    }
}

/* -- the track on its window ---------------------------------------------------------------- */

typedef struct {
    stepper_t s;
    const double *coef;             /* 3 x 3: the step's history coefficients (K, M, C rows) */
    const double *coef_equilibrium; /* Newmark's equilibrium form (NULL for generalised-alpha) */
    index_t use_equilibrium;           /* 1: the committed state is in equilibrium, load_response holds K_eff^-1 f */
    index_t m;                         /* contacts */
    index_t n_elements;
    double x0;                      /* window origin (track coordinate of its first node) */
    double per_element;             /* 1 / element length */
    double r;                       /* factor of the previous load (generalised-alpha), 0 for Newmark */
    const double *shape;            /* 4 x 4: N_p = sum_q xi^q shape[4 q + p] (Hermite) */
    const index_t *table;              /* n_elements x 16: rail rows of gain_rows, rail, slab, CSL DOFs */
    const double *gain_rows;        /* the rows of K_eff^-1 at the rail DOFs over their support (gain_row) */
    const index_t *support;            /* n_rail x 2: where each row is above 1e-20 of its largest entry */
    const double *G;                /* 3 x 4 update of (u, v, a) from (u0, v0, a0, d) */
    double *Y;                      /* 3 n: the committed state [u, v, a] */
    double *d_free;                 /* n: the pending step's increment for zero end-of-step load */
    double *load_response;          /* n: K_eff^-1 sum_j F_j S_j^T of the last commit */
    double *x;                      /* m: the pending step's contact positions */
    index_t *element;                  /* m: their elements */
    double *N;                      /* 4 m: their shape functions */
    double *free_;                  /* 3 m: free rail z, vz, az at the contacts */
    double *compliance;             /* m x m: dz_j / dF_k */
    double *prev_x, *prev_F;        /* m each: the committed forces and where they act */
    index_t *prev_element;             /* m scratch: their elements now */
    index_t *load_dofs;                /* 4 m scratch: the DOFs of the previous load */
    double *load_values;            /* 4 m scratch: its values */
    index_t reach;                  /* compliance entries kept: |j - k| <= reach (m - 1: all; issue 25) */
    const index_t *gain_offset;     /* n_rail: where each row's supported entries start in gain_rows */
} track_t;

/* Row r of K_eff^-1 at the rail DOFs as a pointer g with g[i] its entry at DOF i, valid for i in
 * its support [support[2r], support[2r + 1]) (fmu_track/kernels.py GainRows; zero beyond it) */
static inline const double *gain_row(const track_t *t, index_t r)
{
    return t->gain_rows + t->gain_offset[r] - t->support[2 * r];
}

/* entry i of row r: zero outside its support */
static inline double gain_at(const track_t *t, index_t r, index_t i)
{
    return (i >= t->support[2 * r] && i < t->support[2 * r + 1]) ? gain_row(t, r)[i] : 0.0;
}

/* elements and Hermite shape functions at positions x (checked by the caller to lie in the window) */
static void locate(const track_t *t, const double *x, index_t *element, double *N)
{
    for (index_t j = 0; j < t->m; ++j) {
        const double scaled = (x[j] - t->x0) * t->per_element;
        index_t e = (index_t)scaled;
        if (e > t->n_elements - 1)
            e = t->n_elements - 1;
        if (e < 0)
            e = 0;
        const double xi = scaled - (double)e, p[4] = {1.0, xi, xi * xi, xi * xi * xi};
        element[j] = e;
        for (index_t q = 0; q < 4; ++q)
            N[4 * j + q] = p[0] * t->shape[q] + p[1] * t->shape[4 + q] + p[2] * t->shape[8 + q] + p[3] * t->shape[12 + q];
    }
}

/* the free increment of the step to positions x, the free rail response and the compliance */
static void track_predict_c(track_t *t, const double *x)
{
    const index_t m = t->m, n = t->s.n;
    memcpy(t->x, x, m * sizeof(double));
    locate(t, t->x, t->element, t->N);
    if (t->coef_equilibrium && t->use_equilibrium) { /* Newmark from equilibrium: subtract K_eff^-1 f_n */
        free_increment_c(&t->s, t->coef_equilibrium, t->Y, t->d_free, 0, NULL, NULL, 0.0, t->load_response);
    } else if (t->r != 0.0) { /* generalised-alpha: the load at the start of the step, where it acts now */
        locate(t, t->prev_x, t->prev_element, t->load_values);
        for (index_t j = 0; j < m; ++j) {
            const index_t *row = t->table + 16 * t->prev_element[j];
            for (index_t p = 0; p < 4; ++p) {
                t->load_values[4 * j + p] *= t->prev_F[j];
                t->load_dofs[4 * j + p] = row[4 + p];
            }
        }
        free_increment_c(&t->s, t->coef, t->Y, t->d_free, 4 * m, t->load_dofs, t->load_values, t->r, NULL);
    } else {
        free_increment_c(&t->s, t->coef, t->Y, t->d_free, 0, NULL, NULL, 0.0, NULL);
    }
    const double *Y = t->Y, *d = t->d_free, *G = t->G, *N = t->N;
    for (index_t j = 0; j < m; ++j) {
        const index_t *row = t->table + 16 * t->element[j];
        double at[4] = {0.0, 0.0, 0.0, 0.0};
        for (index_t p = 0; p < 4; ++p) {
            const double w = N[4 * j + p];
            const index_t dof = row[4 + p];
            at[0] += w * Y[dof];
            at[1] += w * Y[n + dof];
            at[2] += w * Y[2 * n + dof];
            at[3] += w * d[dof];
        }
        for (index_t r = 0; r < 3; ++r)
            t->free_[r * m + j] = G[4 * r] * at[0] + G[4 * r + 1] * at[1] + G[4 * r + 2] * at[2] + G[4 * r + 3] * at[3];
    }
    for (index_t j = 0; j < m; ++j) { /* N_j . K_eff^-1 . N_k over the rail DOFs, within the reach */
        const index_t *rj = t->table + 16 * t->element[j];
        const index_t k_lo = j - t->reach > 0 ? j - t->reach : 0, k_hi = j + t->reach < m - 1 ? j + t->reach : m - 1;
        for (index_t k = k_lo; k <= k_hi; ++k) {
            const index_t *rk = t->table + 16 * t->element[k];
            double acc = 0.0;
            for (index_t p = 0; p < 4; ++p) {
                const index_t g = rj[p];
                acc += N[4 * j + p] * (gain_at(t, g, rk[4]) * N[4 * k] + gain_at(t, g, rk[5]) * N[4 * k + 1] +
                                       gain_at(t, g, rk[6]) * N[4 * k + 2] + gain_at(t, g, rk[7]) * N[4 * k + 3]);
            }
            t->compliance[j * m + k] = acc;
        }
    }
}

/* lr (n) = sum_j F_j sum_p N_jp K_eff^-1[rail row jp, :] over the numerical support of contact
 * j's four rows (zero beyond it), four rows per pass; Y += the step for d = d_free + lr; the
 * load recorded */
STREAMING static void track_commit_c(track_t *t, const double *F)
{
    const index_t m = t->m, n = t->s.n;
    double *restrict lr = t->load_response;
    memset(lr, 0, n * sizeof(double));
    for (index_t j = 0; j < m; ++j) {
        const index_t *row = t->table + 16 * t->element[j];
        index_t lo = n, hi = 0, common_lo = 0, common_hi = n; /* the union and the intersection of the supports */
        for (index_t p = 0; p < 4; ++p) {
            const index_t *range = t->support + 2 * row[p];
            lo = range[0] < lo ? range[0] : lo;
            hi = range[1] > hi ? range[1] : hi;
            common_lo = range[0] > common_lo ? range[0] : common_lo;
            common_hi = range[1] < common_hi ? range[1] : common_hi;
        }
        common_hi = common_hi > common_lo ? common_hi : common_lo;
        const double *restrict g0 = gain_row(t, row[0]), *restrict g1 = gain_row(t, row[1]),
                     *restrict g2 = gain_row(t, row[2]), *restrict g3 = gain_row(t, row[3]);
        const double c0 = F[j] * t->N[4 * j], c1 = F[j] * t->N[4 * j + 1], c2 = F[j] * t->N[4 * j + 2],
                     c3 = F[j] * t->N[4 * j + 3];
        for (index_t i = common_lo; i < common_hi; ++i) /* inside all four supports */
            lr[i] += (c0 * g0[i] + c1 * g1[i]) + (c2 * g2[i] + c3 * g3[i]);
        for (index_t i = lo; i < hi; ++i) /* the ends: a row is zero outside its support */
            if (i < common_lo || i >= common_hi)
                lr[i] += (c0 * gain_at(t, row[0], i) + c1 * gain_at(t, row[1], i)) +
                         (c2 * gain_at(t, row[2], i) + c3 * gain_at(t, row[3], i));
    }
    advance_in_place(n, t->G, t->Y, t->Y + n, t->Y + 2 * n, t->d_free, lr); /* the step for d = d_free + lr */
    memcpy(t->prev_x, t->x, m * sizeof(double));
    memcpy(t->prev_F, F, m * sizeof(double));
}

/* Whether positions x (m) are finite, inside the window [x0, x0 + length] and leave it where it is
 * (the rearmost contact less than shift_limit past x0): a step to them needs nothing of the
 * model's general path (fmu_track/model.py SlabTrack._plan_window, which shifts or refuses). */
static int track_plain_positions(const track_t *t, const double *x, double shift_limit, double length)
{
    double x_min = x[0], x_max = x[0], sum = 0.0;
    for (index_t j = 0; j < t->m; ++j) {
        x_min = x[j] < x_min ? x[j] : x_min;
        x_max = x[j] > x_max ? x[j] : x_max;
        sum += x[j];
    }
    return isfinite(sum) && x_min - t->x0 < shift_limit && x_min >= t->x0 && x_max <= t->x0 + length;
}

/* A track FMU's doStep with a step pending (SlabTrack.commit_and_predict): commit it with the
 * forces F, predict the next one to positions x (from equilibrium if use_equilibrium) and copy
 * its compliance (m x m) into `compliance`. Only for finite F and track_plain_positions(x):
 * else 0, nothing changed, and the model's general path shifts the window or names the error. */
__attribute__((unused)) static int track_step_c(track_t *t, const double *F, const double *x, double shift_limit, double length,
                        index_t use_equilibrium, double *compliance)
{
    double sum = 0.0;
    for (index_t j = 0; j < t->m; ++j)
        sum += F[j];
    if (!isfinite(sum) || !track_plain_positions(t, x, shift_limit, length))
        return 0;
    track_commit_c(t, F);
    t->use_equilibrium = use_equilibrium;
    track_predict_c(t, x);
    memcpy(compliance, t->compliance, t->m * t->m * sizeof(double));
    return 1;
}

/* rail z, vz, az (3 m) and, with layers, slab and CSL z (2 m) at the contacts at the end of the
 * pending step for forces F: the free response plus the scheme's dY/dd times the compliance F */
static void track_response_c(const track_t *t, const double *F, int layers, double *out)
{
    const index_t m = t->m;
    for (index_t j = 0; j < m; ++j) {
        const index_t k_lo = j - t->reach > 0 ? j - t->reach : 0, k_hi = j + t->reach < m - 1 ? j + t->reach : m - 1;
        double cf = 0.0;
        for (index_t k = k_lo; k <= k_hi; ++k)
            cf += t->compliance[j * m + k] * F[k];
        for (index_t r = 0; r < 3; ++r)
            out[r * m + j] = t->free_[r * m + j] + t->G[4 * r + 3] * cf;
    }
    if (!layers)
        return;
    index_t *reach_of = t->load_dofs; /* (scratch, 2 m) the union of each contact's four rows' supports */
    for (index_t k = 0; k < m; ++k) {
        const index_t *rk = t->table + 16 * t->element[k];
        reach_of[2 * k] = t->s.n, reach_of[2 * k + 1] = 0;
        for (index_t q = 0; q < 4; ++q) {
            const index_t *range = t->support + 2 * rk[q];
            reach_of[2 * k] = range[0] < reach_of[2 * k] ? range[0] : reach_of[2 * k];
            reach_of[2 * k + 1] = range[1] > reach_of[2 * k + 1] ? range[1] : reach_of[2 * k + 1];
        }
    }
    for (index_t layer = 0; layer < 2; ++layer)
        for (index_t j = 0; j < m; ++j) {
            const index_t *dofs = t->table + 16 * t->element[j] + 8 + 4 * layer;
            double acc = 0.0;
            for (index_t p = 0; p < 4; ++p) {
                double lr = 0.0; /* K_eff^-1 sum F S^T at this DOF (contacts whose rows reach it) */
                for (index_t k = 0; k < m; ++k) {
                    if (dofs[p] < reach_of[2 * k] || dofs[p] >= reach_of[2 * k + 1])
                        continue;
                    const index_t *rk = t->table + 16 * t->element[k];
                    for (index_t q = 0; q < 4; ++q)
                        lr += F[k] * t->N[4 * k + q] * gain_at(t, rk[q], dofs[p]);
                }
                acc += t->N[4 * j + p] * (t->Y[dofs[p]] + (t->d_free[dofs[p]] + lr));
            }
            out[(3 + layer) * m + j] = acc;
        }
}

#endif
