/* The Hertz wheel-rail contact in plain C (fmu_track/contact.py, whose compiled path it is),
 * included with track_core.h by fmu_track/_kernels.c and orchestrator/coupling/_monolithic.c:
 *
 *   contact_solve:  the Hertz contact Newton of fmu_track/contact.py solve_contact;
 *   contact_step:   a step's gap, coupling and start, then contact_solve (Coupler.contact);
 *   the _band_ twins of both for a banded coupling (absent compliance entries zero).
 */
#ifndef VTIM_CONTACT_CORE_H
#define VTIM_CONTACT_CORE_H
#include "track_core.h"

/* Row i of a coupling times x over the row's band [i - b, i + b] (within 0 .. n - 1), entry (i, k)
 * at coupling[i rs + off + k]: dense storage is b = n - 1, rs = n, off = 0; band storage
 * (contact_newton_band_c) rs = 2 b, off = b. The terms in column order, from 0. */
static double coupling_row_times(index_t n, index_t b, index_t rs, index_t off, const double *coupling,
                                 const double *x, index_t i)
{
    const index_t lo = i - b > 0 ? i - b : 0, hi = i + b < n - 1 ? i + b : n - 1;
    const double *row = coupling + i * rs + off;
    double acc = 0.0;
    for (index_t k = lo; k <= hi; ++k)
        acc += row[k] * x[k];
    return acc;
}

/* The end of an iteration of either Newton: F -= step, then whether it has converged (the tests
 * of fmu_track/contact.py solve_contact: the update within limit, or, near the solution with
 * every wheel in contact, the error quadratic convergence predicts after it); the coupling as
 * coupling_row_times takes it. change: n doubles of scratch. */
static int newton_finish(index_t n, index_t b, index_t rs, index_t off, double c, const double *coupling, double *F,
                         const double *step, const double *root, double limit, double force_scale, double *change)
{
    double size = 0.0, least_root = INFINITY;
    for (index_t i = 0; i < n; ++i) {
        F[i] -= step[i];
        size += step[i] * step[i];
        least_root = root[i] < least_root ? root[i] : least_root;
    }
    if (size <= limit)
        return 1;
    if (size <= 1e-6 * force_scale && least_root > 0.0) { /* asymptotic, all wheels in contact */
        double left = 0.0;
        for (index_t i = 0; i < n; ++i) {
            const double ch = coupling_row_times(n, b, rs, off, coupling, step, i);
            change[i] = 0.375 * c * c * (ch * ch / root[i]);
            left += change[i] * change[i];
        }
        if (left <= 1e-2 * limit)
            return 1;
    }
    return 0;
}

/* Hertz contact Newton of fmu_track/contact.py solve_contact (its docstring has the method):
 * F = c max(delta, 0)^{3/2}, delta = offset + coupling F, Jacobian I - 1.5 c sqrt(delta) coupling,
 * solved by Gaussian elimination with partial pivoting (as LAPACK dgesv). Returns the
 * iterations, -1 if not converged in max_iter, -2 for a singular Jacobian; step holds the last
 * update. work: n (n + 3) doubles. */
static index_t contact_newton_c(index_t n, double c, const double *offset, const double *coupling, double *F,
                             double limit, double force_scale, index_t max_iter, double *step, double *work)
{
    double *J = work, *root = work + n * n, *delta = root + n, *change = delta + n;
    for (index_t it = 1; it <= max_iter; ++it) {
        for (index_t i = 0; i < n; ++i) {
            double d = offset[i];
            const double *row = coupling + i * n;
            double acc = 0.0;
            for (index_t k = 0; k < n; ++k)
                acc += row[k] * F[k];
            d = acc + d;
            d = d > 0.0 ? d : 0.0;
            delta[i] = d;
            root[i] = sqrt(d) * c;
            step[i] = F[i] - d * root[i]; /* residual, solved in place */
            for (index_t k = 0; k < n; ++k)
                J[i * n + k] = root[i] * (-1.5 * row[k]) + (i == k ? 1.0 : 0.0);
        }
        for (index_t k = 0; k < n; ++k) { /* LU with partial pivoting, applied to the residual */
            index_t p = k;
            for (index_t i = k + 1; i < n; ++i)
                if (fabs(J[i * n + k]) > fabs(J[p * n + k]))
                    p = i;
            if (J[p * n + k] == 0.0)
                return -2;
            if (p != k) {
                for (index_t m = 0; m < n; ++m) {
                    const double t = J[k * n + m];
                    J[k * n + m] = J[p * n + m];
                    J[p * n + m] = t;
                }
                const double t = step[k];
                step[k] = step[p];
                step[p] = t;
            }
            const double rp = 1.0 / J[k * n + k];
            for (index_t i = k + 1; i < n; ++i) {
                const double l = J[i * n + k] * rp;
                for (index_t m = k + 1; m < n; ++m)
                    J[i * n + m] -= l * J[k * n + m];
                step[i] -= l * step[k];
            }
        }
        for (index_t k = n - 1; k >= 0; --k) {
            double acc = step[k];
            for (index_t m = k + 1; m < n; ++m)
                acc -= J[k * n + m] * step[m];
            step[k] = acc / J[k * n + k];
        }
        if (newton_finish(n, n - 1, n, 0, c, coupling, F, step, root, limit, force_scale, change))
            return it;
    }
    return -1;
}

