/* What the FMI 2.0 and FMI 3.0 layers (fmi2.c, fmi3.c) share, over model.h: the phases of an
 * instance, its FMU state as a copy of ModelData (and the model's heap part), and that state's
 * serialised frame. A state has the same layout in both: ModelData does not depend on the FMI
 * version. Included by one layer per binary; everything is static. */
#ifndef VTIM_NATIVE_FMU_STATE_H
#define VTIM_NATIVE_FMU_STATE_H
#include <string.h>

#include "model.h"

typedef enum { STATE_INSTANTIATED = 1, STATE_INITIALIZATION = 2, STATE_STEPPING = 4, STATE_TERMINATED = 8 } Phase;
#define ANY_STATE (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEPPING | STATE_TERMINATED)
#define READABLE (STATE_INITIALIZATION | STATE_STEPPING | STATE_TERMINATED)
#define SETTABLE_IN (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEPPING)

static const char *phase_name(Phase p)
{
    return p == STATE_INSTANTIATED ? "instantiated" : p == STATE_INITIALIZATION ? "initialization mode"
         : p == STATE_STEPPING ? "step mode" : "terminated";
}

typedef struct {
    Phase phase;
    unsigned stale;  /* the output blocks not calculated since an input changed (model.h) */
    ModelData data;
} Snapshot;         /* the instance's own part of an FMU state */

typedef struct {
    Snapshot now;
    size_t n_heap;   /* doubles of the model's heap part that follow */
    double heap[];
} State;            /* an FMU state */

#ifndef MODEL_HAS_HEAP /* the defaults of model.h for a model held in ModelData alone */
static void model_free(ModelData *m) { (void)m; }
static size_t model_state_size(const ModelData *m) { (void)m; return 0; }
static void model_get_state(const ModelData *m, double *state) { (void)m; (void)state; }
static int model_set_state(ModelData *m, const ModelData *saved, const double *state, size_t n, char *message,
                           size_t size)
{
    (void)state; (void)n; (void)message; (void)size;
    *m = *saved;
    return 0;
}
#endif
#ifndef MODEL_HAS_BLOCKS /* one block: every output */
static void model_calculate_blocks(ModelData *m, unsigned blocks) { (void)blocks; model_calculate(m); }
#endif

/* The instance as after instantiation: defaults, nothing on the heap (fmi2Reset, fmi3Reset). */
static void snapshot_reset(Snapshot *now)
{
    model_free(&now->data);
    memset(now, 0, sizeof *now);
    model_defaults(&now->data);
    now->phase = STATE_INSTANTIATED;
    now->stale = MODEL_ALL_BLOCKS;
}

/* A new State of `now` from `allocate` (calloc's signature), or NULL. */
static State *state_of(const Snapshot *now, void *(*allocate)(size_t, size_t))
{
    const size_t n = model_state_size(&now->data);
    State *s = allocate(1, sizeof(State) + n * sizeof(double));
    if (s) {
        s->now = *now;
        s->n_heap = n;
        model_get_state(&now->data, s->heap);
    }
    return s;
}

/* Make `now` the saved state `s`, keeping now's own heap handle; 0, or a message. */
static int state_restore(Snapshot *now, const State *s, char *message, size_t size)
{
    if (model_set_state(&now->data, &s->now.data, s->heap, s->n_heap, message, size) != 0)
        return 1;
    now->phase = s->now.phase;
    now->stale = s->now.stale;
    return 0;
}

#define SERIAL_MAGIC 0x766d6974u /* "vtim" */
typedef struct { unsigned magic; unsigned size; char identifier[32]; } SerialHeader;

static size_t serial_size(const State *s) { return sizeof(SerialHeader) + sizeof(State) + s->n_heap * sizeof(double); }

/* Write `s` framed by its header to `data` (room for serial_size(s) bytes). */
static void state_serialize(const State *s, unsigned char *data)
{
    SerialHeader h = {SERIAL_MAGIC, (unsigned)sizeof(State), {0}};
    strncpy(h.identifier, MODEL_IDENTIFIER, sizeof h.identifier - 1);
    memcpy(data, &h, sizeof h);
    memcpy(data + sizeof h, s, serial_size(s) - sizeof h);
}

/* A State copied from serialised `data` of `size` bytes with `allocate`; NULL where they are
 * not a serialised state of this model and size (*refused = 1) or memory is out (*refused = 0). */
static State *state_deserialize(const unsigned char *data, size_t size, void *(*allocate)(size_t, size_t),
                                int *refused)
{
    SerialHeader h;
    State head;
    const int framed = size >= sizeof h + sizeof head;
    if (framed) {
        memcpy(&h, data, sizeof h);
        memcpy(&head, data + sizeof h, sizeof head);
    }
    *refused = !framed || h.magic != SERIAL_MAGIC || h.size != sizeof(State)
               || strncmp(h.identifier, MODEL_IDENTIFIER, sizeof h.identifier - 1) != 0 || size != serial_size(&head);
    State *s = *refused ? NULL : allocate(1, size - sizeof h);
    if (s)
        memcpy(s, data + sizeof h, size - sizeof h);
    return s;
}

#endif
