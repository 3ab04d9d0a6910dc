/* The compiled feedthrough loop (orchestrator/coupling/fmi_loop.py, issue 28): many steps of the
 * `feedthrough` scheme (orchestrator/coupling/schemes.py Feedthrough.step) in one call, over two
 * native FMI 2.0 FMUs whose functions it calls directly. The calls are those of the Python step,
 * in its order, with its buffers (the master's Reader and Writer arrays, orchestrator/coupling/driver.py),
 * and the contact Newton is contact_core.h's, as Coupler.contact calls it: so the records equal
 * those of the Python step bit for bit.
 *
 * Per step k (t = k dt): the vehicle's fmi2DoStep; fmi2GetReal of its x, z (and compliance);
 * fmi2SetReal of [the last forces; contact x] on the track; the track's fmi2DoStep; fmi2GetReal of
 * its compliance and z; the compliances scattered into the Newton's storage (absent entries
 * zero); the contact Newton (contact_step_c, or contact_step_band_c for a band narrower than n);
 * fmi2SetReal of the forces on the vehicle, and on the track on a recorded step; on a recorded
 * step, the two recording reads.
 *
 * The wheelset positions and the irregularity under them are made beforehand in Python for the
 * stretch (any irregularity, vectorised). A step whose positions read from the vehicle are not
 * those bits stops the loop after the vehicle's read (stop = STOP_POSITIONS): Python finishes that
 * step. Any FMI status above fmi2Warning, or a Newton that fails, stops it too (STOP_FAILED, with
 * the call and its status): Python raises the error the Python step would.
 *
 * No FMI header is included: the three function types below are FMI 2.0's (fmi2Functions.h),
 * with fmi2Component a pointer, fmi2Real double, fmi2ValueReference unsigned int, fmi2Boolean and
 * fmi2Status int. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "contact_core.h"

typedef int (*do_step_t)(void *component, double t, double h, int no_set_prior_state);
typedef int (*get_real_t)(void *component, const unsigned int *refs, size_t n, double *values);
typedef int (*set_real_t)(void *component, const unsigned int *refs, size_t n, const double *values);

enum { FMI_WARNING = 1 };
enum { STOP_DONE = 0, STOP_POSITIONS = 1, STOP_FAILED = 2 };
/* the calls of a step, in order (fmi_loop.py CALLS names them) */
enum { VEHICLE_STEP, VEHICLE_READ, TRACK_WRITE, TRACK_STEP, TRACK_READ, NEWTON, VEHICLE_FORCES, TRACK_FORCES,
       VEHICLE_RECORD, TRACK_RECORD };

typedef struct { /* one vectorised fmi2GetReal or fmi2SetReal, bound to fixed references and a buffer */
    void *component;
    void *function;
    const unsigned int *refs;
    index_t count;
    double *values;
} real_call_t;

typedef struct {
    index_t n, n_track;          /* wheelsets, track contacts (spare ones ride with the rearmost wheelset) */
    double dt;
    void *vehicle, *track;       /* the components */
    void *vehicle_do_step, *track_do_step;
    real_call_t vehicle_read;    /* x, z (compliance) */
    real_call_t track_write;     /* [forces (n); contact x (n_track)] */
    real_call_t track_read;      /* (compliance,) z */
    real_call_t vehicle_forces, track_forces, vehicle_record, track_record;
    index_t x_at, z_at, rail_z_at; /* where x and z start in vehicle_read.values, z in track_read.values */
    double *wheel_C, *rail_C;    /* the Newton's compliance storage: n x n, or n x (2 band + 1) */
    index_t band;                /* -1: dense */
    const index_t *wheel_at, *rail_at; /* the read entries' places in that storage; NULL: the read values are it */
    index_t wheel_count, rail_count;
    const double *wheel_values, *rail_values; /* the read entries (views of the read buffers) */
    double hertz, tol;
    index_t max_iter;
    const double *offset;        /* n: the gap's static offset */
    double *force, *force_before; /* n each: the last two steps' forces (updated) */
    double *F, *newton_step, *work; /* n, n, n (2 n + 5): the Newton's (Coupler.contact_work) */
    index_t iterations;          /* out: Newton iterations of the steps made */
    index_t rows;                /* out: rows recorded */
    index_t *record_step, *record_iterations; /* per row: the step of the call, its iterations */
    double *record_force, *record_vehicle, *record_track; /* per row: F, vehicle_record's values, track_record's */
    index_t stop, failed_call, status; /* out: why the call stopped; the call that failed and its status */
} loop_t;

