/* The slab track as a plain C model (no Python): the set-up that fmu_track/model.py SlabTrack does
 * in numpy and scipy (assembly, banded Cholesky factor, K_eff^-1 rows of the rail DOFs, the
 * Newmark and generalised-alpha operators, the absorbing ends, the CCM window shifts, the static
 * start) done in C, over the stepping of fmu_track/track_core.h, which it includes and does not
 * copy. A native FMU wraps it with a thin model.c (docs/native-track.md).
 *
 * Life of a model (the same as a track FMU's, fmu_track/vtim_track_slave.py):
 *
 *   track_params_t p;  track_params_default(&p);  ...set parameters...
 *   track_model_t *t = track_model_create(&p, m, x, error, sizeof error);  (NULL: error says why)
 *   track_model_static(t, F);                    the static start under forces F (N), at x
 *   loop: track_model_step(t, F, x, dt);         commit the pending step with F, predict to x
 *         track_model_response(t, F, out);       outputs for the forces now set
 *         track_model_compliance(t);             dz_j/dF_k (m/N), m x m
 *   track_model_free(t);
 *
 * Every function that can fail returns 0 on success, else -1 with nothing changed and a one-line
 * message (naming the value, what is allowed) in track_model_error(t). Units: SI (m, s, kg, N).
 */
#ifndef VTIM_TRACK_MODEL_H
#define VTIM_TRACK_MODEL_H
#include <stddef.h>

/* the parameters of fmu_track/parameters.py TrackParams, MeshParams and WindowParams, same names,
 * same units; booleans as int (0/1) */
typedef struct {
    double rail_E, rail_I, rail_mass, fastener_spacing, pad_stiffness, pad_damping, slab_pitch, slab_E, slab_I,
        slab_mass, mortar_stiffness, mortar_damping, csl_E, csl_I, csl_mass, subgrade_stiffness, subgrade_damping,
        joint_gap, joint_stiffness, joint_damping, joint_bending_stiffness, fastener_offset;
    int continuous_slab, rigid_slab;
    double element_length, rho_infinity;
    double cycle_length, buffer_length;
    int cyclic;
    double fixed_track_length, absorbing_fraction, absorbing_damping;
    int absorbing_by_mass;
} track_params_t;

/* name, offset and kind of every parameter, for an FMU's variable table (kind 'r' double, 'b' int) */
typedef struct {
    const char *name;
    size_t offset;
    char kind;
} track_param_info_t;
extern const track_param_info_t TRACK_PARAMS[];
extern const int TRACK_N_PARAMS;

typedef struct track_model track_model_t;

void track_params_default(track_params_t *p);

/* Check the parameters, place the window over the m contacts at x (m) and assemble M, C, K with
 * the absorbing ends; factorise K for the static start. NULL with a message in `error` if a
 * parameter or a position is not allowed (or memory runs out). */
track_model_t *track_model_create(const track_params_t *p, ptrdiff_t m, const double *x, char *error,
                                  size_t error_size);
void track_model_free(track_model_t *t);
/* Keep only the compliance entries |j - k| <= reach (at most m - 1: all, the default); the others
 * are zero and the rail response uses only those kept (docs/model.md "Sparse compliance"). 0, or
 * -1 with the message set for a reach < 0. */
int track_model_set_reach(track_model_t *t, ptrdiff_t reach);
const char *track_model_error(const track_model_t *t);

/* Static equilibrium K u = sum_j F_j S_j^T at the contacts' current positions; no step pending after. */
int track_model_static(track_model_t *t, const double *F);
/* Build the step operators for dt (s): K_eff and its factor, the K_eff^-1 rows of the rail DOFs.
 * track_model_predict does it when dt changes by more than 1e-9 of itself; call it at set-up to
 * take that time there. */
int track_model_prepare(track_model_t *t, double dt);
/* The free response of one step of dt to contact positions x (shifting the window by the cycle
 * length where the rearmost contact is L + N past its start); a step is then pending. */
int track_model_predict(track_model_t *t, const double *x, double dt);
/* Accept the pending step with end-of-step forces F (N, downward). */
int track_model_commit(track_model_t *t, const double *F);
/* A feedthrough FMU's doStep: commit the pending step (if any) with F, then predict to x. */
int track_model_step(track_model_t *t, const double *F, const double *x, double dt);
int track_model_pending(const track_model_t *t);

/* Rail z, vz, az, slab z, CSL z (5 m, rows of m; a rigid slab's last two rows are zero) at the
 * contacts: at the end of the pending step for forces F, else of the committed state (F unused). */
void track_model_response(const track_model_t *t, const double *F, double *out);
/* Its first `rows` only (3: the rail's z, vz, az; 5: all), the same bits: the slab and CSL rows of
 * a pending step cost O(m^2) gain entries, the rail rows O(m reach). */
void track_model_response_rows(const track_model_t *t, const double *F, int rows, double *out);
/* dz_j/dF_k (m/N), m x m row-major, of the pending step (zeros if none) */
const double *track_model_compliance(const track_model_t *t);

/* The whole state (what a restored model needs to step bit for bit as the original): a flat
 * array of track_model_state_size doubles. set_state refuses an array of another model. */
size_t track_model_state_size(const track_model_t *t);
void track_model_get_state(const track_model_t *t, double *state);
int track_model_set_state(track_model_t *t, const double *state);

/* -- inspection (tests, outputs) ----------------------------------------------------------- */
ptrdiff_t track_model_n_dof(const track_model_t *t);
ptrdiff_t track_model_n_rail(const track_model_t *t);
ptrdiff_t track_model_n_elements(const track_model_t *t);
double track_model_x0(const track_model_t *t);
double track_model_time(const track_model_t *t);
ptrdiff_t track_model_shifts(const track_model_t *t);
/* kd, and the kd + 1 upper diagonals band[k n + i] = A[i, i + k] of A = 'M', 'C', 'K' or 'E'
 * (K_eff of the prepared step); into `out` if given ((kd + 1) n doubles). -1 if not there. */
ptrdiff_t track_model_band(const track_model_t *t, char which, double *out);
/* The Cholesky factor U (A = U^T U) of 'K' (static) or 'E' (K_eff) in LAPACK dpbtrf's upper
 * band storage, out[(kd + i - j) n + j] = U[i, j]; its kd (-1 if not there). */
ptrdiff_t track_model_factor(const track_model_t *t, char which, double *out);
/* the K_eff^-1 rows of the rail DOFs into out (n_rail x n, zero beyond each row's support);
 * after prepare only */
void track_model_gain_rows(const track_model_t *t, double *out);

#endif
