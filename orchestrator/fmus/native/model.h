/* The model interface of vtim's native FMUs: what a model (model.c in a folder of fmu_vehicle/native or fmu_track/native)
 * gives the FMI layer (fmi2.c), which implements every fmi2 function once over it.
 *
 * A model is a plain struct ModelData (defined in its config.h, no pointers: the FMU state is a
 * copy of it, so get/set/serialise state are bit for bit) and a table of its variables. Each
 * variable names where its value lives in ModelData (an offset), so the FMI layer reads and
 * writes values itself and checks types, causalities and the FMI state machine; the model only
 * validates its parameters at initialisation and steps.
 *
 * Sizes fixed at build time (number of cars, loads, contacts) are preprocessor options of
 * config.h (-DN_CARS=3, ...). No Python.h: the FMU runs without a Python interpreter.
 */
#ifndef VTIM_NATIVE_MODEL_H
#define VTIM_NATIVE_MODEL_H
#include <stddef.h>

#include "config.h" /* the model's ModelData, MODEL_IDENTIFIER, MAX_VARIABLES */

typedef enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN, TYPE_STRING } VariableType; /* Boolean as int */
#define STRING_SIZE 256 /* a String variable is a char[STRING_SIZE] in ModelData, NUL-terminated */
typedef enum {
    CAUSALITY_PARAMETER,            /* fixed: settable before initialisation ends */
    CAUSALITY_CALCULATED_PARAMETER, /* fixed, set by the model */
    CAUSALITY_INPUT,                /* continuous: settable at any time, outputs follow */
    CAUSALITY_OUTPUT                /* continuous: computed by model_calculate */
} Causality;

typedef struct {
    char name[48];        /* the FMI name, as the pythonfmu twin's */
    VariableType type;
    Causality causality;
    size_t offset;        /* of its double (Real), int (Integer, Boolean) or char[STRING_SIZE] in ModelData */
    unsigned blocks;      /* the output blocks a read of it calculates first (bits of model_calculate_blocks) */
} Variable;

#define MODEL_ALL_BLOCKS (~0u)

/* Append a variable to `table` at *n (for model_variables). */
static inline void model_add_variable(Variable *table, int *n, const char *name, VariableType type, Causality causality,
                                      size_t offset)
{
    Variable *v = &table[(*n)++];
    size_t k = 0;
    for (; name[k] && k + 1 < sizeof v->name; ++k)
        v->name[k] = name[k];
    v->name[k] = '\0';
    v->type = type;
    v->causality = causality;
    v->offset = offset;
    v->blocks = MODEL_ALL_BLOCKS; /* a read calculates every output, unless the model says less */
}

/* Fill `table` (room for MAX_VARIABLES) with the variables in value-reference order (value
 * reference = index); return their number. */
int model_variables(Variable *table);

/* Start values of every variable (the defaults of the Python parameter dataclasses). */
void model_defaults(ModelData *m);

/* Check the parameters and build the operators (the set-up, at fmi2ExitInitializationMode).
 * `resources` is fmi2Instantiate's fmuResourceLocation (a file: URI, may be empty). 0 on
 * success; else a message naming the parameter, its value and what is allowed. */
int model_initialize(ModelData *m, const char *resources, char *message, size_t size);

/* The outputs for the inputs as they are now (called by the FMI layer before outputs are read
 * after an input changed: direct feedthrough). */
void model_calculate(ModelData *m);

/* A model whose outputs cost much more than a read needs (the track: its slab and CSL at every
 * contact, while the master reads the rail z and the compliance) groups them into blocks, each a
 * bit of a variable's `blocks`, and defines MODEL_HAS_BLOCKS in config.h with this: calculate (at
 * least) the outputs of `blocks`, each as model_calculate does, bit for bit. The FMI layer calls
 * it at a read with the stale blocks of the variables read; its default calls model_calculate. */
#ifdef MODEL_HAS_BLOCKS
void model_calculate_blocks(ModelData *m, unsigned blocks);
#endif

/* One communication step [t, t + h]. 0 on success, else (nothing changed) a message. */
int model_do_step(ModelData *m, double t, double h, char *message, size_t size);

/* A model whose size follows its parameters (the track: its window) keeps that part on the heap,
 * behind a handle in ModelData, and defines MODEL_HAS_HEAP in config.h with these four; for the
 * others the FMI layer's defaults copy ModelData and free nothing.
 *   model_free         at fmi2FreeInstance and fmi2Reset (also for a model never initialised);
 *   model_state_size   doubles of the heap part of an FMU state;
 *   model_get_state    write them;
 *   model_set_state    make `m` the `saved` ModelData with heap part `state` of `n` doubles,
 *                      keeping m's own handle; 0, or a message (a state of another window). */
#ifdef MODEL_HAS_HEAP
void model_free(ModelData *m);
size_t model_state_size(const ModelData *m);
void model_get_state(const ModelData *m, double *state);
int model_set_state(ModelData *m, const ModelData *saved, const double *state, size_t n, char *message, size_t size);
#endif

#endif
