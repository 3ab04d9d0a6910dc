/* Python bindings of the track kernels (track_core.h, contact_core.h and interp.h, which describe
 * them): contiguous numpy buffers in, nothing allocated. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "contact_core.h"
#include "interp.h"
#include "track_core.h"

/* -- Python bindings: contiguous buffers in, nothing allocated ---------------------------- */

static void release(Py_buffer *b, const int *used, int count)
{
    for (int k = 0; k < count; ++k)
        if (used[k])
            PyBuffer_Release(&b[k]);
}

/* The buffers of args[which[k]], writable where asked; None leaves slot k unused where
 * optional[k]. 0, or -1 with the exception set and nothing held. */
static int acquire(PyObject *const *args, int count, const int *which, const int *writable,
                   const int *optional, Py_buffer *b, int *used)
{
    for (int k = 0; k < count; ++k) {
        used[k] = 0;
        PyObject *o = args[which[k]];
        if (optional && optional[k] && o == Py_None)
            continue;
        if (PyObject_GetBuffer(o, &b[k], PyBUF_C_CONTIGUOUS | (writable[k] ? PyBUF_WRITABLE : 0)) != 0) {
            release(b, used, k);
            return -1;
        }
        used[k] = 1;
    }
    return 0;
}

static int check_args(const char *name, Py_ssize_t nargs, Py_ssize_t expected)
{
    if (nargs == expected)
        return 0;
    PyErr_Format(PyExc_TypeError, "%s takes %zd arguments (%zd given)", name, expected, nargs);
    return -1;
}

static PyObject *size_error(const char *name)
{
    PyErr_Format(PyExc_ValueError, "%s: buffer sizes (or DOFs) do not match", name);
    return NULL;
}

#define D ((Py_ssize_t)sizeof(double))

/* free_increment(stepper, coef, Y, out, load_dofs | None, load_values | None, r, subtract | None) */
static PyObject *py_free_increment(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const int which[7] = {0, 1, 2, 3, 4, 5, 7}, writable[7] = {0, 0, 0, 1, 0, 0, 0},
                     optional[7] = {0, 0, 0, 0, 1, 1, 1};
    Py_buffer b[7];
    int used[7];
    if (check_args("free_increment", nargs, 8) < 0)
        return NULL;
    const double r = PyFloat_AsDouble(args[6]);
    if ((r == -1.0 && PyErr_Occurred()) || acquire(args, 7, which, writable, optional, b, used) < 0)
        return NULL;
    const stepper_t *s = b[0].buf;
    const index_t n_load = used[4] ? (index_t)(b[4].len / (Py_ssize_t)sizeof(index_t)) : 0;
    int ok = b[0].len == (Py_ssize_t)sizeof(stepper_t) && b[1].len == 9 * D && b[2].len == 3 * s->n * D &&
             b[3].len == s->n * D && used[4] == used[5] && (!used[5] || b[5].len == n_load * D) &&
             (!used[6] || b[6].len == s->n * D);
    for (index_t k = 0; ok && k < n_load; ++k)
        ok = ((const index_t *)b[4].buf)[k] >= 0 && ((const index_t *)b[4].buf)[k] < s->n;
    if (ok)
        free_increment_c(s, b[1].buf, b[2].buf, b[3].buf, n_load, used[4] ? b[4].buf : NULL,
                         used[5] ? b[5].buf : NULL, r, used[6] ? b[6].buf : NULL);
    release(b, used, 7);
    if (!ok)
        return size_error("free_increment");
    Py_RETURN_NONE;
}

/* advance(G, Y, d, out) */
static PyObject *py_advance(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const int which[4] = {0, 1, 2, 3}, writable[4] = {0, 0, 0, 1};
    Py_buffer b[4];
    int used[4];
    if (check_args("advance", nargs, 4) < 0 || acquire(args, 4, which, writable, NULL, b, used) < 0)
        return NULL;
    const Py_ssize_t n = b[2].len / D;
    const int ok = b[0].len == 12 * D && b[1].len == 3 * n * D && b[3].len == b[1].len;
    if (ok)
        advance_c((index_t)n, b[0].buf, b[1].buf, b[2].buf, b[3].buf);
    release(b, used, 4);
    if (!ok)
        return size_error("advance");
    Py_RETURN_NONE;
}

