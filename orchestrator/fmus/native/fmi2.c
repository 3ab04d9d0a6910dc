/* The FMI 2.0 co-simulation layer of vtim's native FMUs: every fmi2 function, once, over the
 * model interface of model.h (the split of the Modelica Reference-FMUs: FMI plumbing here, each
 * model thin). Compiled together with one model.c; MODEL_GUID comes from the builder
 * (orchestrator/fmus/native/build.py), which writes the same GUID into modelDescription.xml.
 *
 * What it guarantees, for every model:
 * - the FMI 2.0 state machine (FMI 2.0.4 §4.2.4): a call in the wrong state is refused with
 *   fmi2Error and a logged message naming the call and the state; nothing changes;
 * - sets are checked against the variable table: an unknown value reference, the wrong type,
 *   a parameter after initialisation, a calculated parameter or an output give fmi2Error;
 * - a bad parameter found at initialisation gives fmi2Error with the model's message; a step
 *   the model refuses gives fmi2Discard with its message, and the state is as before;
 * - FMU state get/set/serialise copy the model's ModelData (no pointers) and, for a model
 *   with a heap part (MODEL_HAS_HEAP, model.h), that part as the model writes it, so they
 *   round-trip bit for bit; a serialised state of another model or size is refused;
 * - messages of status warning and above are always logged, the rest only with loggingOn.
 * No Python.h.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_state.h"

#ifndef MODEL_GUID
#error "MODEL_GUID must be defined by the builder"
#endif

typedef struct {
    char *name;
    char *resources;
    fmi2CallbackFunctions cb;
    fmi2Boolean logging;
    int n_variables;
    Variable variables[MAX_VARIABLES];
    Snapshot now;
} Instance;

static void logf_(Instance *c, fmi2Status status, const char *category, const char *fmt, ...)
{
    if (!c || !c->cb.logger || (status < fmi2Warning && !c->logging))
        return;
    char message[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", message);
}

/* The instance, if `allowed` holds its phase; else an error is logged. */
static Instance *checked(fmi2Component component, const char *function, int allowed)
{
    Instance *c = (Instance *)component;
    if (!c)
        return NULL;
    if (!(c->now.phase & allowed)) {
        logf_(c, fmi2Error, "logStatusError", "%s is not allowed in %s", function, phase_name(c->now.phase));
        return NULL;
    }
    return c;
}

/* ---------------------------------------------------------------------------------------------
 * Common functions
 * ------------------------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t n, const fmi2String categories[])
{
    (void)n; (void)categories;
    Instance *c = checked(component, "fmi2SetDebugLogging", ANY_STATE);
    if (!c)
        return fmi2Error;
    c->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory)
        return NULL; /* (no way to report it: FMI 2.0 requires both) */
    Instance tmp = {.cb = *functions, .logging = loggingOn, .name = (char *)(name ? name : "?")};
    if (!name || !*name) {
        logf_(&tmp, fmi2Error, "logStatusError", "fmi2Instantiate: an instance name is required");
        return NULL;
    }
    if (type != fmi2CoSimulation) {
        logf_(&tmp, fmi2Error, "logStatusError", "fmi2Instantiate: %s is a co-simulation FMU; model exchange is not supported",
              MODEL_IDENTIFIER);
        return NULL;
    }
    if (!guid || strcmp(guid, MODEL_GUID) != 0) {
        logf_(&tmp, fmi2Error, "logStatusError", "fmi2Instantiate: GUID %s does not match this binary's %s",
              guid ? guid : "(null)", MODEL_GUID);
        return NULL;
    }
    if (!resources)
        resources = "";
    Instance *c = functions->allocateMemory(1, sizeof(Instance));
    char *copy = functions->allocateMemory(strlen(name) + 1, 1);
    char *where = functions->allocateMemory(strlen(resources) + 1, 1);
    if (!c || !copy || !where) {
        logf_(&tmp, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
        if (c) functions->freeMemory(c);
        if (copy) functions->freeMemory(copy);
        if (where) functions->freeMemory(where);
        return NULL;
    }
    strcpy(copy, name);
    strcpy(where, resources);
    c->name = copy;
    c->resources = where;
    c->cb = *functions;
    c->logging = loggingOn;
    c->n_variables = model_variables(c->variables);
    model_defaults(&c->now.data);
    c->now.phase = STATE_INSTANTIATED;
    c->now.stale = 1;
    return c;
}

