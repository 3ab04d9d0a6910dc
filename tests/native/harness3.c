/* harness.c for FMI 3.0: a plain C co-simulation master with no Python. It loads the binary of an
 * FMI 3.0 FMU (dlopen, or LoadLibrary on Windows), instantiates it, sets parameters, runs N
 * communication steps with given inputs and writes the outputs. Used by
 * tests/test_native_windows.py for the FMI 3.0 DLLs under wine, and the Linux binaries.
 *
 *   harness3 LIBRARY TOKEN SCRIPT OUTPUT
 *
 * SCRIPT: as harness.c's, where a value reference is an FMI 3.0 Float64 variable (an array is
 * one value reference and its values row-major):
 *   real VR N V1 .. VN    a Float64 variable of N values, set before initialisation
 *   run DT N K M NK NM    then K input and M output value references, then N lines of the NK
 *                         input values: step s is doStep(s DT, DT), then the inputs are set,
 *                         then the NM output values are read and written as one line, %.17g each.
 * Exit status 0 on success, 1 on any status other than fmi3OK (the FMU's log on stderr), 2 for a
 * bad script.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dl.h"
#include "fmi3Functions.h"

static void log_line(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%d] %s: %s\n", (int)status, category, message);
}

static void *symbol(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "%s is missing from the FMU's binary\n", name);
        exit(1);
    }
    return f;
}

#define CHECK(call)                                                                     \
    do {                                                                                \
        fmi3Status status_ = (call);                                                    \
        if (status_ != fmi3OK) {                                                        \
            fprintf(stderr, "%s returned status %d\n", #call, (int)status_);            \
            return 1;                                                                   \
        }                                                                               \
    } while (0)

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
    fmi3InstantiateCoSimulationTYPE *instantiate = symbol(lib, "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter = symbol(lib, "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *leave = symbol(lib, "fmi3ExitInitializationMode");
    fmi3SetFloat64TYPE *set = symbol(lib, "fmi3SetFloat64");
    fmi3GetFloat64TYPE *get = symbol(lib, "fmi3GetFloat64");
    fmi3DoStepTYPE *do_step = symbol(lib, "fmi3DoStep");
    fmi3TerminateTYPE *terminate = symbol(lib, "fmi3Terminate");
    fmi3FreeInstanceTYPE *free_instance = symbol(lib, "fmi3FreeInstance");
    fmi3Instance c = instantiate("harness3", argv[2], "", fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0, NULL,
                                 log_line, NULL);
    FILE *script = fopen(argv[3], "r"), *out = fopen(argv[4], "w");
    if (!c || !script || !out) {
        fprintf(stderr, "harness3: instantiating %s or opening %s, %s failed\n", argv[1], argv[3], argv[4]);
        return 1;
    }
    CHECK(enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    char word[16];
    unsigned vr;
    double dt = 0.0, start[64];
    int n = 0, k = 0, m = 0, nk = 0, nm = 0, count;
    while (fscanf(script, "%15s", word) == 1) {
        if (strcmp(word, "real") == 0 && fscanf(script, "%u %d", &vr, &count) == 2 && count > 0 && count <= 64) {
            for (int i = 0; i < count; ++i)
                if (fscanf(script, "%lf", &start[i]) != 1)
                    return 2;
            CHECK(set(c, &vr, 1, start, (size_t)count));
        } else if (strcmp(word, "run") == 0 && fscanf(script, "%lf %d %d %d %d %d", &dt, &n, &k, &m, &nk, &nm) == 6) {
            break;
        } else {
            fprintf(stderr, "harness3: bad script line at %s\n", word);
            return 2;
        }
    }
    CHECK(leave(c));
    fmi3ValueReference *in_vr = calloc((size_t)k + 1, sizeof *in_vr), *out_vr = calloc((size_t)m + 1, sizeof *out_vr);
    double *in = calloc((size_t)nk + 1, sizeof *in), *values = calloc((size_t)nm + 1, sizeof *values);
    for (int i = 0; i < k; ++i)
        if (fscanf(script, "%u", &in_vr[i]) != 1)
            return 2;
    for (int i = 0; i < m; ++i)
        if (fscanf(script, "%u", &out_vr[i]) != 1)
            return 2;
    fmi3Boolean event, stop, early;
    fmi3Float64 reached;
    for (int s = 0; s < n; ++s) {
        CHECK(do_step(c, s * dt, dt, fmi3True, &event, &stop, &early, &reached));
        for (int i = 0; i < nk; ++i)
            if (fscanf(script, "%lf", &in[i]) != 1)
                return 2;
        CHECK(set(c, in_vr, (size_t)k, in, (size_t)nk));
        CHECK(get(c, out_vr, (size_t)m, values, (size_t)nm));
        for (int i = 0; i < nm; ++i)
            fprintf(out, i ? " %.17g" : "%.17g", values[i]);
        fputc('\n', out);
    }
    CHECK(terminate(c));
    free_instance(c);
    free(in_vr);
    free(out_vr);
    free(in);
    free(values);
    fclose(out);
    fclose(script);
    return 0;
}