/* The track structure and `count` - 1 arrays of m doubles (x or F, then an output of
 * out_per_contact doubles per contact); the structure itself is trusted (fmu_track/kernels.py
 * builds it). 0, or -1 with the exception set and nothing held. */
static int track_args(const char *name, PyObject *const *args, int count, index_t out_per_contact, Py_buffer *b,
                      int *used, track_t **t)
{
    static const int which[3] = {0, 1, 2}, writable[3] = {0, 0, 1};
    if (acquire(args, count, which, writable, NULL, b, used) < 0)
        return -1;
    *t = b[0].buf;
    if (b[0].len == (Py_ssize_t)sizeof(track_t) && b[1].len == (*t)->m * D &&
        (count < 3 || b[2].len == out_per_contact * (*t)->m * D))
        return 0;
    release(b, used, count);
    size_error(name);
    return -1;
}

/* fn(track, values) for one array of m doubles */
static PyObject *track_call(const char *name, PyObject *const *args, Py_ssize_t nargs,
                            void (*fn)(track_t *, const double *))
{
    Py_buffer b[2];
    int used[2];
    track_t *t;
    if (check_args(name, nargs, 2) < 0 || track_args(name, args, 2, 0, b, used, &t) < 0)
        return NULL;
    fn(t, b[1].buf);
    release(b, used, 2);
    Py_RETURN_NONE;
}

/* track_predict(track, x) */
static PyObject *py_track_predict(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return track_call("track_predict", args, nargs, track_predict_c);
}

/* track_commit(track, F) */
static PyObject *py_track_commit(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return track_call("track_commit", args, nargs, track_commit_c);
}

/* track_response(track, F, out, layers): out = rail z, vz, az, then (layers) slab z, CSL z */
static PyObject *py_track_response(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Py_buffer b[3];
    int used[3];
    track_t *t;
    if (check_args("track_response", nargs, 4) < 0)
        return NULL;
    const int layers = PyObject_IsTrue(args[3]);
    if (layers < 0 || track_args("track_response", args, 3, layers ? 5 : 3, b, used, &t) < 0)
        return NULL;
    track_response_c(t, b[1].buf, layers, b[2].buf);
    release(b, used, 3);
    Py_RETURN_NONE;
}

/* track_step(track, F, x, compliance, shift_limit, length, use_equilibrium) -> whether it
 * stepped (track_step_c) */
static PyObject *py_track_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const int which[4] = {0, 1, 2, 3}, writable[4] = {0, 0, 0, 1};
    Py_buffer b[4];
    int used[4];
    if (check_args("track_step", nargs, 7) < 0)
        return NULL;
    const double shift_limit = PyFloat_AsDouble(args[4]), length = PyFloat_AsDouble(args[5]);
    const int use_equilibrium = PyObject_IsTrue(args[6]);
    if (PyErr_Occurred() || use_equilibrium < 0 || acquire(args, 4, which, writable, NULL, b, used) < 0)
        return NULL;
    const track_t *t = b[0].buf;
    const int ok = b[0].len == (Py_ssize_t)sizeof(track_t) && b[1].len == t->m * D && b[2].len == t->m * D &&
                   b[3].len == t->m * t->m * D;
    const int stepped = ok && track_step_c(b[0].buf, b[1].buf, b[2].buf, shift_limit, length, use_equilibrium, b[3].buf);
    release(b, used, 4);
    if (!ok)
        return size_error("track_step");
    return PyBool_FromLong(stepped);
}

#define MAX_BLOCKS 8

/* interp_sum(x, out, blocks) -> whether it interpolated (interp_sum_c); blocks: a tuple
 * (xp_1, fp_1, xp_2, fp_2, ...) of at most MAX_BLOCKS pairs of equal-length sample arrays */
