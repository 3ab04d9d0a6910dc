/* Compiled step of the linear vehicle models (fmu_vehicle/model.py LinearVehicle, MODEL.md §3),
 * plain C: one affine map
 *
 *   affine(M, x, c, s, r, out):  out = M x + (c + s r)     (r may be None: out = M x + c)
 *
 * serves the step's propagation Y1 = A Y0 + b, its outputs Q Y1 + const + (t + dt) x_rate, the
 * end-of-step forces' part Y1 + D F and the outputs' part base + gain F, each in one call where
 * numpy takes two to four. Rows are summed in order, so every machine gives the same bits. The
 * vehicle package has its own library: a vehicle FMU never bundles the track's (fmu_track).
 * Included by fmu_vehicle/_kernels.c (the Python binding) and orchestrator/_monolithic.c.
 */
#ifndef VTIM_AFFINE_H
#define VTIM_AFFINE_H
#include <Python.h> /* Py_ssize_t */

static void affine_c(Py_ssize_t rows, Py_ssize_t cols, const double *restrict M, const double *restrict x,
                     const double *restrict c, double s, const double *restrict r, double *restrict out)
{
    for (Py_ssize_t i = 0; i < rows; ++i) {
        const double *row = M + i * cols;
        double acc = 0.0;
        for (Py_ssize_t j = 0; j < cols; ++j)
            acc += row[j] * x[j];
        out[i] = acc + (r ? c[i] + s * r[i] : c[i]);
    }
}

#endif