static int read_real(const real_call_t *c)
{
    return ((get_real_t)c->function)(c->component, c->refs, (size_t)c->count, c->values);
}

static int write_real(const real_call_t *c)
{
    return ((set_real_t)c->function)(c->component, c->refs, (size_t)c->count, c->values);
}

static index_t failed(loop_t *L, index_t s, index_t call, index_t status)
{
    L->stop = STOP_FAILED;
    L->failed_call = call;
    L->status = status;
    return s;
}

/* Steps k .. k + count - 1 at positions X with irregularity R (count x n each), record[s] saying
 * which are recorded; returns the steps made (L->stop: why fewer than count). */
static index_t steps_c(loop_t *L, index_t k, const double *X, const double *R, const unsigned char *record,
                       index_t count)
{
    const index_t n = L->n;
    int status;
    L->rows = 0;
    L->stop = STOP_DONE;
    for (index_t s = 0; s < count; ++s) {
        const double t = (double)(k + s) * L->dt;
        const double *x = L->vehicle_read.values + L->x_at, *r = R + s * n;
        if ((status = ((do_step_t)L->vehicle_do_step)(L->vehicle, t, L->dt, 1)) != 0)
            if (status > FMI_WARNING)
                return failed(L, s, VEHICLE_STEP, status);
        if ((status = read_real(&L->vehicle_read)) > FMI_WARNING)
            return failed(L, s, VEHICLE_READ, status);
        if (memcmp(x, X + s * n, n * sizeof(double)) != 0) {
            L->stop = STOP_POSITIONS; /* not the positions the irregularity was made for */
            return s;
        }
        double *fx = L->track_write.values; /* [forces; contact x] (FmuPair.contact_x) */
        memcpy(fx, L->force, n * sizeof(double));
        memcpy(fx + n, x, n * sizeof(double));
        if (L->n_track > n) {
            double least = x[0]; /* as Python's min of a list */
            for (index_t i = 1; i < n; ++i)
                if (x[i] < least)
                    least = x[i];
            for (index_t i = n; i < L->n_track; ++i)
                fx[n + i] = least;
        }
        if ((status = write_real(&L->track_write)) > FMI_WARNING)
            return failed(L, s, TRACK_WRITE, status);
        if ((status = ((do_step_t)L->track_do_step)(L->track, t, L->dt, 1)) > FMI_WARNING)
            return failed(L, s, TRACK_STEP, status);
        if ((status = read_real(&L->track_read)) > FMI_WARNING)
            return failed(L, s, TRACK_READ, status);
        if (L->wheel_at)
            for (index_t i = 0; i < L->wheel_count; ++i)
                L->wheel_C[L->wheel_at[i]] = L->wheel_values[i];
        if (L->rail_at)
            for (index_t i = 0; i < L->rail_count; ++i)
                L->rail_C[L->rail_at[i]] = L->rail_values[i];
        const double *wheel_z = L->vehicle_read.values + L->z_at, *rail_z = L->track_read.values + L->rail_z_at;
        const index_t it =
            L->band < 0 ? contact_step_c(n, L->hertz, wheel_z, L->offset, rail_z, r, L->wheel_C, L->rail_C, L->force,
                                         L->force_before, L->tol, L->max_iter, L->F, L->newton_step, L->work)
                        : contact_step_band_c(n, L->band, L->hertz, wheel_z, L->offset, rail_z, r, L->wheel_C,
                                              L->rail_C, L->force, L->force_before, L->tol, L->max_iter, L->F,
                                              L->newton_step, L->work);
        if (it < 0)
            return failed(L, s, NEWTON, it);
        memcpy(L->vehicle_forces.values, L->F, n * sizeof(double));
        if ((status = write_real(&L->vehicle_forces)) > FMI_WARNING)
            return failed(L, s, VEHICLE_FORCES, status);
        if (record[s]) {
            memcpy(L->track_forces.values, L->F, n * sizeof(double));
            if ((status = write_real(&L->track_forces)) > FMI_WARNING)
                return failed(L, s, TRACK_FORCES, status);
        }
        memcpy(L->force_before, L->force, n * sizeof(double));
        memcpy(L->force, L->F, n * sizeof(double));
        L->iterations += it;
        if (record[s]) { /* Coupler.record: the vehicle's outputs, then the track's */
            const index_t row = L->rows++;
            L->record_step[row] = s;
            L->record_iterations[row] = it;
            memcpy(L->record_force + row * n, L->F, n * sizeof(double));
            if ((status = read_real(&L->vehicle_record)) > FMI_WARNING)
                return failed(L, s, VEHICLE_RECORD, status);
            memcpy(L->record_vehicle + row * L->vehicle_record.count, L->vehicle_record.values,
                   L->vehicle_record.count * sizeof(double));
            if ((status = read_real(&L->track_record)) > FMI_WARNING)
                return failed(L, s, TRACK_RECORD, status);
            memcpy(L->record_track + row * L->track_record.count, L->track_record.values,
                   L->track_record.count * sizeof(double));
        }
    }
    return count;
}

