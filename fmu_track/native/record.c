/* The bundled irregularity record (record.h): read, checked, looked up by ../interp.h. */
#include "record.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#pragma GCC diagnostic ignored "-Wunused-function" /* (track_core.h, which interp.h includes, has more than a lookup uses) */
#include "../interp.h"

static const char MAGIC[8] = {'V', 'T', 'I', 'M', 'R', 'E', 'C', '1'};

void record_free(record_t *record)
{
    free(record->x);
    free(record->r);
    record->x = record->r = NULL;
    record->n = 0;
}

static int little_endian(void)
{
    const uint16_t one = 1;
    unsigned char first;
    memcpy(&first, &one, 1);
    return first == 1;
}

int record_read(const char *path, record_t *record, char *message, size_t size)
{
    record->n = 0;
    record->x = record->r = NULL;
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(message, size, "irregularity record %s cannot be opened", path);
        return -1;
    }
    char magic[8];
    int64_t n = 0;
    const char *problem = NULL;
    if (!little_endian())
        problem = "is little-endian; this machine is not";
    else if (fread(magic, 1, 8, f) != 8 || memcmp(magic, MAGIC, 8) != 0)
        problem = "does not start with VTIMREC1";
    else if (fread(&n, sizeof n, 1, f) != 1 || n < 2 || n > ((int64_t)1 << 40))
        problem = "has no sample count n >= 2";
    else if (!(record->x = malloc((size_t)n * sizeof(double))) || !(record->r = malloc((size_t)n * sizeof(double))))
        problem = "does not fit in memory";
    else if (fread(record->x, sizeof(double), (size_t)n, f) != (size_t)n ||
             fread(record->r, sizeof(double), (size_t)n, f) != (size_t)n)
        problem = "is shorter than its n samples of x and r";
    else if (fgetc(f) != EOF)
        problem = "is longer than its n samples of x and r";
    for (int64_t i = 0; !problem && i < n; ++i)
        if (!isfinite(record->x[i]) || !isfinite(record->r[i]) || (i > 0 && !(record->x[i] > record->x[i - 1])))
            problem = "needs finite r and strictly increasing finite x";
    fclose(f);
    if (problem) {
        snprintf(message, size, "irregularity record %s %s", path, problem);
        record_free(record);
        return -1;
    }
    record->n = (ptrdiff_t)n;
    return 0;
}

int record_at(const record_t *record, double x, double *r)
{
    if (!(record->n >= 2 && record->x[0] <= x && x <= record->x[record->n - 1]))
        return -1;
    *r = interp_one(x, record->x, record->r, record->n);
    return 0;
}
