/* The slab track in plain C: set-up and the window's life around track_core.h's step
 * (track_model.h says what each function does; docs/native-track.md how it is tested).
 *
 * Each part follows a Python function it must equal to round-off:
 *   check_params           parameters.py TrackParams.__post_init__, MeshParams/WindowParams.check_against
 *   number_dofs, assemble  assembly.py assemble (DOF numbering node by node; M, C, K, paper eqs. 4-10)
 *   add_block, sum_triplets  its COO triplets, summed as scipy sums them
 *   add_absorbing          assembly.py absorbing_damping
 *   cholesky_band          LAPACK dpbtf2 (upper), what dpbtrf runs for kd < 32
 *   prepare                newmark.py NewmarkStepper / GeneralizedAlphaStepper, kernels.py CompiledSystem
 *                          and CompiledTrack (K_eff^-1 rows, their numerical support)
 *   solve_lapack_order     LAPACK dpbtrs (the K_eff^-1 rows, the static start)
 *   plan_window, shift     model.py SlabTrack._plan_window, _shift_map, _shift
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

/* -- element matrices (elements.py) --------------------------------------------------------- */

static void hermite_coefficients(double l, double c[16]) /* rows: powers 0..3; columns: N1..N4 */
{
    const double values[16] = {1.0, 0.0, 0.0, 0.0, 0.0, l, 0.0, 0.0, -3.0, -2 * l, 3.0, -l, 2.0, l, -2.0, l};
    memcpy(c, values, sizeof values);
}

static void beam_stiffness(double EI, double l, double out[16])
{
    const double s = EI / pow(l, 3.0); /* (the expressions of elements.py, for the same bits) */
    const double v[16] = {12.0, 6 * l, -12.0, 6 * l, 6 * l, 4 * l * l, -6 * l, 2 * l * l,
                          -12.0, -6 * l, 12.0, -6 * l, 6 * l, 2 * l * l, -6 * l, 4 * l * l};
    for (int i = 0; i < 16; ++i)
        out[i] = s * v[i];
}

static void beam_mass(double mass, double l, double out[16])
{
    const double s = mass * l / 420.0;
    const double v[16] = {156.0, 22 * l, 54.0, -13 * l, 22 * l, 4 * l * l, 13 * l, -3 * l * l,
                          54.0, 13 * l, 156.0, -22 * l, -13 * l, -3 * l * l, -22 * l, 4 * l * l};
    for (int i = 0; i < 16; ++i)
        out[i] = s * v[i];
}

/* the Hermite shape functions at xi in [0, 1] as elements.py hermite_at computes them with numpy:
 * the powers of xi by pow, N = powers . shape in one chain of fused multiply-adds (what numpy's
 * matmul gives through OpenBLAS on a processor with FMA; elsewhere the two differ at round-off).
 * (The stepping's own, track_core.h locate, rounds otherwise, as the compiled Python path does.) */
static void hermite_numpy(double xi, const double shape[16], double N[4])
{
    const double pw[4] = {1.0, xi, pow(xi, 2.0), pow(xi, 3.0)};
    for (int i = 0; i < 4; ++i)
        N[i] = fma(pw[3], shape[12 + i], fma(pw[2], shape[8 + i], fma(pw[1], shape[4 + i], pw[0] * shape[i])));
}

/* k times the integral of N^T N over [a, b] of an element of length l, by 4-point Gauss-Legendre
 * (exact to degree 7), as elements.py foundation computes it: numpy.polynomial.legendre.leggauss(4)'s
 * points and weights (to the last bit), N by hermite_numpy, the sum over the points in their order */
static void foundation(double k, double l, double a, double b, const double shape[16], double out[16])
{
    static const double point[4] = {-0.8611363115940526, -0.33998104358485626, 0.33998104358485626,
                                    0.8611363115940526};
    static const double weight[4] = {0.34785484513745357, 0.6521451548625464, 0.6521451548625464,
                                     0.34785484513745357};
    double n[4][4];
    for (int q = 0; q < 4; ++q)
        hermite_numpy((0.5 * (b - a) * point[q] + 0.5 * (a + b)) / l, shape, n[q]);
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            double acc = 0.0;
            for (int q = 0; q < 4; ++q)
                acc += weight[q] * n[q][i] * n[q][j];
            out[4 * i + j] = k * 0.5 * (b - a) * acc;
        }
}

/* -- assembly (assembly.py) ----------------------------------------------------------------- */

