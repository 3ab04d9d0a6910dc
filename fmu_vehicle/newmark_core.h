/* Newmark's step as one affine map, plain C (fmu_vehicle/newmark.py Newmark.propagator; N. M.
 * Newmark 1959, average acceleration β = 1/4, γ = 1/2):
 *
 *   [u₁; v₁; a₁] = A [u; v; a] + B f₁,   K_eff = K + 4/Δt² M + 2/Δt C,   Bu = K_eff⁻¹,
 *   Au = Bu [4/Δt² M + 2/Δt C, 4/Δt M + C, M],   Aa = −Bu [4/Δt² K, 4/Δt K + 4/Δt² C, K + 2/Δt C],
 *   Ba = 4/Δt² Bu,   Av = [0, I, Δt/2 I] + Δt/2 Aa,   Bv = Δt/2 Ba.
 *
 * Aa is Newmark's a₁ = 4/Δt² (u₁ − u) − 4/Δt v − a with Bu K_eff = I used to cancel the
 * identities exactly: 4/Δt² (Au − [I 0 0]) − [0, 4/Δt I, I] computed as it reads loses about
 * 4/Δt² Δt²-scaled digits to cancellation (4e-11 of the entries at Δt = 0.1 ms, against an
 * exact rational reference), this form none (3e-16).
 * The set-up of the vehicle's step operators: the Python extension (fmu_vehicle/_kernels.c,
 * which Newmark.propagator calls where built) and the native FMUs (fmu_vehicle/native) run this
 * very code, so the pythonfmu and the native vehicle step with the same bits. Sums run in
 * order, one Cholesky factor (K_eff is symmetric positive definite when M is). No Python.h.
 */
#ifndef VTIM_NEWMARK_CORE_H
#define VTIM_NEWMARK_CORE_H
#include <math.h>
#include <stddef.h>

/* In place: the lower Cholesky factor of the symmetric n x n `a` (row-major). 0, or 1 if `a`
 * is not positive definite. */
static int cholesky_c(ptrdiff_t n, double *a)
{
    for (ptrdiff_t j = 0; j < n; ++j) {
        double d = a[j * n + j];
        for (ptrdiff_t k = 0; k < j; ++k)
            d -= a[j * n + k] * a[j * n + k];
        if (!(d > 0.0))
            return 1;
        d = sqrt(d);
        a[j * n + j] = d;
        for (ptrdiff_t i = j + 1; i < n; ++i) {
            double s = a[i * n + j];
            for (ptrdiff_t k = 0; k < j; ++k)
                s -= a[i * n + k] * a[j * n + k];
            a[i * n + j] = s / d;
        }
    }
    return 0;
}

/* x = (L Lᵀ)⁻¹ x for a factor L of cholesky_c. */
static void cholesky_solve_c(ptrdiff_t n, const double *L, double *x)
{
    for (ptrdiff_t i = 0; i < n; ++i) {
        double s = x[i];
        for (ptrdiff_t k = 0; k < i; ++k)
            s -= L[i * n + k] * x[k];
        x[i] = s / L[i * n + i];
    }
    for (ptrdiff_t i = n - 1; i >= 0; --i) {
        double s = x[i];
        for (ptrdiff_t k = i + 1; k < n; ++k)
            s -= L[k * n + i] * x[k];
        x[i] = s / L[i * n + i];
    }
}

/* A (3n x 3n) and B (3n x n), row-major, for M, C, K (n x n) and step size dt. `work` holds
 * NEWMARK_WORK(n) doubles. 0, or 1 if K_eff is not positive definite. */
#define NEWMARK_WORK(n) (8 * (n) * (n) + (n))
__attribute__((unused)) static int newmark_propagator_c(ptrdiff_t n, const double *M, const double *C, const double *K,
                                                        double dt, double *A, double *B, double *work)
{
    const ptrdiff_t ny = 3 * n;
    const double a0 = 4.0 / (dt * dt), a1 = 2.0 / dt, a2 = 4.0 / dt;
    double *L = work, *Bu = L + n * n, *H = Bu + n * n, *G = H + n * ny, *e = G + n * ny;
    for (ptrdiff_t i = 0; i < n; ++i)
        for (ptrdiff_t j = 0; j < n; ++j) {
            const double m = M[i * n + j], c = C[i * n + j];
            L[i * n + j] = K[i * n + j] + a0 * m + a1 * c;
            H[i * ny + j] = a0 * m + a1 * c; /* the history [4/Δt² M + 2/Δt C, 4/Δt M + C, M] */
            H[i * ny + n + j] = a2 * m + c;
            H[i * ny + 2 * n + j] = m;
            const double k = K[i * n + j];
            G[i * ny + j] = a0 * k; /* −Aa = Bu [4/Δt² K, 4/Δt K + 4/Δt² C, K + 2/Δt C] */
            G[i * ny + n + j] = a2 * k + a0 * c;
            G[i * ny + 2 * n + j] = k + a1 * c;
        }
    if (cholesky_c(n, L))
        return 1;
    for (ptrdiff_t j = 0; j < n; ++j) { /* Bu = K_eff⁻¹, column by column */
        for (ptrdiff_t i = 0; i < n; ++i)
            e[i] = i == j ? 1.0 : 0.0;
        cholesky_solve_c(n, L, e);
        for (ptrdiff_t i = 0; i < n; ++i)
            Bu[i * n + j] = e[i];
    }
    for (ptrdiff_t i = 0; i < n; ++i) {
        for (ptrdiff_t j = 0; j < ny; ++j) {
            double s = 0.0, g = 0.0;
            for (ptrdiff_t k = 0; k < n; ++k) {
                s += Bu[i * n + k] * H[k * ny + j];
                g += Bu[i * n + k] * G[k * ny + j];
            }
            const double Iv = j == n + i, Ia = j == 2 * n + i;
            A[i * ny + j] = s;
            A[(2 * n + i) * ny + j] = -g;
            A[(n + i) * ny + j] = (Iv + 0.5 * dt * Ia) + 0.5 * dt * -g;
        }
        for (ptrdiff_t j = 0; j < n; ++j) {
            const double ba = a0 * Bu[i * n + j];
            B[i * n + j] = Bu[i * n + j];
            B[(n + i) * n + j] = 0.5 * dt * ba;
            B[(2 * n + i) * n + j] = ba;
        }
    }
    return 0;
}

#endif