/* solve_contact's compiled path (fmu_track/contact.py): F (in: the start, out: the forces)
 * solving F = Hertz(delta(F)), delta(F) = gap + coupling (F - guess), with the force scale
 * max(F.F, 1) of the start and the limit tol^2 of it; contact_newton_c's result. work: n (n + 4). */
/* What both solves start from: offset = gap - coupling guess (the coupling as coupling_row_times
 * takes it) and the force scale max(F.F, 1) of the start F. */
static double contact_solve_start(index_t n, index_t b, index_t rs, index_t off, const double *gap,
                                  const double *coupling, const double *guess, const double *F, double *offset)
{
    double scale = 0.0;
    for (index_t i = 0; i < n; ++i)
        scale += F[i] * F[i];
    for (index_t i = 0; i < n; ++i)
        offset[i] = gap[i] - coupling_row_times(n, b, rs, off, coupling, guess, i);
    return scale > 1.0 ? scale : 1.0;
}

static index_t contact_solve_c(index_t n, double c, const double *gap, const double *coupling, const double *guess,
                               double *F, double tol, index_t max_iter, double *step, double *work)
{
    double *offset = work + n * (n + 3);
    const double scale = contact_solve_start(n, n - 1, n, 0, gap, coupling, guess, F, offset);
    return contact_newton_c(n, c, offset, coupling, F, tol * tol * scale, scale, max_iter, step, work);
}

/* A step's contact (orchestrator/coupling/driver.py Coupler.contact): from the heights at the last
 * forces, the gap ((z_wheel + offset) - z_rail) - r, the coupling C_wheel - C_rail and the
 * Newton's start max(2 F - F_before, 0) (as numpy's maximum: NaN kept), then contact_solve_c
 * into F. work: n (2 n + 5). */
static index_t contact_step_c(index_t n, double c, const double *wheel_z, const double *offset, const double *rail_z,
                              const double *r, const double *wheel_C, const double *rail_C, const double *force,
                              const double *force_before, double tol, index_t max_iter, double *F, double *step,
                              double *work)
{
    double *gap = work, *coupling = gap + n;
    for (index_t i = 0; i < n; ++i) {
        gap[i] = ((wheel_z[i] + offset[i]) - rail_z[i]) - r[i];
        const double e = 2.0 * force[i] - force_before[i];
        F[i] = (e >= 0.0 || e != e) ? e : 0.0;
    }
    for (index_t i = 0; i < n * n; ++i)
        coupling[i] = wheel_C[i] - rail_C[i];
    return contact_solve_c(n, c, gap, coupling, force, F, tol, max_iter, step, coupling + n * n);
}

/* The same Newton for a banded coupling (contact_newton_c's method and tests; issue 25): row i of
 * the coupling holds entries k = i - b .. i + b at coupling[i w + (k - i + b)], w = 2 b + 1, the
 * entries outside the band being zero (absent compliance entries, ../shared/INTERFACE.md). The
 * Jacobian I - 1.5 diag(c sqrt(delta)) coupling is I + D P with D >= 0 diagonal and P = -1.5
 * coupling positive definite, so every leading minor is det(I + D_k^1/2 P_k D_k^1/2) > 0 and
 * Gaussian elimination needs no pivoting (Golub & Van Loan 2013, sec. 4.3, band LU): it keeps
 * the band, O(n b^2) a solve. work: n (w + 3) doubles. */