/* The blocks are kept as assembly.py's COO triplets (rows of each block in turn, in the order of
 * the add calls) and summed as scipy sums them: by row in that order (coo_tocsr), each row's
 * entries ordered by column with std::sort (libstdc++'s introsort, which does not keep the order
 * of equal columns: csr_sort_indices), then equal columns summed in turn (csr_sum_duplicates).
 * So M, C and K come out bit for bit as scipy's from the same element matrices. */
typedef struct {
    index_t col, at; /* column, position in the triplets */
} sort_key_t;

#define SORT_THRESHOLD 16

static void swap_keys(sort_key_t *a, sort_key_t *b)
{
    const sort_key_t tmp = *a;
    *a = *b, *b = tmp;
}

static void unguarded_linear_insert(sort_key_t *last)
{
    const sort_key_t value = *last;
    sort_key_t *next = last - 1;
    while (value.col < next->col)
        *last = *next, last = next--;
    *last = value;
}

static void insertion_sort(sort_key_t *first, sort_key_t *last)
{
    if (first == last)
        return;
    for (sort_key_t *i = first + 1; i != last; ++i) {
        if (i->col < first->col) {
            const sort_key_t value = *i;
            memmove(first + 1, first, (size_t)(i - first) * sizeof *i);
            *first = value;
        } else {
            unguarded_linear_insert(i);
        }
    }
}

static void move_median_to_first(sort_key_t *result, sort_key_t *a, sort_key_t *b, sort_key_t *c)
{
    if (a->col < b->col) {
        if (b->col < c->col) swap_keys(result, b);
        else if (a->col < c->col) swap_keys(result, c);
        else swap_keys(result, a);
    } else if (a->col < c->col) swap_keys(result, a);
    else if (b->col < c->col) swap_keys(result, c);
    else swap_keys(result, b);
}

static sort_key_t *unguarded_partition(sort_key_t *first, sort_key_t *last, const sort_key_t *pivot)
{
    for (;;) {
        while (first->col < pivot->col)
            ++first;
        --last;
        while (pivot->col < last->col)
            --last;
        if (!(first < last))
            return first;
        swap_keys(first, last);
        ++first;
    }
}

static void heap_sift(sort_key_t *a, index_t start, index_t end) /* (the introsort's fallback; never reached here) */
{
    for (index_t root = start; 2 * root + 1 < end;) {
        index_t child = 2 * root + 1;
        if (child + 1 < end && a[child].col < a[child + 1].col)
            ++child;
        if (!(a[root].col < a[child].col))
            return;
        swap_keys(&a[root], &a[child]);
        root = child;
    }
}

static void introsort_loop(sort_key_t *first, sort_key_t *last, int depth)
{
    while (last - first > SORT_THRESHOLD) {
        if (depth == 0) {
            const index_t n = last - first;
            for (index_t i = n / 2 - 1; i >= 0; --i)
                heap_sift(first, i, n);
            for (index_t end = n - 1; end > 0; --end)
                swap_keys(&first[0], &first[end]), heap_sift(first, 0, end);
            return;
        }
        --depth;
        sort_key_t *mid = first + (last - first) / 2;
        move_median_to_first(first, first + 1, mid, last - 1);
        sort_key_t *cut = unguarded_partition(first + 1, last, first);
        introsort_loop(cut, last, depth);
        last = cut;
    }
}

static void std_sort(sort_key_t *first, sort_key_t *last)
{
    const index_t n = last - first;
    if (n < 2)
        return;
    int lg = 0;
    while (((index_t)1 << (lg + 1)) <= n)
        ++lg;
    introsort_loop(first, last, 2 * lg);
    if (n > SORT_THRESHOLD) {
        insertion_sort(first, first + SORT_THRESHOLD);
        for (sort_key_t *i = first + SORT_THRESHOLD; i != last; ++i)
            unguarded_linear_insert(i);
    } else {
        insertion_sort(first, last);
    }
}

/* add a block over `dofs` (count of them) to M, C, K (NULL: zeros, as assembly.py's add), values row-major */
static void add_block(track_model_t *t, const index_t *dofs, int count, const double *M, const double *C,
                      const double *K)
{
    for (int a = 0; a < count; ++a)
        for (int b = 0; b < count; ++b) {
            triplet_t *e = &t->triplets[t->n_triplets++];
            e->row = dofs[a], e->col = dofs[b];
            e->value[0] = M ? M[a * count + b] : 0.0;
            e->value[1] = C ? C[a * count + b] : 0.0;
            e->value[2] = K ? K[a * count + b] : 0.0;
            if (e->col - e->row > t->pattern_kd)
                t->pattern_kd = e->col - e->row;
        }
}

