/* Loading one FMU's binary and its FMI 2.0 functions with dlopen (LoadLibrary on Windows: the
 * harness cross-compiled with mingw-w64, tests/test_native_windows.py), for the plain C masters
 * of the tests (harness.c, couple.c). No Python. */
#ifndef VTIM_TEST_FMU_H
#define VTIM_TEST_FMU_H
#include "dl.h"
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

typedef struct {
    fmi2Component c;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *leave;
    fmi2SetRealTYPE *set_real;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Fmu;


static void log_line(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                     fmi2String message, ...)
{
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%d] %s %s: ", (int)status, name, category);
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

/* dlopen `library`, instantiate it as `name` with logging on, set up the experiment at t = 0
 * and enter initialisation mode. 0, or 1 with the reason on stderr. */
static int fmu_open(Fmu *f, const char *library, const char *guid, const char *name)
{
    void *lib = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "%s\n", dlerror());
        return 1;
    }
    fmi2InstantiateTYPE *instantiate = dl_symbol(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = dl_symbol(lib, "fmi2SetupExperiment");
    f->enter = dl_symbol(lib, "fmi2EnterInitializationMode");
    f->leave = dl_symbol(lib, "fmi2ExitInitializationMode");
    f->set_real = dl_symbol(lib, "fmi2SetReal");
    f->set_boolean = dl_symbol(lib, "fmi2SetBoolean");
    f->get_real = dl_symbol(lib, "fmi2GetReal");
    f->do_step = dl_symbol(lib, "fmi2DoStep");
    f->terminate = dl_symbol(lib, "fmi2Terminate");
    f->free_instance = dl_symbol(lib, "fmi2FreeInstance");
    static const fmi2CallbackFunctions callbacks = {log_line, calloc, free, NULL, NULL};
    f->c = instantiate(name, fmi2CoSimulation, guid, "", &callbacks, fmi2False, fmi2True);
    if (!f->c) {
        fprintf(stderr, "fmi2Instantiate of %s failed\n", library);
        return 1;
    }
    if (setup(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK || f->enter(f->c) != fmi2OK) {
        fprintf(stderr, "setting up %s failed\n", library);
        return 1;
    }
    return 0;
}

#define CHECK(call)                                                                     \
    do {                                                                                \
        fmi2Status status_ = (call);                                                    \
        if (status_ != fmi2OK) {                                                        \
            fprintf(stderr, "%s returned status %d\n", #call, (int)status_);            \
            return 1;                                                                   \
        }                                                                               \
    } while (0)

#endif
