/* Python bindings of the vehicle's affine map and step (affine.h, which describes them). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "affine.h"
#include "newmark_core.h"

#define D ((Py_ssize_t)sizeof(double))

static void release(Py_buffer *b, const int *used, int count)
{
    for (int k = 0; k < count; ++k)
        if (used[k])
            PyBuffer_Release(&b[k]);
}

/* The bindings' arguments: nargs checked against `expected`, args[3] as a double into *scalar,
 * and the contiguous buffers of the other arguments in order (those from `first_out` on
 * writable; args[optional] may be None, leaving its slot unused). 0, or -1 with the exception
 * set and nothing held. */
static int parse(const char *name, PyObject *const *args, Py_ssize_t nargs, Py_ssize_t expected, int first_out,
                 int optional, double *scalar, Py_buffer *b, int *used)
{
    const int count = (int)expected - 1;
    for (int k = 0; k < count; ++k)
        used[k] = 0;
    if (nargs != expected) {
        PyErr_Format(PyExc_TypeError, "%s takes %zd arguments (%zd given)", name, expected, nargs);
        return -1;
    }
    *scalar = PyFloat_AsDouble(args[3]);
    if (*scalar == -1.0 && PyErr_Occurred())
        return -1;
    for (int k = 0; k < count; ++k) {
        const int at = k < 3 ? k : k + 1; /* (args[3] is the scalar) */
        if (at == optional && args[at] == Py_None)
            continue;
        if (PyObject_GetBuffer(args[at], &b[k], PyBUF_C_CONTIGUOUS | (at >= first_out ? PyBUF_WRITABLE : 0)) != 0) {
            release(b, used, count);
            return -1;
        }
        used[k] = 1;
    }
    return 0;
}

/* A ranges argument (rows x segments x 2 index_t), or None: 0, 1 (held in *b, the segments per row
 * in *segments), or -1 with the exception set */
static int ranges_arg(PyObject *arg, Py_ssize_t rows, Py_buffer *b, Py_ssize_t *segments)
{
    if (arg == Py_None)
        return 0;
    if (PyObject_GetBuffer(arg, b, PyBUF_C_CONTIGUOUS) != 0)
        return -1;
    const Py_ssize_t pair = 2 * (Py_ssize_t)sizeof(ptrdiff_t);
    *segments = rows > 0 ? b->len / (rows * pair) : 0;
    if (*segments > 0 && b->len == *segments * rows * pair)
        return 1;
    PyBuffer_Release(b);
    PyErr_SetString(PyExc_ValueError, "ranges: one [first, last + 1) pair per row is required");
    return -1;
}

/* affine(M, x, c, s, r | None, out[, ranges | None]) */
static PyObject *py_affine(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Py_buffer b[5], rb;
    int used[5];
    double s;
    if (parse("affine", args, nargs == 7 ? 6 : nargs, 6, 5, 4, &s, b, used) < 0)
        return NULL;
    const Py_ssize_t rows = b[4].len / D, cols = b[1].len / D;
    Py_ssize_t segments = 0;
    const int has_ranges = nargs == 7 ? ranges_arg(args[6], rows, &rb, &segments) : 0;
    if (has_ranges < 0) {
        release(b, used, 5);
        return NULL;
    }
    const int ok = b[0].len == rows * cols * D && b[2].len == rows * D && (!used[3] || b[3].len == rows * D) &&
                   b[4].len % D == 0;
    if (ok)
        affine_c(rows, cols, b[0].buf, b[1].buf, b[2].buf, s, used[3] ? b[3].buf : NULL, b[4].buf,
                 has_ranges ? rb.buf : NULL, segments);
    if (has_ranges)
        PyBuffer_Release(&rb);
    release(b, used, 5);
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "affine: buffer sizes do not match");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* vehicle_step(ops, F, Y1, t_end, Y, Y1_next, base, ranges) -> whether it stepped (vehicle_step_c;
 * sizes from Y (ny), F (n) and base (n_out)) */
static PyObject *py_vehicle_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Py_buffer b[6], rb;
    int used[6];
    double t_end;
    if (parse("vehicle_step", args, nargs == 8 ? 7 : nargs, 7, 4, -1, &t_end, b, used) < 0)
        return NULL;
    if (nargs != 8) {
        release(b, used, 6);
        PyErr_SetString(PyExc_TypeError, "vehicle_step takes 8 arguments");
        return NULL;
    }
    const Py_ssize_t ny = b[3].len / D, n = b[1].len / D, n_out = b[5].len / D;
    Py_ssize_t segments = 0;
    const int has_ranges = ranges_arg(args[7], 4 * ny + n_out, &rb, &segments); /* (A's 3 segments, D's, Q's) */
    if (has_ranges <= 0 || segments != 1) {
        if (has_ranges > 0)
            PyBuffer_Release(&rb);
        release(b, used, 6);
        if (has_ranges >= 0)
            PyErr_SetString(PyExc_ValueError, "vehicle_step: ranges of A (3 per row), D and Q are required");
        return NULL;
    }
    const int ok = b[0].len == (ny * ny + ny + ny * n + n_out * ny + 2 * n_out) * D && b[2].len == ny * D &&
                   b[4].len == ny * D;
    const int stepped = ok && vehicle_step_c(ny, n, n_out, b[0].buf, rb.buf, b[1].buf, b[2].buf, t_end, b[3].buf,
                                             b[4].buf, b[5].buf);
    PyBuffer_Release(&rb);
    release(b, used, 6);
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "vehicle_step: buffer sizes do not match");
        return NULL;
    }
    return PyBool_FromLong(stepped);
}

/* newmark_propagator(M, C, K, dt, A, B) -> whether K_eff is positive definite (newmark_core.h;
 * n from M (n x n), A 3n x 3n and B 3n x n written) */
static PyObject *py_newmark_propagator(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Py_buffer b[5];
    int used[5];
    double dt;
    if (parse("newmark_propagator", args, nargs, 6, 4, -1, &dt, b, used) < 0)
        return NULL;
    const Py_ssize_t n = (Py_ssize_t)(sqrt((double)(b[0].len / D)) + 0.5);
    const int ok = b[0].len == n * n * D && b[1].len == n * n * D && b[2].len == n * n * D &&
                   b[3].len == 9 * n * n * D && b[4].len == 3 * n * n * D;
    double *work = ok ? PyMem_Malloc((size_t)NEWMARK_WORK(n) * sizeof(double)) : NULL;
    const int factored = work && newmark_propagator_c(n, b[0].buf, b[1].buf, b[2].buf, dt, b[3].buf, b[4].buf, work) == 0;
    PyMem_Free(work);
    release(b, used, 5);
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "newmark_propagator: buffer sizes do not match");
        return NULL;
    }
    if (!work)
        return PyErr_NoMemory();
    return PyBool_FromLong(factored);
}

static PyMethodDef methods[] = {
    {"newmark_propagator", (PyCFunction)(void (*)(void))py_newmark_propagator, METH_FASTCALL,
     "newmark_propagator(M, C, K, dt, A, B): Newmark's step [u1; v1; a1] = A [u; v; a] + B f1"},
    {"vehicle_step", (PyCFunction)(void (*)(void))py_vehicle_step, METH_FASTCALL,
     "vehicle_step(ops, F, Y1, t_end, Y, Y1_next, base, ranges): commit the pending step for F, predict the next"},
    {"affine", (PyCFunction)(void (*)(void))py_affine, METH_FASTCALL,
     "affine(M, x, c, s, r, out[, ranges]): out = M x + (c + s r), r may be None; rows summed over ranges"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels", "Compiled step of the linear vehicle models.",
                                    -1, methods};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
