/* ModelData of the linear vehicles (linear_vehicle.h), sized by the including config.h:
 * N_CARS cars of 10 DOFs, 4 wheelsets each; N_NAMED model-specific outputs. */
#ifndef VTIM_VEHICLE_DATA_H
#define VTIM_VEHICLE_DATA_H
#include <stddef.h>

#define N_CAR_PARAMETERS 13
#define N_PER_CAR 9 /* the first 9 car parameters (M_c .. c_s), each car's own in a train (parameters.py PER_CAR) */
#define NDOF (10 * N_CARS)
#define NW (4 * N_CARS)
#define NY (3 * NDOF)
#ifndef REACH
#define REACH (NW - 1) /* the compliance outputs wheelset[i].compliance[k]: |i - k| <= REACH */
#endif
#define N_COMP (NW * (2 * REACH + 1) - REACH * (REACH + 1)) /* how many there are */
#define N_OUT (5 * NW + N_COMP + N_NAMED)
#define MAX_VARIABLES (N_CAR_PARAMETERS + N_CARS * N_PER_CAR + 9 + NW + N_OUT)
enum { KIND_U = 0, KIND_V = 1, KIND_A = 2 };

typedef struct {
    /* parameters (fmu_vehicle/parameters.py CarParams, car_length of TrainParams, Motion) */
    double car[N_CAR_PARAMETERS], car_length, speed, x_start;
    double own[N_CARS][N_PER_CAR]; /* car[c].<field> of a train: -1 (the start value) takes the train's */
    double coupler_k, coupler_c;   /* N/m, N*s/m (a train's couplers; parameters.py TrainParams) */
    int feedthrough, n_wheelsets, n_cars, compliance_reach;
    /* inputs and outputs */
    double force[NW], out[N_OUT];
    /* the set-up */
    double M[NDOF * NDOF], C[NDOF * NDOF], K[NDOF * NDOF], static_load[NW];
    int row[N_OUT];                      /* each output's entry of Y = [u; v; a], -1 if none */
    double const0[N_OUT], x_rate[N_OUT]; /* outputs without a step pending: const0 + t x_rate + Y[row] */
    double ops_dt;                       /* the step size of ops, 0 before the first step */
    double ops[NY * NY + NY + NY * NW + N_OUT * NY + 2 * N_OUT]; /* [A, b, D, Q, const, x_rate] (affine.h) */
    double gain[N_OUT * NW];             /* Q D */
    ptrdiff_t ranges[8 * NY + 2 * N_OUT]; /* the row ranges of A (3 per row), D and Q (affine.h vehicle_step_c) */
    /* the state */
    double t, Y[NY], Y1[NY], base[N_OUT];
    int pending;                         /* a predicted step Y1 waits for its end-of-step forces */
} ModelData;

#endif