/* the triplets summed into the bands of M, C, K as scipy sums them (above) */
static int sum_triplets(track_model_t *t)
{
    const index_t n = t->n, count = t->n_triplets;
    index_t *start = calloc((size_t)n + 1, sizeof(index_t));
    sort_key_t *keys = malloc((size_t)(count ? count : 1) * sizeof(sort_key_t));
    if (!start || !keys) {
        free(start), free(keys);
        return fail(t, "out of memory");
    }
    for (index_t p = 0; p < count; ++p)
        ++start[t->triplets[p].row + 1];
    for (index_t i = 0; i < n; ++i)
        start[i + 1] += start[i];
    index_t *fill = malloc((size_t)(n ? n : 1) * sizeof(index_t));
    if (!fill) {
        free(start), free(keys);
        return fail(t, "out of memory");
    }
    memcpy(fill, start, n * sizeof(index_t));
    for (index_t p = 0; p < count; ++p) { /* by row, in order (coo_tocsr) */
        const triplet_t *e = &t->triplets[p];
        keys[fill[e->row]++] = (sort_key_t){e->col, p};
    }
    band_t *bands[3] = {&t->M, &t->C, &t->K};
    for (index_t i = 0; i < n; ++i) {
        sort_key_t *first = keys + start[i], *last = keys + start[i + 1];
        std_sort(first, last);
        for (sort_key_t *k = first; k < last;) {
            const index_t col = k->col;
            double sum[3];
            memcpy(sum, t->triplets[k->at].value, sizeof sum);
            for (++k; k < last && k->col == col; ++k)
                for (int m = 0; m < 3; ++m)
                    sum[m] += t->triplets[k->at].value[m];
            if (col >= i)
                for (int m = 0; m < 3; ++m)
                    bands[m]->d[(col - i) * n + i] = sum[m];
        }
    }
    free(start), free(keys), free(fill);
    return 0;
}

/* [[F, -F], [-F, F]] of a 4 x 4 F (elements.py coupling) */
static void coupling(const double F[16], double out[64])
{
    for (int i = 0; i < 8; ++i)
        for (int j = 0; j < 8; ++j)
            out[8 * i + j] = ((i < 4) == (j < 4) ? 1.0 : -1.0) * F[4 * (i % 4) + j % 4];
}

static void scaled(double k, const double *in, int size, double *out)
{
    for (int i = 0; i < size; ++i)
        out[i] = k * in[i];
}

static int is_joint(const track_model_t *t, index_t k)
{
    return k % (index_t)nearbyint(t->p.slab_pitch / t->le) == 0;
}

static int is_fastener(const track_model_t *t, index_t k)
{
    const index_t per_pitch = (index_t)nearbyint(t->p.slab_pitch / t->le),
                  per_spacing = (index_t)nearbyint(t->p.fastener_spacing / t->le),
                  offset = (index_t)nearbyint(t->p.fastener_offset / t->le);
    index_t r = (k % per_pitch - offset) % per_spacing;
    return (r < 0 ? r + per_spacing : r) == 0;
}

static void number_dofs(track_model_t *t)
{
    const int discontinuous = !(t->p.continuous_slab || t->p.rigid_slab);
    index_t n = 0;
    for (index_t k = 0; k < t->n_nodes; ++k) {
        index_t *rail = t->rail + 2 * k, *left = t->slab_left + 2 * k, *right = t->slab_right + 2 * k,
                *csl = t->csl + 2 * k;
        left[0] = left[1] = right[0] = right[1] = csl[0] = csl[1] = NO_DOF;
        rail[0] = n++, rail[1] = n++;
        if (t->p.rigid_slab)
            continue;
        const int split = discontinuous && is_joint(t, k) && 0 < k && k < t->n_elements;
        if (k > 0)
            left[0] = n++, left[1] = n++;
        if (split || k == 0)
            right[0] = n++, right[1] = n++;
        else
            right[0] = left[0], right[1] = left[1];
        if (k == 0)
            left[0] = right[0], left[1] = right[1];
        csl[0] = n++, csl[1] = n++;
    }
    t->n = n;
}

/* the DOFs (w1, th1, w2, th2) of element e in a layer: 0 rail, 1 slab, 2 CSL */
static void element_dofs(const track_model_t *t, int layer, index_t e, index_t out[4])
{
    const index_t *first = layer == 0 ? t->rail : layer == 1 ? t->slab_right : t->csl;
    const index_t *second = layer == 0 ? t->rail : layer == 1 ? t->slab_left : t->csl;
    out[0] = first[2 * e], out[1] = first[2 * e + 1], out[2] = second[2 * e + 2], out[3] = second[2 * e + 3];
}

