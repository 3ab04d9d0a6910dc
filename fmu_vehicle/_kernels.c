/* Python binding of the vehicle's affine map (affine.h, which describes it). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "affine.h"

/* affine(M, x, c, s, r | None, out) */
static PyObject *py_affine(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const int which[5] = {0, 1, 2, 4, 5}, writable[5] = {0, 0, 0, 0, 1};
    Py_buffer b[5];
    int used[5] = {0, 0, 0, 0, 0}, k = 0;
    if (nargs != 6) {
        PyErr_Format(PyExc_TypeError, "affine takes 6 arguments (%zd given)", nargs);
        return NULL;
    }
    const double s = PyFloat_AsDouble(args[3]);
    if (s == -1.0 && PyErr_Occurred())
        return NULL;
    for (; k < 5; ++k) {
        if (k == 3 && args[which[k]] == Py_None)
            continue;
        if (PyObject_GetBuffer(args[which[k]], &b[k], PyBUF_C_CONTIGUOUS | (writable[k] ? PyBUF_WRITABLE : 0)) != 0)
            break;
        used[k] = 1;
    }
    int ok = k == 5;
    const Py_ssize_t D = (Py_ssize_t)sizeof(double);
    Py_ssize_t rows = 0, cols = 0;
    if (ok) {
        rows = b[4].len / D;
        cols = b[1].len / D;
        ok = b[0].len == rows * cols * D && b[2].len == rows * D && (!used[3] || b[3].len == rows * D) &&
             b[4].len % D == 0;
        if (ok)
            affine_c(rows, cols, b[0].buf, b[1].buf, b[2].buf, s, used[3] ? b[3].buf : NULL, b[4].buf);
        else
            PyErr_SetString(PyExc_ValueError, "affine: buffer sizes do not match");
    }
    for (int m = 0; m < 5; ++m)
        if (used[m])
            PyBuffer_Release(&b[m]);
    if (!ok)
        return NULL;
    Py_RETURN_NONE;
}

/* vehicle_step(ops, F, Y1, t_end, Y, Y1_next, base) -> whether it stepped (vehicle_step_c; sizes from
 * Y (ny), F (n) and base (n_out)) */
static PyObject *py_vehicle_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const int which[6] = {0, 1, 2, 4, 5, 6};
    Py_buffer b[6];
    int k = 0;
    if (nargs != 7) {
        PyErr_Format(PyExc_TypeError, "vehicle_step takes 7 arguments (%zd given)", nargs);
        return NULL;
    }
    const double t_end = PyFloat_AsDouble(args[3]);
    if (t_end == -1.0 && PyErr_Occurred())
        return NULL;
    for (; k < 6; ++k)
        if (PyObject_GetBuffer(args[which[k]], &b[k], PyBUF_C_CONTIGUOUS | (k >= 3 ? PyBUF_WRITABLE : 0)) != 0)
            break;
    const Py_ssize_t D = (Py_ssize_t)sizeof(double);
    int ok = k == 6, stepped = 0;
    if (ok) {
        const Py_ssize_t ny = b[3].len / D, n = b[1].len / D, n_out = b[5].len / D;
        ok = b[0].len == (ny * ny + ny + ny * n + n_out * ny + 2 * n_out) * D && b[2].len == ny * D &&
             b[4].len == ny * D;
        stepped = ok && vehicle_step_c(ny, n, n_out, b[0].buf, b[1].buf, b[2].buf, t_end,
                                       b[3].buf, b[4].buf, b[5].buf);
    }
    for (int m = 0; m < k; ++m)
        PyBuffer_Release(&b[m]);
    if (k == 6 && !ok)
        PyErr_SetString(PyExc_ValueError, "vehicle_step: buffer sizes do not match");
    if (!ok)
        return NULL;
    return PyBool_FromLong(stepped);
}

static PyMethodDef methods[] = {
    {"vehicle_step", (PyCFunction)(void (*)(void))py_vehicle_step, METH_FASTCALL,
     "vehicle_step(ops, F, Y1, t_end, Y, Y1_next, base): commit the pending step for F, predict the next"},
    {"affine", (PyCFunction)(void (*)(void))py_affine, METH_FASTCALL,
     "affine(M, x, c, s, r, out): out = M x + (c + s r), r may be None"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels", "Compiled step of the linear vehicle models.",
                                    -1, methods};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
