/* Part of track_model.c, #included there in place (one translation unit with it: not compiled
 * on its own): the banded Cholesky factor (LAPACK dpbtf2) and the band of a step's history
 * operators. */

/* -- banded Cholesky (LAPACK dpbtf2, upper: A = U^T U) --------------------------------------- */

/* half-bandwidth of A's nonzero entries */
static index_t band_kd(const track_model_t *t, const band_t *A)
{
    index_t kd = 0;
    for (index_t k = 1; k <= KD_CAP; ++k)
        for (index_t i = 0; i + k < t->n; ++i)
            if (A->d[k * t->n + i] != 0.0)
                kd = k;
    return kd;
}

static void free_factor(factor_t *f)
{
    free(f->ab), free(f->cols), free(f->rows), free(f->rdiag), free(f->band3), free(f->sparse_value), free(f->work);
    free(f->dense), free(f->sparse_at);
    memset(f, 0, sizeof *f);
}

/* Factorise A (kd) as dpbtf2 does: U[j, j] = sqrt(a_jj), the row beyond it scaled by 1 / U[j, j],
 * then the trailing block less its outer product (dsyr). Then the unit-diagonal forms that
 * track_core.h's solve uses (kernels.py CompiledSystem). */
static int cholesky_band(track_model_t *t, const band_t *A, index_t kd, factor_t *f, const char *what)
{
    const index_t n = t->n;
    free_factor(f);
    f->kd = kd;
    double *u = malloc((size_t)(kd + 1) * n * sizeof(double)); /* u[j (kd + 1) + k] = U[j, j + k] */
    f->ab = calloc((size_t)(kd + 1) * n, sizeof(double));
    f->cols = calloc((size_t)n * (kd ? kd : 1), sizeof(double));
    f->rows = calloc((size_t)n * (kd ? kd : 1), sizeof(double));
    f->rdiag = malloc((size_t)n * sizeof(double));
    if (!u || !f->ab || !f->cols || !f->rows || !f->rdiag) {
        free(u);
        return fail(t, "out of memory");
    }
    for (index_t j = 0; j < n; ++j)
        for (index_t k = 0; k <= kd; ++k)
            u[j * (kd + 1) + k] = j + k < n ? A->d[k * n + j] : 0.0;
    for (index_t j = 0; j < n; ++j) {
        double *row = u + j * (kd + 1);
        if (!(row[0] > 0.0)) {
            free(u);
            return fail(t, "%s is not positive definite (leading minor %td of %td); check the parameters", what,
                        j + 1, n);
        }
        const double ajj = sqrt(row[0]), scale = 1.0 / ajj;
        const index_t kn = kd < n - 1 - j ? kd : n - 1 - j;
        row[0] = ajj;
        for (index_t k = 1; k <= kn; ++k)
            row[k] *= scale;
        for (index_t p = 1; p <= kn; ++p) /* dsyr: A[j + p, j + q] -= U[j, j + p] U[j, j + q], q >= p */
            for (index_t q = p; q <= kn; ++q)
                u[(j + p) * (kd + 1) + (q - p)] += -row[p] * row[q];
    }
    for (index_t j = 0; j < n; ++j) {
        const double *row = u + j * (kd + 1);
        f->rdiag[j] = 1.0 / (row[0] * row[0]);
        for (index_t k = 0; k <= kd && j + k < n; ++k)
            f->ab[(kd - k) * n + j + k] = row[k];
        for (index_t k = 0; k < kd && j + 1 + k < n; ++k) {
            const double v = row[1 + k] / row[0];
            f->rows[j * kd + k] = v;
            f->cols[(j + 1 + k) * kd + (kd - 1 - k)] = v;
        }
    }
    free(u);
    f->work = calloc(3 * (size_t)n, sizeof(double));
    if (!f->work)
        return fail(t, "out of memory");
    f->s = (stepper_t){.n = n, .kd = kd, .cols = f->cols, .rows = f->rows, .rdiag = f->rdiag, .work = f->work};
    return 0;
}

