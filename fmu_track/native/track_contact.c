/* The track with contact in plain C (track_contact.h): the static start and the step of
 * fmu_track/vtim_track_contact_slave.py (_start, _step), in its order of operations. */
#include "track_contact.h"

#include <stdio.h>
#include <stdlib.h>

#include "message.h"

#pragma GCC diagnostic ignored "-Wunused-function" /* (track_core.h has more than this file uses) */
#include "../contact_core.h"

#define CONTACT_TOL 1e-9 /* contact.py solve_contact's defaults */
#define CONTACT_MAX_ITER 30

struct track_contact {
    track_params_t params;
    track_model_t *track; /* NULL before the static start */
    char error[512];
    index_t m, n;         /* contacts, loaded wheelsets (the first n) */
    index_t reach;        /* compliance entries |i - k| <= reach (m - 1: all) */
    double coefficient, speed; /* speed: the irregularity's (m/s, fixed-point runs) */
    double wheel_speed;        /* the vehicle's (m/s): the first step's prediction of the wheels */
    int stepped;               /* a step since the static start (else no x_before to extrapolate from) */
    record_t record;      /* n = 0: a perfect rail */
    double *force, *force_before, *x_before, *offset, *table; /* table: 5 m, the outputs */
    int order; /* ORDER_PARALLEL, ORDER_VEHICLE_FIRST or ORDER_TRACK_FIRST */
    double *x_end, *wheel, *rail, *step, *forces_n;
    double *coupling, *work; /* the Newton's, sized in the static start: n x w (w = 2 reach + 1 < n), or n x n */
};

DEFINE_FAIL(contact_fail, track_contact_t)

const char *track_contact_error(const track_contact_t *c) { return c->error; }

void hertz_default(hertz_t *h)
{
    *h = (hertz_t){.wheel_radius = 0.43, .rail_head_radius = 0.3, .youngs_modulus = 2.1e11, .poisson_ratio = 0.3,
                   .law = 0};
}

int hertz_coefficient(const hertz_t *h, double *coefficient, char *message, size_t size)
{
    const char *names[3] = {"wheel_radius", "rail_head_radius", "youngs_modulus"};
    const double values[3] = {h->wheel_radius, h->rail_head_radius, h->youngs_modulus};
    for (int i = 0; i < 3; ++i)
        if (!(isfinite(values[i]) && values[i] > 0)) {
            snprintf(message, size, "%s = %.17g is not allowed: must be a finite number > 0", names[i], values[i]);
            return -1;
        }
    if (!(0 <= h->poisson_ratio && h->poisson_ratio < 0.5)) {
        snprintf(message, size, "poisson_ratio = %.17g is not allowed: must lie in [0, 0.5)", h->poisson_ratio);
        return -1;
    }
    if (h->law != 0 && h->law != 1) {
        snprintf(message, size, "law = %d is not allowed: 0 (zhai) or 1 (paper-eq14)", h->law);
        return -1;
    }
    const double nu = h->poisson_ratio;
    const double per_wheel = h->law == 0 ? pow(4.57e-8 * pow(h->wheel_radius, -0.149), -1.5)
                                         : 2.0 * h->youngs_modulus / (3.0 * (1.0 - nu * nu)) *
                                               sqrt(sqrt(h->wheel_radius * h->rail_head_radius));
    *coefficient = 2 * per_wheel;
    return 0;
}

void track_contact_free(track_contact_t *c)
{
    if (!c)
        return;
    track_model_free(c->track);
    record_free(&c->record);
    double *arrays[] = {c->force, c->force_before, c->x_before, c->offset, c->table, c->x_end, c->wheel, c->rail,
                        c->coupling, c->step, c->work, c->forces_n};
    for (size_t i = 0; i < sizeof arrays / sizeof arrays[0]; ++i)
        free(arrays[i]);
    free(c);
}

