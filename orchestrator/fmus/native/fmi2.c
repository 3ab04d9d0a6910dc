/* The FMI 2.0 co-simulation layer of vtim's native FMUs: every fmi2 function, once, over the
 * model interface of model.h (the split of the Modelica Reference-FMUs: FMI plumbing here, each
 * model thin). What does not depend on the FMI version is in fmi_common.h, shared with fmi3.c;
 * here are FMI 2.0's signatures, its callbacks and its table of scalar variables. Compiled
 * together with one model.c; MODEL_GUID comes from the builder
 * (orchestrator/fmus/native_build.py), which writes the same GUID into modelDescription.xml.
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
#include "fmi2Functions.h"
#include "fmi_common.h"

#ifndef MODEL_GUID
#error "MODEL_GUID must be defined by the builder"
#endif

typedef char fmi2_status_codes_are_the_cores[((int)fmi2OK == STATUS_OK && (int)fmi2Warning == STATUS_WARNING &&
                                               (int)fmi2Discard == STATUS_DISCARD && (int)fmi2Error == STATUS_ERROR) ? 1 : -1];

typedef struct {
    Core core; /* first: an Instance is its Core (fmi_common.h) */
    fmi2CallbackFunctions cb;
    int n_variables;
    Variable variables[MAX_VARIABLES];
} Instance;

static void emit(const Core *core, int status, const char *category, const char *message)
{
    const Instance *c = (const Instance *)core;
    if (c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, core->name, (fmi2Status)status, category, "%s", message);
}

#define CHECKED(component, function, allowed) ((Instance *)core_checked((component), (function), (allowed)))

/* ---------------------------------------------------------------------------------------------
 * Common functions
 * ------------------------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t n, const fmi2String categories[])
{
    (void)n; (void)categories;
    Instance *c = CHECKED(component, "fmi2SetDebugLogging", ANY_STATE);
    if (!c)
        return fmi2Error;
    c->core.logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory)
        return NULL; /* (no way to report it: FMI 2.0 requires both) */
    Instance *c = functions->allocateMemory(1, sizeof(Instance)); /* (never on the stack: a train's is megabytes) */
    if (!c) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name ? name : "?", fmi2Error, "logStatusError",
                              "fmi2Instantiate: out of memory");
        return NULL;
    }
    c->core.name = (char *)(name ? name : "?");
    c->core.logging = loggingOn;
    c->core.emit = emit;
    c->core.allocate = functions->allocateMemory;
    c->core.release = functions->freeMemory;
    c->cb = *functions;
    int refused = !core_name_given(&c->core, "fmi2Instantiate", name);
    if (!refused && type != fmi2CoSimulation) {
        CORE_ERROR(c, "fmi2Instantiate: %s is a co-simulation FMU; model exchange is not supported", MODEL_IDENTIFIER);
        refused = 1;
    }
    if (refused || !core_token_matches(&c->core, "fmi2Instantiate", "GUID", guid)
        || core_start(&c->core, "fmi2Instantiate", name, "", resources) != 0) {
        functions->freeMemory(c);
        return NULL;
    }
    c->n_variables = model_variables(c->variables);
    return c;
}

void fmi2FreeInstance(fmi2Component component) { core_free((Core *)component); }

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)startTime; (void)stopTimeDefined; (void)stopTime;
    return CHECKED(component, "fmi2SetupExperiment", STATE_INSTANTIATED) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    return core_move(component, "fmi2EnterInitializationMode", STATE_INSTANTIATED, STATE_INITIALIZATION);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    return core_exit_initialization(component, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component component)
{
    return core_move(component, "fmi2Terminate", STATE_STEPPING, STATE_TERMINATED);
}

fmi2Status fmi2Reset(fmi2Component component) { return core_reset(component, "fmi2Reset"); }

/* ---------------------------------------------------------------------------------------------
 * Getting and setting values
 * ------------------------------------------------------------------------------------------- */
