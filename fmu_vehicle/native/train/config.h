/* The native train: fmu_vehicle/model.py Train (N_CARS cars, each with its own parameters, and
 * optional couplers; N_CARS and COMPLIANCE_REACH are build options), the
 * pythonfmu twin fmu_vehicle/vtim_train_slave.py. */
#ifndef VTIM_TRAIN_CONFIG_H
#define VTIM_TRAIN_CONFIG_H
#ifndef N_CARS
#define N_CARS 3
#endif
#define IS_TRAIN 1
#ifndef COMPLIANCE_REACH /* a build option, as the twin's */
#define COMPLIANCE_REACH 3
#endif
#define REACH (COMPLIANCE_REACH < 4 * N_CARS - 1 ? COMPLIANCE_REACH : 4 * N_CARS - 1)
#define N_NAMED (3 + 3 * N_CARS + 4 * N_CARS) /* carbody.*, carbody[c].*, bogie[b].* */
#include "../vehicle_data.h"
#endif
