/* The linear vehicles (car, train) of the native FMUs: the set-up and the model interface
 * (orchestrator/fmus/native/model.h), in C, after fmu_vehicle/model.py LinearVehicle.
 *
 * Set-up at initialisation (so every parameter stays settable before it): the car's M, C, K
 * (car_matrices: M diagonal, C = Bᵀ diag(c) B, K = Bᵀ diag(k) B with the suspension incidence
 * B), block-diagonal over the cars of a train; at the first step of a step size Δt, Newmark's
 * propagator Y₁ = A Y + B f₁ (newmark_core.h, which the Python extension runs too), and the step operators of
 * affine.h vehicle_step_c: b = B Sᵀ P₀, D = −B Sᵀ, the outputs' selection Q, their constants
 * and the compliances S D. The step itself is affine.h, the code the Python extension runs.
 *
 * The including model.c defines, before including this file (its config.h has the sizes):
 *   static void named_output(int k, char name[48], int *kind, int *dof);
 * output k = 0 .. N_NAMED-1 of the model-specific outputs, as Car's/Train's named_dofs
 * (kind KIND_U, KIND_V or KIND_A of DOF dof).
 */
#ifndef VTIM_LINEAR_VEHICLE_H
#define VTIM_LINEAR_VEHICLE_H
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "affine.h"
#include "model.h"
#include "motion.h"
#include "newmark_core.h"


static const char *const CAR_NAMES[N_CAR_PARAMETERS] = {"M_c", "M_t", "M_w", "J_c", "J_t", "k_p", "c_p", "k_s",
                                                      "c_s", "l_c", "l_t", "wheel_radius", "g"};
static const char *const CAR_UNITS[N_CAR_PARAMETERS] = {"kg", "kg", "kg", "kg*m^2", "kg*m^2", "N/m", "N*s/m", "N/m",
                                                      "N*s/m", "m", "m", "m", "m/s^2"};
/* fmu_vehicle/parameters.py CarParams' defaults (paper Table 2) */
static const double CAR_DEFAULTS[N_CAR_PARAMETERS] = {31994.0, 3333.0, 1650.0, 2.1e6, 3.2e3, 2.36e6, 8.0e4, 0.8e6,
                                                    1.0e5, 8.75, 1.25, 0.43, 9.81};
enum { M_C, M_T, M_W, J_C, J_T, K_P, C_P, K_S, C_S, L_C, L_T, WHEEL_RADIUS, G };
#define PAPER_SPEED (350.0 / 3.6)

/* The output names in the order of LinearVehicle._build_output_map, with the row of each in
 * Y = [u; v; a] (-1: not a state entry). Returns their number (N_OUT). */
static int output_map(char names[][48], int *rows)
{
    static const int WS_DOFS[4] = {6, 7, 8, 9};
    int j = 0;
#define WS_DOF(i) (10 * ((i) / 4) + WS_DOFS[(i) % 4])
    for (int i = 0; i < NW; ++i, ++j) { snprintf(names[j], 48, "wheelset[%d].x", i + 1); rows[j] = -1; }
    for (int i = 0; i < NW; ++i, ++j) { snprintf(names[j], 48, "wheelset[%d].z", i + 1); rows[j] = WS_DOF(i); }
    for (int i = 0; i < NW; ++i) /* the band |i - k| <= REACH (LinearVehicle._comp_entries) */
        for (int k = i - REACH > 0 ? i - REACH : 0; k < NW && k <= i + REACH; ++k, ++j) {
            snprintf(names[j], 48, "wheelset[%d].compliance[%d]", i + 1, k + 1);
            rows[j] = -1;
        }
    for (int i = 0; i < NW; ++i, ++j) { snprintf(names[j], 48, "wheelset[%d].vz", i + 1); rows[j] = NDOF + WS_DOF(i); }
    for (int i = 0; i < NW; ++i, ++j) { snprintf(names[j], 48, "wheelset[%d].az", i + 1); rows[j] = 2 * NDOF + WS_DOF(i); }
    for (int i = 0; i < NW; ++i, ++j) { snprintf(names[j], 48, "wheelset[%d].static_load", i + 1); rows[j] = -1; }
    for (int k = 0; k < N_NAMED; ++k, ++j) {
        int kind, dof;
        named_output(k, names[j], &kind, &dof);
        rows[j] = kind * NDOF + dof;
    }
#undef WS_DOF
    return j;
}

