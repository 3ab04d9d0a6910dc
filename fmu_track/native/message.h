/* One-line error messages of the native models: DEFINE_FAIL(type) defines
 * `static int fail(type *owner, const char *format, ...)`, which formats the message into
 * owner->error (a char array) and returns -1, the models' failure status. */
#ifndef VTIM_NATIVE_MESSAGE_H
#define VTIM_NATIVE_MESSAGE_H
#include <stdarg.h>
#include <stdio.h>

#define DEFINE_FAIL(type)                                                                                            \
    __attribute__((format(printf, 2, 3))) static int fail(type *owner, const char *format, ...)                      \
    {                                                                                                                \
        va_list args;                                                                                                \
        va_start(args, format);                                                                                      \
        vsnprintf(owner->error, sizeof owner->error, format, args);                                                  \
        va_end(args);                                                                                                \
        return -1;                                                                                                   \
    }

#endif