static void assemble(track_model_t *t)
{
    const track_params_t *p = &t->p;
    const double le = t->le;
    const int discontinuous = !(p->continuous_slab || p->rigid_slab);
    double k_rail[16], m_rail[16];
    beam_stiffness(2 * p->rail_E * p->rail_I, le, k_rail);
    beam_mass(2 * p->rail_mass, le, m_rail);
    for (index_t e = 0; e < t->n_elements; ++e) {
        index_t dofs[4];
        element_dofs(t, 0, e, dofs);
        add_block(t, dofs, 4, m_rail, NULL, k_rail);
    }
    const double k_pad = 2 * p->pad_stiffness, c_pad = 2 * p->pad_damping;
    for (index_t k = 0; k < t->n_nodes; ++k) {
        if (!is_fastener(t, k))
            continue;
        if (p->rigid_slab) {
            add_block(t, &t->rail[2 * k], 1, NULL, &c_pad, &k_pad);
        } else {
            const index_t dofs[2] = {t->rail[2 * k], t->slab_right[2 * k]};
            const double K[4] = {k_pad, -k_pad, -k_pad, k_pad}, C[4] = {c_pad, -c_pad, -c_pad, c_pad};
            add_block(t, dofs, 2, NULL, C, K);
        }
    }
    if (p->rigid_slab)
        return;
    const double half_gap = discontinuous ? 0.5 * p->joint_gap : 0.0;
    double k_slab[16], k_csl[16], m_csl[16], full[16];
    beam_stiffness(p->slab_E * p->slab_I, le, k_slab);
    beam_stiffness(p->csl_E * p->csl_I, le, k_csl);
    beam_mass(p->csl_mass, le, m_csl);
    foundation(1.0, le, 0.0, le, t->shape, full);
    for (index_t e = 0; e < t->n_elements; ++e) {
        const double a = is_joint(t, e) ? half_gap : 0.0, b = is_joint(t, e + 1) ? le - half_gap : le;
        double cover[16], tmp[16], K8[64], C8[64], K_csl[16], C_csl[16];
        foundation(1.0, le, a, b, t->shape, cover);
        index_t dofs[8];
        element_dofs(t, 1, e, dofs);
        element_dofs(t, 2, e, dofs + 4);
        scaled(p->slab_mass, cover, 16, tmp);
        add_block(t, dofs, 4, tmp, NULL, k_slab);
        scaled(p->mortar_stiffness, cover, 16, tmp);
        coupling(tmp, K8);
        scaled(p->mortar_damping, cover, 16, tmp);
        coupling(tmp, C8);
        add_block(t, dofs, 8, NULL, C8, K8);
        for (int i = 0; i < 16; ++i)
            K_csl[i] = k_csl[i] + p->subgrade_stiffness * full[i], C_csl[i] = p->subgrade_damping * full[i];
        add_block(t, dofs + 4, 4, m_csl, C_csl, K_csl);
    }
    for (index_t k = 0; k < t->n_nodes; ++k)
        if (is_joint(t, k) && t->slab_left[2 * k] != t->slab_right[2 * k]) {
            const index_t w[2] = {t->slab_left[2 * k], t->slab_right[2 * k]},
                          th[2] = {t->slab_left[2 * k + 1], t->slab_right[2 * k + 1]};
            const double ks = p->joint_stiffness, cs = p->joint_damping, kb = p->joint_bending_stiffness;
            const double K[4] = {ks, -ks, -ks, ks}, C[4] = {cs, -cs, -cs, cs}, Kb[4] = {kb, -kb, -kb, kb};
            add_block(t, w, 2, NULL, C, K);
            add_block(t, th, 2, NULL, NULL, Kb);
        }
}

/* dashpots to ground growing quadratically towards both window ends, on every layer, slab and
 * CSL scaled by their mass per metre over the rail's where absorbing_by_mass; added to C after
 * it is assembled (as fem.C + extra) */