static PyObject *py_interp_sum(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_args("interp_sum", nargs, 3) < 0)
        return NULL;
    PyObject *blocks = args[2];
    if (!PyTuple_Check(blocks) || PyTuple_GET_SIZE(blocks) % 2 || PyTuple_GET_SIZE(blocks) < 2 ||
        PyTuple_GET_SIZE(blocks) > 2 * MAX_BLOCKS) {
        PyErr_Format(PyExc_ValueError, "interp_sum: blocks must be a tuple of 1 to %d (xp, fp) pairs", MAX_BLOCKS);
        return NULL;
    }
    const int count = 2 + (int)PyTuple_GET_SIZE(blocks);
    PyObject *objects[2 + 2 * MAX_BLOCKS];
    static const int which[2 + 2 * MAX_BLOCKS] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17},
                     writable[2 + 2 * MAX_BLOCKS] = {0, 1};
    objects[0] = args[0];
    objects[1] = args[1];
    for (int k = 2; k < count; ++k)
        objects[k] = PyTuple_GET_ITEM(blocks, k - 2);
    Py_buffer b[2 + 2 * MAX_BLOCKS];
    int used[2 + 2 * MAX_BLOCKS];
    if (acquire(objects, count, which, writable, NULL, b, used) < 0)
        return NULL;
    const index_t n = b[0].len / D, pairs = (count - 2) / 2;
    const double *xp[MAX_BLOCKS], *fp[MAX_BLOCKS];
    index_t len[MAX_BLOCKS];
    int ok = b[1].len == n * D;
    for (index_t k = 0; ok && k < pairs; ++k) {
        xp[k] = b[2 + 2 * k].buf;
        fp[k] = b[3 + 2 * k].buf;
        len[k] = b[2 + 2 * k].len / D;
        ok = len[k] > 0 && b[3 + 2 * k].len == len[k] * D;
    }
    const int done = ok && interp_sum_c(n, b[0].buf, pairs, xp, fp, len, b[1].buf);
    release(b, used, count);
    if (!ok)
        return size_error("interp_sum");
    return PyBool_FromLong(done);
}

/* What the two Newton bindings take: their buffers (at most 11), the Hertz coefficient, tol,
 * max_iter, and the wheelsets n (from the first buffer's length). */
typedef struct {
    Py_buffer b[11];
    int used[11], count;
    double c, tol;
    index_t max_iter;
    Py_ssize_t n;
} newton_args_t;

/* A Newton binding's arguments: nargs checked against `expected`, the Hertz coefficient args[0],
 * tol args[at] and max_iter args[at + 1], and the `count` buffers of args[which[k]] (writable
 * where asked). 0, or -1 with the exception set and nothing held. */
static int newton_args(const char *name, PyObject *const *args, Py_ssize_t nargs, Py_ssize_t expected, int at,
                       int count, const int *which, const int *writable, newton_args_t *a)
{
    if (check_args(name, nargs, expected) < 0)
        return -1;
    a->c = PyFloat_AsDouble(args[0]);
    a->tol = PyFloat_AsDouble(args[at]);
    a->max_iter = PyLong_AsSsize_t(args[at + 1]);
    if (PyErr_Occurred() || acquire(args, count, which, writable, NULL, a->b, a->used) < 0)
        return -1;
    a->count = count;
    a->n = a->b[0].len / D;
    return 0;
}

/* A Newton binding's end: the buffers released, then the iterations, or the size error. */
static PyObject *newton_result(const char *name, newton_args_t *a, int ok, index_t result)
{
    release(a->b, a->used, a->count);
    return ok ? PyLong_FromSsize_t(result) : size_error(name);
}

/* contact_solve(c, gap, coupling, guess, F, tol, max_iter, step, work) -> iterations */
static PyObject *py_contact_solve(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const int which[6] = {1, 2, 3, 4, 7, 8}, writable[6] = {0, 0, 0, 1, 1, 1};
    newton_args_t a;
    if (newton_args("contact_solve", args, nargs, 9, 5, 6, which, writable, &a) < 0)
        return NULL;
    const Py_ssize_t n = a.n;
    const Py_buffer *b = a.b;
    /* the coupling n x n (dense), or n x w with w = 2 b + 1 < n (banded, contact_solve_band_c) */
    const Py_ssize_t w = n > 0 ? b[1].len / (n * D) : 0, band = w < n ? (w - 1) / 2 : -1;
    const int ok = n > 0 && w <= n && b[1].len == n * w * D && (band < 0 || w % 2 == 1) && b[2].len == n * D &&
                   b[3].len == n * D && b[4].len == n * D && b[5].len >= n * (w + 4) * D;
    index_t result = 0;
    if (ok && band < 0)
        result = contact_solve_c((index_t)n, a.c, b[0].buf, b[1].buf, b[2].buf, b[3].buf, a.tol, a.max_iter,
                                 b[4].buf, b[5].buf);
    else if (ok)
        result = contact_solve_band_c((index_t)n, (index_t)band, a.c, b[0].buf, b[1].buf, b[2].buf, b[3].buf, a.tol,
                                      a.max_iter, b[4].buf, b[5].buf);
    return newton_result("contact_solve", &a, ok, result);
}

