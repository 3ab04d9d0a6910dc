/* A plain C co-simulation master with no Python: the native car and the native track, coupled
 * by direct feedthrough with the Hertz contact solved here (fmu_track/contact_core.h, the
 * contact Newton vtim's master runs), step by step as orchestrator/coupling/schemes.py
 * Feedthrough does. Used by tests/test_native_fmus.py against `vtim run`.
 *
 *   couple VEHICLE_LIBRARY VEHICLE_GUID TRACK_LIBRARY TRACK_GUID SCRIPT OUTPUT
 *
 * SCRIPT (text, written by the test; n = 4 wheelsets, value references as integers):
 *   vehicle value references: x[n] z[n] compliance[n*n] force[n] static_load[n]
 *   track value references:   x[n] force[n] z[n] compliance[n*n]
 *   c dt steps tol max_iter   Hertz coefficient (N/m^1.5), step (s), steps, Newton's tolerance and limit
 *   delta0[n] r0[n]           static compression of the static loads (m), irregularity at t = 0 (m)
 *   steps lines of r[n]       the irregularity under the wheels at the end of each step (m)
 * OUTPUT: one line of the n contact forces (N) per step, %.17g. Exit 0, or 1 (reason on stderr).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "contact_core.h"
#include "fmu.h"

#define N 4

static int read_vrs(FILE *f, fmi2ValueReference *vr, int count)
{
    for (int i = 0; i < count; ++i)
        if (fscanf(f, "%u", &vr[i]) != 1)
            return 1;
    return 0;
}

static int read_values(FILE *f, double *v, int count)
{
    for (int i = 0; i < count; ++i)
        if (fscanf(f, "%lf", &v[i]) != 1)
            return 1;
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 7) {
        fprintf(stderr, "usage: couple VEHICLE_LIBRARY VEHICLE_GUID TRACK_LIBRARY TRACK_GUID SCRIPT OUTPUT\n");
        return 2;
    }
    FILE *script = fopen(argv[5], "r"), *out = fopen(argv[6], "w");
    if (!script || !out)
        return 2;
    fmi2ValueReference v_x[N], v_z[N], v_C[N * N], v_f[N], v_load[N], t_x[N], t_f[N], t_z[N], t_C[N * N];
    double c, dt, tol, delta0[N], r0[N];
    int steps, max_iter;
    if (read_vrs(script, v_x, N) || read_vrs(script, v_z, N) || read_vrs(script, v_C, N * N) ||
        read_vrs(script, v_f, N) || read_vrs(script, v_load, N) || read_vrs(script, t_x, N) ||
        read_vrs(script, t_f, N) || read_vrs(script, t_z, N) || read_vrs(script, t_C, N * N) ||
        fscanf(script, "%lf %lf %d %lf %d", &c, &dt, &steps, &tol, &max_iter) != 5 || read_values(script, delta0, N) ||
        read_values(script, r0, N)) {
        fprintf(stderr, "couple: bad script\n");
        return 2;
    }
    Fmu vehicle, track;
    if (fmu_open(&vehicle, argv[1], argv[2], "vehicle") || fmu_open(&track, argv[3], argv[4], "track"))
        return 1;
    /* the static start (orchestrator/coupling/driver.py open_pair, Coupler) */
    double x[N], loads[N], wheel_z[N], wheel_C[N * N], rail_z[N], rail_C[N * N], offset[N], r[N];
    double force[N], before[N], next[N], step[N], work[N * (2 * N + 5)];
    CHECK(vehicle.leave(vehicle.c));
    CHECK(vehicle.get_real(vehicle.c, v_x, N, x));
    CHECK(vehicle.get_real(vehicle.c, v_load, N, loads));
    CHECK(vehicle.set_real(vehicle.c, v_f, N, loads));
    CHECK(track.set_real(track.c, t_x, N, x));
    CHECK(track.set_real(track.c, t_f, N, loads));
    CHECK(track.leave(track.c));
    CHECK(track.get_real(track.c, t_z, N, rail_z));
    CHECK(vehicle.get_real(vehicle.c, v_z, N, wheel_z));
    for (int i = 0; i < N; ++i) {
        offset[i] = ((delta0[i] + rail_z[i]) + r0[i]) - wheel_z[i];
        force[i] = before[i] = loads[i];
    }
    /* the steps (schemes.py Feedthrough.step) */
    for (int s = 0; s < steps; ++s) {
        const double t = s * dt;
        CHECK(vehicle.do_step(vehicle.c, t, dt, fmi2True));
        CHECK(vehicle.get_real(vehicle.c, v_x, N, x));
        CHECK(vehicle.get_real(vehicle.c, v_z, N, wheel_z));
        CHECK(vehicle.get_real(vehicle.c, v_C, N * N, wheel_C));
        CHECK(track.set_real(track.c, t_f, N, force));
        CHECK(track.set_real(track.c, t_x, N, x));
        CHECK(track.do_step(track.c, t, dt, fmi2True));
        CHECK(track.get_real(track.c, t_C, N * N, rail_C));
        CHECK(track.get_real(track.c, t_z, N, rail_z));
        if (read_values(script, r, N))
            return 2;
        if (contact_step_c(N, c, wheel_z, offset, rail_z, r, wheel_C, rail_C, force, before, tol, max_iter, next, step,
                           work) < 0) {
            fprintf(stderr, "couple: the contact Newton failed at step %d\n", s + 1);
            return 1;
        }
        CHECK(vehicle.set_real(vehicle.c, v_f, N, next));
        CHECK(track.set_real(track.c, t_f, N, next));
        memcpy(before, force, sizeof force);
        memcpy(force, next, sizeof next);
        for (int i = 0; i < N; ++i)
            fprintf(out, i ? " %.17g" : "%.17g", next[i]);
        fputc('\n', out);
    }
    CHECK(vehicle.terminate(vehicle.c));
    CHECK(track.terminate(track.c));
    vehicle.free_instance(vehicle.c);
    track.free_instance(track.c);
    fclose(out);
    fclose(script);
    return 0;
}
