/* The native track with contact (fmu_track/vtim_track_contact_slave.py VtimTrackContact in C): the
 * variable table of the twin, its static start and its doStep, over ../track_contact.h. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "config.h"
#include "model.h"

#include "../record.c"
#include "../track_contact.c"
#include "../track_model.c"
#include "../track_fmu.h"

#define BUNDLED_RECORD "irregularity.bin"

int model_variables(Variable *t)
{
    static const char *const INPUTS[5] = {"x", "z", "vz", "az", "static_load"};
    static const char *const RAIL[N_TABLE - 1] = {"z", "vz", "az", "irregularity"};
    const size_t D = sizeof(double), inputs[5] = {offsetof(ModelData, x), offsetof(ModelData, z),
                                                  offsetof(ModelData, vz), offsetof(ModelData, az),
                                                  offsetof(ModelData, static_load)};
    int n = 0;
    char name[48];
    add_track_parameters(t, &n, offsetof(ModelData, n_contacts), offsetof(ModelData, p));
    model_add_variable(t, &n, "wheel_radius", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, wheel_radius));
    model_add_variable(t, &n, "law", TYPE_STRING, CAUSALITY_PARAMETER, offsetof(ModelData, law));
    model_add_variable(t, &n, "rail_head_radius", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, rail_head_radius));
    model_add_variable(t, &n, "youngs_modulus", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, youngs_modulus));
    model_add_variable(t, &n, "poisson_ratio", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, poisson_ratio));
    model_add_variable(t, &n, "master_order", TYPE_STRING, CAUSALITY_PARAMETER, offsetof(ModelData, master_order));
    model_add_variable(t, &n, "irregularity_speed", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, irregularity_speed));
    model_add_variable(t, &n, "irregularity_file", TYPE_STRING, CAUSALITY_PARAMETER, offsetof(ModelData, irregularity_file));
    model_add_variable(t, &n, "speed", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, speed));
    for (int i = 0; i < NC; ++i) {
        for (int q = 0; q < 5; ++q) {
            snprintf(name, sizeof name, "wheelset[%d].%s", i + 1, INPUTS[q]);
            model_add_variable(t, &n, name, TYPE_REAL, CAUSALITY_INPUT, inputs[q] + i * D);
        }
        for (int k = i - REACH > 0 ? i - REACH : 0; k < NC && k <= i + REACH; ++k) { /* the band (twin's) */
            snprintf(name, sizeof name, "wheelset[%d].compliance[%d]", i + 1, k + 1);
            model_add_variable(t, &n, name, TYPE_REAL, CAUSALITY_INPUT, offsetof(ModelData, compliance) + (i * NC + k) * D);
        }
        snprintf(name, sizeof name, "wheelset[%d].force", i + 1);
        model_add_variable(t, &n, name, TYPE_REAL, CAUSALITY_OUTPUT, offsetof(ModelData, out) + i * D);
    }
    for (int q = 0; q < N_TABLE - 1; ++q)
        for (int i = 0; i < NC; ++i) {
            snprintf(name, sizeof name, "contact[%d].%s", i + 1, RAIL[q]);
            model_add_variable(t, &n, name, TYPE_REAL, CAUSALITY_OUTPUT, offsetof(ModelData, out) + ((q + 1) * NC + i) * D);
        }
    model_add_variable(t, &n, "compliance_reach", TYPE_INTEGER, CAUSALITY_CALCULATED_PARAMETER,
                       offsetof(ModelData, compliance_reach));
    return n;
}

void model_defaults(ModelData *m)
{
    memset(m, 0, sizeof *m);
    m->n_contacts = NC;
    m->compliance_reach = REACH;
    track_params_default(&m->p);
    hertz_t h;
    hertz_default(&h);
    m->wheel_radius = h.wheel_radius, m->rail_head_radius = h.rail_head_radius;
    m->youngs_modulus = h.youngs_modulus, m->poisson_ratio = h.poisson_ratio;
    snprintf(m->law, sizeof m->law, "zhai");
    snprintf(m->master_order, sizeof m->master_order, "parallel");
}

void model_free(ModelData *m)
{
    track_contact_free(m->model);
    m->model = NULL;
}

/* the path of the record: irregularity_file (absolute, or in the resources), else the bundled one;
 * "" for a perfect rail; 1 and a message if the named file is missing or of a kind not read here */
static int record_path(const ModelData *m, const char *resources, char *path, size_t size, char *message,
                       size_t message_size)
{
    if (strncmp(resources, "file://", 7) == 0) /* fmuResourceLocation: a file URI (no %-escapes expected) */
        resources += 7;
    else if (strncmp(resources, "file:", 5) == 0)
        resources += 5;
    if (!m->irregularity_file[0] && !resources[0]) { /* nothing named, no resources: a perfect rail */
        path[0] = '\0';
        return 0;
    }
    const char *name = m->irregularity_file[0] ? m->irregularity_file : BUNDLED_RECORD;
    snprintf(path, size, name[0] == '/' || !resources[0] ? "%s%s" : "%s/%s", name[0] == '/' ? "" : resources, name);
    FILE *f = fopen(path, "rb");
    if (f) {
        fclose(f);
    } else if (m->irregularity_file[0]) {
        snprintf(message, message_size, "irregularity_file = '%s' is not allowed: no such file (%s)",
                 m->irregularity_file, path);
        return 1;
    } else {
        path[0] = '\0'; /* nothing bundled: a perfect rail */
    }
    const size_t length = strlen(path);
    if (length >= 4 && strcmp(path + length - 4, ".npz") == 0) {
        snprintf(message, message_size, "irregularity_file = '%s' is not allowed: a native FMU reads the binary "
                 "record (write_native_record) or two columns x r (m), not .npz", m->irregularity_file);
        return 1;
    }
    return 0;
}