int model_variables(Variable *table)
{
    int n = 0;
    for (int k = 0; k < N_CAR_PARAMETERS; ++k)
        model_add_variable(table, &n, CAR_NAMES[k], TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, car) + k * sizeof(double));
#if IS_TRAIN
    char own[48];
    for (int c = 0; c < N_CARS; ++c)
        for (int k = 0; k < N_PER_CAR; ++k) {
            snprintf(own, sizeof own, "car[%d].%s", c + 1, CAR_NAMES[k]);
            model_add_variable(table, &n, own, TYPE_REAL, CAUSALITY_PARAMETER,
                               offsetof(ModelData, own) + (c * N_PER_CAR + k) * sizeof(double));
        }
    model_add_variable(table, &n, "car_length", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, car_length));
    model_add_variable(table, &n, "coupler_k", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, coupler_k));
    model_add_variable(table, &n, "coupler_c", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, coupler_c));
#endif
    model_add_variable(table, &n, "speed", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, speed));
    model_add_variable(table, &n, "x_start", TYPE_REAL, CAUSALITY_PARAMETER, offsetof(ModelData, x_start));
    model_add_variable(table, &n, "direct_feedthrough", TYPE_BOOLEAN, CAUSALITY_PARAMETER, offsetof(ModelData, feedthrough));
    model_add_variable(table, &n, "n_wheelsets", TYPE_INTEGER, CAUSALITY_CALCULATED_PARAMETER, offsetof(ModelData, n_wheelsets));
#if IS_TRAIN
    model_add_variable(table, &n, "n_cars", TYPE_INTEGER, CAUSALITY_CALCULATED_PARAMETER, offsetof(ModelData, n_cars));
    model_add_variable(table, &n, "compliance_reach", TYPE_INTEGER, CAUSALITY_CALCULATED_PARAMETER,
                       offsetof(ModelData, compliance_reach));
#endif
    char name[48];
    for (int i = 0; i < NW; ++i) {
        snprintf(name, sizeof name, "wheelset[%d].force", i + 1);
        model_add_variable(table, &n, name, TYPE_REAL, CAUSALITY_INPUT, offsetof(ModelData, force) + i * sizeof(double));
    }
    static char names[N_OUT][48];
    static int rows[N_OUT];
    output_map(names, rows);
    for (int j = 0; j < N_OUT; ++j)
        model_add_variable(table, &n, names[j], TYPE_REAL, CAUSALITY_OUTPUT, offsetof(ModelData, out) + j * sizeof(double));
    return n;
}

static double static_wheelset_load(const double *car) { return (car[M_C] / 4.0 + car[M_T] / 2.0 + car[M_W]) * car[G]; }

/* Distances of the wheelsets behind wheelset 1 (CarParams/TrainParams.wheelset_offsets), m. */
static void wheelset_offsets(const ModelData *m, double *offsets)
{
    const double lc = m->car[L_C], lt = m->car[L_T];
    const double car[4] = {0.0, 2.0 * lt, 2.0 * lc, 2.0 * (lc + lt)};
    for (int i = 0; i < NW; ++i)
        offsets[i] = N_CARS == 1 ? car[i] : (i / 4) * m->car_length + car[i % 4];
}

/* Car c's parameters: the train's, with the car's own where set (not -1; vtim_train_slave.py). */
static void car_parameters(const ModelData *m, int c, double *p)
{
    memcpy(p, m->car, sizeof m->car);
    for (int k = 0; k < N_PER_CAR; ++k)
        p[k] = m->own[c][k] == -1.0 ? p[k] : m->own[c][k];
}

