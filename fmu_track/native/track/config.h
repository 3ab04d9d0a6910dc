/* The native track: fmu_track/model.py SlabTrack behind the FMI layer, over part B's C model
 * (../track_model.h); the pythonfmu twin is fmu_track/vtim_track_slave.py. N_CONTACTS and
 * COMPLIANCE_REACH are build options. The window's size follows the parameters, so the model lives on the heap
 * behind `model` (MODEL_HAS_HEAP, orchestrator/fmus/native/model.h). */
#ifndef VTIM_TRACK_CONFIG_H
#define VTIM_TRACK_CONFIG_H
#include "../track_model.h"

#ifndef N_CONTACTS
#define N_CONTACTS 4
#endif
#define NC N_CONTACTS
#ifndef COMPLIANCE_REACH /* contact[j].compliance[k] only for |j - k| <= it (a build option, as the twin's) */
#define COMPLIANCE_REACH 3
#endif
#define REACH (COMPLIANCE_REACH < NC - 1 ? COMPLIANCE_REACH : NC - 1)
#define N_RESPONSES 5                      /* per contact: z, vz, az, slab_z, csl_z */
#define N_OUT (NC * NC + N_RESPONSES * NC) /* the compliance, then the responses by quantity */
#define MAX_VARIABLES (64 + 2 * NC + N_OUT)
#define MODEL_HAS_HEAP
#define MODEL_HAS_BLOCKS /* the outputs in three blocks, computed at a read of one (model.c) */

typedef struct {
    int n_contacts, compliance_reach;
    track_params_t p;                /* the parameters, by TRACK_PARAMS' names and offsets */
    int feedthrough;
    double x[NC], force[NC];         /* inputs */
    double out[N_OUT], window_start; /* outputs */
    int pending;                     /* a predicted step waits for its end-of-step forces */
    track_model_t *model;            /* NULL before initialisation */
} ModelData;
#endif