static index_t contact_newton_band_c(index_t n, index_t b, double c, const double *offset, const double *coupling,
                                     double *F, double limit, double force_scale, index_t max_iter, double *step,
                                     double *work)
{
    const index_t w = 2 * b + 1;
    double *J = work, *root = work + n * w, *delta = root + n, *change = delta + n;
    for (index_t it = 1; it <= max_iter; ++it) {
        for (index_t i = 0; i < n; ++i) {
            const index_t lo = i - b > 0 ? i - b : 0, hi = i + b < n - 1 ? i + b : n - 1;
            const double *row = coupling + i * w - i + b; /* row[k] = coupling (i, k) */
            double d = coupling_row_times(n, b, w - 1, b, coupling, F, i) + offset[i];
            d = d > 0.0 ? d : 0.0;
            delta[i] = d;
            root[i] = sqrt(d) * c;
            step[i] = F[i] - d * root[i]; /* residual, solved in place */
            double *Ji = J + i * w - i + b;
            for (index_t k = 0; k < w; ++k)
                J[i * w + k] = 0.0;
            for (index_t k = lo; k <= hi; ++k)
                Ji[k] = root[i] * (-1.5 * row[k]) + (i == k ? 1.0 : 0.0);
        }
        for (index_t k = 0; k < n; ++k) { /* band LU without pivoting, applied to the residual */
            double *Jk = J + k * w - k + b;
            if (Jk[k] == 0.0)
                return -2;
            const double rp = 1.0 / Jk[k];
            const index_t last = k + b < n - 1 ? k + b : n - 1;
            for (index_t i = k + 1; i <= last; ++i) {
                double *Ji = J + i * w - i + b;
                const double l = Ji[k] * rp;
                for (index_t m = k + 1; m <= last; ++m)
                    Ji[m] -= l * Jk[m];
                step[i] -= l * step[k];
            }
        }
        for (index_t k = n - 1; k >= 0; --k) {
            const double *Jk = J + k * w - k + b;
            const index_t last = k + b < n - 1 ? k + b : n - 1;
            double acc = step[k];
            for (index_t m = k + 1; m <= last; ++m)
                acc -= Jk[m] * step[m];
            step[k] = acc / Jk[k];
        }
        if (newton_finish(n, b, w - 1, b, c, coupling, F, step, root, limit, force_scale, change))
            return it;
    }
    return -1;
}

/* contact_solve_c for a banded coupling (n x w, w = 2 b + 1, as contact_newton_band_c): the same
 * start and tests, the band LU; the track with contact's solve (issue 25). work: n (w + 4). */
static index_t contact_solve_band_c(index_t n, index_t b, double c, const double *gap, const double *coupling,
                                    const double *guess, double *F, double tol, index_t max_iter, double *step,
                                    double *work)
{
    const index_t w = 2 * b + 1;
    double *offset = work + n * (w + 3);
    const double scale = contact_solve_start(n, b, w - 1, b, gap, coupling, guess, F, offset);
    return contact_newton_band_c(n, b, c, offset, coupling, F, tol * tol * scale, scale, max_iter, step, work);
}

/* contact_step_c for banded compliances (wheel_C, rail_C: n x w, w = 2 b + 1, as
 * contact_newton_band_c): the same gap and start, then contact_solve_band_c. work: n (2 w + 5). */
static index_t contact_step_band_c(index_t n, index_t b, double c, const double *wheel_z, const double *offset,
                                   const double *rail_z, const double *r, const double *wheel_C, const double *rail_C,
                                   const double *force, const double *force_before, double tol, index_t max_iter,
                                   double *F, double *step, double *work)
{
    const index_t w = 2 * b + 1;
    double *gap = work, *coupling = gap + n;
    for (index_t i = 0; i < n; ++i) {
        gap[i] = ((wheel_z[i] + offset[i]) - rail_z[i]) - r[i];
        const double e = 2.0 * force[i] - force_before[i];
        F[i] = (e >= 0.0 || e != e) ? e : 0.0;
    }
    for (index_t i = 0; i < n * w; ++i)
        coupling[i] = wheel_C[i] - rail_C[i];
    return contact_solve_band_c(n, b, c, gap, coupling, force, F, tol, max_iter, step, coupling + n * w);
}

#endif