/* Constants of the outputs without a step pending: x = x_start − offset (+ speed·t), the static loads. */
static void output_constants(ModelData *m)
{
    static char names[N_OUT][48];
    output_map(names, m->row);
    double offsets[NW], p[N_CAR_PARAMETERS];
    wheelset_offsets(m, offsets);
    memset(m->const0, 0, sizeof m->const0);
    memset(m->x_rate, 0, sizeof m->x_rate);
    for (int i = 0; i < NW; ++i) {
        car_parameters(m, i / 4, p);
        m->const0[i] = m->x_start - offsets[i];
        m->x_rate[i] = m->speed;
        m->const0[4 * NW + N_COMP + i] = static_wheelset_load(p); /* (x, z, compliance, vz, az, then these) */
        m->static_load[i] = static_wheelset_load(p);
    }
}

void model_defaults(ModelData *m)
{
    memset(m, 0, sizeof *m);
    memcpy(m->car, CAR_DEFAULTS, sizeof m->car);
    m->car_length = 25.0;
    m->speed = PAPER_SPEED;
    m->x_start = 0.0;
    m->feedthrough = 1;
    m->n_wheelsets = NW;
    m->n_cars = N_CARS;
    m->compliance_reach = REACH;
    for (int c = 0; c < N_CARS; ++c)
        for (int k = 0; k < N_PER_CAR; ++k)
            m->own[c][k] = -1.0;
    output_constants(m);
    for (int i = 0; i < NW; ++i)
        m->force[i] = m->static_load[i];
    model_calculate(m);
}

/* Car parameter k = v: CarParams' check with its message (prefix: "" or "car[c]."); 1 if refused. */
static int car_parameter_problem(const char *prefix, int k, double v, char *message, size_t size)
{
    const int damping = k == C_P || k == C_S;
    if (!isfinite(v)) {
        snprintf(message, size, "%s%s = %.17g is not allowed; a finite real number is required", prefix, CAR_NAMES[k], v);
        return 1;
    }
    if (damping ? v < 0.0 : v <= 0.0) {
        snprintf(message, size, "%s%s = %.17g %s is not allowed; it must be %s", prefix, CAR_NAMES[k], v, CAR_UNITS[k],
                 damping ? ">= 0" : "> 0");
        return 1;
    }
    return 0;
}

/* fmu_vehicle/parameters.py's checks, with its messages. */
static int check_parameters(const ModelData *m, char *message, size_t size)
{
    for (int k = 0; k < N_CAR_PARAMETERS; ++k)
        if (car_parameter_problem("", k, m->car[k], message, size))
            return 1;
#if IS_TRAIN
    for (int c = 0; c < N_CARS; ++c) { /* each car's own (vtim_train_slave.py: "car[c]." and CarParams' message) */
        char prefix[24];
        snprintf(prefix, sizeof prefix, "car[%d].", c + 1);
        for (int k = 0; k < N_PER_CAR; ++k)
            if (m->own[c][k] != -1.0 && car_parameter_problem(prefix, k, m->own[c][k], message, size))
                return 1;
    }
    const double coupler[2] = {m->coupler_k, m->coupler_c};
    static const char *const COUPLER[2][2] = {{"coupler_k", "N/m"}, {"coupler_c", "N*s/m"}};
    for (int q = 0; q < 2; ++q) {
        if (!isfinite(coupler[q])) {
            snprintf(message, size, "%s = %.17g is not allowed; a finite real number is required", COUPLER[q][0], coupler[q]);
            return 1;
        }
        if (coupler[q] < 0.0) {
            snprintf(message, size, "%s = %.17g %s is not allowed; it must be >= 0", COUPLER[q][0], coupler[q], COUPLER[q][1]);
            return 1;
        }
    }
#endif
    if (m->car[L_T] >= m->car[L_C]) {
        snprintf(message, size, "l_t = %.17g m is not allowed with l_c = %.17g m; the half wheelbase l_t must be smaller "
                 "than the half bogie spacing l_c (bogies would overlap)", m->car[L_T], m->car[L_C]);
        return 1;
    }
#if IS_TRAIN
    const double span = 2.0 * (m->car[L_C] + m->car[L_T]);
    if (!isfinite(m->car_length) || m->car_length <= span) {
        snprintf(message, size, "car_length = %.17g m is not allowed; it must exceed the outer wheelset span "
                 "2(l_c + l_t) = %.17g m, or neighbouring cars would overlap", m->car_length, span);
        return 1;
    }
#endif
    if (motion_problem(m->speed, m->x_start, message, size))
        return 1;
    return 0;
}

