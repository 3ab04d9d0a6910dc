/* The native track with contact: fmu_track/vtim_track_contact_slave.py VtimTrackContact behind
 * the FMI layer, over ../track_contact.h. N_CONTACTS and COMPLIANCE_REACH are build options. The window's size follows
 * the parameters, so the model lives on the heap behind `model` (MODEL_HAS_HEAP,
 * orchestrator/fmus/native/model.h). */
#ifndef VTIM_TRACK_CONTACT_CONFIG_H
#define VTIM_TRACK_CONTACT_CONFIG_H
#include "../track_contact.h"

#ifndef N_CONTACTS
#define N_CONTACTS 4
#endif
#define NC N_CONTACTS
#ifndef COMPLIANCE_REACH /* wheelset[i].compliance[k] only for |i - k| <= it (a build option, as the twin's) */
#define COMPLIANCE_REACH 3
#endif
#define REACH (COMPLIANCE_REACH < NC - 1 ? COMPLIANCE_REACH : NC - 1)
#define N_TABLE 5 /* per contact: wheelset force, rail z, vz, az, irregularity */
#define MAX_VARIABLES (64 + NC * (7 + NC) + N_TABLE * NC)
#define MODEL_HAS_HEAP
#define STRING_SIZE 256 /* (as model.h, which includes this file first) */

typedef struct {
    int n_contacts, compliance_reach;
    track_params_t p;                     /* the track's parameters, by TRACK_PARAMS' names and offsets */
    double wheel_radius, rail_head_radius, youngs_modulus, poisson_ratio; /* the Hertz law's (fmu_track/contact.py) */
    char law[STRING_SIZE];                /* "zhai" or "paper-eq14" */
    char master_order[STRING_SIZE];       /* "parallel", "vehicle-first" or "track-first" */
    double irregularity_speed;            /* m/s */
    char irregularity_file[STRING_SIZE];  /* empty: resources/irregularity.bin where bundled, else a perfect rail */
    double speed;                         /* m/s, the vehicle's: the first step's prediction of the wheels */
    double x[NC], z[NC], vz[NC], az[NC], static_load[NC], compliance[NC * NC]; /* inputs, per wheelset
                                      (compliance: (i, k) at i NC + k, zero outside the reach) */
    double out[N_TABLE * NC];             /* outputs: track_contact_outputs' table */
    track_contact_t *model;               /* NULL before initialisation */
} ModelData;
#endif
