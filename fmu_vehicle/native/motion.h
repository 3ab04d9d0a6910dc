/* The vehicles' motion parameters (fmu_vehicle/parameters.py Motion), checked as there. */
#ifndef VTIM_MOTION_H
#define VTIM_MOTION_H
#include <math.h>
#include <stdio.h>

/* 0, or 1 with a message naming speed (m/s, finite, >= 0) or x_start (m, finite). */
static int motion_problem(double speed, double x_start, char *message, size_t size)
{
    if (!isfinite(speed) || speed < 0.0) {
        snprintf(message, size, "speed = %.17g m/s is not allowed; it must be finite and >= 0", speed);
        return 1;
    }
    if (!isfinite(x_start)) {
        snprintf(message, size, "x_start = %.17g is not allowed; a finite real number is required", x_start);
        return 1;
    }
    return 0;
}

#endif