/* A x = b in place (b zero before entry `first`) by LAPACK dpbtrs's two substitutions in their order (reference dtbsv: U^T y = b by
 * dot products of the columns, then U x = y by column updates), on the unscaled factor: the
 * operations scipy's BandedSolver.solve runs, for the K_eff^-1 rows and the static start (the
 * stepping's own solve, track_core.h banded_solve, works on the scaled factor and is faster) */
static void solve_lapack_order(const track_model_t *t, const factor_t *f, double *x, index_t first)
{
    const index_t n = t->n, kd = f->kd;
    const double *ab = f->ab;
    for (index_t i = first; i < n; ++i) { /* (b zero before `first`: so is y, and zero terms add nothing) */
        const index_t len = i < kd ? i : kd;
        double dot = 0.0;
        for (index_t r = i - len > first ? i - len : first; r < i; ++r)
            dot += ab[(kd + r - i) * n + i] * x[r];
        x[i] = (x[i] - dot) / ab[kd * n + i];
    }
    for (index_t i = n - 1; i >= 0; --i) {
        x[i] /= ab[kd * n + i];
        const index_t len = i < kd ? i : kd;
        for (index_t r = i - len; r < i; ++r)
            x[r] += -x[i] * ab[(kd + r - i) * n + i];
    }
}

/* the history matrices K, M, C for the step's products, split as kernels.py CompiledSystem does:
 * diagonals more than a quarter full streamed, the entries of the others one by one */
static int history_band(track_model_t *t, factor_t *f)
{
    const index_t n = t->n, kd = f->kd;
    const band_t *A[3] = {&t->K, &t->M, &t->C};
    f->band3 = calloc(3 * (size_t)(kd + 1) * n, sizeof(double));
    f->dense = calloc((size_t)kd + 1, sizeof(index_t));
    index_t n_sparse = 0;
    int streamed[3][KD_CAP + 1];
    if (!f->band3 || !f->dense)
        return fail(t, "out of memory");
    for (int m = 0; m < 3; ++m)
        for (index_t k = 0; k <= kd; ++k) {
            index_t filled = 0;
            for (index_t i = 0; i < n; ++i)
                filled += A[m]->d[k * n + i] != 0.0;
            streamed[m][k] = filled > DENSE_DIAGONAL * n || k == 0;
            f->dense[k] |= (index_t)streamed[m][k] << m;
        }
    for (index_t k = 0; k <= kd; ++k) /* entries visited one by one: where any unstreamed one is nonzero */
        for (index_t i = 0; i < n; ++i)
            for (int m = 0; m < 3; ++m)
                if (!streamed[m][k] && A[m]->d[k * n + i] != 0.0) {
                    ++n_sparse;
                    break;
                }
    f->sparse_at = malloc(2 * (size_t)(n_sparse ? n_sparse : 1) * sizeof(index_t));
    f->sparse_value = malloc(3 * (size_t)(n_sparse ? n_sparse : 1) * sizeof(double));
    if (!f->sparse_at || !f->sparse_value)
        return fail(t, "out of memory");
    index_t p = 0;
    for (index_t k = 0; k <= kd; ++k) /* (numpy's nonzero order: by diagonal, then row) */
        for (index_t i = 0; i < n; ++i) {
            int any = 0;
            for (int m = 0; m < 3; ++m)
                any |= !streamed[m][k] && A[m]->d[k * n + i] != 0.0;
            if (!any)
                continue;
            f->sparse_at[p] = i, f->sparse_at[n_sparse + p] = k;
            for (int m = 0; m < 3; ++m)
                f->sparse_value[3 * p + m] = streamed[m][k] ? 0.0 : A[m]->d[k * n + i];
            ++p;
        }
    for (int m = 0; m < 3; ++m)
        for (index_t k = 0; k <= kd; ++k)
            if (streamed[m][k])
                memcpy(f->band3 + (m * (kd + 1) + k) * n, A[m]->d + k * n, n * sizeof(double));
    f->s.band = f->band3, f->s.dense = f->dense, f->s.n_sparse = n_sparse, f->s.sparse_at = f->sparse_at;
    f->s.sparse_value = f->sparse_value;
    return 0;
}
