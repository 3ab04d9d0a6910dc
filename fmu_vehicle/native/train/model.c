/* The native train (fmu_vehicle/model.py Train): linear_vehicle.h with the train's named outputs. */
#include <stdio.h>

#include "config.h"

static void named_output(int k, char name[48], int *kind, int *dof);
#include "../linear_vehicle.h"

/* carbody.z/.az/.pitch of the leading car, carbody[c].z/.az/.pitch, bogie[b].z/.az (b = 2c + j) */
static void named_output(int k, char name[48], int *kind, int *dof)
{
    static const char *const SUFFIX[3] = {"z", "az", "pitch"};
    static const int KINDS[3] = {KIND_U, KIND_A, KIND_U}, DOFS[3] = {0, 0, 1};
    if (k < 3) {
        snprintf(name, 48, "carbody.%s", SUFFIX[k]);
        *kind = KINDS[k];
        *dof = DOFS[k];
    } else if (k < 3 + 3 * N_CARS) {
        const int c = (k - 3) / 3, q = (k - 3) % 3;
        snprintf(name, 48, "carbody[%d].%s", c + 1, SUFFIX[q]);
        *kind = KINDS[q];
        *dof = 10 * c + DOFS[q];
    } else {
        const int b = (k - 3 - 3 * N_CARS) / 2, q = (k - 3 - 3 * N_CARS) % 2; /* b = 2c + j - 1 */
        snprintf(name, 48, "bogie[%d].%s", b + 1, q ? "az" : "z");
        *kind = q ? KIND_A : KIND_U;
        *dof = 10 * (b / 2) + (b % 2 ? 4 : 2);
    }
}
