/* The native track (fmu_track/vtim_track_slave.py VtimTrack in C): the variable table of the
 * twin, and its doStep, over part B's track model (../track_model.h). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "config.h"
#include "model.h"

#include "../track_model.c"
#include "../track_fmu.h"

/* The output blocks (model.h MODEL_HAS_BLOCKS): the master reads the rail z and the compliance
 * band at each step; the slab and CSL rows cost O(NC^2) gain entries (track_model_response_rows). */
enum { BLOCK_RAIL = 1, BLOCK_LAYERS = 2, BLOCK_COMPLIANCE = 4 };

/* contact[j].compliance[k] exists for k in [band_first(j), band_last(j)] (the twin's band) */
static int band_first(int j) { return j - REACH > 0 ? j - REACH : 0; }
static int band_last(int j) { return j + REACH < NC - 1 ? j + REACH : NC - 1; }

/* model_add_variable, calculated in `blocks` */
static void add(Variable *t, int *n, const char *name, VariableType type, Causality causality, size_t offset,
                unsigned blocks)
{
    model_add_variable(t, n, name, type, causality, offset);
    t[*n - 1].blocks = blocks;
}

int model_variables(Variable *t)
{
    static const char *const RESPONSES[N_RESPONSES] = {"z", "vz", "az", "slab_z", "csl_z"};
    const size_t D = sizeof(double);
    int n = 0;
    char name[48];
    add_track_parameters(t, &n, offsetof(ModelData, n_contacts), offsetof(ModelData, p));
    for (int k = 0; k < n; ++k)
        t[k].blocks = 0; /* parameters: nothing to calculate */
    add(t, &n, "direct_feedthrough", TYPE_BOOLEAN, CAUSALITY_PARAMETER, offsetof(ModelData, feedthrough), 0);
    for (int j = 0; j < NC; ++j) {
        snprintf(name, sizeof name, "contact[%d].x", j + 1);
        add(t, &n, name, TYPE_REAL, CAUSALITY_INPUT, offsetof(ModelData, x) + j * D, 0);
        snprintf(name, sizeof name, "contact[%d].force", j + 1);
        add(t, &n, name, TYPE_REAL, CAUSALITY_INPUT, offsetof(ModelData, force) + j * D, 0);
        for (int i = 0; i < N_RESPONSES; ++i) {
            snprintf(name, sizeof name, "contact[%d].%s", j + 1, RESPONSES[i]);
            add(t, &n, name, TYPE_REAL, CAUSALITY_OUTPUT, offsetof(ModelData, out) + (NC * NC + i * NC + j) * D,
                i < 3 ? BLOCK_RAIL : BLOCK_LAYERS);
        }
        for (int k = band_first(j); k <= band_last(j); ++k) {
            snprintf(name, sizeof name, "contact[%d].compliance[%d]", j + 1, k + 1);
            add(t, &n, name, TYPE_REAL, CAUSALITY_OUTPUT, offsetof(ModelData, out) + (j * NC + k) * D,
                BLOCK_COMPLIANCE);
        }
    }
    add(t, &n, "compliance_reach", TYPE_INTEGER, CAUSALITY_CALCULATED_PARAMETER, offsetof(ModelData, compliance_reach),
        0);
    add(t, &n, "window_start", TYPE_REAL, CAUSALITY_OUTPUT, offsetof(ModelData, window_start), BLOCK_RAIL);
    return n;
}

void model_defaults(ModelData *m)
{
    memset(m, 0, sizeof *m);
    m->n_contacts = NC;
    m->compliance_reach = REACH;
    track_params_default(&m->p);
    m->feedthrough = 1;
}

void model_free(ModelData *m)
{
    if (m->model)
        track_model_free(m->model);
    m->model = NULL;
}

int model_initialize(ModelData *m, const char *resources, char *message, size_t size)
{
    (void)resources;
    model_free(m);
    char error[512] = "";
    m->model = track_model_create(&m->p, NC, m->x, error, sizeof error);
    if (!m->model) {
        snprintf(message, size, "track FMU initialisation failed: %s", error);
        return 1;
    }
    track_model_set_reach(m->model, REACH); /* (REACH >= 0) */
    if (track_model_static(m->model, m->force) != 0) {
        snprintf(message, size, "track FMU initialisation failed: %s", track_model_error(m->model));
        model_free(m);
        return 1;
    }
    m->pending = 0;
    return 0;
}

/* The outputs of `blocks` (and window_start): the rail rows, with the slab and CSL rows for
 * BLOCK_LAYERS; the compliance band only (the entries that are variables). */
void model_calculate_blocks(ModelData *m, unsigned blocks)
{
    if (!m->model)
        return; /* before initialisation: the start values */
    if (blocks & (BLOCK_RAIL | BLOCK_LAYERS))
        track_model_response_rows(m->model, m->force, blocks & BLOCK_LAYERS ? N_RESPONSES : 3, m->out + NC * NC);
    if (blocks & BLOCK_COMPLIANCE) {
        const double *compliance = track_model_compliance(m->model);
        for (int j = 0; j < NC; ++j)
            for (int k = band_first(j); k <= band_last(j); ++k)
                m->out[j * NC + k] = compliance[j * NC + k];
    }
    m->window_start = track_model_x0(m->model);
}

void model_calculate(ModelData *m) { model_calculate_blocks(m, MODEL_ALL_BLOCKS); }

/* The inputs that are not finite, by FMI name (vtim_track_slave.py _not_finite); 0 if none. */
static int not_finite(const ModelData *m, char *message, size_t size)
{
    for (int j = 0; j < NC; ++j) {
        if (!isfinite(m->force[j])) {
            snprintf(message, size, "contact[%d].force = %g is not finite", j + 1, m->force[j]);
            return 1;
        }
        if (!isfinite(m->x[j])) {
            snprintf(message, size, "contact[%d].x = %g is not finite", j + 1, m->x[j]);
            return 1;
        }
    }
    return 0;
}

int model_do_step(ModelData *m, double t, double h, char *message, size_t size)
{
    (void)t;
    if (!m->feedthrough && not_finite(m, message, size)) /* checked first: commit follows a predict */
        return 1;
    int failed;
    if (m->pending) {
        failed = track_model_step(m->model, m->force, m->x, h);
    } else {
        failed = track_model_predict(m->model, m->x, h);
        if (!failed && !m->feedthrough)
            failed = track_model_commit(m->model, m->force);
    }
    if (failed) {
        if (!not_finite(m, message, size))
            snprintf(message, size, "%s", track_model_error(m->model));
        return 1;
    }
    m->pending = m->feedthrough;
    return 0;
}

DEFINE_HEAP_STATE(track_model_t, track_model)
