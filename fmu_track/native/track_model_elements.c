/* Part of track_model.c, #included there in place (one translation unit with it: not compiled
 * on its own): the element matrices, as elements.py. */

/* -- element matrices (elements.py) --------------------------------------------------------- */

static void hermite_coefficients(double l, double c[16]) /* rows: powers 0..3; columns: N1..N4 */
{
    const double values[16] = {1.0, 0.0, 0.0, 0.0, 0.0, l, 0.0, 0.0, -3.0, -2 * l, 3.0, -l, 2.0, l, -2.0, l};
    memcpy(c, values, sizeof values);
}

static void beam_stiffness(double EI, double l, double out[16])
{
    const double s = EI / pow(l, 3.0); /* (the expressions of elements.py, for the same bits) */
    const double v[16] = {12.0, 6 * l, -12.0, 6 * l, 6 * l, 4 * l * l, -6 * l, 2 * l * l,
                          -12.0, -6 * l, 12.0, -6 * l, 6 * l, 2 * l * l, -6 * l, 4 * l * l};
    for (int i = 0; i < 16; ++i)
        out[i] = s * v[i];
}

static void beam_mass(double mass, double l, double out[16])
{
    const double s = mass * l / 420.0;
    const double v[16] = {156.0, 22 * l, 54.0, -13 * l, 22 * l, 4 * l * l, 13 * l, -3 * l * l,
                          54.0, 13 * l, 156.0, -22 * l, -13 * l, -3 * l * l, -22 * l, 4 * l * l};
    for (int i = 0; i < 16; ++i)
        out[i] = s * v[i];
}

/* the Hermite shape functions at xi in [0, 1] as elements.py hermite_at computes them with numpy:
 * the powers of xi by pow, N = powers . shape in one chain of fused multiply-adds (what numpy's
 * matmul gives through OpenBLAS on a processor with FMA; elsewhere the two differ at round-off).
 * (The stepping's own, track_core.h locate, rounds otherwise, as the compiled Python path does.) */
static void hermite_numpy(double xi, const double shape[16], double N[4])
{
    const double pw[4] = {1.0, xi, pow(xi, 2.0), pow(xi, 3.0)};
    for (int i = 0; i < 4; ++i)
        N[i] = fma(pw[3], shape[12 + i], fma(pw[2], shape[8 + i], fma(pw[1], shape[4 + i], pw[0] * shape[i])));
}

/* k times the integral of N^T N over [a, b] of an element of length l, by 4-point Gauss-Legendre
 * (exact to degree 7), as elements.py foundation computes it: numpy.polynomial.legendre.leggauss(4)'s
 * points and weights (to the last bit), N by hermite_numpy, the sum over the points in their order */
static void foundation(double k, double l, double a, double b, const double shape[16], double out[16])
{
    static const double point[4] = {-0.8611363115940526, -0.33998104358485626, 0.33998104358485626,
                                    0.8611363115940526};
    static const double weight[4] = {0.34785484513745357, 0.6521451548625464, 0.6521451548625464,
                                     0.34785484513745357};
    double n[4][4];
    for (int q = 0; q < 4; ++q)
        hermite_numpy((0.5 * (b - a) * point[q] + 0.5 * (a + b)) / l, shape, n[q]);
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            double acc = 0.0;
            for (int q = 0; q < 4; ++q)
                acc += weight[q] * n[q][i] * n[q][j];
            out[4 * i + j] = k * 0.5 * (b - a) * acc;
        }
}