static int add_absorbing(track_model_t *t)
{
    const track_params_t *p = &t->p;
    const double length = p->absorbing_fraction * p->buffer_length, c_end = p->absorbing_damping;
    if (!(length > 0 && c_end > 0))
        return 0;
    double *extra = calloc((size_t)(KD_CAP + 1) * t->n, sizeof(double));
    if (!extra)
        return fail(t, "out of memory");
    double unit[16];
    foundation(1.0, t->le, 0.0, t->le, t->shape, unit);
    const double rail_mass = 2 * p->rail_mass;
    const double scale[3] = {1.0, p->absorbing_by_mass ? p->slab_mass / rail_mass : 1.0,
                             p->absorbing_by_mass ? p->csl_mass / rail_mass : 1.0};
    for (int layer = 0; layer < (p->rigid_slab ? 1 : 3); ++layer)
        for (index_t e = 0; e < t->n_elements; ++e) {
            const double centre = ((double)e + 0.5) * t->le, distance = fmin(centre, t->length - centre);
            const double ramp = fmax(1.0 - distance / length, 0.0), c = c_end * (ramp * ramp);
            if (c == 0.0)
                continue;
            index_t dofs[4];
            element_dofs(t, layer, e, dofs);
            for (int a = 0; a < 4; ++a)
                for (int b = 0; b < 4; ++b)
                    if (dofs[a] <= dofs[b])
                        extra[(dofs[b] - dofs[a]) * t->n + dofs[a]] += scale[layer] * c * unit[4 * a + b];
        }
    for (index_t i = 0; i < (KD_CAP + 1) * t->n; ++i)
        t->C.d[i] += extra[i];
    free(extra);
    return 0;
}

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

/* the source of every state entry after a shift by the cycle length: the DOF of the same kind
 * (layer table, w or theta) at the node that many elements ahead, else 3 n (enters at rest);
 * a DOF's kind is the first table that names it (model.py _shift_map, assembly.py node_kinds) */
static int shift_map(track_model_t *t)
{
    const index_t n = t->n, nodes = t->n_nodes, step = (index_t)nearbyint(t->p.cycle_length / t->le);
    const index_t *tables[4] = {t->rail, t->slab_left, t->slab_right, t->csl};
    index_t *kind_node = malloc(n * sizeof(index_t)), *kind = malloc(n * sizeof(index_t)),
            *where = malloc(8 * nodes * sizeof(index_t));
    if (!kind_node || !kind || !where || ALLOC(shift_source, 3 * n)) {
        free(kind_node), free(kind), free(where);
        return fail(t, "out of memory");
    }
    for (index_t i = 0; i < n; ++i)
        kind[i] = -1;
    for (index_t i = 0; i < 8 * nodes; ++i)
        where[i] = -1;
    for (int table = 0; table < 4; ++table)
        for (index_t node = 0; node < nodes; ++node)
            for (int j = 0; j < 2; ++j) {
                const index_t dof = tables[table][2 * node + j];
                if (dof != NO_DOF && kind[dof] < 0) {
                    kind[dof] = 2 * table + j, kind_node[dof] = node;
                    where[8 * node + 2 * table + j] = dof;
                }
            }
    for (index_t i = 0; i < n; ++i) {
        const index_t node = kind_node[i] + step, src = node < nodes ? where[8 * node + kind[i]] : -1;
        for (index_t block = 0; block < 3; ++block)
            t->shift_source[block * n + i] = src >= 0 ? src + block * n : 3 * n;
    }
    free(kind_node), free(kind), free(where);
    return 0;
}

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

/* model.py _plan_window: whether the step to x shifts the window; -1 (message) for positions it
 * cannot take */
static int plan_window(track_model_t *t, const double *x, int *shift)
{
    if (finite_values(t, "x", x))
        return -1;
    index_t lowest = 0, highest = 0;
    for (index_t j = 1; j < t->m; ++j) {
        lowest = x[j] < x[lowest] ? j : lowest;
        highest = x[j] > x[highest] ? j : highest;
    }
    const double limit = t->p.cyclic ? t->p.buffer_length + t->p.cycle_length - 1e-9 : INFINITY;
    *shift = x[lowest] - t->x0 >= limit;
    const double lo = t->x0 + (*shift ? t->p.cycle_length : 0.0), hi = lo + t->length;
    if (x[lowest] < lo || x[highest] > hi || x[lowest] - lo >= limit) {
        const index_t j = x[lowest] < lo ? lowest : highest;
        return fail(t, "contact[%td].x = %.17g m is outside the track window [%.17g, %.17g] m (contacts may only "
                       "move forward, and by less than one cycle length per step)", j + 1, x[j], lo, hi);
    }
    return 0;
}

static void shift(track_model_t *t)
{
    const index_t n3 = 3 * t->n;
    memcpy(t->scratch, t->Y, n3 * sizeof(double));
    t->scratch[n3] = 0.0;
    for (index_t i = 0; i < n3; ++i)
        t->Y[i] = t->scratch[t->shift_source[i]];
    t->x0 += t->p.cycle_length;
    t->core.x0 = t->x0;
    t->shifts += 1;
    t->load_valid = 0;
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
    const index_t m = t->m;
    if (t->pending) {
        track_response_c(&t->core, F, !t->p.rigid_slab, out);
        if (t->p.rigid_slab)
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
        for (int r = 0; r < 5; ++r) {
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
