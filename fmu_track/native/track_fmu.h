/* What both track FMUs' model.c share (track/, track_contact/), after model.h and the model's .c:
 *
 * add_track_parameters: n_contacts and the track's parameters (TRACK_PARAMS), their first
 * variables.
 *
 * The FMI layer's heap-state hooks (orchestrator/fmus/native/model.h, MODEL_HAS_HEAP) for a track
 * model.c whose ModelData holds its model behind `model` (NULL before initialisation):
 * DEFINE_HEAP_STATE(type, prefix) defines model_state_size, model_get_state and model_set_state
 * over prefix##_state_size, prefix##_get_state, prefix##_set_state (0 or -1) and prefix##_error.
 * A state of another size (another window, or saved before the static start) is refused. */
#ifndef VTIM_NATIVE_TRACK_FMU_H
#define VTIM_NATIVE_TRACK_FMU_H
#include <stdio.h>

static void add_track_parameters(Variable *t, int *n, size_t n_contacts_offset, size_t params_offset)
{
    model_add_variable(t, n, "n_contacts", TYPE_INTEGER, CAUSALITY_CALCULATED_PARAMETER, n_contacts_offset);
    for (int k = 0; k < TRACK_N_PARAMS; ++k)
        model_add_variable(t, n, TRACK_PARAMS[k].name, TRACK_PARAMS[k].kind == 'b' ? TYPE_BOOLEAN : TYPE_REAL,
                           CAUSALITY_PARAMETER, params_offset + TRACK_PARAMS[k].offset);
}

#define DEFINE_HEAP_STATE(type, prefix)                                                                              \
    size_t model_state_size(const ModelData *m) { return m->model ? prefix##_state_size(m->model) : 0; }             \
                                                                                                                     \
    void model_get_state(const ModelData *m, double *state)                                                          \
    {                                                                                                                \
        if (m->model)                                                                                                \
            prefix##_get_state(m->model, state);                                                                     \
    }                                                                                                                \
                                                                                                                     \
    int model_set_state(ModelData *m, const ModelData *saved, const double *state, size_t n, char *message,         \
                        size_t size)                                                                                 \
    {                                                                                                                \
        type *own = m->model;                                                                                        \
        if (n && (!own || n != prefix##_state_size(own))) {                                                          \
            snprintf(message, size, "a state of another track window (%zu values; this one has %zu)", n,            \
                     own ? prefix##_state_size(own) : (size_t)0);                                                    \
            return 1;                                                                                                \
        }                                                                                                            \
        if (n && prefix##_set_state(own, state) != 0) {                                                              \
            snprintf(message, size, "%s", prefix##_error(own));                                                      \
            return 1;                                                                                                \
        }                                                                                                            \
        *m = *saved;                                                                                                 \
        m->model = own;                                                                                              \
        return 0;                                                                                                    \
    }

#endif
