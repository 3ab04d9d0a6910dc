/* The slab track in plain C: set-up and the window's life around track_core.h's step
 * (track_model.h says what each function does; docs/native-track.md how it is tested).
 *
 * Each part follows a Python function it must equal to round-off (in brackets: the part file,
 * #included here in place, that holds it):
 *   check_params           parameters.py TrackParams.__post_init__, MeshParams/WindowParams.check_against
 *   number_dofs, assemble  assembly.py assemble (DOF numbering node by node; M, C, K, paper eqs. 4-10)
 *                          [track_model_assembly.c; element matrices: track_model_elements.c]
 *   add_block, sum_triplets  its COO triplets, summed as scipy sums them [track_model_assembly.c]
 *   add_absorbing          assembly.py absorbing_damping [track_model_assembly.c]
 *   cholesky_band          LAPACK dpbtf2 (upper), what dpbtrf runs for kd < 32 [track_model_banded.c]
 *   prepare                newmark.py NewmarkStepper / GeneralizedAlphaStepper, kernels.py CompiledSystem
 *                          and CompiledTrack (K_eff^-1 rows, their numerical support)
 *   solve_lapack_order     LAPACK dpbtrs (the K_eff^-1 rows, the static start) [track_model_banded.c]
 *   plan_window, shift     model.py SlabTrack._plan_window, _shift_map, _shift [track_model_window.c]
 * and rounds as they do (docs/native-track.md, "The same bits as the Python set-up").
 */
#include "track_model.h"

#include <stdio.h>
#include <stdlib.h>

#include "message.h"

#include "../track_core.h"

#define NO_DOF (-1)
#define KD_CAP 15 /* an element block spans two nodes of at most 8 DOFs */
#define FULL_STEP_EVERY 1000 /* model.py FULL_STEP_EVERY */
#define SUPPORT 1e-20        /* kernels.py SUPPORT */
#define DENSE_DIAGONAL 0.25  /* kernels.py CompiledSystem.DENSE_DIAGONAL */
#define STATE_TAG 2805.0     /* first entry of a state array: its format */

const track_param_info_t TRACK_PARAMS[] = {
#define R(name) {#name, offsetof(track_params_t, name), 'r'}
#define B(name) {#name, offsetof(track_params_t, name), 'b'}
    R(rail_E), R(rail_I), R(rail_mass), R(fastener_spacing), R(pad_stiffness), R(pad_damping), R(slab_pitch),
    R(slab_E), R(slab_I), R(slab_mass), R(mortar_stiffness), R(mortar_damping), R(csl_E), R(csl_I), R(csl_mass),
    R(subgrade_stiffness), R(subgrade_damping), R(joint_gap), R(joint_stiffness), R(joint_damping),
    R(joint_bending_stiffness), R(fastener_offset), B(continuous_slab), B(rigid_slab), R(element_length),
    R(rho_infinity), R(cycle_length), R(buffer_length), B(cyclic), R(fixed_track_length), R(absorbing_fraction),
    R(absorbing_damping), B(absorbing_by_mass),
#undef R
#undef B
};
const int TRACK_N_PARAMS = sizeof TRACK_PARAMS / sizeof TRACK_PARAMS[0];

void track_params_default(track_params_t *p)
{
    *p = (track_params_t){.rail_E = 2.1e11, .rail_I = 3.09e-5, .rail_mass = 60.8, .fastener_spacing = 0.65,
                          .pad_stiffness = 60e6, .pad_damping = 75e3, .slab_pitch = 6.5, .slab_E = 3.5e10,
                          .slab_I = 6.69e-4, .slab_mass = 2500.0, .mortar_stiffness = 1250e6, .mortar_damping = 83e3,
                          .csl_E = 4.2e10, .csl_I = 3.2e-3, .csl_mass = 2500.0, .subgrade_stiffness = 60e6,
                          .subgrade_damping = 90e3, .joint_gap = 0.07, .joint_stiffness = 1.0e7,
                          .joint_damping = 1.0e4, .joint_bending_stiffness = 0.0, .fastener_offset = 0.325,
                          .continuous_slab = 0, .rigid_slab = 0, .element_length = 0.325, .rho_infinity = 0.8,
                          .cycle_length = 6.5, .buffer_length = 26.0, .cyclic = 1, .fixed_track_length = 0.0,
                          .absorbing_fraction = 0.75, .absorbing_damping = 3e5, .absorbing_by_mass = 1};
}

