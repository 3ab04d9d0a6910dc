/* The version-neutral core of vtim's FMI layers (fmi2.c, fmi3.c): what an instance does whatever
 * the FMI version, over model.h and fmu_state.h. Each layer keeps only its version's signatures,
 * its callbacks and its variable table (FMI 2.0 scalars, FMI 3.0 arrays), and calls these.
 *
 * An instance of either layer starts with a Core: its name, resources, logging, allocator and
 * Snapshot, and `emit`, the layer's way of handing a message to its logger callback. The status
 * codes are FMI's own: OK 0, Warning 1, Discard 2, Error 3 in FMI 2.0 and 3.0 alike (each layer
 * checks that at compile time). Included by one layer per binary; everything is static. */
#ifndef VTIM_NATIVE_FMI_COMMON_H
#define VTIM_NATIVE_FMI_COMMON_H
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmu_state.h"

enum { STATUS_OK = 0, STATUS_WARNING = 1, STATUS_DISCARD = 2, STATUS_ERROR = 3 };

typedef struct Core Core;
struct Core {
    char *name;
    char *resources;                      /* a file: URI, or "" */
    int logging;                          /* loggingOn: messages below warning are logged too */
    void *(*allocate)(size_t, size_t);    /* calloc's signature: the instance's memory and its FMU states */
    void (*release)(void *);
    void (*emit)(const Core *c, int status, const char *category, const char *message); /* to the logger */
    Snapshot now;
};

