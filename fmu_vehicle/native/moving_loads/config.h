/* The native moving loads: fmu_vehicle/model.py MovingLoads (N_LOADS constant loads, a build
 * option), the pythonfmu twin fmu_vehicle/vtim_moving_loads_slave.py. */
#ifndef VTIM_MOVING_LOADS_CONFIG_H
#define VTIM_MOVING_LOADS_CONFIG_H
#ifndef N_LOADS
#define N_LOADS 4
#endif
#define NW N_LOADS
#define STRIDE 5 /* per load i: x, z, vz, static_load, compliance[i] (diagonal: the others are zero and absent) */
#define N_OUT (NW * STRIDE)
#define MAX_VARIABLES (2 * NW + 7 + NW + N_OUT)

typedef struct {
    double load[NW], spacing[NW > 1 ? NW - 1 : 1], c_soft, speed, x_start; /* parameters */
    int feedthrough, n_wheelsets, n_loads, compliance_reach; /* compliance_reach: 0, the diagonal */
    double force[NW], out[N_OUT];
    double offset[NW];                             /* of each load behind load 1, m */
    double t, dt, z[NW], vz[NW];                   /* the state; dt > 0: a step is pending */
} ModelData;
#endif