/* a symmetric banded matrix by its upper diagonals: d[k n + i] = A[i, i + k], k <= KD_CAP */
typedef struct {
    double *d;
} band_t;

typedef struct {
    index_t row, col;
    double value[3]; /* M, C, K */
} triplet_t;

/* a banded Cholesky factor, kept as track_core.h's stepper_t wants it (cols, rows, rdiag) and in
 * LAPACK storage (ab) for inspection */
typedef struct {
    index_t kd;
    double *ab, *cols, *rows, *rdiag, *band3, *sparse_value, *work;
    index_t *dense, *sparse_at;
    stepper_t s;
} factor_t;

struct track_model {
    track_params_t p;
    char error[512];
    index_t m, n, n_nodes, n_elements, n_rail;
    double le, length, x0, t, dt;
    index_t shifts, steps_in_equilibrium, pending, load_valid, prepared;
    index_t *rail, *slab_left, *slab_right, *csl; /* n_nodes x 2 each */
    index_t *table;                               /* n_elements x 16 */
    index_t *shift_source;                        /* 3 n: source in [Y, 0] after a shift */
    index_t pattern_kd;                           /* half-bandwidth of the assembled pattern */
    triplet_t *triplets;                          /* the element blocks before they are summed */
    index_t n_triplets;
    band_t M, C, K, E;                            /* E: K_eff of the prepared step */
    factor_t static_factor, step_factor;
    double coef[9], coef_equilibrium[9], G[12], shape[16], r;
    int newmark;
    double *gain_rows;                            /* packed over each row's support (kernels.py GainRows) */
    index_t *support, *gain_offset, reach;        /* reach: compliance entries |j - k| <= reach */
    double *Y, *d_free, *load_response, *x, *N, *free_, *compliance, *prev_x, *prev_F, *load_values, *scratch;
    index_t *element, *prev_element, *load_dofs;
    track_t core;
};

/* -- errors --------------------------------------------------------------------------------- */

DEFINE_FAIL(fail, track_model_t)

const char *track_model_error(const track_model_t *t) { return t->error; }

static int is_multiple(double length, double unit)
{
    const double ratio = length / unit, whole = nearbyint(ratio);
    return fabs(ratio - whole) <= 1e-9 * (ratio > 1.0 ? ratio : 1.0) && whole >= 1;
}

