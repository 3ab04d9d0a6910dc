/* dlopen and dlsym, also on Windows (LoadLibraryA, GetProcAddress): for the C importers built
 * with mingw-w64 (tests/test_native_windows.py). */
#ifndef VTIM_TEST_DL_H
#define VTIM_TEST_DL_H
#ifdef _WIN32
#include <windows.h>
#define dlopen(path, flags) ((void *)LoadLibraryA(path))
#define dlsym(lib, name) ((void *)(size_t)GetProcAddress((HMODULE)(lib), (name)))
static const char *dlerror(void) { return "LoadLibraryA failed"; }
#else
#include <dlfcn.h>
#endif
#include <stdio.h>
#include <stdlib.h>

/* Function `name` of the loaded library `lib`; a missing one ends the program (status 1). */
static void *dl_symbol(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "%s is missing from the FMU's binary\n", name);
        exit(1);
    }
    return f;
}
#endif
