/* The FMI 3.0 co-simulation layer of vtim's native FMUs: every fmi3 function, once, over the
 * same model interface (model.h) and version-neutral core (fmi_common.h) as the FMI 2.0 layer
 * fmi2.c; here are FMI 3.0's signatures, its callbacks and its arrays. Compiled together with one model.c;
 * MODEL_GUID comes from the builder (orchestrator/fmus/native_build.py), which writes it into
 * modelDescription.xml as the instantiationToken.
 *
 * Arrays (FMI 3.0 §2.4.7.1): the model's scalar variables `a[i].b` and `a[i].b[k]` are grouped
 * into one 1-D array `a.b` and one 2-D array `a.b` (the compliance matrix), row-major, when their
 * indices fill a rectangle; the rest stay scalars. The grouping is done here, once, by
 * fmi3_variables(); the builder reads it back (vtim_variable3) to write the description.
 * Value reference = index in that table.
 *
 * The guarantees are fmi2.c's: the state machine (FMI 3.0 §5.3, co-simulation without event
 * mode), checked sets, fmi3Error for a bad parameter at initialisation with the model's message,
 * fmi3Discard for a refused step with the state as before, FMU states that are copies of
 * ModelData (and the model's heap part) and round-trip bit for bit. No Python.h.
 */
#include <stdlib.h>

#include "fmi3Functions.h"
#include "fmi_common.h"

#ifndef MODEL_GUID
#error "MODEL_GUID must be defined by the builder"
#endif


/* ---------------------------------------------------------------------------------------------
 * The FMI 3.0 variables: scalars of model.h grouped into arrays
 * ------------------------------------------------------------------------------------------- */
typedef struct {
    char name[48];      /* the array's name: the scalar name without its [index] parts */
    VariableType type;
    Causality causality;
    int n_dims;         /* 0 (a scalar), 1 or 2 */
    int dims[2];
    int origin[2];      /* the first index of each dimension in the scalar names */
    int first;          /* its elements are scalars element[first .. first + count) */
    unsigned blocks;    /* the output blocks of its elements (model.h) */
} Array;

typedef struct {
    int n_scalars, n_arrays;
    Variable scalars[MAX_VARIABLES];
    Array arrays[MAX_VARIABLES];
    int element[MAX_VARIABLES];
} Table;

/* `name` without its [digits] parts into `base`; its indices into `index`; their number. */
static int split_name(const char *name, char base[48], int index[2])
{
    int n = 0;
    size_t k = 0;
    for (const char *p = name; *p && k + 1 < 48; ++p) {
        if (*p == '[' && p[1] >= '0' && p[1] <= '9') {
            char *end;
            long i = strtol(p + 1, &end, 10);
            if (*end == ']' && n < 2) {
                index[n++] = (int)i;
                p = end;
                continue;
            }
            if (*end == ']')
                return -1; /* three indices: not grouped */
        }
        base[k++] = *p;
    }
    base[k] = '\0';
    return n;
}

static int count_of(const Array *a) { return a->n_dims == 0 ? 1 : a->n_dims == 1 ? a->dims[0] : a->dims[0] * a->dims[1]; }

/* Try to make scalars [from, n) named like `base` with `dims` indices into one array; not where a
 * scalar is named `base` itself (the train's carbody.z, the lead car's, beside carbody[k].z). */
