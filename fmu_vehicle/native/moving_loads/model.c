/* The native moving loads, after fmu_vehicle/model.py MovingLoads: constant loads P_i on
 * massless points whose position after a step is z_i(F) = z_i − c_soft (F_i − P_i), with
 * vz = (z(F) − z)/Δt; compliance −c_soft on the diagonal while a step is pending (only the
 * diagonal entries wheelset[i].compliance[i] exist, as the twin's). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "config.h"
#include "model.h"
#include "../motion.h"

/* fmu_vehicle/parameters.py: the paper car's static wheelset load and wheelbase pattern */
#define P0 ((31994.0 / 4.0 + 3333.0 / 2.0 + 1650.0) * 9.81)
static const double PATTERN[4] = {2.0 * 1.25, 2.0 * (8.75 - 1.25), 2.0 * 1.25, 25.0 - 2.0 * (8.75 + 1.25)};

static void add(Variable *table, int *n, VariableType type, Causality causality, size_t offset, const char *fmt, int i, int k)
{
    char name[48];
    snprintf(name, sizeof name, fmt, i, k);
    model_add_variable(table, n, name, type, causality, offset);
}

int model_variables(Variable *t)
{
    int n = 0;
    const size_t D = sizeof(double);
    for (int i = 0; i < NW; ++i)
        add(t, &n, TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, load) + i * D, "load[%d]", i + 1, 0);
    for (int i = 0; i < NW - 1; ++i)
        add(t, &n, TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, spacing) + i * D, "spacing[%d]", i + 1, 0);
    add(t, &n, TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, c_soft), "c_soft", 0, 0);
    add(t, &n, TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, speed), "speed", 0, 0);
    add(t, &n, TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, x_start), "x_start", 0, 0);
    add(t, &n, TYPE_BOOLEAN, CAUSALITY_PARAMETER, offsetof(ModelData, feedthrough), "direct_feedthrough", 0, 0);
    add(t, &n, TYPE_INTEGER, CAUSALITY_CALCULATED_PARAMETER, offsetof(ModelData, n_wheelsets), "n_wheelsets", 0, 0);
    add(t, &n, TYPE_INTEGER, CAUSALITY_CALCULATED_PARAMETER, offsetof(ModelData, n_loads), "n_loads", 0, 0);
    add(t, &n, TYPE_INTEGER, CAUSALITY_CALCULATED_PARAMETER, offsetof(ModelData, compliance_reach), "compliance_reach", 0, 0);
    for (int i = 0; i < NW; ++i)
        add(t, &n, TYPE_REAL, CAUSALITY_INPUT, offsetof(ModelData, force) + i * D, "wheelset[%d].force", i + 1, 0);
    static const char *const QUANTITY[4] = {"wheelset[%d].x", "wheelset[%d].z", "wheelset[%d].vz", "wheelset[%d].static_load"};
    for (int i = 0; i < NW; ++i) {
        for (int q = 0; q < 4; ++q)
            add(t, &n, TYPE_REAL, CAUSALITY_OUTPUT, offsetof(ModelData, out) + (i * STRIDE + q) * D, QUANTITY[q], i + 1, 0);
        add(t, &n, TYPE_REAL, CAUSALITY_OUTPUT, offsetof(ModelData, out) + (i * STRIDE + 4) * D,
            "wheelset[%d].compliance[%d]", i + 1, i + 1);
    }
    return n;
}

static void offsets(ModelData *m)
{
    double acc = 0.0;
    m->offset[0] = 0.0;
    for (int i = 1; i < NW; ++i)
        m->offset[i] = acc += m->spacing[i - 1];
}

void model_defaults(ModelData *m)
{
    memset(m, 0, sizeof *m);
    for (int i = 0; i < NW; ++i) {
        m->load[i] = m->force[i] = P0;
        if (i < NW - 1)
            m->spacing[i] = PATTERN[i % 4];
    }
    m->c_soft = 1.0e-3;
    m->speed = 350.0 / 3.6;
    m->feedthrough = 1;
    m->n_wheelsets = m->n_loads = NW;
    offsets(m);
    model_calculate(m);
}

static int positive(const char *name, int i, double v, const char *unit, char *message, size_t size)
{
    if (isfinite(v) && v > 0.0)
        return 0;
    char full[32];
    snprintf(full, sizeof full, i ? "%s[%d]" : "%s", name, i);
    snprintf(message, size, "%s = %.17g %s is not allowed; it must be finite and > 0", full, v, unit);
    return 1;
}

int model_initialize(ModelData *m, const char *resources, char *message, size_t size)
{
    (void)resources;
    for (int i = 0; i < NW; ++i)
        if (positive("load", i + 1, m->load[i], "N", message, size))
            return 1;
    for (int i = 0; i < NW - 1; ++i)
        if (positive("spacing", i + 1, m->spacing[i], "m", message, size))
            return 1;
    if (positive("c_soft", 0, m->c_soft, "m/N", message, size))
        return 1;
    if (motion_problem(m->speed, m->x_start, message, size))
        return 1;
    offsets(m);
    m->t = m->dt = 0.0;
    memset(m->z, 0, sizeof m->z);
    memset(m->vz, 0, sizeof m->vz);
    model_calculate(m);
    return 0;
}

static double end_z(const ModelData *m, int i) { return m->dt > 0.0 ? m->z[i] - m->c_soft * (m->force[i] - m->load[i]) : m->z[i]; }

void model_calculate(ModelData *m)
{
    const double t = m->dt > 0.0 ? m->t + m->dt : m->t;
    for (int i = 0; i < NW; ++i) {
        double *o = m->out + i * STRIDE;
        const double z = end_z(m, i);
        o[0] = (m->x_start - m->offset[i]) + m->speed * t;
        o[1] = z;
        o[2] = m->dt > 0.0 ? (z - m->z[i]) / m->dt : m->vz[i];
        o[3] = m->load[i];
        o[4] = m->dt > 0.0 ? -m->c_soft : 0.0; /* compliance[i]: diagonal */
    }
}

static void commit(ModelData *m)
{
    for (int i = 0; i < NW; ++i) {
        const double z = end_z(m, i);
        m->vz[i] = (z - m->z[i]) / m->dt;
        m->z[i] = z;
    }
    m->t += m->dt;
    m->dt = 0.0;
}

int model_do_step(ModelData *m, double t, double h, char *message, size_t size)
{
    for (int i = 0; i < NW; ++i)
        if (!isfinite(m->force[i])) {
            snprintf(message, size, "wheelset[%d].force = %.17g N is not allowed; a finite force is required", i + 1, m->force[i]);
            return 1;
        }
    if (m->dt > 0.0)
        commit(m);
    m->t = t;
    m->dt = h;
    if (!m->feedthrough)
        commit(m);
    return 0;
}
