/* Part of track_model.c, #included there in place (one translation unit with it: not compiled
 * on its own): the assembly of M, C, K and the absorbing ends, as assembly.py. */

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