static int group(Table *t, int from, const char *base, int n_index, int used[], int *next)
{
    for (int s = 0; s < t->n_scalars; ++s)
        if (strcmp(t->scalars[s].name, base) == 0)
            return 0;
    Array a = {.type = t->scalars[from].type, .causality = t->scalars[from].causality, .n_dims = n_index};
    snprintf(a.name, sizeof a.name, "%s", base);
    int lo[2] = {1 << 30, 1 << 30}, hi[2] = {-1, -1}, members = 0;
    char other[48];
    int index[2];
    for (int s = 0; s < t->n_scalars; ++s) {
        if (split_name(t->scalars[s].name, other, index) != n_index || strcmp(other, base) != 0)
            continue;
        if (used[s]) /* a scalar of `base` placed already: its rest is no array either (the last rows of
                      * a banded matrix alone would be a rectangle) */
            return 0;
        if (t->scalars[s].type != a.type || t->scalars[s].causality != a.causality)
            return 0;
        for (int d = 0; d < n_index; ++d) {
            lo[d] = index[d] < lo[d] ? index[d] : lo[d];
            hi[d] = index[d] > hi[d] ? index[d] : hi[d];
        }
        ++members;
    }
    for (int d = 0; d < n_index; ++d) {
        a.origin[d] = lo[d];
        a.dims[d] = hi[d] - lo[d] + 1;
    }
    if (members != count_of(&a))
        return 0; /* not a full rectangle (a sparse compliance): scalars */
    a.first = *next;
    for (int k = 0; k < members; ++k)
        t->element[a.first + k] = -1;
    for (int s = 0; s < t->n_scalars; ++s) {
        if (used[s] || split_name(t->scalars[s].name, other, index) != n_index || strcmp(other, base) != 0)
            continue;
        int at = index[0] - lo[0];
        if (n_index == 2)
            at = at * a.dims[1] + index[1] - lo[1];
        if (t->element[a.first + at] != -1)
            return 0; /* the same element twice */
        t->element[a.first + at] = s;
        a.blocks |= t->scalars[s].blocks;
    }
    for (int k = 0; k < members; ++k)
        used[t->element[a.first + k]] = 1;
    *next += members;
    t->arrays[t->n_arrays++] = a;
    return 1;
}

/* Fill `t` from the model's scalar table, in the order of each array's first element. */
static void fmi3_variables(Table *t)
{
    t->n_scalars = model_variables(t->scalars);
    t->n_arrays = 0;
    int used[MAX_VARIABLES] = {0}, next = 0, index[2];
    char base[48];
    for (int s = 0; s < t->n_scalars; ++s) {
        if (used[s])
            continue;
        int n_index = split_name(t->scalars[s].name, base, index);
        if (n_index > 0 && group(t, s, base, n_index, used, &next))
            continue;
        Array a = {.type = t->scalars[s].type, .causality = t->scalars[s].causality, .first = next,
                   .blocks = t->scalars[s].blocks};
        snprintf(a.name, sizeof a.name, "%s", t->scalars[s].name);
        t->element[next++] = s;
        used[s] = 1;
        t->arrays[t->n_arrays++] = a;
    }
}

/* ---------------------------------------------------------------------------------------------
 * The instance
 * ------------------------------------------------------------------------------------------- */
typedef char fmi3_status_codes_are_the_cores[((int)fmi3OK == STATUS_OK && (int)fmi3Warning == STATUS_WARNING &&
                                               (int)fmi3Discard == STATUS_DISCARD && (int)fmi3Error == STATUS_ERROR) ? 1 : -1];

typedef struct {
    Core core; /* first: an Instance is its Core (fmi_common.h) */
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logger;
    Table table;
} Instance;

static void emit(const Core *core, int status, const char *category, const char *message)
{
    const Instance *c = (const Instance *)core;
    if (c->logger)
        c->logger(c->environment, (fmi3Status)status, category, message);
}

static void release(void *p) { free(p); }

#define ERROR CORE_ERROR
#define CHECKED(instance, function, allowed) ((Instance *)core_checked((instance), (function), (allowed)))
/* An error where there is no instance (an Instance can be megabytes: it is never made on the stack). */
static void refuse(fmi3InstanceEnvironment environment, fmi3LogMessageCallback logger, const char *message)
{
    if (logger)
        logger(environment, fmi3Error, "logStatusError", message);
}

/* What comes before a resource path to make it a URI (file:///a/b/): fmi2.c's models take a
 * file: URI for their resources. */
