/* Compiled step of the linear vehicle models (fmu_vehicle/model.py LinearVehicle, MODEL.md §3),
 * plain C: one affine map
 *
 *   affine(M, x, c, s, r, out):  out = M x + (c + s r)     (r may be None: out = M x + c)
 *
 * serves the step's propagation Y1 = A Y0 + b, its outputs Q Y1 + const + (t + dt) x_rate, the
 * end-of-step forces' part Y1 + D F and the outputs' part base + gain F, each in one call where
 * numpy takes two to four. Rows are summed in order, so every machine gives the same bits. The
 * vehicle package has its own library: a vehicle FMU never bundles the track's (fmu_track).
 * `ranges` (rows x segments x 2, or NULL for whole rows): row i sums only the columns of its
 * `segments` ranges [first, last + 1), one per block of columns, outside which its entries are
 * zero (fmu_vehicle/model.py row_ranges); the same terms in the same order as the whole row,
 * but a train's operators are block-banded, so a step costs O(cars), not O(cars^2) (issue 25).
 * Included by fmu_vehicle/_kernels.c (the Python binding) and orchestrator/coupling/_monolithic.c.
 */
#ifndef VTIM_AFFINE_H
#define VTIM_AFFINE_H
#include <math.h>
#include <stddef.h>

static void affine_c(ptrdiff_t rows, ptrdiff_t cols, const double *restrict M, const double *restrict x,
                     const double *restrict c, double s, const double *restrict r, double *restrict out,
                     const ptrdiff_t *restrict ranges, ptrdiff_t segments)
{
    for (ptrdiff_t i = 0; i < rows; ++i) {
        const double *row = M + i * cols;
        double acc = 0.0;
        if (!ranges) {
            for (ptrdiff_t j = 0; j < cols; ++j)
                acc += row[j] * x[j];
        } else {
            for (ptrdiff_t g = 0; g < segments; ++g) {
                const ptrdiff_t *range = ranges + 2 * (i * segments + g);
                for (ptrdiff_t j = range[0]; j < range[1]; ++j)
                    acc += row[j] * x[j];
            }
        }
        out[i] = acc + (r ? c[i] + s * r[i] : c[i]);
    }
}

/* One doStep of a vehicle with a step pending (fmu_vehicle/model.py LinearVehicle.commit_and_predict):
 * the pending step Y1 committed for end-of-step forces F, Y = Y1 + D F, and the next one
 * predicted, Y1_next = A Y + b with the outputs' base Q Y1_next + const + t_end x_rate; the same
 * three affine maps as commit and predict. `ops`: one step size's operators packed as
 * [A (ny x ny), b (ny), D (ny x n), Q (n_out x ny), const (n_out), x_rate (n_out)], `ranges` the
 * row ranges of A (3 segments: the columns of u, v, a), D and Q (1 each) in that order. 0, and
 * nothing written, if F is not finite (commit then names the bad force). */
__attribute__((unused)) static int vehicle_step_c(ptrdiff_t ny, ptrdiff_t n, ptrdiff_t n_out, const double *ops,
                                                  const ptrdiff_t *ranges, const double *F, const double *Y1,
                                                  double t_end, double *Y, double *Y1_next, double *base)
{
    double sum = 0.0;
    for (ptrdiff_t i = 0; i < n; ++i)
        sum += F[i];
    if (!isfinite(sum))
        return 0;
    const double *A = ops, *b = A + ny * ny, *D = b + ny, *Q = D + ny * n, *cst = Q + n_out * ny, *x_rate = cst + n_out;
    affine_c(ny, n, D, F, Y1, 0.0, NULL, Y, ranges + 6 * ny, 1);                   /* commit */
    affine_c(ny, ny, A, Y, b, 0.0, NULL, Y1_next, ranges, 3);                      /* predict */
    affine_c(n_out, ny, Q, Y1_next, cst, t_end, x_rate, base, ranges + 8 * ny, 1);
    return 1;
}

#endif
