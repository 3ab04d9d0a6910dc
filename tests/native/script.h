/* The script loop of the C harnesses (harness.c for FMI 2.0, harness3.c for FMI 3.0), once: read
 * the parameter lines and set them, leave initialisation, then step with the given inputs and
 * write the outputs. Each harness gives the FMI calls of its version as a Driver. No Python.
 *
 * SCRIPT (text, written by the tests):
 *   real VR VALUE          a Real parameter (FMI 2.0), set before initialisation
 *   real VR N V1 .. VN     a Float64 variable of N values (FMI 3.0: an array is one value reference)
 *   boolean VR 0|1         a Boolean parameter (FMI 2.0)
 *   run DT N K M           (FMI 2.0) or run DT N K M NK NM (FMI 3.0: NK input, NM output values)
 *                          then K input and M output value references, then N lines of the input
 *                          values: step s is doStep(s DT, DT), then the inputs are set (the end-of-step
 *                          forces of direct feedthrough), then the outputs are read and written to
 *                          OUTPUT as one line, %.17g each.
 */
#ifndef VTIM_TEST_SCRIPT_H
#define VTIM_TEST_SCRIPT_H
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    const char *program;  /* for messages */
    int arrays;           /* 1: FMI 3.0's lines (counts of values); 0: FMI 2.0's */
    void *fmu;
    /* each returns 0 on success (an FMI status of OK), else 1 with the reason on stderr */
    int (*set_real)(void *fmu, unsigned vr, const double *values, size_t n);
    int (*set_boolean)(void *fmu, unsigned vr, int value); /* NULL: no boolean lines */
    int (*leave)(void *fmu);
    int (*step)(void *fmu, double t, double dt);
    int (*set_inputs)(void *fmu, const unsigned *vr, size_t k, const double *values, size_t n);
    int (*get_outputs)(void *fmu, const unsigned *vr, size_t m, double *values, size_t n);
    int (*finish)(void *fmu); /* terminate and free the instance */
} Driver;

/* Run SCRIPT `script_path` on the FMU of `d`, the outputs into `output_path`. The harness's exit
 * status: 0 done, 1 an FMI call failed or a file did not open, 2 a bad script. */
static int run_script(const Driver *d, const char *script_path, const char *output_path)
{
    FILE *script = fopen(script_path, "r"), *out = fopen(output_path, "w");
    if (!script || !out) {
        fprintf(stderr, "%s: cannot open %s or %s\n", d->program, script_path, output_path);
        return 1;
    }
    char word[16];
    unsigned vr;
    double dt = 0.0, start[64];
    int n = 0, k = 0, m = 0, nk = 0, nm = 0, count = 1;
    while (fscanf(script, "%15s", word) == 1) {
        if (strcmp(word, "real") == 0 && fscanf(script, "%u", &vr) == 1
            && (!d->arrays || (fscanf(script, "%d", &count) == 1 && count > 0 && count <= 64))) {
            for (int i = 0; i < count; ++i)
                if (fscanf(script, "%lf", &start[i]) != 1)
                    return 2;
            if (d->set_real(d->fmu, vr, start, (size_t)count))
                return 1;
        } else if (strcmp(word, "boolean") == 0 && d->set_boolean && fscanf(script, "%u %lf", &vr, &start[0]) == 2) {
            if (d->set_boolean(d->fmu, vr, start[0] != 0.0))
                return 1;
        } else if (strcmp(word, "run") == 0 && fscanf(script, "%lf %d %d %d", &dt, &n, &k, &m) == 4
                   && (!d->arrays || fscanf(script, "%d %d", &nk, &nm) == 2)) {
            break;
        } else {
            fprintf(stderr, "%s: bad script line at %s\n", d->program, word);
            return 2;
        }
    }
    if (!d->arrays)
        nk = k, nm = m;
    if (d->leave(d->fmu))
        return 1;
    unsigned *in_vr = calloc((size_t)k + 1, sizeof *in_vr), *out_vr = calloc((size_t)m + 1, sizeof *out_vr);
    double *in = calloc((size_t)nk + 1, sizeof *in), *values = calloc((size_t)nm + 1, sizeof *values);
    for (int i = 0; i < k; ++i)
        if (fscanf(script, "%u", &in_vr[i]) != 1)
            return 2;
    for (int i = 0; i < m; ++i)
        if (fscanf(script, "%u", &out_vr[i]) != 1)
            return 2;
    for (int s = 0; s < n; ++s) {
        if (d->step(d->fmu, s * dt, dt))
            return 1;
        for (int i = 0; i < nk; ++i)
            if (fscanf(script, "%lf", &in[i]) != 1)
                return 2;
        if (d->set_inputs(d->fmu, in_vr, (size_t)k, in, (size_t)nk) || d->get_outputs(d->fmu, out_vr, (size_t)m, values, (size_t)nm))
            return 1;
        for (int i = 0; i < nm; ++i)
            fprintf(out, i ? " %.17g" : "%.17g", values[i]);
        fputc('\n', out);
    }
    const int failed = d->finish(d->fmu);
    free(in_vr);
    free(out_vr);
    free(in);
    free(values);
    fclose(out);
    fclose(script);
    return failed;
}

#endif
