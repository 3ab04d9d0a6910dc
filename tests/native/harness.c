/* A plain C FMI 2.0 co-simulation master, with no Python: it dlopens the binary of an FMU,
 * instantiates it, sets parameters, runs N communication steps with given inputs and writes
 * the outputs. Used by tests/test_native_fmus.py to show that a native FMU runs without a
 * Python interpreter, and computes what its pythonfmu twin computes.
 *
 *   harness LIBRARY GUID SCRIPT OUTPUT
 *
 * SCRIPT (text, written by the test):
 *   real VR VALUE         a Real parameter, set before initialisation (any number of lines)
 *   boolean VR 0|1        a Boolean parameter
 *   run DT N K M          then K input value references, M output value references, then N
 *                         lines of K input values: step s is doStep(s DT, DT), then its inputs
 *                         are set (the end-of-step forces of direct feedthrough), then its M
 *                         outputs are read and written to OUTPUT as one line, %.17g each.
 * Exit status 0 on success, 1 on any FMI status other than fmi2OK (the FMU's log on stderr).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu.h"

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: harness LIBRARY GUID SCRIPT OUTPUT\n");
        return 2;
    }
    Fmu f;
    if (fmu_open(&f, argv[1], argv[2], "harness"))
        return 1;
    fmi2Component c = f.c;
    FILE *script = fopen(argv[3], "r"), *out = fopen(argv[4], "w");
    if (!script || !out) {
        fprintf(stderr, "harness: cannot open %s or %s\n", argv[3], argv[4]);
        return 1;
    }
    char word[16];
    unsigned vr;
    double value, dt = 0.0;
    int n = 0, k = 0, m = 0;
    while (fscanf(script, "%15s", word) == 1) {
        if (strcmp(word, "real") == 0 && fscanf(script, "%u %lf", &vr, &value) == 2) {
            CHECK(f.set_real(c, &vr, 1, &value));
        } else if (strcmp(word, "boolean") == 0 && fscanf(script, "%u %lf", &vr, &value) == 2) {
            fmi2Boolean b = value != 0.0;
            CHECK(f.set_boolean(c, &vr, 1, &b));
        } else if (strcmp(word, "run") == 0 && fscanf(script, "%lf %d %d %d", &dt, &n, &k, &m) == 4) {
            break;
        } else {
            fprintf(stderr, "harness: bad script line at %s\n", word);
            return 2;
        }
    }
    CHECK(f.leave(c));
    fmi2ValueReference *in_vr = calloc((size_t)k + 1, sizeof *in_vr), *out_vr = calloc((size_t)m + 1, sizeof *out_vr);
    double *in = calloc((size_t)k + 1, sizeof *in), *values = calloc((size_t)m + 1, sizeof *values);
    for (int i = 0; i < k; ++i)
        if (fscanf(script, "%u", &in_vr[i]) != 1)
            return 2;
    for (int i = 0; i < m; ++i)
        if (fscanf(script, "%u", &out_vr[i]) != 1)
            return 2;
    for (int s = 0; s < n; ++s) {
        CHECK(f.do_step(c, s * dt, dt, fmi2True));
        for (int i = 0; i < k; ++i)
            if (fscanf(script, "%lf", &in[i]) != 1)
                return 2;
        CHECK(f.set_real(c, in_vr, (size_t)k, in));
        CHECK(f.get_real(c, out_vr, (size_t)m, values));
        for (int i = 0; i < m; ++i)
            fprintf(out, i ? " %.17g" : "%.17g", values[i]);
        fputc('\n', out);
    }
    CHECK(f.terminate(c));
    f.free_instance(c);
    free(in_vr);
    free(out_vr);
    free(in);
    free(values);
    fclose(out);
    fclose(script);
    return 0;
}
