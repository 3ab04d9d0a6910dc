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

/* the checks both formats share: finite r, strictly increasing finite x; NULL if none fails */
static const char *check_samples(const record_t *record)
{
    for (ptrdiff_t i = 0; i < record->n; ++i)
        if (!isfinite(record->x[i]) || !isfinite(record->r[i]) || (i > 0 && !(record->x[i] > record->x[i - 1])))
            return "needs finite r and strictly increasing finite x";
    return NULL;
}

static const char *read_binary(FILE *f, record_t *record)
{
    int64_t n = 0;
    if (!little_endian())
        return "is little-endian; this machine is not";
    if (fread(&n, sizeof n, 1, f) != 1 || n < 2 || n > ((int64_t)1 << 40))
        return "has no sample count n >= 2";
    if (!(record->x = malloc((size_t)n * sizeof(double))) || !(record->r = malloc((size_t)n * sizeof(double))))
        return "does not fit in memory";
    if (fread(record->x, sizeof(double), (size_t)n, f) != (size_t)n ||
        fread(record->r, sizeof(double), (size_t)n, f) != (size_t)n)
        return "is shorter than its n samples of x and r";
    if (fgetc(f) != EOF)
        return "is longer than its n samples of x and r";
    record->n = (ptrdiff_t)n;
    return NULL;
}

/* two columns x r (m) a line, '#' comments and blank lines skipped (numpy.loadtxt's text) */
static const char *read_text(FILE *f, record_t *record, long *line_number)
{
    char line[512];
    size_t room = 0;
    while (fgets(line, sizeof line, f)) {
        ++*line_number;
        char *hash = strchr(line, '#');
        if (hash)
            *hash = '\0';
        char *rest = line;
        while (*rest == ' ' || *rest == '\t' || *rest == ',')
            ++rest;
        if (*rest == '\0' || *rest == '\n' || *rest == '\r')
            continue;
        double x, r;
        char tail[2];
        if (sscanf(rest, "%lf%*[ \t,]%lf %1s", &x, &r, tail) != 2)
            return "needs two numbers x r (m) on each line";
        if ((size_t)record->n == room) {
            room = room ? 2 * room : 1024;
            double *nx = realloc(record->x, room * sizeof(double)), *nr = nx ? realloc(record->r, room * sizeof(double)) : NULL;
            if (nx)
                record->x = nx;
            if (!nx || !nr)
                return "does not fit in memory";
            record->r = nr;
        }
        record->x[record->n] = x, record->r[record->n] = r;
        ++record->n;
    }
    *line_number = 0;
    return record->n >= 2 ? NULL : "has fewer than two samples";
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
    long line_number = 0;
    const char *problem;
    if (fread(magic, 1, 8, f) == 8 && memcmp(magic, MAGIC, 8) == 0) {
        problem = read_binary(f, record);
    } else {
        rewind(f);
        problem = read_text(f, record, &line_number);
    }
    problem = problem ? problem : check_samples(record);
    fclose(f);
    if (problem) {
        if (line_number > 0)
            snprintf(message, size, "irregularity record %s, line %ld, %s", path, line_number, problem);
        else
            snprintf(message, size, "irregularity record %s %s", path, problem);
        record_free(record);
        return -1;
    }
    return 0;
}

int record_at(const record_t *record, double x, double *r)
{
    if (!(record->n >= 2 && record->x[0] <= x && x <= record->x[record->n - 1]))
        return -1;
    *r = interp_one(x, record->x, record->r, record->n);
    return 0;
}