/* Log a message of `status` (printf's `fmt`) through the layer's logger; `c` may be NULL. */
static void core_log(const Core *c, int status, const char *fmt, ...)
{
    if (!c || !c->emit || (status < STATUS_WARNING && !c->logging))
        return;
    char message[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    c->emit(c, status, "logStatusError", message);
}

#define CORE_ERROR(c, ...) core_log((const Core *)(c), STATUS_ERROR, __VA_ARGS__)

/* The instance, if `allowed` holds its phase; else an error is logged. */
static Core *core_checked(void *instance, const char *function, int allowed)
{
    Core *c = (Core *)instance;
    if (!c)
        return NULL;
    if (!(c->now.phase & allowed)) {
        CORE_ERROR(c, "%s is not allowed in %s", function, phase_name(c->now.phase));
        return NULL;
    }
    return c;
}

/* ---------------------------------------------------------------------------------------------
 * Instantiation and the life cycle
 * ------------------------------------------------------------------------------------------- */
/* Whether `name` is an instance name and `token` (the GUID, or the instantiation token: `what`)
 * is this binary's; else an error is logged through `c` (a stand-in with the logger only). */
static int core_name_given(const Core *c, const char *function, const char *name)
{
    if (!name || !*name)
        CORE_ERROR(c, "%s: an instance name is required", function);
    return name && *name;
}

static int core_token_matches(const Core *c, const char *function, const char *what, const char *token)
{
    if (!token || strcmp(token, MODEL_GUID) != 0)
        CORE_ERROR(c, "%s: %s %s does not match this binary's %s", function, what, token ? token : "(null)", MODEL_GUID);
    return token && strcmp(token, MODEL_GUID) == 0;
}

/* Start the new instance `c` (its allocate, release, emit and logging set): its own copies of
 * `name` and of `prefix` + `resources`, the model's defaults, phase instantiated. 0, or -1 with
 * nothing kept (out of memory, logged). */
static int core_start(Core *c, const char *function, const char *name, const char *prefix, const char *resources)
{
    if (!resources)
        resources = "";
    const size_t where = strlen(prefix) + strlen(resources) + 1;
    c->name = c->allocate(strlen(name) + 1, 1);
    c->resources = c->allocate(where, 1);
    if (!c->name || !c->resources) {
        if (c->name) c->release(c->name);
        if (c->resources) c->release(c->resources);
        c->name = (char *)name; /* (for the message; not a copy of c: its ModelData can be megabytes) */
        CORE_ERROR(c, "%s: out of memory", function);
        return -1;
    }
    strcpy(c->name, name);
    snprintf(c->resources, where, "%s%s", prefix, resources);
    model_defaults(&c->now.data);
    c->now.phase = STATE_INSTANTIATED;
    c->now.stale = MODEL_ALL_BLOCKS;
    return 0;
}

/* Free the instance `c` (the Core at its start) and all it holds. */
static void core_free(Core *c)
{
    if (!c)
        return;
    void (*release)(void *) = c->release;
    model_free(&c->now.data);
    release(c->name);
    release(c->resources);
    release(c);
}

/* `function` moves the instance from a phase in `allowed` to `to`. */
static int core_move(void *instance, const char *function, int allowed, Phase to)
{
    Core *c = core_checked(instance, function, allowed);
    if (!c)
        return STATUS_ERROR;
    c->now.phase = to;
    return STATUS_OK;
}

/* Initialise the model from its parameters and enter step mode; a bad parameter is an error
 * with the model's message. */
static int core_exit_initialization(void *instance, const char *function)
{
    Core *c = core_checked(instance, function, STATE_INITIALIZATION);
    if (!c)
        return STATUS_ERROR;
    char message[512] = "";
    if (model_initialize(&c->now.data, c->resources, message, sizeof message) != 0) {
        CORE_ERROR(c, "invalid parameter: %s", message);
        return STATUS_ERROR;
    }
    c->now.stale = MODEL_ALL_BLOCKS;
    c->now.phase = STATE_STEPPING;
    return STATUS_OK;
}

static int core_reset(void *instance, const char *function)
{
    Core *c = core_checked(instance, function, ANY_STATE);
    if (!c)
        return STATUS_ERROR;
    snapshot_reset(&c->now);
    return STATUS_OK;
}

/* One communication step [t, t + h] of the checked instance `c`: a step size that is not finite
 * and > 0 or a step the model refuses is a discard, with the state as before. */
static int core_do_step(Core *c, double t, double h)
{
    if (!(h > 0.0 && h < INFINITY) || !isfinite(t)) {
        CORE_ERROR(c, "doStep at t = %.17g s: step size %.17g s is not allowed; it must be finite and > 0 (and t finite)",
                   t, h);
        return STATUS_DISCARD;
    }
    char message[512] = "";
    if (model_do_step(&c->now.data, t, h, message, sizeof message) != 0) {
        CORE_ERROR(c, "doStep at t = %.17g s refused: %s", t, message);
        return STATUS_DISCARD;
    }
    c->now.stale = MODEL_ALL_BLOCKS;
    return STATUS_OK;
}

/* ---------------------------------------------------------------------------------------------
 * Getting and setting values: the checks of each variable, whatever the table
 * ------------------------------------------------------------------------------------------- */
/* Whether value reference `vr` is one of the `n` of the table; else an error is logged. */
static int core_known(const Core *c, const char *function, unsigned vr, int n)
{
    if (vr >= (unsigned)n)
        CORE_ERROR(c, "%s: value reference %u is not allowed; this FMU has 0 .. %d", function, vr, n - 1);
    return vr < (unsigned)n;
}

/* Whether the variable `name` (value reference `vr`) of `type` is of the `wanted` type; else an
 * error is logged, with the type as the FMI version calls it (`type_name`). */
static int core_typed(const Core *c, const char *function, unsigned vr, const char *name, VariableType type,
                      VariableType wanted, const char *(*type_name)(VariableType))
{
    if (type != wanted)
        CORE_ERROR(c, "%s: %s (value reference %u) is a %s variable", function, name, vr, type_name(type));
    return type == wanted;
}

/* Whether the variable `name` of `causality` may be set now; else an error is logged. */
static int core_settable(const Core *c, const char *function, const char *name, Causality causality)
{
    const char *why = causality == CAUSALITY_CALCULATED_PARAMETER ? "it is a calculated parameter"
                    : causality == CAUSALITY_OUTPUT ? "it is an output"
                    : causality == CAUSALITY_PARAMETER && !(c->now.phase & (STATE_INSTANTIATED | STATE_INITIALIZATION))
                        ? "it is a parameter, settable only before initialisation ends"
                    : c->now.phase == STATE_TERMINATED ? "the FMU is terminated" : NULL;
    if (why)
        CORE_ERROR(c, "%s: %s cannot be set: %s", function, name, why);
    return why == NULL;
}

/* After the checks of a get (setting 0) or a set (1): a set makes all outputs stale; a get of
 * variables in `blocks` first calculates those of them that are (direct feedthrough). */
static void core_accessed(Core *c, int setting, unsigned blocks)
{
    if (setting)
        c->now.stale = MODEL_ALL_BLOCKS;
    else if ((c->now.stale & blocks) && c->now.phase != STATE_INSTANTIATED) {
        model_calculate_blocks(&c->now.data, c->now.stale & blocks);
        c->now.stale &= ~blocks;
    }
}

/* Whether the `n` strings `values` fit a String variable; else an error is logged (checked
 * before anything is set: a refused call changes nothing). */
static int core_strings_fit(const Core *c, const char *function, const char *const values[], size_t n)
{
    for (size_t i = 0; values && i < n; ++i)
        if (!values[i] || strlen(values[i]) >= STRING_SIZE) {
            CORE_ERROR(c, "%s: value %zu is not allowed: %s; at most %d characters", function, i,
                       values[i] ? "too long" : "NULL", STRING_SIZE - 1);
            return 0;
        }
    return 1;
}

/* ---------------------------------------------------------------------------------------------
 * FMU state: a copy of the Snapshot and the model's heap part (bit for bit)
 * ------------------------------------------------------------------------------------------- */
static int core_get_state(void *instance, const char *function, void **state)
{
    Core *c = core_checked(instance, function, ANY_STATE);
    if (!c || !state)
        return STATUS_ERROR;
    State *s = state_of(&c->now, c->allocate);
    if (!s) {
        CORE_ERROR(c, "%s: out of memory", function);
        return STATUS_ERROR;
    }
    if (*state)
        c->release(*state);
    *state = s;
    return STATUS_OK;
}

static int core_set_state(void *instance, const char *function, const void *state)
{
    Core *c = core_checked(instance, function, ANY_STATE);
    if (!c)
        return STATUS_ERROR;
    if (!state) {
        CORE_ERROR(c, "%s: the state is NULL", function);
        return STATUS_ERROR;
    }
    char message[512] = "";
    if (state_restore(&c->now, state, message, sizeof message) != 0) {
        CORE_ERROR(c, "%s refused: %s", function, message);
        return STATUS_ERROR;
    }
    return STATUS_OK;
}

static int core_free_state(void *instance, const char *function, void **state)
{
    Core *c = core_checked(instance, function, ANY_STATE);
    if (!c || !state)
        return STATUS_ERROR;
    if (*state)
        c->release(*state);
    *state = NULL;
    return STATUS_OK;
}

static int core_serialized_size(void *instance, const char *function, const void *state, size_t *size)
{
    if (!core_checked(instance, function, ANY_STATE) || !state || !size)
        return STATUS_ERROR;
    *size = serial_size(state);
    return STATUS_OK;
}

static int core_serialize(void *instance, const char *function, const void *state, unsigned char *data, size_t size)
{
    Core *c = core_checked(instance, function, ANY_STATE);
    if (!c || !state || !data)
        return STATUS_ERROR;
    const State *s = state;
    if (size < serial_size(s)) {
        CORE_ERROR(c, "%s: %zu bytes given; %zu are required", function, size, serial_size(s));
        return STATUS_ERROR;
    }
    state_serialize(s, data);
    return STATUS_OK;
}

static int core_deserialize(void *instance, const char *function, const unsigned char *data, size_t size, void **state)
{
    Core *c = core_checked(instance, function, ANY_STATE);
    if (!c || !data || !state)
        return STATUS_ERROR;
    int refused;
    State *s = state_deserialize(data, size, c->allocate, &refused);
    if (!s) {
        if (refused)
            CORE_ERROR(c, "%s: %zu bytes are not a serialised state of %s", function, size, MODEL_IDENTIFIER);
        else
            CORE_ERROR(c, "%s: out of memory", function);
        return STATUS_ERROR;
    }
    if (*state)
        c->release(*state);
    *state = s;
    return STATUS_OK;
}

#endif
