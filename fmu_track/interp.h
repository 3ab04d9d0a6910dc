/* The rail irregularity under the wheels in plain C: numpy.interp in sampled blocks, summed
 * (orchestrator/excitation/blocks.py BlockProfile.at), included by fmu_track/_kernels.c.
 *
 *   interp_sum:     out_i = sum over the blocks of numpy.interp(x_i, xp_b, fp_b).
 */
#ifndef VTIM_INTERP_H
#define VTIM_INTERP_H
#include "track_core.h"

/* numpy.interp(x, xp, fp) at one x inside [xp[0], xp[len - 1]] (xp increasing), as numpy's
 * arr_interp computes it: the interval j with xp[j] <= x < xp[j + 1] (bisection), fp[j] at a
 * node, else slope (fp[j+1] - fp[j]) / (xp[j+1] - xp[j]) times x - xp[j] plus fp[j] (from the
 * other end if that is NaN). */
static double interp_one(double x, const double *xp, const double *fp, index_t len)
{
    if (x == xp[len - 1])
        return fp[len - 1];
    index_t lo = 0, hi = len - 1; /* xp[lo] <= x < xp[hi] */
    while (hi - lo > 1) {
        const index_t mid = lo + (hi - lo) / 2;
        if (xp[mid] <= x)
            lo = mid;
        else
            hi = mid;
    }
    if (xp[lo] == x)
        return fp[lo];
    const double slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo]);
    double value = slope * (x - xp[lo]) + fp[lo];
    if (isnan(value)) {
        value = slope * (x - xp[lo + 1]) + fp[lo + 1];
        if (isnan(value) && fp[lo] == fp[lo + 1])
            value = fp[lo];
    }
    return value;
}

/* out_i = sum over the blocks b (in order) of numpy.interp(x_i, xp_b, fp_b): the sampled rail
 * components under the wheels. 0, and nothing written, if a position is not finite or lies
 * outside a block (the caller's general path makes the blocks or names the error). */
__attribute__((unused)) static int interp_sum_c(index_t n, const double *x, index_t blocks, const double *const *xp, const double *const *fp,
                        const index_t *len, double *out)
{
    for (index_t i = 0; i < n; ++i) {
        if (!isfinite(x[i]))
            return 0;
        for (index_t b = 0; b < blocks; ++b)
            if (!(xp[b][0] <= x[i] && x[i] <= xp[b][len[b] - 1]))
                return 0;
    }
    for (index_t i = 0; i < n; ++i) {
        double sum = interp_one(x[i], xp[0], fp[0], len[0]);
        for (index_t b = 1; b < blocks; ++b)
            sum = sum + interp_one(x[i], xp[b], fp[b], len[b]);
        out[i] = sum;
    }
    return 1;
}

#endif
