/* The track with contact as a plain C model (no Python): fmu_track/vtim_track_contact_slave.py's
 * arithmetic over track_model.h, contact_core.h (the Hertz Newton) and record.h (the rail
 * irregularity), for a native track-with-contact FMU's thin model.c.
 *
 *   track_contact_t *c = track_contact_create(&params, &hertz, n_contacts, record, speed, error, size);
 *   track_contact_start(c, t, x, z, static_load);    the static start (first n wheelsets loaded)
 *   loop: track_contact_step(c, t, dt, x, z, vz, az, wheel_compliance);
 *         track_contact_outputs(c)                   force, rail z, vz, az, irregularity (5 x n_contacts)
 *
 * Inputs are the vehicle's outputs at t (arrays of n_contacts; wheel_compliance n_contacts^2, row-
 * major, NULL for none; only its entries |i - k| <= the reach are read). Failing calls return -1
 * with a message in track_contact_error(c). */
#ifndef VTIM_TRACK_CONTACT_H
#define VTIM_TRACK_CONTACT_H
#include "record.h"
#include "track_model.h"

/* fmu_track/contact.py Hertz, two wheels per wheelset; law 0: Zhai's G of the wheel radius, 1: the
 * paper's eq. 14 */
typedef struct {
    double wheel_radius, rail_head_radius, youngs_modulus, poisson_ratio;
    int law;
} hertz_t;

typedef struct track_contact track_contact_t;

void hertz_default(hertz_t *h);
/* F = coefficient delta^(3/2) per wheelset (N/m^1.5); -1 with a message naming a bad parameter */
int hertz_coefficient(const hertz_t *h, double *coefficient, char *message, size_t size);

/* record: the rail irregularity (copied; NULL: a perfect rail); speed (m/s): the record moves
 * under the wheels at it (fixed-point runs), r(x + speed t) */
track_contact_t *track_contact_create(const track_params_t *p, const hertz_t *h, ptrdiff_t n_contacts,
                                      const record_t *record, double speed, char *error, size_t error_size);
void track_contact_free(track_contact_t *c);
/* How the master steps the two FMUs (the twin's master_order): both from the same values (parallel),
 * or sequentially, the vehicle or the track first */
enum { ORDER_PARALLEL, ORDER_VEHICLE_FIRST, ORDER_TRACK_FIRST };
void track_contact_set_order(track_contact_t *c, int order);
/* The vehicle's speed (m/s, the twin's speed): the first step, which has no earlier position,
 * predicts the wheels at x + speed dt (later steps: 2 x - x_before). Default 0; -1 with the
 * message set for a non-finite speed. */
int track_contact_set_speed(track_contact_t *c, double speed);
/* Keep only the compliance entries |i - k| <= reach, of the vehicle and of the track (at most
 * n_contacts - 1: all, the default), as the twin's compliance_reach; where 2 reach + 1 < n the
 * contact Newton is the band LU (contact_core.h), O(n reach^2) a step. Before the static start;
 * -1 with the message set for a reach < 0 or after it. */
int track_contact_set_reach(track_contact_t *c, ptrdiff_t reach);
const char *track_contact_error(const track_contact_t *c);
int track_contact_start(track_contact_t *c, double t, const double *x, const double *z, const double *static_load);
int track_contact_started(const track_contact_t *c);
int track_contact_step(track_contact_t *c, double t, double dt, const double *x, const double *z, const double *vz,
                       const double *az, const double *wheel_compliance);
/* force, rail z, vz, az, irregularity under each contact (5 x n_contacts, rows) */
const double *track_contact_outputs(const track_contact_t *c);
const track_model_t *track_contact_track(const track_contact_t *c);

/* The whole state as a flat array of track_contact_state_size doubles (the track's included once
 * started); set_state refuses a state saved on the other side of the static start, or of
 * another track window (the track's own check). */
size_t track_contact_state_size(const track_contact_t *c);
void track_contact_get_state(const track_contact_t *c, double *state);
int track_contact_set_state(track_contact_t *c, const double *state);

#endif
