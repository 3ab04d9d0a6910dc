/* The native car: fmu_vehicle/model.py Car, the pythonfmu twin fmu_vehicle/vtim_car_slave.py. */
#ifndef VTIM_CAR_CONFIG_H
#define VTIM_CAR_CONFIG_H
#define N_CARS 1
#define IS_TRAIN 0
#define N_NAMED 7 /* carbody.z/.az/.pitch, bogie[j].z/.az */
#include "../vehicle_data.h"
#endif