static int started(const ModelData *m) { return m->model && track_contact_started(m->model); }

static const char *const ORDERS[] = {"parallel", "vehicle-first", "track-first"}; /* ORDER_* */

/* the master_order's ORDER_*, or -1 */
static int master_order(const ModelData *m)
{
    for (int k = 0; k < 3; ++k)
        if (strcmp(m->master_order, ORDERS[k]) == 0)
            return k;
    return -1;
}

/* what is wrong with the static_load inputs (0 if nothing): each a finite number >= 0 N (0: spare) */
static int bad_static_load(const ModelData *m, char *message, size_t size, const char *before)
{
    for (int i = 0; i < NC; ++i)
        if (!(isfinite(m->static_load[i]) && m->static_load[i] >= 0)) {
            snprintf(message, size, "%swheelset[%d].static_load = %.17g N is not allowed: must be a finite number >= 0",
                     before, i + 1, m->static_load[i]);
            return 1;
        }
    return 0;
}

static int any_load(const ModelData *m)
{
    for (int i = 0; i < NC; ++i)
        if (m->static_load[i] > 0)
            return 1;
    return 0;
}

int model_initialize(ModelData *m, const char *resources, char *message, size_t size)
{
    model_free(m);
    hertz_t h = {m->wheel_radius, m->rail_head_radius, m->youngs_modulus, m->poisson_ratio,
                 strcmp(m->law, "paper-eq14") == 0};
    if (strcmp(m->law, "zhai") != 0 && strcmp(m->law, "paper-eq14") != 0) {
        snprintf(message, size, "track-with-contact FMU initialisation failed: law = '%s' is not allowed: choose one "
                 "of zhai, paper-eq14", m->law);
        return 1;
    }
    if (master_order(m) < 0) {
        snprintf(message, size, "track-with-contact FMU initialisation failed: master_order = '%s' is not allowed: "
                 "choose parallel, vehicle-first, track-first", m->master_order);
        return 1;
    }
    if (bad_static_load(m, message, size, "track-with-contact FMU initialisation failed: "))
        return 1;
    char path[2 * STRING_SIZE + 16], error[512] = "";
    record_t record = {0, NULL, NULL};
    if (record_path(m, resources ? resources : "", path, sizeof path, error, sizeof error) ||
        (path[0] && record_read(path, &record, error, sizeof error))) {
        snprintf(message, size, "track-with-contact FMU initialisation failed: %s", error);
        return 1;
    }
    m->model = track_contact_create(&m->p, &h, NC, &record, m->irregularity_speed, error, sizeof error);
    record_free(&record);
    if (m->model) {
        track_contact_set_order(m->model, master_order(m));
        track_contact_set_reach(m->model, REACH); /* (REACH >= 0) */
    }
    if (m->model && track_contact_set_speed(m->model, m->speed)) {
        snprintf(message, size, "track-with-contact FMU initialisation failed: %s", track_contact_error(m->model));
        model_free(m);
        return 1;
    }
    if (!m->model || (any_load(m) && track_contact_start(m->model, 0.0, m->x, m->z, m->static_load))) {
        snprintf(message, size, "track-with-contact FMU initialisation failed: %s",
                 m->model ? track_contact_error(m->model) : error);
        model_free(m);
        return 1;
    }
    return 0;
}

void model_calculate(ModelData *m)
{
    if (started(m))
        memcpy(m->out, track_contact_outputs(m->model), sizeof m->out);
}

int model_do_step(ModelData *m, double t, double h, char *message, size_t size)
{
    if (!started(m)) {
        char before[64];
        snprintf(before, sizeof before, "step at t = %.17g s rejected: ", t);
        if (bad_static_load(m, message, size, before))
            return 1;
        if (!any_load(m))
            return 0; /* (fmpy's SSP loop sets the vehicle's outputs only just before doStep: forces stay 0) */
        if (track_contact_start(m->model, t, m->x, m->z, m->static_load)) {
            snprintf(message, size, "step at t = %.17g s rejected: %s", t, track_contact_error(m->model));
            return 1;
        }
    }
    if (track_contact_step(m->model, t, h, m->x, m->z, m->vz, m->az, m->compliance)) {
        snprintf(message, size, "step at t = %.17g s rejected: %s", t, track_contact_error(m->model));
        return 1;
    }
    model_calculate(m);
    return 0;
}

DEFINE_HEAP_STATE(track_contact_t, track_contact)
