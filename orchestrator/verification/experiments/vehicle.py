"""The car against its matrices typed by hand: harmonic responses and the frequency response on a
linear contact spring."""
from __future__ import annotations

import numpy as np


def vehicle_harmonic_response(frequency: float, *, k_h: float = 1.2e9, amplitude: float = 1e-3,
                              speed: float = 97.0, dt: float = 5e-4, duration: float = 8.0,
                              settle: float = 5.0) -> dict:
    """The car on a rigid rail with a linear contact spring F = P0 + k_H(z_w − r), over
    r = A cos(2πx/λ) with λ = v/f: car-body acceleration amplitude from time stepping (a
    least-squares sine fit after ``settle`` s) against |ω² U_c| of U = (K + k_H SᵀS − ω²M +
    iωC)⁻¹ k_H Sᵀ r̂, the frequency-domain solution with M, C, K typed from Table 2
    (:func:`references.car_matrices_by_hand`, not the model's)."""
    from fmu_vehicle import Car, CarParams, Motion

    from ..references import car_matrices_by_hand

    params = CarParams()
    M, C, K = car_matrices_by_hand()  # the reference's matrices, not the model's car_matrices
    S = np.eye(10)[6:]
    w, wavelength = 2 * np.pi * frequency, speed / frequency
    car = Car(params, Motion(speed=speed, x_start=3.0))
    static = car.static_loads
    phase = 2 * np.pi * car.wheelset_x(0.0) / wavelength
    U = np.linalg.solve(K + k_h * S.T @ S - w**2 * M + 1j * w * C, k_h * S.T @ (amplitude * np.exp(1j * phase)))
    expected = float(w**2 * abs(U[0]))
    n_steps = int(round(duration / dt))
    acc, t_end = np.empty(n_steps), np.arange(1, n_steps + 1) * dt
    j_az = car.output_names.index("carbody.az")
    for n in range(n_steps):
        car.predict(dt)
        z_free = car.wheelset_z(np.zeros(4))
        r = amplitude * np.cos(2 * np.pi * car.wheelset_x(t_end[n]) / wavelength)
        F = np.linalg.solve(np.eye(4) - k_h * car.compliance, static + k_h * (z_free - r))
        acc[n] = car.output_vector(F)[j_az]
        car.commit(F)
    tail = t_end > settle
    basis = np.column_stack([np.ones(tail.sum()), np.cos(w * t_end[tail]), np.sin(w * t_end[tail])])
    coef = np.linalg.lstsq(basis, acc[tail], rcond=None)[0]
    return {"computed": float(np.hypot(coef[1], coef[2])), "expected": expected, "t": t_end, "acc": acc}


def vehicle_frf(frequencies, *, k_h: float = 1.2e9, amplitude: float = 1e-3, speed: float = 97.0) -> np.ndarray:
    """Car-body acceleration amplitude of :func:`vehicle_harmonic_response`'s frequency-domain
    solution over an array of frequencies (for the plot)."""
    from fmu_vehicle import Car, CarParams, Motion

    from ..references import car_matrices_by_hand

    params = CarParams()
    M, C, K = car_matrices_by_hand()  # the reference's matrices, not the model's car_matrices
    S = np.eye(10)[6:]
    x = Car(params, Motion(speed=speed, x_start=3.0)).wheelset_x(0.0)
    out = []
    for f in np.atleast_1d(frequencies):
        w = 2 * np.pi * f
        U = np.linalg.solve(K + k_h * S.T @ S - w**2 * M + 1j * w * C,
                            k_h * S.T @ (amplitude * np.exp(2j * np.pi * x * f / speed)))
        out.append(w**2 * abs(U[0]))
    return np.array(out)