void fmi2FreeInstance(fmi2Component component)
{
    Instance *c = (Instance *)component;
    if (!c)
        return;
    fmi2CallbackFreeMemory release = c->cb.freeMemory;
    model_free(&c->now.data);
    release(c->name);
    release(c->resources);
    release(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)startTime; (void)stopTimeDefined; (void)stopTime;
    return checked(component, "fmi2SetupExperiment", STATE_INSTANTIATED) ? fmi2OK : fmi2Error;
}

/* `function` moves the instance from a phase in `allowed` to `to`. */
static fmi2Status move(fmi2Component component, const char *function, int allowed, Phase to)
{
    Instance *c = checked(component, function, allowed);
    if (!c)
        return fmi2Error;
    c->now.phase = to;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    return move(component, "fmi2EnterInitializationMode", STATE_INSTANTIATED, STATE_INITIALIZATION);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    Instance *c = checked(component, "fmi2ExitInitializationMode", STATE_INITIALIZATION);
    if (!c)
        return fmi2Error;
    char message[512] = "";
    if (model_initialize(&c->now.data, c->resources, message, sizeof message) != 0) {
        logf_(c, fmi2Error, "logStatusError", "invalid parameter: %s", message);
        return fmi2Error;
    }
    c->now.stale = 1;
    c->now.phase = STATE_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component component)
{
    return move(component, "fmi2Terminate", STATE_STEPPING, STATE_TERMINATED);
}

fmi2Status fmi2Reset(fmi2Component component)
{
    Instance *c = checked(component, "fmi2Reset", ANY_STATE);
    if (!c)
        return fmi2Error;
    snapshot_reset(&c->now);
    return fmi2OK;
}

/* ---------------------------------------------------------------------------------------------
 * Getting and setting values
 * ------------------------------------------------------------------------------------------- */
static const char *type_name(VariableType t)
{
    return t == TYPE_REAL ? "Real" : t == TYPE_INTEGER ? "Integer" : t == TYPE_BOOLEAN ? "Boolean" : "String";
}

/* The variable of `vr` if it is of `type`; else an error is logged. */
static const Variable *variable(Instance *c, fmi2ValueReference vr, VariableType type, const char *function)
{
    if (vr >= (fmi2ValueReference)c->n_variables) {
        logf_(c, fmi2Error, "logStatusError", "%s: value reference %u is not allowed; this FMU has 0 .. %d",
              function, vr, c->n_variables - 1);
        return NULL;
    }
    const Variable *v = &c->variables[vr];
    if (v->type != type) {
        logf_(c, fmi2Error, "logStatusError", "%s: %s (value reference %u) is a %s variable", function, v->name, vr,
              type_name(v->type));
        return NULL;
    }
    return v;
}

/* Whether `v` may be set now; else an error is logged. */
static int settable(Instance *c, const Variable *v, const char *function)
{
    const char *why = NULL;
    if (v->causality == CAUSALITY_CALCULATED_PARAMETER)
        why = "it is a calculated parameter";
    else if (v->causality == CAUSALITY_OUTPUT)
        why = "it is an output";
    else if (v->causality == CAUSALITY_PARAMETER && !(c->now.phase & (STATE_INSTANTIATED | STATE_INITIALIZATION)))
        why = "it is a parameter, settable only before initialisation ends";
    else if (c->now.phase == STATE_TERMINATED)
        why = "the FMU is terminated";
    if (why)
        logf_(c, fmi2Error, "logStatusError", "%s: %s cannot be set: %s", function, v->name, why);
    return why == NULL;
}

static void fresh(Instance *c)
{
    if (c->now.stale && c->now.phase != STATE_INSTANTIATED) {
        model_calculate(&c->now.data);
        c->now.stale = 0;
    }
}

#define SLOT(c, v, T) ((T *)((char *)&(c)->now.data + (v)->offset))

/* The instance if `function` may read (setting 0) or write (setting 1) the n variables `vr` of
 * `type` now, else NULL with the reason logged: all are checked before anything is done. */
