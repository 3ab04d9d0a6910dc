/* The native car (fmu_vehicle/model.py Car): linear_vehicle.h with the car's named outputs. */
#include <stdio.h>

#include "config.h"

static void named_output(int k, char name[48], int *kind, int *dof);
#include "../linear_vehicle.h"

static void named_output(int k, char name[48], int *kind, int *dof)
{
    static const char *const NAMES[N_NAMED] = {"carbody.z", "carbody.az", "carbody.pitch", "bogie[1].z", "bogie[1].az",
                                               "bogie[2].z", "bogie[2].az"};
    static const int KINDS[N_NAMED] = {KIND_U, KIND_A, KIND_U, KIND_U, KIND_A, KIND_U, KIND_A};
    static const int DOFS[N_NAMED] = {0, 0, 1, 2, 2, 4, 4};
    snprintf(name, 48, "%s", NAMES[k]);
    *kind = KINDS[k];
    *dof = DOFS[k];
}
