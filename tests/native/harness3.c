/* harness.c for FMI 3.0: a plain C co-simulation master with no Python. It loads the binary of an
 * FMI 3.0 FMU (dlopen, or LoadLibrary on Windows), instantiates it, sets parameters, runs N
 * communication steps with given inputs and writes the outputs. Used by
 * tests/test_native_windows.py for the FMI 3.0 DLLs under wine, and the Linux binaries.
 *
 *   harness3 LIBRARY TOKEN SCRIPT OUTPUT
 *
 * SCRIPT: the FMI 3.0 lines of script.h (the loop both harnesses share), where a value reference
 * is a Float64 variable (an array is one value reference and its values row-major):
 * `real VR N V1 .. VN`, `run DT N K M NK NM`, the value references and the inputs.
 * Exit status 0 on success, 1 on any status other than fmi3OK (the FMU's log on stderr), 2 for a
 * bad script.
 */
#include "dl.h"
#include "fmi3Functions.h"
#include "script.h"

static void log_line(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%d] %s: %s\n", (int)status, category, message);
}

#define CHECK(call)                                                                     \
    do {                                                                                \
        fmi3Status status_ = (call);                                                    \
        if (status_ != fmi3OK) {                                                        \
            fprintf(stderr, "%s returned status %d\n", #call, (int)status_);            \
            return 1;                                                                   \
        }                                                                               \
    } while (0)

typedef struct {
    fmi3Instance c;
    fmi3ExitInitializationModeTYPE *leave;
    fmi3SetFloat64TYPE *set;
    fmi3GetFloat64TYPE *get;
    fmi3DoStepTYPE *do_step;
    fmi3TerminateTYPE *terminate;
    fmi3FreeInstanceTYPE *free_instance;
} Fmu3;

static int set_real(void *fmu, unsigned vr, const double *values, size_t n)
{
    Fmu3 *f = fmu;
    CHECK(f->set(f->c, &vr, 1, values, n));
    return 0;
}

static int leave(void *fmu)
{
    Fmu3 *f = fmu;
    CHECK(f->leave(f->c));
    return 0;
}

static int step(void *fmu, double t, double dt)
{
    Fmu3 *f = fmu;
    fmi3Boolean event, stop, early;
    fmi3Float64 reached;
    CHECK(f->do_step(f->c, t, dt, fmi3True, &event, &stop, &early, &reached));
    return 0;
}

static int set_inputs(void *fmu, const unsigned *vr, size_t k, const double *values, size_t n)
{
    Fmu3 *f = fmu;
    CHECK(f->set(f->c, vr, k, values, n));
    return 0;
}

static int get_outputs(void *fmu, const unsigned *vr, size_t m, double *values, size_t n)
{
    Fmu3 *f = fmu;
    CHECK(f->get(f->c, vr, m, values, n));
    return 0;
}

static int finish(void *fmu)
{
    Fmu3 *f = fmu;
    CHECK(f->terminate(f->c));
    f->free_instance(f->c);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: harness3 LIBRARY TOKEN SCRIPT OUTPUT\n");
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "cannot load %s: %s\n", argv[1], dlerror());
        return 1;
    }
    fmi3InstantiateCoSimulationTYPE *instantiate = dl_symbol(lib, "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter = dl_symbol(lib, "fmi3EnterInitializationMode");
    Fmu3 f = {NULL, dl_symbol(lib, "fmi3ExitInitializationMode"), dl_symbol(lib, "fmi3SetFloat64"),
              dl_symbol(lib, "fmi3GetFloat64"), dl_symbol(lib, "fmi3DoStep"), dl_symbol(lib, "fmi3Terminate"),
              dl_symbol(lib, "fmi3FreeInstance")};
    f.c = instantiate("harness3", argv[2], "", fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0, NULL, log_line, NULL);
    if (!f.c) {
        fprintf(stderr, "harness3: instantiating %s failed\n", argv[1]);
        return 1;
    }
    CHECK(enter(f.c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    const Driver d = {"harness3", 1, &f, set_real, NULL, leave, step, set_inputs, get_outputs, finish};
    return run_script(&d, argv[3], argv[4]);
}