/* One car's M (diagonal), C, K into the car's block of the NDOF x NDOF matrices at DOF `at`
 * (fmu_vehicle/model.py car_incidence and car_matrices). */
static void car_matrices(const double *p, int at, double *M, double *C, double *K)
{
    const double lc = p[L_C], lt = p[L_T];
    const double B[6][10] = {
        {-1.0, -lc, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0},  /* secondary, front bogie */
        {-1.0, +lc, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0},  /* secondary, rear bogie */
        {0.0, 0.0, -1.0, -lt, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0},  /* primary, wheelset 1 */
        {0.0, 0.0, -1.0, +lt, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0},  /* primary, wheelset 2 */
        {0.0, 0.0, 0.0, 0.0, -1.0, -lt, 0.0, 0.0, 1.0, 0.0},  /* primary, wheelset 3 */
        {0.0, 0.0, 0.0, 0.0, -1.0, +lt, 0.0, 0.0, 0.0, 1.0}}; /* primary, wheelset 4 */
    const double k[6] = {p[K_S], p[K_S], p[K_P], p[K_P], p[K_P], p[K_P]};
    const double c[6] = {p[C_S], p[C_S], p[C_P], p[C_P], p[C_P], p[C_P]};
    const double mass[10] = {p[M_C], p[J_C], p[M_T], p[J_T], p[M_T], p[J_T], p[M_W], p[M_W], p[M_W], p[M_W]};
    for (int i = 0; i < 10; ++i) {
        M[(at + i) * NDOF + at + i] = mass[i];
        for (int j = 0; j < 10; ++j) {
            double kij = 0.0, cij = 0.0;
            for (int e = 0; e < 6; ++e) {
                kij += B[e][i] * (k[e] * B[e][j]);
                cij += B[e][i] * (c[e] * B[e][j]);
            }
            K[(at + i) * NDOF + at + j] = kij;
            C[(at + i) * NDOF + at + j] = cij;
        }
    }
}

/* The couplers (fmu_vehicle/model.py coupler_incidence, train_matrices): coupler c's elongation
 * e = (Z_c+1 + (L/2) beta_c+1) - (Z_c - (L/2) beta_c), K += (k B^T) B, C += (c B^T) B. */
static void add_couplers(ModelData *m)
{
    const double half = 0.5 * m->car_length;
    static double B[(N_CARS > 1 ? N_CARS - 1 : 1) * NDOF];
    memset(B, 0, sizeof B);
    for (int c = 0; c < N_CARS - 1; ++c) {
        B[c * NDOF + 10 * c] = -1.0, B[c * NDOF + 10 * c + 1] = half;
        B[c * NDOF + 10 * (c + 1)] = 1.0, B[c * NDOF + 10 * (c + 1) + 1] = half;
    }
    for (int i = 0; i < NDOF; ++i)
        for (int j = 0; j < NDOF; ++j) {
            double k = 0.0, d = 0.0;
            for (int c = 0; c < N_CARS - 1; ++c) {
                k += (m->coupler_k * B[c * NDOF + i]) * B[c * NDOF + j];
                d += (m->coupler_c * B[c * NDOF + i]) * B[c * NDOF + j];
            }
            m->K[i * NDOF + j] += k;
            m->C[i * NDOF + j] += d;
        }
}

int model_initialize(ModelData *m, const char *resources, char *message, size_t size)
{
    (void)resources;
    if (check_parameters(m, message, size))
        return 1;
    memset(m->M, 0, sizeof m->M);
    memset(m->C, 0, sizeof m->C);
    memset(m->K, 0, sizeof m->K);
    for (int car = 0; car < N_CARS; ++car) {
        double p[N_CAR_PARAMETERS];
        car_parameters(m, car, p);
        car_matrices(p, 10 * car, m->M, m->C, m->K);
    }
    if (N_CARS > 1 && (m->coupler_k > 0.0 || m->coupler_c > 0.0))
        add_couplers(m);
    output_constants(m);
    m->ops_dt = 0.0; /* the step operators follow at the first step */
    m->t = 0.0;
    memset(m->Y, 0, sizeof m->Y);
    m->pending = 0;
    model_calculate(m);
    return 0;
}