static const char *type_name(VariableType t)
{
    return t == TYPE_REAL ? "Real" : t == TYPE_INTEGER ? "Integer" : t == TYPE_BOOLEAN ? "Boolean" : "String";
}

#define SLOT(c, v, T) ((T *)((char *)&(c)->core.now.data + (v)->offset))

/* The instance if `function` may read (setting 0) or write (setting 1) the n variables `vr` of
 * `type` now, else NULL with the reason logged: all are checked before anything is done. */
static Instance *access(fmi2Component component, const char *function, const fmi2ValueReference vr[], size_t n,
                        const void *value, VariableType type, int setting)
{
    Instance *c = CHECKED(component, function, setting ? SETTABLE_IN : READABLE | STATE_INSTANTIATED);
    if (!c || (n && (!vr || !value)))
        return NULL;
    unsigned blocks = 0;
    for (size_t i = 0; i < n; ++i) {
        if (!core_known(&c->core, function, vr[i], c->n_variables))
            return NULL;
        const Variable *v = &c->variables[vr[i]];
        if (!core_typed(&c->core, function, vr[i], v->name, v->type, type, type_name)
            || (setting && !core_settable(&c->core, function, v->name, v->causality)))
            return NULL;
        blocks |= v->blocks;
    }
    core_accessed(&c->core, setting, blocks);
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
    if (!core_strings_fit((const Core *)component, "fmi2SetString", value, n))
        return fmi2Error;
    Instance *c = access(component, "fmi2SetString", vr, n, value, TYPE_STRING, 1);
    for (size_t i = 0; c && i < n; ++i)
        strcpy(SLOT(c, &c->variables[vr[i]], char), value[i]);
    return c ? fmi2OK : fmi2Error;
}

/* ---------------------------------------------------------------------------------------------
 * FMU state: a copy of the Snapshot (bit for bit)
 * ------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    return core_get_state(component, "fmi2GetFMUstate", state);
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate state)
{
    return core_set_state(component, "fmi2SetFMUstate", state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    return core_free_state(component, "fmi2FreeFMUstate", state);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate state, size_t *size)
{
    return core_serialized_size(component, "fmi2SerializedFMUstateSize", state, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate state, fmi2Byte data[], size_t size)
{
    return core_serialize(component, "fmi2SerializeFMUstate", state, (unsigned char *)data, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte data[], size_t size, fmi2FMUstate *state)
{
    return core_deserialize(component, "fmi2DeSerializeFMUstate", (const unsigned char *)data, size, state);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference unknown[], size_t n_unknown,
                                        const fmi2ValueReference known[], size_t n_known, const fmi2Real dv_known[],
                                        fmi2Real dv_unknown[])
{
    (void)unknown; (void)n_unknown; (void)known; (void)n_known; (void)dv_known; (void)dv_unknown;
    Instance *c = (Instance *)component;
    CORE_ERROR(c, "fmi2GetDirectionalDerivative is not supported; read the compliance outputs");
    return fmi2Error;
}

/* ---------------------------------------------------------------------------------------------
 * Co-simulation
 * ------------------------------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)n; (void)order; (void)value;
    CORE_ERROR(component, "fmi2SetRealInputDerivatives is not supported "
          "(canInterpolateInputs = false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)n; (void)order; (void)value;
    CORE_ERROR(component, "fmi2GetRealOutputDerivatives is not supported "
          "(maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Core *c = core_checked(component, "fmi2DoStep", STATE_STEPPING);
    return c ? (fmi2Status)core_do_step(c, t, h) : fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component component)
{
    CORE_ERROR(component, "fmi2CancelStep: doStep is synchronous, there is nothing to cancel");
    return fmi2Error;
}

static fmi2Status no_status(fmi2Component component, const char *function)
{
    CORE_ERROR(component, "%s: doStep is synchronous, there is no status to ask for", function);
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