#define NEED(ok, name, allowed, ...)                                                                               \
    do {                                                                                                           \
        if (!(ok))                                                                                                 \
            return fail(t, "%s = %.17g is not allowed: " allowed, #name, (double)p->name, ##__VA_ARGS__);          \
    } while (0)
#define POSITIVE(name) NEED(isfinite(p->name) && p->name > 0, name, "must be a finite number > 0")
#define NON_NEGATIVE(name) NEED(isfinite(p->name) && p->name >= 0, name, "must be a finite number >= 0")
#define BOOLEAN(name) NEED(p->name == 0 || p->name == 1, name, "must be 0 or 1 (false or true)")

static int check_params(track_model_t *t)
{
    const track_params_t *p = &t->p;
    POSITIVE(rail_E); POSITIVE(rail_I); POSITIVE(rail_mass); POSITIVE(fastener_spacing); POSITIVE(pad_stiffness);
    POSITIVE(slab_pitch); POSITIVE(slab_E); POSITIVE(slab_I); POSITIVE(slab_mass); POSITIVE(mortar_stiffness);
    POSITIVE(csl_E); POSITIVE(csl_I); POSITIVE(csl_mass); POSITIVE(subgrade_stiffness);
    NON_NEGATIVE(pad_damping); NON_NEGATIVE(mortar_damping); NON_NEGATIVE(subgrade_damping); NON_NEGATIVE(joint_gap);
    NON_NEGATIVE(joint_stiffness); NON_NEGATIVE(joint_damping); NON_NEGATIVE(joint_bending_stiffness);
    NON_NEGATIVE(fastener_offset);
    BOOLEAN(continuous_slab); BOOLEAN(rigid_slab); BOOLEAN(cyclic); BOOLEAN(absorbing_by_mass);
    NEED(is_multiple(p->slab_pitch, p->fastener_spacing), slab_pitch,
         "must be a whole number of fastener spacings (%.17g m)", p->fastener_spacing);
    NEED(0 < p->fastener_offset && p->fastener_offset < p->fastener_spacing, fastener_offset,
         "must lie strictly inside a fastener spacing, 0 < offset < %.17g m", p->fastener_spacing);
    NEED(p->joint_gap < 2 * p->fastener_offset, joint_gap, "must be shorter than twice the fastener offset (%.17g m)",
         2 * p->fastener_offset);
    NEED(isfinite(p->rho_infinity) && 0 <= p->rho_infinity && p->rho_infinity <= 1, rho_infinity,
         "must be a number in [0, 1] (1: the paper's Newmark average acceleration; below 1: generalised-alpha "
         "with that spectral radius at infinite frequency)");
    POSITIVE(element_length);
    NEED(is_multiple(p->fastener_spacing, p->element_length), element_length,
         "must divide the fastener spacing (%.17g m) a whole number of times", p->fastener_spacing);
    NEED(is_multiple(p->fastener_offset, p->element_length), element_length,
         "must divide the fastener offset (%.17g m) a whole number of times, so that every fastener sits on a node",
         p->fastener_offset);
    POSITIVE(buffer_length); NON_NEGATIVE(absorbing_damping);
    NEED(isfinite(p->absorbing_fraction) && 0 <= p->absorbing_fraction && p->absorbing_fraction < 1,
         absorbing_fraction, "must be in [0, 1): the zone lies inside the buffer, where no contact is");
    if (p->cyclic)
        NEED(isfinite(p->cycle_length) && is_multiple(p->cycle_length, p->slab_pitch), cycle_length,
             "must be a whole number of slab pitches (%.17g m)", p->slab_pitch);
    else
        NEED(isfinite(p->fixed_track_length) && p->fixed_track_length > 0, fixed_track_length,
             "must be a finite number > 0 when cyclic is false");
    if (!(p->continuous_slab || p->rigid_slab))
        NEED(p->element_length > p->joint_gap, element_length, "must exceed joint_gap (%.17g m)", p->joint_gap);
    return 0;
}

static int finite_values(track_model_t *t, const char *name, const double *v)
{
    for (index_t j = 0; j < t->m; ++j)
        if (!isfinite(v[j]))
            return fail(t, "contact[%td].%s = %.17g is not allowed: must be finite", j + 1, name, v[j]);
    return 0;
}

/* The set-up by concern, each part #included in place: element matrices, assembly, the banded
 * factor and the step operators' band (track_model_*.c); the window follows allocate below. */
#include "track_model_elements.c"

#include "track_model_assembly.c"

#include "track_model_banded.c"

/* -- the model ------------------------------------------------------------------------------ */

void track_model_free(track_model_t *t)
{
    if (!t)
        return;
    free_factor(&t->static_factor), free_factor(&t->step_factor);
    void *arrays[] = {t->rail, t->slab_left, t->slab_right, t->csl, t->table, t->shift_source, t->M.d, t->C.d,
                      t->K.d, t->E.d, t->gain_rows, t->support, t->gain_offset, t->Y, t->d_free, t->load_response, t->x, t->N,
                      t->free_, t->compliance, t->prev_x, t->prev_F, t->load_values, t->scratch, t->element,
                      t->prev_element, t->load_dofs, t->triplets};
    for (size_t i = 0; i < sizeof arrays / sizeof arrays[0]; ++i)
        free(arrays[i]);
    free(t);
}

/* calloc of count (at least 1) items; whether it failed */
static int allocate(void *field, index_t count, size_t size)
{
    void *p = calloc(count > 0 ? (size_t)count : 1, size);
    memcpy(field, &p, sizeof p);
    return p == NULL;
}
#define ALLOC(field, count) allocate(&t->field, (count), sizeof *t->field)

#include "track_model_window.c"

track_model_t *track_model_create(const track_params_t *p, ptrdiff_t m, const double *x, char *error,
                                  size_t error_size)
{
    track_model_t *t = calloc(1, sizeof *t);
    if (!t) {
        snprintf(error, error_size, "out of memory");
        return NULL;
    }
    t->p = *p;
    t->m = m;
    t->le = p->element_length;
    int status = m >= 1 ? 0 : fail(t, "n_contacts = %td is not allowed: must be at least 1", (index_t)m);
    status = status ? status : check_params(t);
    status = status ? status : finite_values(t, "x", x);
    double x_min = 0, x_max = 0;
    if (!status) {
        x_min = x_max = x[0];
        for (index_t j = 1; j < m; ++j)
            x_min = fmin(x_min, x[j]), x_max = fmax(x_max, x[j]);
        /* model.py window_elements: N + 2L + span + one pitch, or the fixed length */
        const double length = p->cyclic ? p->cycle_length + 2 * p->buffer_length + (x_max - x_min) + p->slab_pitch
                                        : p->fixed_track_length;
        const double elements = ceil(length / t->le - 1e-9);
        t->n_elements = elements > 1 ? (index_t)elements : 1;
        t->n_nodes = t->n_elements + 1;
        t->length = (double)t->n_elements * t->le;
        t->x0 = floor((x_min - p->buffer_length) / p->slab_pitch + 1e-9) * p->slab_pitch;
        if (!p->cyclic && x_max > t->x0 + t->length)
            status = fail(t, "fixed_track_length = %.17g is not allowed: the window [%.17g, %.17g] m must hold "
                             "every contact (up to x = %.17g m)", p->fixed_track_length, t->x0, t->x0 + t->length, x_max);
    }
    if (!status && (ALLOC(rail, 2 * t->n_nodes) || ALLOC(slab_left, 2 * t->n_nodes) ||
                    ALLOC(slab_right, 2 * t->n_nodes) || ALLOC(csl, 2 * t->n_nodes)))
        status = fail(t, "out of memory");
    if (!status) {
        hermite_coefficients(t->le, t->shape);
        number_dofs(t);
        const index_t n = t->n, diagonals = (KD_CAP + 1) * n;
        if (ALLOC(M.d, diagonals) || ALLOC(C.d, diagonals) || ALLOC(K.d, diagonals) || ALLOC(table, 16 * t->n_elements))
            status = fail(t, "out of memory");
    }
    if (!status) { /* at most: per element rail, slab, mortar, CSL blocks; per node a pad and a joint */
        const index_t most = t->n_elements * (16 + 16 + 64 + 16) + t->n_nodes * (4 + 8);
        status = ALLOC(triplets, most) ? fail(t, "out of memory") : 0;
    }
    if (!status) {
        assemble(t);
        status = sum_triplets(t);
        free(t->triplets);
        t->triplets = NULL;
    }
    status = status ? status : add_absorbing(t);
    if (!status) { /* per element: rows of its rail DOFs among the rail DOFs, then rail, slab, CSL DOFs */
        t->n_rail = 2 * t->n_nodes;
        for (index_t e = 0; e < t->n_elements; ++e) {
            index_t *row = t->table + 16 * e;
            for (int q = 0; q < 4; ++q)
                row[q] = 2 * e + q; /* rail DOF (node k, j) is rail row 2k + j */
            for (int layer = 0; layer < 3; ++layer)
                element_dofs(t, p->rigid_slab ? 0 : layer, e, row + 4 + 4 * layer);
        }
        status = p->cyclic ? shift_map(t) : 0;
    }
    if (!status) {
        const index_t n = t->n;
        if (ALLOC(Y, 3 * n) || ALLOC(d_free, n) || ALLOC(load_response, n) || ALLOC(x, m) || ALLOC(N, 4 * m) ||
            ALLOC(free_, 3 * m) || ALLOC(compliance, m * m) || ALLOC(prev_x, m) || ALLOC(prev_F, m) ||
            ALLOC(load_values, 4 * m) || ALLOC(scratch, 3 * n + 1) || ALLOC(element, m) || ALLOC(prev_element, m) ||
            ALLOC(load_dofs, 4 * m))
            status = fail(t, "out of memory");
    }
    status = status ? status : cholesky_band(t, &t->K, t->pattern_kd, &t->static_factor, "the stiffness matrix K");
    if (status) {
        snprintf(error, error_size, "%s", t->error);
        track_model_free(t);
        return NULL;
    }
    memcpy(t->x, x, m * sizeof(double));
    memcpy(t->prev_x, x, m * sizeof(double));
    t->core = (track_t){.m = m, .n_elements = t->n_elements, .x0 = t->x0, .per_element = 1.0 / t->le,
                        .shape = t->shape, .table = t->table, .Y = t->Y, .d_free = t->d_free,
                        .load_response = t->load_response, .x = t->x, .element = t->element, .N = t->N,
                        .free_ = t->free_, .compliance = t->compliance, .prev_x = t->prev_x, .prev_F = t->prev_F,
                        .prev_element = t->prev_element, .load_dofs = t->load_dofs, .load_values = t->load_values,
                        .reach = m - 1};
    t->reach = m - 1;
    locate(&t->core, t->x, t->element, t->N);
    return t;
}

int track_model_static(track_model_t *t, const double *F)
{
    if (finite_values(t, "force", F))
        return -1;
    const index_t n = t->n;
    double *f = t->Y;
    memset(t->Y, 0, 3 * n * sizeof(double));
    locate(&t->core, t->x, t->element, t->N);
    for (index_t j = 0; j < t->m; ++j) { /* model.py SlabTrack.static: N as numpy computes it */
        double N[4];
        hermite_numpy((t->x[j] - t->x0) * t->core.per_element - (double)t->element[j], t->shape, N);
        for (int q = 0; q < 4; ++q)
            f[t->table[16 * t->element[j] + 4 + q]] += F[j] * N[q];
    }
    solve_lapack_order(t, &t->static_factor, f, 0);
    memcpy(t->prev_F, F, t->m * sizeof(double));
    memcpy(t->prev_x, t->x, t->m * sizeof(double));
    t->pending = 0;
    t->load_valid = 0;
    return 0;
}

/* The K_eff^-1 rows of the rail DOFs (columns, by symmetry), each kept over its numerical support
 * only and packed row after row (fmu_track/kernels.py GainRows.solve): row r's entry at DOF i,
 * support[2r] <= i < support[2r + 1], is gain_rows[gain_offset[r] + i - support[2r]]. Memory
 * grows with the window, not with its square (issue 25). 0, or -1 with the message set. */
static int gain_rows(track_model_t *t)
{
    const index_t n = t->n, n_rail = t->n_rail;
    free(t->gain_rows), free(t->support), free(t->gain_offset);
    t->gain_rows = NULL, t->support = NULL, t->gain_offset = NULL;
    double *g = malloc(n * sizeof(double));
    index_t capacity = 4 * n, used = 0;
    if (!g || ALLOC(gain_rows, capacity) || ALLOC(support, 2 * n_rail) || ALLOC(gain_offset, n_rail)) {
        free(g);
        return fail(t, "out of memory");
    }
    for (index_t r = 0; r < n_rail; ++r) {
        double big = 0.0;
        memset(g, 0, n * sizeof(double));
        g[t->rail[r]] = 1.0; /* rail row r is DOF rail[r] (rail DOFs of node r / 2) */
        solve_lapack_order(t, &t->step_factor, g, t->rail[r]); /* (the unit vector's first nonzero) */
        for (index_t i = 0; i < n; ++i)
            big = fmax(big, fabs(g[i]));
        index_t lo = 0, hi = n;
        while (lo < n && !(fabs(g[lo]) > SUPPORT * big))
            ++lo;
        while (hi > lo && !(fabs(g[hi - 1]) > SUPPORT * big))
            --hi;
        lo = lo < n ? lo : 0; /* (kernels.py numerical_support of a zero row: all of it) */
        t->support[2 * r] = lo, t->support[2 * r + 1] = hi;
        if (used + (hi - lo) > capacity) {
            capacity = 2 * (used + (hi - lo));
            double *grown = realloc(t->gain_rows, capacity * sizeof(double));
            if (!grown) {
                free(g);
                return fail(t, "out of memory");
            }
            t->gain_rows = grown;
        }
        memcpy(t->gain_rows + used, g + lo, (hi - lo) * sizeof(double));
        t->gain_offset[r] = used;
        used += hi - lo;
    }
    free(g);
    return 0;
}

/* model.py NewmarkStepper / GeneralizedAlphaStepper: the coefficients, K_eff, its factor; then
 * the K_eff^-1 rows of the rail DOFs (columns, by symmetry) and their numerical support */
int track_model_prepare(track_model_t *t, double dt)
{
    if (!(isfinite(dt) && dt > 0))
        return fail(t, "step size dt = %.17g is not allowed: must be a finite number > 0", dt);
    if (t->prepared && fabs(dt - t->dt) <= 1e-9 * t->dt) /* newmark.py same_step */
        return 0;
    const double rho = t->p.rho_infinity;
    double mass_factor, damping_factor;
    memset(t->coef_equilibrium, 0, sizeof t->coef_equilibrium);
    t->newmark = rho == 1.0;
    if (t->newmark) {
        const double a0 = 4.0 / (dt * dt), a1 = 2.0 / dt, a2 = 4.0 / dt;
        const double coef[9] = {-1.0, 0.0, 0.0, 0.0, a2, 1.0, 0.0, 1.0, 0.0},
                     equilibrium[9] = {0.0, 0.0, 0.0, 0.0, a2, 2.0, 0.0, 2.0, 0.0},
                     G[12] = {1.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0, a1, 0.0, -a2, -1.0, a0};
        memcpy(t->coef, coef, sizeof coef), memcpy(t->coef_equilibrium, equilibrium, sizeof equilibrium);
        memcpy(t->G, G, sizeof G);
        mass_factor = a0, damping_factor = a1, t->r = 0.0;
    } else { /* Chung & Hulbert (1993), newmark.py generalized_alpha */
        const double am = (2 * rho - 1) / (rho + 1), af = rho / (rho + 1), gamma = 0.5 - am + af,
                     beta = 0.25 * ((1 - am + af) * (1 - am + af));
        const double c0 = 1 / (beta * (dt * dt)), c1 = gamma / (beta * dt), c2 = 1 / (beta * dt), c3 = 0.5 / beta - 1;
        const double s = (1 - am) / (1 - af);
        t->r = af / (1 - af);
        const double coef[9] = {-1 / (1 - af), 0.0, 0.0, 0.0, s * c2, ((1 - am) * c3 - am) / (1 - af),
                                0.0, -(1 - gamma / beta + t->r), -dt * (1 - gamma / (2 * beta))},
                     G[12] = {1.0, 0.0, 0.0, 1.0, 0.0, 1 - gamma / beta, dt * (1 - gamma / (2 * beta)), c1,
                              0.0, -c2, -c3, c0};
        memcpy(t->coef, coef, sizeof coef), memcpy(t->G, G, sizeof G);
        mass_factor = s * c0, damping_factor = c1;
    }
    const index_t n = t->n, diagonals = (KD_CAP + 1) * n;
    if (!t->E.d && ALLOC(E.d, diagonals))
        return fail(t, "out of memory");
    for (index_t i = 0; i < diagonals; ++i)
        t->E.d[i] = (t->K.d[i] + mass_factor * t->M.d[i]) + damping_factor * t->C.d[i];
    t->prepared = 0;
    if (cholesky_band(t, &t->E, band_kd(t, &t->E), &t->step_factor, "the effective stiffness K_eff") ||
        history_band(t, &t->step_factor))
        return -1;
    if (gain_rows(t))
        return -1;
    t->core.s = t->step_factor.s;
    t->core.coef = t->coef;
    t->core.coef_equilibrium = t->newmark ? t->coef_equilibrium : NULL;
    t->core.r = t->r;
    t->core.gain_rows = t->gain_rows;
    t->core.support = t->support;
    t->core.gain_offset = t->gain_offset;
    t->core.G = t->G;
    t->dt = dt;
    t->prepared = 1;
    t->load_valid = 0;
    return 0;
}

static void predict_checked(track_model_t *t, const double *x, int shift_now)
{
    if (shift_now)
        shift(t);
    t->core.use_equilibrium = t->load_valid;
    track_predict_c(&t->core, x);
    t->pending = 1;
}

int track_model_predict(track_model_t *t, const double *x, double dt)
{
    int shift_now;
    if (plan_window(t, x, &shift_now) || track_model_prepare(t, dt))
        return -1;
    predict_checked(t, x, shift_now);
    return 0;
}

static void commit_checked(track_model_t *t, const double *F)
{
    track_commit_c(&t->core, F);
    t->t += t->dt;
    t->pending = 0;
    t->steps_in_equilibrium += 1;
    t->load_valid = t->steps_in_equilibrium % FULL_STEP_EVERY != 0;
}

int track_model_commit(track_model_t *t, const double *F)
{
    if (!t->pending)
        return fail(t, "no step is pending: predict one first");
    if (finite_values(t, "force", F))
        return -1;
    commit_checked(t, F);
    return 0;
}

int track_model_step(track_model_t *t, const double *F, const double *x, double dt)
{
    int shift_now;
    if ((t->pending && finite_values(t, "force", F)) || plan_window(t, x, &shift_now))
        return -1;
    if (t->pending && fabs(dt - t->dt) > 1e-9 * t->dt) { /* a new step size: commit, then rebuild */
        commit_checked(t, F);
        if (track_model_prepare(t, dt))
            return -1; /* (only for a bad dt: the commit stands, no step pending) */
    } else if (t->pending) {
        commit_checked(t, F);
    } else if (track_model_prepare(t, dt)) {
        return -1;
    }
    predict_checked(t, x, shift_now);
    return 0;
}

int track_model_pending(const track_model_t *t) { return (int)t->pending; }

void track_model_response(const track_model_t *t, const double *F, double *out)
{
    track_model_response_rows(t, F, 5, out);
}

void track_model_response_rows(const track_model_t *t, const double *F, int rows, double *out)
{
    const index_t m = t->m;
    if (t->pending) {
        track_response_c(&t->core, F, rows == 5 && !t->p.rigid_slab, out);
        if (rows == 5 && t->p.rigid_slab)
            memset(out + 3 * m, 0, 2 * m * sizeof(double));
        return;
    }
    const index_t n = t->n;
    for (index_t j = 0; j < m; ++j) { /* the committed state at the contacts' last positions, as model.py's
                                         * _dot: N as numpy's, the sum as numpy's einsum adds four terms */
        const index_t *row = t->table + 16 * t->element[j];
        double N[4];
        hermite_numpy((t->x[j] - t->x0) * t->core.per_element - (double)t->element[j], t->shape, N);
        const index_t offsets[5][2] = {{4, 0}, {4, n}, {4, 2 * n}, {8, 0}, {12, 0}}; /* (DOF columns, block of Y) */
        for (int r = 0; r < rows; ++r) {
            const index_t *dofs = row + offsets[r][0];
            const double *y = t->Y + offsets[r][1];
            const double value = (N[0] * y[dofs[0]] + N[2] * y[dofs[2]]) + (N[1] * y[dofs[1]] + N[3] * y[dofs[3]]);
            out[r * m + j] = r >= 3 && t->p.rigid_slab ? 0.0 : value;
        }
    }
}

const double *track_model_compliance(const track_model_t *t)
{
    if (!t->pending)
        memset(t->compliance, 0, t->m * t->m * sizeof(double));
    return t->compliance;
}

/* -- state: [tag, n, m, x0, t, shifts, steps, pending, load_valid, dt, Y (3n), load_response (n),
 *            prev_F (m), prev_x (m), x (m)] ---------------------------------------------------- */

#define HEADER 10

size_t track_model_state_size(const track_model_t *t) { return HEADER + 4 * (size_t)t->n + 3 * (size_t)t->m; }

void track_model_get_state(const track_model_t *t, double *s)
{
    const index_t n = t->n, m = t->m;
    const double header[HEADER] = {STATE_TAG, (double)n, (double)m, t->x0, t->t, (double)t->shifts,
                                   (double)t->steps_in_equilibrium, (double)t->pending, (double)t->load_valid,
                                   t->prepared ? t->dt : 0.0};
    memcpy(s, header, sizeof header);
    memcpy(s + HEADER, t->Y, 3 * n * sizeof(double));
    memcpy(s + HEADER + 3 * n, t->load_response, n * sizeof(double));
    memcpy(s + HEADER + 4 * n, t->prev_F, m * sizeof(double));
    memcpy(s + HEADER + 4 * n + m, t->prev_x, m * sizeof(double));
    memcpy(s + HEADER + 4 * n + 2 * m, t->x, m * sizeof(double));
}

int track_model_set_state(track_model_t *t, const double *s)
{
    const index_t n = t->n, m = t->m;
    if (s[0] != STATE_TAG || s[1] != (double)n || s[2] != (double)m)
        return fail(t, "state is not one of this track (format %.17g, %.17g DOFs, %.17g contacts; expected %.17g, "
                       "%td, %td)", s[0], s[1], s[2], STATE_TAG, n, m);
    const int pending = s[7] != 0.0;
    if (pending && track_model_prepare(t, s[9]))
        return -1;
    t->x0 = s[3], t->core.x0 = s[3], t->t = s[4], t->shifts = (index_t)s[5], t->steps_in_equilibrium = (index_t)s[6];
    memcpy(t->Y, s + HEADER, 3 * n * sizeof(double));
    memcpy(t->load_response, s + HEADER + 3 * n, n * sizeof(double));
    memcpy(t->prev_F, s + HEADER + 4 * n, m * sizeof(double));
    memcpy(t->prev_x, s + HEADER + 4 * n + m, m * sizeof(double));
    memcpy(t->x, s + HEADER + 4 * n + 2 * m, m * sizeof(double));
    t->load_valid = s[8] != 0.0 && t->prepared && s[9] == t->dt;
    t->pending = 0;
    if (pending) /* the pending step again, from the restored state (vtim_track_slave.py _set_fmu_state) */
        predict_checked(t, t->x, 0);
    else
        locate(&t->core, t->x, t->element, t->N);
    return 0;
}

/* -- inspection ----------------------------------------------------------------------------- */

ptrdiff_t track_model_n_dof(const track_model_t *t) { return t->n; }
ptrdiff_t track_model_n_rail(const track_model_t *t) { return t->n_rail; }
ptrdiff_t track_model_n_elements(const track_model_t *t) { return t->n_elements; }
double track_model_x0(const track_model_t *t) { return t->x0; }
double track_model_time(const track_model_t *t) { return t->t; }
ptrdiff_t track_model_shifts(const track_model_t *t) { return t->shifts; }
void track_model_gain_rows(const track_model_t *t, double *out)
{
    memset(out, 0, t->n_rail * t->n * sizeof(double));
    for (index_t r = 0; r < t->n_rail; ++r) {
        const index_t lo = t->support[2 * r], hi = t->support[2 * r + 1];
        memcpy(out + r * t->n + lo, t->gain_rows + t->gain_offset[r], (hi - lo) * sizeof(double));
    }
}

int track_model_set_reach(track_model_t *t, ptrdiff_t reach)
{
    if (reach < 0)
        return fail(t, "compliance_reach = %td is not allowed: must be a whole number >= 0", reach);
    t->reach = t->core.reach = reach < t->m - 1 ? reach : t->m - 1;
    return 0;
}

ptrdiff_t track_model_band(const track_model_t *t, char which, double *out)
{
    const band_t *A = which == 'M' ? &t->M : which == 'C' ? &t->C : which == 'K' ? &t->K : which == 'E' ? &t->E : NULL;
    if (!A || !A->d)
        return -1;
    const index_t kd = which == 'E' ? t->step_factor.kd : t->pattern_kd;
    if (out)
        memcpy(out, A->d, (size_t)(kd + 1) * t->n * sizeof(double));
    return kd;
}

ptrdiff_t track_model_factor(const track_model_t *t, char which, double *out)
{
    const factor_t *f = which == 'K' ? &t->static_factor : which == 'E' ? &t->step_factor : NULL;
    if (!f || !f->ab)
        return -1;
    if (out)
        memcpy(out, f->ab, (size_t)(f->kd + 1) * t->n * sizeof(double));
    return f->kd;
}
