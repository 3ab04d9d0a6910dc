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
#endif
