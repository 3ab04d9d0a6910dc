/* The native train: fmu_vehicle/model.py Train (N_CARS uncoupled cars, a build option), the
 * pythonfmu twin fmu_vehicle/vtim_train_slave.py. */
#ifndef VTIM_TRAIN_CONFIG_H
#define VTIM_TRAIN_CONFIG_H
#ifndef N_CARS
#define N_CARS 3
#endif
#define IS_TRAIN 1
#define N_NAMED (3 + 3 * N_CARS + 4 * N_CARS) /* carbody.*, carbody[c].*, bogie[b].* */
#include "../vehicle_data.h"
#endif