static const char *resource_prefix(const char *path)
{
    if (!path || !*path || strncmp(path, "file:", 5) == 0)
        return "";
    return path[0] == '/' ? "file://" : "file:///";
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t n, const fmi3String categories[])
{
    (void)n; (void)categories;
    Instance *c = CHECKED(instance, "fmi3SetDebugLogging", ANY_STATE);
    if (!c)
        return fmi3Error;
    c->core.logging = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference required[],
                                         size_t n_required, fmi3InstanceEnvironment environment,
                                         fmi3LogMessageCallback logger, fmi3IntermediateUpdateCallback update)
{
    (void)visible; (void)earlyReturnAllowed; (void)required; (void)n_required; (void)update;
    Instance *c = calloc(1, sizeof(Instance));
    if (!c) {
        refuse(environment, logger, "fmi3InstantiateCoSimulation: out of memory");
        return NULL;
    }
    c->core.emit = emit;
    c->core.logging = loggingOn;
    c->core.allocate = calloc;
    c->core.release = release;
    c->environment = environment;
    c->logger = logger;
    int refused = !core_name_given(&c->core, "fmi3InstantiateCoSimulation", name);
    if (!refused && eventModeUsed) {
        ERROR(c, "fmi3InstantiateCoSimulation: %s has no event mode (hasEventMode = false)", MODEL_IDENTIFIER);
        refused = 1;
    }
    if (refused || !core_token_matches(&c->core, "fmi3InstantiateCoSimulation", "instantiation token", token)
        || core_start(&c->core, "fmi3InstantiateCoSimulation", name, resource_prefix(resources), resources) != 0) {
        free(c);
        return NULL;
    }
    fmi3_variables(&c->table);
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources,
                                          fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment environment, fmi3LogMessageCallback logger)
{
    (void)name; (void)token; (void)resources; (void)visible;
    (void)loggingOn;
    refuse(environment, logger, MODEL_IDENTIFIER " is a co-simulation FMU; model exchange is not supported");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resources,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment environment, fmi3LogMessageCallback logger,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lock, fmi3UnlockPreemptionCallback unlock)
{
    (void)name; (void)token; (void)resources; (void)visible; (void)clockUpdate; (void)lock; (void)unlock;
    (void)loggingOn;
    refuse(environment, logger, MODEL_IDENTIFIER " is a co-simulation FMU; scheduled execution is not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { core_free((Core *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)startTime; (void)stopTimeDefined; (void)stopTime;
    return core_move(instance, "fmi3EnterInitializationMode", STATE_INSTANTIATED, STATE_INITIALIZATION);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return core_exit_initialization(instance, "fmi3ExitInitializationMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    return core_move(instance, "fmi3Terminate", STATE_STEPPING, STATE_TERMINATED);
}

fmi3Status fmi3Reset(fmi3Instance instance) { return core_reset(instance, "fmi3Reset"); }

/* ---------------------------------------------------------------------------------------------
 * Getting and setting values: each value reference is an array of count_of() values
 * ------------------------------------------------------------------------------------------- */
static const char *type_name(VariableType t)
{
    return t == TYPE_REAL ? "Float64" : t == TYPE_INTEGER ? "Int32" : t == TYPE_BOOLEAN ? "Boolean" : "String";
}

/* The instance if `function` may read (setting 0) or write (setting 1) the variables `vr` of
 * `type`, holding `n_values` values in all, now; else NULL with the reason logged. */
static Instance *access(fmi3Instance instance, const char *function, const fmi3ValueReference vr[], size_t n,
                        const void *values, size_t n_values, VariableType type, int setting)
{
    Instance *c = CHECKED(instance, function, setting ? SETTABLE_IN : ANY_STATE);
    if (!c || (n && (!vr || !values)))
        return NULL;
    size_t total = 0;
    unsigned blocks = 0;
    for (size_t i = 0; i < n; ++i) {
        if (!core_known(&c->core, function, vr[i], c->table.n_arrays))
            return NULL;
        const Array *a = &c->table.arrays[vr[i]];
        if (!core_typed(&c->core, function, vr[i], a->name, a->type, type, type_name)
            || (setting && !core_settable(&c->core, function, a->name, a->causality)))
            return NULL;
        total += (size_t)count_of(a);
        blocks |= a->blocks;
    }
    if (total != n_values) {
        ERROR(c, "%s: %zu values given; these %zu variables hold %zu", function, n_values, n, total);
        return NULL;
    }
    core_accessed(&c->core, setting, blocks);
    return c;
}

/* The slot of the k-th value of the variables vr[0 .. n) as they are laid out in a values[] array. */
#define EACH_VALUE(c, vr, n, slot, body)                                                              \
    for (size_t i_ = 0, k_ = 0; (c) && i_ < (n); ++i_) {                                              \
        const Array *a_ = &(c)->table.arrays[(vr)[i_]];                                               \
        for (int e_ = 0; e_ < count_of(a_); ++e_, ++k_) {                                             \
            char *slot = (char *)&(c)->core.now.data + (c)->table.scalars[(c)->table.element[a_->first + e_]].offset; \
            const size_t k = k_;                                                                      \
            body;                                                                                     \
        }                                                                                             \
    }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 values[],
                          size_t nv)
{
    Instance *c = access(instance, "fmi3GetFloat64", vr, n, values, nv, TYPE_REAL, 0);
    EACH_VALUE(c, vr, n, slot, values[k] = *(double *)slot)
    return c ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Float64 values[],
                          size_t nv)
{
    Instance *c = access(instance, "fmi3SetFloat64", vr, n, values, nv, TYPE_REAL, 1);
    EACH_VALUE(c, vr, n, slot, *(double *)slot = values[k])
    return c ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Int32 values[], size_t nv)
{
    Instance *c = access(instance, "fmi3GetInt32", vr, n, values, nv, TYPE_INTEGER, 0);
    EACH_VALUE(c, vr, n, slot, values[k] = *(int *)slot)
    return c ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Int32 values[],
                        size_t nv)
{
    Instance *c = access(instance, "fmi3SetInt32", vr, n, values, nv, TYPE_INTEGER, 1);
    EACH_VALUE(c, vr, n, slot, *(int *)slot = values[k])
    return c ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Boolean values[],
                          size_t nv)
{
    Instance *c = access(instance, "fmi3GetBoolean", vr, n, values, nv, TYPE_BOOLEAN, 0);
    EACH_VALUE(c, vr, n, slot, values[k] = *(int *)slot != 0)
    return c ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Boolean values[],
                          size_t nv)
{
    Instance *c = access(instance, "fmi3SetBoolean", vr, n, values, nv, TYPE_BOOLEAN, 1);
    EACH_VALUE(c, vr, n, slot, *(int *)slot = values[k] ? 1 : 0)
    return c ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3String values[],
                         size_t nv)
{
    Instance *c = access(instance, "fmi3GetString", vr, n, values, nv, TYPE_STRING, 0);
    EACH_VALUE(c, vr, n, slot, values[k] = slot) /* valid until the next call (FMI 3.0 §2.2.6.2) */
    return c ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3String values[],
                         size_t nv)
{
    if (!core_strings_fit((const Core *)instance, "fmi3SetString", values, nv))
        return fmi3Error;
    Instance *c = access(instance, "fmi3SetString", vr, n, values, nv, TYPE_STRING, 1);
    EACH_VALUE(c, vr, n, slot, strcpy(slot, values[k]))
    return c ? fmi3OK : fmi3Error;
}

/* The types this FMU has no variables of: any value reference is refused. */
#define NO_VARIABLES_OF(T, CT)                                                                                   \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, CT values[], size_t nv) \
    {                                                                                                            \
        (void)vr; (void)values; (void)nv;                                                                        \
        if (n == 0)                                                                                              \
            return fmi3OK;                                                                                       \
        ERROR(instance, "fmi3Get" #T ": value reference %u is not a " #T " variable; this FMU has none", vr[0]);    \
        return fmi3Error;                                                                                        \
    }                                                                                                            \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const CT values[],     \
                          size_t nv)                                                                             \
    {                                                                                                            \
        (void)vr; (void)values; (void)nv;                                                                        \
        if (n == 0)                                                                                              \
            return fmi3OK;                                                                                       \
        ERROR(instance, "fmi3Set" #T ": value reference %u is not a " #T " variable; this FMU has none", vr[0]);    \
        return fmi3Error;                                                                                        \
    }
NO_VARIABLES_OF(Float32, fmi3Float32)
NO_VARIABLES_OF(Int8, fmi3Int8)
NO_VARIABLES_OF(UInt8, fmi3UInt8)
NO_VARIABLES_OF(Int16, fmi3Int16)
NO_VARIABLES_OF(UInt16, fmi3UInt16)
NO_VARIABLES_OF(UInt32, fmi3UInt32)
NO_VARIABLES_OF(Int64, fmi3Int64)
NO_VARIABLES_OF(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, size_t sizes[],
                         fmi3Binary values[], size_t nv)
{
    (void)sizes; (void)values; (void)nv;
    if (n == 0)
        return fmi3OK;
    ERROR(instance, "fmi3GetBinary: value reference %u is not a Binary variable; this FMU has none", vr[0]);
    return fmi3Error;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const size_t sizes[],
                         const fmi3Binary values[], size_t nv)
{
    (void)sizes; (void)values; (void)nv;
    if (n == 0)
        return fmi3OK;
    ERROR(instance, "fmi3SetBinary: value reference %u is not a Binary variable; this FMU has none", vr[0]);
    return fmi3Error;
}

/* ---------------------------------------------------------------------------------------------
 * FMU state: a copy of the Snapshot and the model's heap part (bit for bit)
 * ------------------------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    return core_get_state(instance, "fmi3GetFMUState", state);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    return core_set_state(instance, "fmi3SetFMUState", state);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    return core_free_state(instance, "fmi3FreeFMUState", state);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size)
{
    return core_serialized_size(instance, "fmi3SerializedFMUStateSize", state, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte data[], size_t size)
{
    return core_serialize(instance, "fmi3SerializeFMUState", state, data, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte data[], size_t size, fmi3FMUState *state)
{
    return core_deserialize(instance, "fmi3DeserializeFMUState", data, size, state);
}

/* ---------------------------------------------------------------------------------------------
 * Co-simulation
 * ------------------------------------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Core *c = core_checked(instance, "fmi3DoStep", STATE_STEPPING);
    if (!c)
        return fmi3Error;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    const int status = core_do_step(c, t, h);
    if (lastSuccessfulTime) *lastSuccessfulTime = status == STATUS_OK ? t + h : t;
    return (fmi3Status)status;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    ERROR(instance, "fmi3EnterStepMode: this FMU has no event mode; step mode follows fmi3ExitInitializationMode");
    return fmi3Error;
}

/* What this co-simulation FMU does not provide (its description says so): refused, logged. */
#define UNSUPPORTED(instance, function, why) \
    do { ERROR(instance, "%s is not supported: %s", function, why); return fmi3Error; } while (0)
#define NOT_CS "it belongs to model exchange or scheduled execution"

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nv)
{
    (void)vr; (void)n; (void)orders; (void)values; (void)nv;
    UNSUPPORTED(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr, size_t *n)
{
    (void)vr; (void)n;
    UNSUPPORTED(instance, "fmi3GetNumberOfVariableDependencies", "the dependencies are in modelDescription.xml");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndices[],
                                       fmi3ValueReference independents[], size_t independentIndices[],
                                       fmi3DependencyKind kinds[], size_t n)
{
    (void)dependent; (void)elementIndices; (void)independents; (void)independentIndices; (void)kinds; (void)n;
    UNSUPPORTED(instance, "fmi3GetVariableDependencies", "the dependencies are in modelDescription.xml");
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nu,
                                        const fmi3ValueReference knowns[], size_t nk, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 sensitivity[], size_t nsens)
{
    (void)unknowns; (void)nu; (void)knowns; (void)nk; (void)seed; (void)ns; (void)sensitivity; (void)nsens;
    UNSUPPORTED(instance, "fmi3GetDirectionalDerivative", "read the compliance outputs");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nu,
                                    const fmi3ValueReference knowns[], size_t nk, const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sensitivity[], size_t nsens)
{
    (void)unknowns; (void)nu; (void)knowns; (void)nk; (void)seed; (void)ns; (void)sensitivity; (void)nsens;
    UNSUPPORTED(instance, "fmi3GetAdjointDerivative", "read the compliance outputs");
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{ UNSUPPORTED(instance, "fmi3EnterConfigurationMode", "the FMU has no structural parameters"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{ UNSUPPORTED(instance, "fmi3ExitConfigurationMode", "the FMU has no structural parameters"); }
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { UNSUPPORTED(instance, "fmi3EnterEventMode", "hasEventMode = false"); }
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Clock values[])
{ (void)vr; (void)n; (void)values; UNSUPPORTED(instance, "fmi3GetClock", "the FMU has no clocks"); }
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Clock values[])
{ (void)vr; (void)n; (void)values; UNSUPPORTED(instance, "fmi3SetClock", "the FMU has no clocks"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 i[],
                                  fmi3IntervalQualifier q[])
{ (void)vr; (void)n; (void)i; (void)q; UNSUPPORTED(instance, "fmi3GetIntervalDecimal", "the FMU has no clocks"); }
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3UInt64 c[],
                                   fmi3UInt64 r[], fmi3IntervalQualifier q[])
{ (void)vr; (void)n; (void)c; (void)r; (void)q; UNSUPPORTED(instance, "fmi3GetIntervalFraction", "the FMU has no clocks"); }
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 s[])
{ (void)vr; (void)n; (void)s; UNSUPPORTED(instance, "fmi3GetShiftDecimal", "the FMU has no clocks"); }
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3UInt64 c[],
                                fmi3UInt64 r[])
{ (void)vr; (void)n; (void)c; (void)r; UNSUPPORTED(instance, "fmi3GetShiftFraction", "the FMU has no clocks"); }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Float64 i[])
{ (void)vr; (void)n; (void)i; UNSUPPORTED(instance, "fmi3SetIntervalDecimal", "the FMU has no clocks"); }
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 c[], const fmi3UInt64 r[])
{ (void)vr; (void)n; (void)c; (void)r; UNSUPPORTED(instance, "fmi3SetIntervalFraction", "the FMU has no clocks"); }
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Float64 s[])
{ (void)vr; (void)n; (void)s; UNSUPPORTED(instance, "fmi3SetShiftDecimal", "the FMU has no clocks"); }
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 c[],
                                const fmi3UInt64 r[])
{ (void)vr; (void)n; (void)c; (void)r; UNSUPPORTED(instance, "fmi3SetShiftFraction", "the FMU has no clocks"); }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { UNSUPPORTED(instance, "fmi3EvaluateDiscreteStates", NOT_CS); }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *c_,
                                    fmi3Boolean *d, fmi3Boolean *e, fmi3Float64 *f)
{ (void)a; (void)b; (void)c_; (void)d; (void)e; (void)f; UNSUPPORTED(instance, "fmi3UpdateDiscreteStates", NOT_CS); }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { UNSUPPORTED(instance, "fmi3EnterContinuousTimeMode", NOT_CS); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean a, fmi3Boolean *b, fmi3Boolean *c_)
{ (void)a; (void)b; (void)c_; UNSUPPORTED(instance, "fmi3CompletedIntegratorStep", NOT_CS); }
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 t) { (void)t; UNSUPPORTED(instance, "fmi3SetTime", NOT_CS); }
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t n)
{ (void)x; (void)n; UNSUPPORTED(instance, "fmi3SetContinuousStates", NOT_CS); }
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 d[], size_t n)
{ (void)d; (void)n; UNSUPPORTED(instance, "fmi3GetContinuousStateDerivatives", NOT_CS); }
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 e[], size_t n)
{ (void)e; (void)n; UNSUPPORTED(instance, "fmi3GetEventIndicators", NOT_CS); }
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; UNSUPPORTED(instance, "fmi3GetContinuousStates", NOT_CS); }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; UNSUPPORTED(instance, "fmi3GetNominalsOfContinuousStates", NOT_CS); }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n)
{ (void)n; UNSUPPORTED(instance, "fmi3GetNumberOfEventIndicators", NOT_CS); }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n)
{ (void)n; UNSUPPORTED(instance, "fmi3GetNumberOfContinuousStates", NOT_CS); }
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference vr, fmi3Float64 t)
{ (void)vr; (void)t; UNSUPPORTED(instance, "fmi3ActivateModelPartition", NOT_CS); }

/* ---------------------------------------------------------------------------------------------
 * The FMI 3.0 variable table, for the builder (not FMI): name, type (model.h), causality,
 * dimensions and their index origins, and the FMI 2.0 value reference of each element.
 * ------------------------------------------------------------------------------------------- */
static const Table *table3(void)
{
    static Table t;
    static int done = 0;
    if (!done) {
        fmi3_variables(&t);
        done = 1;
    }
    return &t;
}

FMI3_Export int vtim_variable3_count(void) { return table3()->n_arrays; }

FMI3_Export int vtim_variable3(int vr, const char **name, int *type, int *causality, int dims[2], int origin[2],
                               int *count, const int **elements)
{
    const Table *t = table3();
    if (vr < 0 || vr >= t->n_arrays)
        return -1;
    const Array *a = &t->arrays[vr];
    *name = a->name;
    *type = (int)a->type;
    *causality = (int)a->causality;
    dims[0] = a->dims[0], dims[1] = a->dims[1];
    origin[0] = a->origin[0], origin[1] = a->origin[1];
    *count = count_of(a);
    *elements = &t->element[a->first];
    return a->n_dims;
}