static Instance *access(fmi2Component component, const char *function, const fmi2ValueReference vr[], size_t n,
                        const void *value, VariableType type, int setting)
{
    Instance *c = checked(component, function, setting ? SETTABLE_IN : READABLE | STATE_INSTANTIATED);
    if (!c || (n && (!vr || !value)))
        return NULL;
    for (size_t i = 0; i < n; ++i) {
        const Variable *v = variable(c, vr[i], type, function);
        if (!v || (setting && !settable(c, v, function)))
            return NULL;
    }
    if (setting)
        c->now.stale = 1;
    else
        fresh(c);
    return c;
}

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    Instance *c = access(component, "fmi2GetReal", vr, n, value, TYPE_REAL, 0);
    for (size_t i = 0; c && i < n; ++i)
        value[i] = *SLOT(c, &c->variables[vr[i]], double);
    return c ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t n, fmi2Integer value[])
{
    Instance *c = access(component, "fmi2GetInteger", vr, n, value, TYPE_INTEGER, 0);
    for (size_t i = 0; c && i < n; ++i)
        value[i] = *SLOT(c, &c->variables[vr[i]], int);
    return c ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[])
{
    Instance *c = access(component, "fmi2GetBoolean", vr, n, value, TYPE_BOOLEAN, 0);
    for (size_t i = 0; c && i < n; ++i)
        value[i] = *SLOT(c, &c->variables[vr[i]], int) ? fmi2True : fmi2False;
    return c ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t n, fmi2String value[])
{
    Instance *c = access(component, "fmi2GetString", vr, n, value, TYPE_STRING, 0);
    for (size_t i = 0; c && i < n; ++i)
        value[i] = SLOT(c, &c->variables[vr[i]], char); /* valid until the next call (FMI 2.0 §2.1.7) */
    return c ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    Instance *c = access(component, "fmi2SetReal", vr, n, value, TYPE_REAL, 1);
    for (size_t i = 0; c && i < n; ++i)
        *SLOT(c, &c->variables[vr[i]], double) = value[i];
    return c ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[])
{
    Instance *c = access(component, "fmi2SetInteger", vr, n, value, TYPE_INTEGER, 1);
    for (size_t i = 0; c && i < n; ++i)
        *SLOT(c, &c->variables[vr[i]], int) = value[i];
    return c ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[])
{
    Instance *c = access(component, "fmi2SetBoolean", vr, n, value, TYPE_BOOLEAN, 1);
    for (size_t i = 0; c && i < n; ++i)
        *SLOT(c, &c->variables[vr[i]], int) = value[i] != fmi2False;
    return c ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t n, const fmi2String value[])
{
    for (size_t i = 0; component && value && i < n; ++i) /* (checked first: a refused call changes nothing) */
        if (!value[i] || strlen(value[i]) >= STRING_SIZE) {
            logf_((Instance *)component, fmi2Error, "logStatusError", "fmi2SetString: value %zu is not allowed: %s; "
                  "at most %d characters", i, value[i] ? "too long" : "NULL", STRING_SIZE - 1);
            return fmi2Error;
        }
    Instance *c = access(component, "fmi2SetString", vr, n, value, TYPE_STRING, 1);
    for (size_t i = 0; c && i < n; ++i)
        strcpy(SLOT(c, &c->variables[vr[i]], char), value[i]);
    return c ? fmi2OK : fmi2Error;
}

/* ---------------------------------------------------------------------------------------------
 * FMU state: a copy of the Snapshot (bit for bit)
 * ------------------------------------------------------------------------------------------- */
/* A new State of the instance now, or NULL (logged). */
static State *snapshot(Instance *c, const char *function)
{
    State *s = state_of(&c->now, c->cb.allocateMemory);
    if (!s)
        logf_(c, fmi2Error, "logStatusError", "%s: out of memory", function);
    return s;
}

fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    Instance *c = checked(component, "fmi2GetFMUstate", ANY_STATE);
    if (!c || !state)
        return fmi2Error;
    State *s = snapshot(c, "fmi2GetFMUstate");
    if (!s)
        return fmi2Error;
    if (*state)
        c->cb.freeMemory(*state);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate state)
{
    Instance *c = checked(component, "fmi2SetFMUstate", ANY_STATE);
    if (!c)
        return fmi2Error;
    if (!state) {
        logf_(c, fmi2Error, "logStatusError", "fmi2SetFMUstate: the state is NULL");
        return fmi2Error;
    }
    char message[512] = "";
    if (state_restore(&c->now, state, message, sizeof message) != 0) {
        logf_(c, fmi2Error, "logStatusError", "fmi2SetFMUstate refused: %s", message);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    Instance *c = checked(component, "fmi2FreeFMUstate", ANY_STATE);
    if (!c || !state)
        return fmi2Error;
    if (*state)
        c->cb.freeMemory(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate state, size_t *size)
{
    Instance *c = checked(component, "fmi2SerializedFMUstateSize", ANY_STATE);
    if (!c || !state || !size)
        return fmi2Error;
    *size = serial_size(state);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate state, fmi2Byte data[], size_t size)
{
    Instance *c = checked(component, "fmi2SerializeFMUstate", ANY_STATE);
    if (!c || !state || !data)
        return fmi2Error;
    const State *s = state;
    if (size < serial_size(s)) {
        logf_(c, fmi2Error, "logStatusError", "fmi2SerializeFMUstate: %zu bytes given; %zu are required", size,
              serial_size(s));
        return fmi2Error;
    }
    state_serialize(s, (unsigned char *)data);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte data[], size_t size, fmi2FMUstate *state)
{
    Instance *c = checked(component, "fmi2DeSerializeFMUstate", ANY_STATE);
    if (!c || !data || !state)
        return fmi2Error;
    int refused;
    State *s = state_deserialize((const unsigned char *)data, size, c->cb.allocateMemory, &refused);
    if (!s) {
        if (refused)
            logf_(c, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: %zu bytes are not a serialised state of %s",
                  size, MODEL_IDENTIFIER);
        else
            logf_(c, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    if (*state)
        c->cb.freeMemory(*state);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference unknown[], size_t n_unknown,
                                        const fmi2ValueReference known[], size_t n_known, const fmi2Real dv_known[],
                                        fmi2Real dv_unknown[])
{
    (void)unknown; (void)n_unknown; (void)known; (void)n_known; (void)dv_known; (void)dv_unknown;
    Instance *c = (Instance *)component;
    logf_(c, fmi2Error, "logStatusError", "fmi2GetDirectionalDerivative is not supported; read the compliance outputs");
    return fmi2Error;
}

/* ---------------------------------------------------------------------------------------------
 * Co-simulation
 * ------------------------------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)n; (void)order; (void)value;
    logf_((Instance *)component, fmi2Error, "logStatusError", "fmi2SetRealInputDerivatives is not supported "
          "(canInterpolateInputs = false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)n; (void)order; (void)value;
    logf_((Instance *)component, fmi2Error, "logStatusError", "fmi2GetRealOutputDerivatives is not supported "
          "(maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *c = checked(component, "fmi2DoStep", STATE_STEPPING);
    if (!c)
        return fmi2Error;
    if (!(h > 0.0 && h < INFINITY) || !isfinite(t)) {
        logf_(c, fmi2Error, "logStatusError", "doStep at t = %.17g s: step size %.17g s is not allowed; "
              "it must be finite and > 0 (and t finite)", t, h);
        return fmi2Discard;
    }
    char message[512] = "";
    if (model_do_step(&c->now.data, t, h, message, sizeof message) != 0) {
        logf_(c, fmi2Error, "logStatusError", "doStep at t = %.17g s refused: %s", t, message);
        return fmi2Discard;
    }
    c->now.stale = 1;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component)
{
    logf_((Instance *)component, fmi2Error, "logStatusError", "fmi2CancelStep: doStep is synchronous, there is nothing to cancel");
    return fmi2Error;
}

static fmi2Status no_status(fmi2Component component, const char *function)
{
    logf_((Instance *)component, fmi2Error, "logStatusError", "%s: doStep is synchronous, there is no status to ask for", function);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { (void)s; (void)v; return no_status(c, "fmi2GetStatus"); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { (void)s; (void)v; return no_status(c, "fmi2GetRealStatus"); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { (void)s; (void)v; return no_status(c, "fmi2GetIntegerStatus"); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { (void)s; (void)v; return no_status(c, "fmi2GetBooleanStatus"); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { (void)s; (void)v; return no_status(c, "fmi2GetStringStatus"); }

/* ---------------------------------------------------------------------------------------------
 * The variable table, for the builder (not FMI): it checks the table against the pythonfmu
 * twin's modelDescription.xml and writes the native one from both.
 * ------------------------------------------------------------------------------------------- */
FMI2_Export int vtim_variable_count(void)
{
    static Variable table[MAX_VARIABLES];
    return model_variables(table);
}

/* Name, type (0 Real, 1 Integer, 2 Boolean, 3 String), causality (model.h) and start value (0 for
 * a String) of variable `vr`. */
FMI2_Export int vtim_variable(int vr, const char **name, int *type, int *causality, double *start)
{
    static Variable table[MAX_VARIABLES];
    static ModelData defaults;
    int n = model_variables(table);
    if (vr < 0 || vr >= n)
        return 0;
    model_defaults(&defaults);
    const Variable *v = &table[vr];
    const char *at = (const char *)&defaults + v->offset;
    *name = v->name;
    *type = (int)v->type;
    *causality = (int)v->causality;
    *start = v->type == TYPE_REAL ? *(const double *)at : v->type == TYPE_STRING ? 0.0 : (double)*(const int *)at;
    return 1;
}
