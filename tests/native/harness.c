/* A plain C FMI 2.0 co-simulation master, with no Python: it dlopens the binary of an FMU,
 * instantiates it, sets parameters, runs N communication steps with given inputs and writes
 * the outputs. Used by tests/test_native_fmus.py to show that a native FMU runs without a
 * Python interpreter, and computes what its pythonfmu twin computes.
 *
 *   harness LIBRARY GUID SCRIPT OUTPUT
 *
 * SCRIPT: the FMI 2.0 lines of script.h (the loop both harnesses share): `real VR VALUE`,
 * `boolean VR 0|1`, `run DT N K M`, the value references and the inputs.
 * Exit status 0 on success, 1 on any FMI status other than fmi2OK (the FMU's log on stderr), 2
 * for a bad script.
 */
#include "fmu.h"
#include "script.h"

static int set_real(void *fmu, unsigned vr, const double *values, size_t n)
{
    Fmu *f = fmu;
    CHECK(f->set_real(f->c, &vr, n, values));
    return 0;
}

static int set_boolean(void *fmu, unsigned vr, int value)
{
    Fmu *f = fmu;
    fmi2Boolean b = value ? fmi2True : fmi2False;
    CHECK(f->set_boolean(f->c, &vr, 1, &b));
    return 0;
}

static int leave(void *fmu)
{
    Fmu *f = fmu;
    CHECK(f->leave(f->c));
    return 0;
}

static int step(void *fmu, double t, double dt)
{
    Fmu *f = fmu;
    CHECK(f->do_step(f->c, t, dt, fmi2True));
    return 0;
}

static int set_inputs(void *fmu, const unsigned *vr, size_t k, const double *values, size_t n)
{
    (void)n;
    Fmu *f = fmu;
    CHECK(f->set_real(f->c, vr, k, values));
    return 0;
}

static int get_outputs(void *fmu, const unsigned *vr, size_t m, double *values, size_t n)
{
    (void)n;
    Fmu *f = fmu;
    CHECK(f->get_real(f->c, vr, m, values));
    return 0;
}

static int finish(void *fmu)
{
    Fmu *f = fmu;
    CHECK(f->terminate(f->c));
    f->free_instance(f->c);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: harness LIBRARY GUID SCRIPT OUTPUT\n");
        return 2;
    }
    Fmu f;
    if (fmu_open(&f, argv[1], argv[2], "harness"))
        return 1;
    const Driver d = {"harness", 0, &f, set_real, set_boolean, leave, step, set_inputs, get_outputs, finish};
    return run_script(&d, argv[3], argv[4]);
}