track_contact_t *track_contact_create(const track_params_t *p, const hertz_t *h, ptrdiff_t n_contacts,
                                      const record_t *record, double speed, char *error, size_t error_size)
{
    track_contact_t *c = calloc(1, sizeof *c);
    if (!c) {
        snprintf(error, error_size, "out of memory");
        return NULL;
    }
    c->params = *p;
    c->m = n_contacts;
    c->reach = n_contacts - 1;
    c->speed = speed;
    int status = n_contacts >= 1 ? 0 : contact_fail(c, "n_contacts = %td is not allowed: must be at least 1", (index_t)n_contacts);
    if (!status && hertz_coefficient(h, &c->coefficient, c->error, sizeof c->error))
        status = -1;
    if (!status && !isfinite(speed))
        status = contact_fail(c, "irregularity_speed = %.17g m/s is not allowed: must be finite", speed);
    const size_t m = (size_t)(n_contacts > 0 ? n_contacts : 1);
    if (!status) {
        double **arrays[] = {&c->force, &c->force_before, &c->x_before, &c->offset, &c->x_end, &c->wheel, &c->step,
                             &c->forces_n};
        for (size_t i = 0; i < sizeof arrays / sizeof arrays[0]; ++i)
            status |= (*arrays[i] = calloc(m, sizeof(double))) == NULL;
        status |= (c->table = calloc(5 * m, sizeof(double))) == NULL;
        status |= (c->rail = calloc(5 * m, sizeof(double))) == NULL;
        if (status)
            status = contact_fail(c, "out of memory");
    }
    if (!status && record && record->n >= 2) { /* a copy, owned */
        c->record.x = malloc((size_t)record->n * sizeof(double));
        c->record.r = malloc((size_t)record->n * sizeof(double));
        if (!c->record.x || !c->record.r) {
            status = contact_fail(c, "out of memory");
        } else {
            memcpy(c->record.x, record->x, (size_t)record->n * sizeof(double));
            memcpy(c->record.r, record->r, (size_t)record->n * sizeof(double));
            c->record.n = record->n;
        }
    }
    if (status) {
        snprintf(error, error_size, "%s", c->error);
        track_contact_free(c);
        return NULL;
    }
    return c;
}

int track_contact_started(const track_contact_t *c) { return c->track != NULL; }
const track_model_t *track_contact_track(const track_contact_t *c) { return c->track; }
const double *track_contact_outputs(const track_contact_t *c) { return c->table; }

/* r under positions x (m of them) at time t (slave _r): 0 on a perfect rail; -1 outside the record */
static int irregularity(track_contact_t *c, const double *x, double t, double *r)
{
    for (index_t j = 0; j < c->m; ++j) {
        if (c->record.n == 0) {
            r[j] = 0.0;
            continue;
        }
        const double where = x[j] + c->speed * t;
        if (record_at(&c->record, where, &r[j]))
            return contact_fail(c, "contact[%td] at x = %.17g m is outside the irregularity record [%.17g, %.17g] m", j + 1,
                        where, c->record.x[0], c->record.x[c->record.n - 1]);
    }
    return 0;
}

void track_contact_set_order(track_contact_t *c, int order) { c->order = order; }

int track_contact_set_speed(track_contact_t *c, double speed)
{
    if (!isfinite(speed))
        return contact_fail(c, "speed = %.17g m/s is not allowed: must be finite", speed);
    c->wheel_speed = speed;
    return 0;
}

int track_contact_set_reach(track_contact_t *c, ptrdiff_t reach)
{
    if (reach < 0)
        return contact_fail(c, "compliance_reach = %td is not allowed: must be a whole number >= 0", reach);
    if (c->track)
        return contact_fail(c, "compliance_reach cannot change after the static start");
    c->reach = reach < c->m - 1 ? reach : c->m - 1;
    return 0;
}

/* The Newton's coupling width for n loaded wheelsets: 2 reach + 1 where narrower than n (band), else n */
static index_t coupling_width(const track_contact_t *c, index_t n)
{
    return 2 * c->reach + 1 < n ? 2 * c->reach + 1 : n;
}

/* the output table: forces, the committed rail z, vz, az at the contacts, r */
static void write_table(track_contact_t *c, const double *r)
{
    const index_t m = c->m;
    track_model_response(c->track, c->force, c->rail);
    /* track-first: the vehicle steps after this FMU and commits its step [t - dt, t] with the forces
     * it gets now, so it gets the forces at t (one step late), those of a parallel master */
    memcpy(c->table, c->order == ORDER_TRACK_FIRST ? c->force_before : c->force, m * sizeof(double));
    memcpy(c->table + m, c->rail, 3 * m * sizeof(double));
    memcpy(c->table + 4 * m, r, m * sizeof(double));
}