/* steps(loop, k, X, R, record) -> steps made; X and R: count x n, record: count bytes, at most
 * the record buffers' rows (the structure is trusted: orchestrator/coupling/fmi_loop.py builds it) */
static PyObject *py_steps(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 5) {
        PyErr_Format(PyExc_TypeError, "steps takes 5 arguments (%zd given)", nargs);
        return NULL;
    }
    const Py_ssize_t k = PyLong_AsSsize_t(args[1]);
    if (k == -1 && PyErr_Occurred())
        return NULL;
    Py_buffer b[4];
    PyObject *const buffers[4] = {args[0], args[2], args[3], args[4]};
    int m = 0;
    for (; m < 4; ++m)
        if (PyObject_GetBuffer(buffers[m], &b[m], PyBUF_C_CONTIGUOUS | (m == 0 ? PyBUF_WRITABLE : 0)) != 0)
            break;
    index_t made = -1;
    if (m == 4) {
        loop_t *L = b[0].buf;
        const Py_ssize_t row = L->n * (Py_ssize_t)sizeof(double);
        if (b[0].len == (Py_ssize_t)sizeof(loop_t) && b[1].len % row == 0 && b[2].len == b[1].len &&
            b[3].len * row == b[1].len)
            made = steps_c(L, k, b[1].buf, b[2].buf, b[3].buf, b[3].len);
        else
            PyErr_SetString(PyExc_ValueError, "steps: buffer sizes do not match");
    }
    for (int j = 0; j < m; ++j)
        PyBuffer_Release(&b[j]);
    return made < 0 ? NULL : PyLong_FromSsize_t(made);
}

static PyMethodDef methods[] = {
    {"steps", (PyCFunction)(void (*)(void))py_steps, METH_FASTCALL,
     "steps(loop, k, X, R, record): feedthrough steps k, k + 1, ... over two FMI 2.0 FMUs at positions X with "
     "irregularity R, those with record[s] recorded; the steps made"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_fmi_loop",
                                    "The compiled feedthrough loop over native FMI 2.0 FMUs.", -1, methods};

PyMODINIT_FUNC PyInit__fmi_loop(void) { return PyModule_Create(&module); }