/* contact_step(c, wheel_z, offset, rail_z, r, wheel_C, rail_C, force, force_before, tol, max_iter, F, step, work)
 * -> iterations */
static PyObject *py_contact_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const int which[11] = {1, 2, 3, 4, 5, 6, 7, 8, 11, 12, 13}, writable[11] = {0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1};
    newton_args_t a;
    if (newton_args("contact_step", args, nargs, 14, 9, 11, which, writable, &a) < 0)
        return NULL;
    const Py_ssize_t n = a.n;
    const Py_buffer *b = a.b;
    /* the compliances n x n (dense), or n x w with w = 2 b + 1 < n (banded, contact_step_band_c) */
    const Py_ssize_t w = n > 0 ? b[4].len / (n * D) : 0, band = w < n ? (w - 1) / 2 : -1;
    int ok = n > 0 && w <= n && b[4].len == n * w * D && (band < 0 || w % 2 == 1) &&
             b[10].len >= n * (band < 0 ? 2 * n + 5 : 2 * w + 5) * D;
    for (int k = 0; k < 10; ++k)
        ok = ok && b[k].len == (k == 4 || k == 5 ? n * w : n) * D;
    index_t result = 0;
    if (ok && band < 0)
        result = contact_step_c((index_t)n, a.c, b[0].buf, b[1].buf, b[2].buf, b[3].buf, b[4].buf, b[5].buf,
                                b[6].buf, b[7].buf, a.tol, a.max_iter, b[8].buf, b[9].buf, b[10].buf);
    else if (ok)
        result = contact_step_band_c((index_t)n, (index_t)band, a.c, b[0].buf, b[1].buf, b[2].buf, b[3].buf,
                                     b[4].buf, b[5].buf, b[6].buf, b[7].buf, a.tol, a.max_iter, b[8].buf, b[9].buf,
                                     b[10].buf);
    return newton_result("contact_step", &a, ok, result);
}

static PyMethodDef methods[] = {
    {"contact_step", (PyCFunction)(void (*)(void))py_contact_step, METH_FASTCALL,
     "contact_step(c, wheel_z, offset, rail_z, r, wheel_C, rail_C, force, force_before, tol, max_iter, F, step, work): "
     "a step's contact forces F from the heights at the last forces"},
    {"track_predict", (PyCFunction)(void (*)(void))py_track_predict, METH_FASTCALL,
     "track_predict(track, x): the free step to contact positions x, its rail response and compliance"},
    {"track_commit", (PyCFunction)(void (*)(void))py_track_commit, METH_FASTCALL,
     "track_commit(track, F): accept the pending step for end-of-step contact forces F"},
    {"interp_sum", (PyCFunction)(void (*)(void))py_interp_sum, METH_FASTCALL,
     "interp_sum(x, out, (xp_1, fp_1, ...)): out = sum of numpy.interp(x, xp_b, fp_b) where every x is inside "
     "every block; whether it did"},
    {"track_step", (PyCFunction)(void (*)(void))py_track_step, METH_FASTCALL,
     "track_step(track, F, x, compliance, shift_limit, length, use_equilibrium): commit with F and predict to x "
     "in one call where nothing else is due; whether it did"},
    {"track_response", (PyCFunction)(void (*)(void))py_track_response, METH_FASTCALL,
     "track_response(track, F, out, layers): rail z, vz, az (and slab, CSL z) for end-of-step forces F"},
    {"contact_solve", (PyCFunction)(void (*)(void))py_contact_solve, METH_FASTCALL,
     "contact_solve(c, gap, coupling, guess, F, tol, max_iter, step, work): Hertz contact Newton from F (coupling "
     "n x n, or banded n x (2 b + 1))"},
    {"free_increment", (PyCFunction)(void (*)(void))py_free_increment, METH_FASTCALL,
     "free_increment(stepper, coef, Y, out, load_dofs, load_values, r, subtract): out = K_eff^-1 (B Y + r f) - s"},
    {"advance", (PyCFunction)(void (*)(void))py_advance, METH_FASTCALL,
     "advance(G, Y, d, out): out = [u + d, G1 (v, a, d), G2 (v, a, d)]"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels",
                                    "Compiled stepping kernels of the slab track.", -1, methods};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
