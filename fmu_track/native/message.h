/* One-line error messages of the native models: DEFINE_FAIL(name, type) defines
 * `static int name(type *owner, const char *format, ...)`, which formats the message into
 * owner->error (a char array) and returns -1, the models' failure status. (Each model its own
 * name: an FMU's model.c may include several models' .c files.) */
#ifndef VTIM_NATIVE_MESSAGE_H
#define VTIM_NATIVE_MESSAGE_H
#include <stdarg.h>
#include <stdio.h>

#define DEFINE_FAIL(name, type)                                                                                            \
    __attribute__((format(printf, 2, 3))) static int name(type *owner, const char *format, ...)                      \
    {                                                                                                                \
        va_list args;                                                                                                \
        va_start(args, format);                                                                                      \
        vsnprintf(owner->error, sizeof owner->error, format, args);                                                  \
        va_end(args);                                                                                                \
        return -1;                                                                                                   \
    }

#endif
