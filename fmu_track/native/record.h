/* The rail irregularity record a native track-with-contact FMU carries (resources/irregularity.bin),
 * read and looked up in plain C. Format (fmu_track/native/README; written by
 * orchestrator/excitation/records.py write_native_record), little-endian:
 *   "VTIMREC1" (8 bytes), int64 n >= 2, n float64 x (m, strictly increasing), n float64 r (m, finite).
 */
#ifndef VTIM_RECORD_H
#define VTIM_RECORD_H
#include <stddef.h>

typedef struct {
    ptrdiff_t n;
    double *x, *r; /* n each */
} record_t;

/* Read the record at `path` into `record`: the binary format above where the file starts with its
 * magic, else text of two columns x r (m) a line ('#' comments), as the pythonfmu twin reads a
 * text record. 0, or -1 with a message naming the file and what is wrong (nothing left allocated). */
int record_read(const char *path, record_t *record, char *message, size_t size);
void record_free(record_t *record);
/* r at x by numpy.interp's rule: 0, or -1 where x is not finite or outside [x_0, x_{n-1}]. */
int record_at(const record_t *record, double x, double *r);

#endif