int track_contact_start(track_contact_t *c, double t, const double *x, const double *z, const double *static_load)
{
    const index_t m = c->m;
    index_t n = 0;
    while (n < m && static_load[n] > 0)
        ++n;
    for (index_t j = n; j < m; ++j)
        if (static_load[j] > 0 || !isfinite(static_load[j]))
            return contact_fail(c, "wheelset[%td].static_load = 0 before a loaded wheelset: connect wheelsets 1..n of the "
                           "vehicle, spare contacts last", n + 1);
    if (n == 0)
        return contact_fail(c, "no wheelset[i].static_load > 0: the static start needs the vehicle's loads");
    double x_min = x[0];
    for (index_t j = 0; j < n; ++j)
        x_min = fmin(x_min, x[j]);
    for (index_t j = 0; j < m; ++j) /* spare contacts ride with the rearmost wheelset */
        c->x_end[j] = j < n ? x[j] : x_min;
    double *r = c->step;
    if (irregularity(c, c->x_end, t, r))
        return -1;
    track_model_t *track = track_model_create(&c->params, m, c->x_end, c->error, sizeof c->error);
    if (!track)
        return -1;
    track_model_set_reach(track, c->reach); /* (reach >= 0) */
    const index_t w = coupling_width(c, n);
    double *coupling = calloc((size_t)(n * w), sizeof(double)), *work = calloc((size_t)(n * (w + 4)), sizeof(double));
    if (!coupling || !work) {
        free(coupling), free(work);
        track_model_free(track);
        return contact_fail(c, "out of memory");
    }
    free(c->coupling), free(c->work);
    c->coupling = coupling, c->work = work;
    if (track_model_static(track, static_load)) {
        contact_fail(c, "%s", track_model_error(track));
        track_model_free(track);
        return -1;
    }
    track_model_free(c->track);
    c->track = track;
    c->n = n;
    track_model_response(track, static_load, c->rail);
    for (index_t j = 0; j < n; ++j)
        c->offset[j] = ((pow(static_load[j] / c->coefficient, 2.0 / 3.0) + c->rail[j]) + r[j]) - z[j];
    memcpy(c->force, static_load, m * sizeof(double));
    memcpy(c->force_before, static_load, m * sizeof(double));
    memcpy(c->x_before, x, n * sizeof(double));
    c->stepped = 0;
    write_table(c, r);
    return 0;
}