/* Entries of each row of M (rows x cols) at most NEGLIGIBLE of the row's largest magnitude set to
 * zero (fmu_vehicle/model.py negligible_dropped). */
#define NEGLIGIBLE 1e-20
static void negligible_dropped(int rows, int cols, double *M)
{
    for (int i = 0; i < rows; ++i) {
        double peak = 0.0, *row = M + i * cols;
        for (int j = 0; j < cols; ++j)
            peak = fmax(peak, fabs(row[j]));
        for (int j = 0; j < cols; ++j)
            row[j] = fabs(row[j]) <= NEGLIGIBLE * peak ? 0.0 : row[j];
    }
}

/* [first, last + 1) of each row's non-zero entries in each of `segments` equal blocks of columns
 * (an empty range at the block's start where it is zero), rows x segments x 2: what affine.h
 * affine_c sums over (fmu_vehicle/model.py row_ranges). */
static void row_ranges(int rows, int cols, const double *M, int segments, ptrdiff_t *out)
{
    const int width = cols / segments;
    for (int i = 0; i < rows; ++i)
        for (int g = 0; g < segments; ++g) {
            const double *row = M + i * cols;
            int lo = (g + 1) * width, hi = g * width;
            for (int j = g * width; j < (g + 1) * width; ++j)
                if (row[j] != 0.0) {
                    lo = j < lo ? j : lo;
                    hi = j + 1;
                }
            ptrdiff_t *range = out + 2 * (i * segments + g);
            range[0] = lo < hi ? lo : g * width, range[1] = lo < hi ? hi : g * width;
        }
}

/* The step operators for step size dt, packed as affine.h vehicle_step_c wants them, and the
 * outputs' gain Q D (fmu_vehicle/model.py LinearVehicle._operators). 0, or 1 with a message. */
static int build_operators(ModelData *m, double dt, char *message, size_t size)
{
    static double B[NY * NDOF], work[NEWMARK_WORK(NDOF)], f_static[NDOF], zeros[NY]; /* (large for the stack) */
    double *A = m->ops, *b = A + NY * NY, *D = b + NY, *Q = D + NY * NW, *cst = Q + N_OUT * NY, *x_rate = cst + N_OUT;
    if (newmark_propagator_c(NDOF, m->M, m->C, m->K, dt, A, B, work)) {
        snprintf(message, size, "K_eff = K + 4/dt^2 M + 2/dt C is not positive definite for dt = %.17g s", dt);
        return 1;
    }
    static const int WS_DOFS[4] = {6, 7, 8, 9};
    memset(f_static, 0, sizeof f_static); /* f = Sᵀ P₀ (S selects the wheelset DOFs) */
    for (int i = 0; i < NW; ++i)
        f_static[10 * (i / 4) + WS_DOFS[i % 4]] = m->static_load[i];
    affine_c(NY, NDOF, B, f_static, zeros, 0.0, NULL, b, NULL, 0); /* b = B Sᵀ P₀, as LinearVehicle._operators */
    for (int r = 0; r < NY; ++r) /* D = −B Sᵀ */
        for (int i = 0; i < NW; ++i)
            D[r * NW + i] = -B[r * NDOF + 10 * (i / 4) + WS_DOFS[i % 4]];
    negligible_dropped(NY, NY, A), negligible_dropped(NY, NW, D); /* (as LinearVehicle._operators) */
    memset(Q, 0, sizeof(double) * N_OUT * NY);
    memcpy(cst, m->const0, sizeof m->const0);
    memcpy(x_rate, m->x_rate, sizeof m->x_rate);
    for (int j = 0; j < N_OUT; ++j)
        if (m->row[j] >= 0)
            Q[j * NY + m->row[j]] = 1.0;
    int entry = 2 * NW; /* the compliance S D[:n_dof] over the band, in the outputs' constants */
    for (int i = 0; i < NW; ++i)
        for (int k = i - REACH > 0 ? i - REACH : 0; k < NW && k <= i + REACH; ++k)
            cst[entry++] = D[(10 * (i / 4) + WS_DOFS[i % 4]) * NW + k];
    for (int j = 0; j < N_OUT; ++j) /* gain = Q D */
        for (int k = 0; k < NW; ++k)
            m->gain[j * NW + k] = m->row[j] >= 0 ? D[m->row[j] * NW + k] : 0.0;
    row_ranges(NY, NY, A, 3, m->ranges); /* vehicle_step_c's: A (u, v, a columns), D, Q */
    row_ranges(NY, NW, D, 1, m->ranges + 6 * NY);
    row_ranges(N_OUT, NY, Q, 1, m->ranges + 8 * NY);
    m->ops_dt = dt;
    return 0;
}

