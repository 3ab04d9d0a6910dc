/* The compiled monolithic loop (orchestrator/coupling/monolithic.py, issue 16): many steps of the
 * `monolithic` scheme (orchestrator/coupling/schemes.py Monolithic.step) in one call, with the very
 * functions the track and the vehicle step with (fmu_track/track_core.h and contact_core.h, fmu_vehicle/affine.h)
 * called in the same order on the same numbers, so that the records equal those of the
 * Python step, and so of co-simulation, bit for bit.
 *
 * Per step, for the wheelset positions x and the irregularity r under them (made beforehand in
 * Python for the whole stretch): the vehicle's free step Y1 = A Y + b, the track's free step to x,
 * the gap at the last forces (vehicle z - rail z of those forces, with the static offset and r),
 * the contact Newton from the extrapolated forces (contact_solve_c), and both commits.
 *
 * A step that the loop does not make as the Python step would (a shift of the track window due,
 * positions outside it or not finite, a Newton that fails, forces that are not finite) is left
 * undone: the call returns the steps made, and the caller makes that step in Python, which
 * shifts the window or raises the error with its message. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "affine.h"
#include "contact_core.h"
#include "track_core.h"

typedef struct {
    index_t n;                  /* wheelsets = track contacts */
    index_t ny, nd, n_out;      /* vehicle state 3 n_dof, n_dof, outputs */
    const double *A, *b;        /* ny x ny, ny: Y1 = A Y + b */
    const double *S;            /* n x nd: wheelset DOFs */
    const double *Cv;           /* n x n: vehicle compliance */
    const double *Dv;           /* ny x n: Y_end = Y1 + D F */
    const double *Q, *cst, *x_rate, *gain; /* outputs: Q Y1 + cst + (t + dt) x_rate + gain F */
    double *Yv;                 /* ny: the vehicle's committed state (updated in place) */
    double t_vehicle, dt_vehicle; /* the vehicle's time (accumulated as it does) and step */
    double t_track, dt_track;   /* the track's */
    double hertz, tol;          /* F = hertz delta^3/2 per wheelset; Newton tolerance */
    index_t max_iter;
    double *force, *force_before; /* n each: the last two steps' forces (updated) */
    const double *offset;       /* n: static offset of the gap */
    double shift_limit;         /* a step whose rearmost contact is this far past x0 shifts the window (inf: never) */
    double length;              /* window length */
    index_t in_equilibrium;     /* Newmark track: steps since a full step; a full one every `equilibrium_every` */
    index_t equilibrium_every;
    index_t use_equilibrium;    /* the track's load_response holds K_eff^-1 f of the committed forces */
    index_t iterations;         /* out: Newton iterations of the steps made */
    index_t layers;             /* record slab and CSL z too */
    index_t capacity;           /* rows of the record buffers */
    index_t rows;               /* out: rows recorded by the call */
    index_t *record_step;       /* capacity: which step of the call each row is */
    index_t *record_iterations; /* capacity: its Newton iterations */
    double *record_force;       /* capacity x n: its forces */
    double *record_rail;        /* capacity x 5 n: its rail z, vz, az, slab z, CSL z (rows of n) */
    double *record_vehicle;     /* capacity x n_out: its vehicle outputs */
    double *record_wheel_z;     /* capacity x n: its wheelset z */
    double *work;               /* ny + n_out + 2 n (2 n + 6) doubles of scratch (7 n + n (2 n + 5) + 2 n^2) */
    const index_t *A_ranges, *S_ranges, *Cv_ranges, *Dv_ranges, *Q_ranges, *gain_ranges; /* row ranges (affine.h; A's 3 segments a row) */
    index_t reach;              /* compliance entries |j - k| <= reach; banded contact Newton where 2 reach + 1 < n */
} loop_t;

/* the vehicle's wheelset z for forces F in the pending state Y1: S Y1 + (Cv F + 0) (wheelset_z) */
static void wheelset_z(const loop_t *L, const double *Y1, const double *F, double *tmp, double *out)
{
    static const double zero[64] = {0.0};
    affine_c(L->n, L->n, L->Cv, F, zero, 0.0, NULL, tmp, L->Cv_ranges, 1);
    affine_c(L->n, L->nd, L->S, Y1, tmp, 0.0, NULL, out, L->S_ranges, 1);
}

/* the entries |j - k| <= b of an n x n matrix in band storage n x (2 b + 1) (fmu_track/contact.py band_of) */
static void band_of(index_t n, index_t b, const double *dense, double *band)
{
    const index_t w = 2 * b + 1;
    for (index_t j = 0; j < n; ++j)
        for (index_t d = -b; d <= b; ++d)
            band[j * w + d + b] = (j + d >= 0 && j + d < n) ? dense[j * n + j + d] : 0.0;
}

/* Steps with positions X and irregularity R (count x n each), those with record[s] recorded
 * (at most `capacity`); returns the steps made (fewer than count: the next one is for the
 * caller to make). */
