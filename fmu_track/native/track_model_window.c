/* Part of track_model.c, #included there in place (one translation unit with it: not compiled
 * on its own): the CCM window: the DOF map of a shift, the plan of a step and the shift itself,
 * as model.py _shift_map, _plan_window and _shift. */

/* -- the window (CCM) ------------------------------------------------------------------------ */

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