int track_contact_step(track_contact_t *c, double t, double dt, const double *x, const double *z, const double *vz,
                       const double *az, const double *wheel_compliance)
{
    if (!c->track)
        return contact_fail(c, "step at t = %.17g s before the static start", t);
    const index_t m = c->m, n = c->n, b = c->reach, w = coupling_width(c, n);
    const double dt2 = dt * dt;
    double sum = 0.0;
    for (index_t j = 0; j < n; ++j)
        sum += ((x[j] + z[j]) + vz[j]) + az[j];
    if (wheel_compliance) /* the entries |j - k| <= reach: those the FMU has */
        for (index_t j = 0; j < m; ++j)
            for (index_t k = j - b > 0 ? j - b : 0; k < m && k <= j + b; ++k)
                sum += wheel_compliance[j * m + k];
    if (!isfinite(sum))
        return contact_fail(c, "a wheelset[i] input (x, z, vz, az or compliance[k]) is not finite");
    for (index_t j = 0; j < n; ++j) { /* the vehicle's outputs corrected to the last forces, then its end */
        if (c->order == ORDER_VEHICLE_FIRST) { /* the vehicle stepped first: its outputs are at t + dt, */
            c->wheel[j] = z[j], c->x_end[j] = x[j]; /* for the forces this FMU output last */
            continue;
        }
        double change = 0.0;
        if (wheel_compliance)
            for (index_t k = j - b > 0 ? j - b : 0; k < n && k <= j + b; ++k)
                change += wheel_compliance[j * m + k] * (c->force[k] - c->force_before[k]);
        const double zj = z[j] + change, vj = vz[j] + (2.0 / dt) * change, aj = az[j] + (4.0 / dt2) * change;
        c->wheel[j] = (zj + vj * dt) + (0.5 * dt2) * aj;
        /* constant speed: from the last two positions, or at the first step from the parameter */
        c->x_end[j] = c->stepped ? 2.0 * x[j] - c->x_before[j] : x[j] + c->wheel_speed * dt;
    }
    double x_min = c->x_end[0];
    for (index_t j = 0; j < n; ++j)
        x_min = fmin(x_min, c->x_end[j]);
    for (index_t j = n; j < m; ++j)
        c->x_end[j] = x_min;
    double r_end[m > 0 ? m : 1];
    if (irregularity(c, c->x_end, t + dt, r_end))
        return -1;
    if (track_model_predict(c->track, c->x_end, dt))
        return contact_fail(c, "%s", track_model_error(c->track));
    track_model_response(c->track, c->force, c->rail); /* the rail at the last forces */
    const double *compliance = track_model_compliance(c->track);
    double gap[m > 0 ? m : 1];
    for (index_t j = 0; j < n; ++j) { /* C_wheel - C_rail: band storage, (i, k) at i w + k - i + b, or dense */
        gap[j] = ((c->wheel[j] + c->offset[j]) - c->rail[j]) - r_end[j];
        double *row = w < n ? c->coupling + j * w - j + b : c->coupling + j * n;
        for (index_t k = j - b > 0 ? j - b : 0; k < n && k <= j + b; ++k)
            row[k] = (wheel_compliance ? wheel_compliance[j * m + k] : 0.0) - compliance[j * m + k];
    }
    memcpy(c->forces_n, c->force, n * sizeof(double));
    const index_t iterations =
        w < n ? contact_solve_band_c(n, b, c->coefficient, gap, c->coupling, c->force, c->forces_n, CONTACT_TOL,
                                     CONTACT_MAX_ITER, c->step, c->work)
              : contact_solve_c(n, c->coefficient, gap, c->coupling, c->force, c->forces_n, CONTACT_TOL,
                                CONTACT_MAX_ITER, c->step, c->work);
    if (iterations < 0)
        return contact_fail(c, iterations == -2 ? "contact Jacobian is singular"
                                        : "contact Newton did not converge in %d iterations", CONTACT_MAX_ITER);
    double *force_new = c->force_before; /* (the old force_before is not needed any more) */
    for (index_t j = 0; j < m; ++j)
        force_new[j] = j < n ? c->forces_n[j] : 0.0;
    if (track_model_commit(c->track, force_new))
        return contact_fail(c, "%s", track_model_error(c->track));
    c->force_before = c->force, c->force = force_new;
    memcpy(c->x_before, x, n * sizeof(double));
    c->stepped = 1;
    write_table(c, r_end);
    return 0;
}

/* -- state: [started, n, stepped, force (m), force_before (m), x_before (m), offset (m), table (5 m), then
 *            the track's state (track_model.h)] ------------------------------------------------ */

#define CONTACT_HEADER 3

size_t track_contact_state_size(const track_contact_t *c)
{
    return CONTACT_HEADER + 9 * (size_t)c->m + (c->track ? track_model_state_size(c->track) : 0);
}

void track_contact_get_state(const track_contact_t *c, double *s)
{
    const index_t m = c->m;
    s[0] = c->track != NULL, s[1] = (double)c->n, s[2] = c->stepped;
    double *at = s + CONTACT_HEADER;
    const double *parts[4] = {c->force, c->force_before, c->x_before, c->offset};
    for (int p = 0; p < 4; ++p, at += m)
        memcpy(at, parts[p], m * sizeof(double));
    memcpy(at, c->table, 5 * m * sizeof(double));
    if (c->track)
        track_model_get_state(c->track, at + 5 * m);
}

int track_contact_set_state(track_contact_t *c, const double *s)
{
    const index_t m = c->m;
    if ((s[0] != 0.0) != (c->track != NULL))
        return contact_fail(c, s[0] != 0.0 ? "a state saved after the static start cannot be restored before it"
                                           : "a state saved before the static start cannot be restored after it");
    if (c->track && track_model_set_state(c->track, s + CONTACT_HEADER + 9 * m))
        return contact_fail(c, "%s", track_model_error(c->track));
    c->n = (index_t)s[1], c->stepped = s[2] != 0.0;
    const double *at = s + CONTACT_HEADER;
    double *parts[4] = {c->force, c->force_before, c->x_before, c->offset};
    for (int p = 0; p < 4; ++p, at += m)
        memcpy(parts[p], at, m * sizeof(double));
    memcpy(c->table, at, 5 * m * sizeof(double));
    return 0;
}