static index_t steps_c(loop_t *L, track_t *T, const double *X, const double *R, const unsigned char *record,
                       index_t count)
{
    const index_t n = L->n;
    double *Y1 = L->work, *wz = Y1 + L->ny, *start = wz + n, *step = start + n, *tmp = step + n, *rail = tmp + n,
           *contact = rail + 3 * n, *base = contact + n * (2 * n + 5), *bands = base + L->n_out;
    const index_t b = L->reach, w = 2 * b + 1;
    L->rows = 0;
    for (index_t s = 0; s < count; ++s) {
        const double *x = X + s * n, *r = R + s * n;
        double sum = 0.0;
        for (index_t i = 0; i < n; ++i)
            sum += r[i];
        if (!isfinite(sum) || !track_plain_positions(T, x, L->shift_limit, L->length))
            return s; /* a window shift, or an error the Python step names */
        affine_c(L->ny, L->ny, L->A, L->Yv, L->b, 0.0, NULL, Y1, L->A_ranges, 3); /* vehicle.predict */
        T->use_equilibrium = L->use_equilibrium;
        track_predict_c(T, x);                                             /* track.predict */
        wheelset_z(L, Y1, L->force, tmp, wz);
        track_response_c(T, L->force, 0, rail);                            /* track.rail_z(guess) */
        index_t it;
        if (w < n) { /* Coupler.contact with the compliances' band (Monolithic.step) */
            band_of(n, b, L->Cv, bands);
            band_of(n, b, T->compliance, bands + n * w);
            it = contact_step_band_c(n, b, L->hertz, wz, L->offset, rail, r, bands, bands + n * w, L->force,
                                     L->force_before, L->tol, L->max_iter, start, step, contact);
        } else {
            it = contact_step_c(n, L->hertz, wz, L->offset, rail, r, L->Cv, T->compliance, L->force,
                                L->force_before, L->tol, L->max_iter, start, step, contact); /* Coupler.contact */
        }
        double total = 0.0;
        for (index_t i = 0; i < n; ++i)
            total += start[i];
        if (it < 0 || !isfinite(total) || (record[s] && L->rows == L->capacity))
            return s; /* the Python step raises the Newton's or the forces' error */
        const double *F = start;
        if (record[s]) { /* read while the step is pending, as the FMUs' outputs are */
            const index_t row = L->rows++;
            L->record_step[row] = s;
            L->record_iterations[row] = it;
            memcpy(L->record_force + row * n, F, n * sizeof(double));
            track_response_c(T, F, (int)L->layers, L->record_rail + row * 5 * n);
            affine_c(L->n_out, L->ny, L->Q, Y1, L->cst, L->t_vehicle + L->dt_vehicle, L->x_rate, base, L->Q_ranges, 1);
            affine_c(L->n_out, n, L->gain, F, base, 0.0, NULL, L->record_vehicle + row * L->n_out,
                     L->gain_ranges, 1); /* output_vector */
            wheelset_z(L, Y1, F, tmp, L->record_wheel_z + row * n);
        }
        affine_c(L->ny, n, L->Dv, F, Y1, 0.0, NULL, L->Yv, L->Dv_ranges, 1);  /* vehicle.commit */
        L->t_vehicle += L->dt_vehicle;
        track_commit_c(T, F);                                              /* track.commit */
        L->t_track += L->dt_track;
        L->in_equilibrium += 1;
        L->use_equilibrium = L->in_equilibrium % L->equilibrium_every != 0;
        memcpy(L->force_before, L->force, n * sizeof(double));
        memcpy(L->force, F, n * sizeof(double));
        L->iterations += it;
    }
    return count;
}

/* steps(loop, track, X, R, record) -> steps made; X and R: count x n, record: count bytes
 * (the structures are trusted: orchestrator/coupling/monolithic.py and fmu_track/kernels.py build them) */
static PyObject *py_steps(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 5) {
        PyErr_Format(PyExc_TypeError, "steps takes 5 arguments (%zd given)", nargs);
        return NULL;
    }
    Py_buffer b[5];
    int k = 0;
    for (; k < 5; ++k)
        if (PyObject_GetBuffer(args[k], &b[k], PyBUF_C_CONTIGUOUS | (k < 2 ? PyBUF_WRITABLE : 0)) != 0)
            break;
    index_t made = -1;
    if (k == 5) {
        loop_t *L = b[0].buf;
        track_t *T = b[1].buf;
        const Py_ssize_t D = (Py_ssize_t)sizeof(double), row = L->n * D;
        if (b[0].len == (Py_ssize_t)sizeof(loop_t) && b[1].len == (Py_ssize_t)sizeof(track_t) && T->m == L->n &&
            L->n <= 64 && b[2].len % row == 0 && b[3].len == b[2].len && b[4].len * row == b[2].len)
            made = steps_c(L, T, b[2].buf, b[3].buf, b[4].buf, b[4].len);
        else
            PyErr_SetString(PyExc_ValueError, "steps: buffer sizes do not match");
    }
    for (int m = 0; m < k; ++m)
        PyBuffer_Release(&b[m]);
    return made < 0 ? NULL : PyLong_FromSsize_t(made);
}

static PyMethodDef methods[] = {
    {"steps", (PyCFunction)(void (*)(void))py_steps, METH_FASTCALL,
     "steps(loop, track, X, R, record): monolithic steps at positions X with irregularity R, those with record[s] recorded; the steps made"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_monolithic",
                                    "The compiled monolithic loop.", -1, methods};

PyMODINIT_FUNC PyInit__monolithic(void) { return PyModule_Create(&module); }
