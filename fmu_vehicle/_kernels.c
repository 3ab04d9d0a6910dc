/* Compiled step of the linear vehicle models (fmu_vehicle/model.py LinearVehicle, MODEL.md §3),
 * called from Python with numpy arrays (buffer protocol): one affine map
 *
 *   affine(M, x, c, s, r, out):  out = M x + (c + s r)     (r may be None: out = M x + c)
 *
 * serves the step's propagation Y1 = A Y0 + b, its outputs Q Y1 + const + (t + dt) x_rate, the
 * end-of-step forces' part Y1 + D F and the outputs' part base + gain F, each in one call where
 * numpy takes two to four. Rows are summed in order, so every machine gives the same bits. The
 * vehicle package has its own library: a vehicle FMU never bundles the track's (fmu_track).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

static void affine_c(Py_ssize_t rows, Py_ssize_t cols, const double *restrict M, const double *restrict x,
                     const double *restrict c, double s, const double *restrict r, double *restrict out)
{
    for (Py_ssize_t i = 0; i < rows; ++i) {
        const double *row = M + i * cols;
        double acc = 0.0;
        for (Py_ssize_t j = 0; j < cols; ++j)
            acc += row[j] * x[j];
        out[i] = acc + (r ? c[i] + s * r[i] : c[i]);
    }
}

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

static PyMethodDef methods[] = {
    {"affine", (PyCFunction)(void (*)(void))py_affine, METH_FASTCALL,
     "affine(M, x, c, s, r, out): out = M x + (c + s r), r may be None"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels", "Compiled step of the linear vehicle models.",
                                    -1, methods};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