void model_calculate(ModelData *m)
{
    if (m->pending) { /* outputs(F) = base + (Q D) F */
        affine_c(N_OUT, NW, m->gain, m->force, m->base, 0.0, NULL, m->out, NULL, 0);
        return;
    }
    for (int j = 0; j < N_OUT; ++j)
        m->out[j] = (m->const0[j] + m->t * m->x_rate[j]) + (m->row[j] >= 0 ? m->Y[m->row[j]] : 0.0);
}

static int force_problem(const ModelData *m, char *message, size_t size)
{
    for (int i = 0; i < NW; ++i)
        if (!isfinite(m->force[i])) {
            snprintf(message, size, "wheelset[%d].force = %.17g N is not allowed; a finite force is required", i + 1,
                     m->force[i]);
            return 1;
        }
    return 0;
}

/* Whether dt is the operators' step size to 1e-9 of it (fmu_vehicle/newmark.py same_step). */
static int same_step(double dt, double reference) { return fabs(dt - reference) <= 1e-9 * reference; }

/* fmu_vehicle/slave_base.py VehicleSlave.do_step over LinearVehicle: with a step pending (direct
 * feedthrough) commit it with the forces now set, then predict over [t, t + h]. */
int model_do_step(ModelData *m, double t, double h, char *message, size_t size)
{
    if (force_problem(m, message, size)) /* nothing changed */
        return 1;
    const double *D = m->ops + NY * NY + NY;
    double Y[NY];
    if (m->pending && m->ops_dt > 0.0 && h == m->ops_dt) { /* commit and predict, one call (affine.h) */
        vehicle_step_c(NY, NW, N_OUT, m->ops, m->ranges, m->force, m->Y1, t + h, m->Y, m->Y1, m->base);
        m->t = t;
        return 0;
    }
    if (m->pending) { /* commit with the pending step's operators */
        affine_c(NY, NW, D, m->force, m->Y1, 0.0, NULL, Y, m->ranges + 6 * NY, 1);
        memcpy(m->Y, Y, sizeof Y);
        m->pending = 0;
    }
    if (!(m->ops_dt > 0.0 && same_step(h, m->ops_dt)) && build_operators(m, h, message, size))
        return 1;
    const double dt = m->ops_dt;
    m->t = t;
    affine_c(NY, NY, m->ops, m->Y, m->ops + NY * NY, 0.0, NULL, m->Y1, m->ranges, 3); /* predict */
    affine_c(N_OUT, NY, m->ops + NY * NY + NY + NY * NW, m->Y1, m->ops + NY * NY + NY + NY * NW + N_OUT * NY, t + dt,
             m->x_rate, m->base, m->ranges + 8 * NY, 1);
    if (m->feedthrough) {
        m->pending = 1;
    } else { /* commit at once with the forces set before the step */
        affine_c(NY, NW, D, m->force, m->Y1, 0.0, NULL, Y, m->ranges + 6 * NY, 1);
        memcpy(m->Y, Y, sizeof Y);
        m->t = t + dt;
    }
    return 0;
}

#endif
