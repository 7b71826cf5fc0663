"""SYNTHETIC track kernels (for tests and trials, not physics): small LTI track models whose
exact zero-order-hold step responses are written as a kernel file the FMU builder takes."""

from __future__ import annotations

import math

import numpy as np

from .car import DEFAULT_WHEEL_POSITIONS

__all__ = ["synthetic_track_kernels"]


def _zoh_kernels(x0, dt, n_mem, rail_mass, track_stiffness, damping_ratio, coupling_stiffness):
    """(n_mem, nw, nw) end-of-step responses and (M, C, K) of one rail mass per wheel on a
    spring-damper, the two masses of each bogie joined by a spring."""
    from scipy.linalg import expm
    nw = x0.size
    order = np.argsort(x0)
    M = np.eye(nw) * rail_mass
    K = np.eye(nw) * track_stiffness
    C = np.eye(nw) * 2 * damping_ratio * math.sqrt(track_stiffness * rail_mass)
    for a, b in ((order[0], order[1]), (order[2], order[3])) if nw == 4 else ():
        K[a, a] += coupling_stiffness
        K[b, b] += coupling_stiffness
        K[a, b] -= coupling_stiffness
        K[b, a] -= coupling_stiffness
    n = nw
    A = np.zeros((3 * n, 3 * n))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n] = -np.linalg.solve(M, K)
    A[n:2 * n, n:2 * n] = -np.linalg.solve(M, C)
    A[n:2 * n, 2 * n:] = np.linalg.inv(M)
    E = expm(A * dt)
    Phi, G = E[:2 * n, :2 * n], E[:2 * n, 2 * n:]
    rail = np.empty((n_mem, n, n))
    Y = G.copy()
    for lag in range(n_mem):
        rail[lag] = Y[:n]
        Y = Phi @ Y
    return rail, (M, C, K)


def _sides(heave, roll):
    """(n_mem, 2n, 2n) two-rail contact kernels, left then right: (heave +- roll) / 2 on the
    same / the other rail (the response of a rail per unit force on one rail)."""
    same, cross = 0.5 * (heave + roll), 0.5 * (heave - roll)
    return np.concatenate([np.concatenate([same, cross], axis=2), np.concatenate([cross, same], axis=2)], axis=1)


def synthetic_track_kernels(path, *, dt=1e-3, speed=25.0, wheel_positions=DEFAULT_WHEEL_POSITIONS,
                            observer_x=(30.0, 45.0), observer_y=(0.0, 5.0), memory=0.3,
                            rail_mass=150.0, track_stiffness=80e6, damping_ratio=0.5,
                            coupling_stiffness=10e6, soil_ratio=0.1, rails=1, roll_stiffness=140e6,
                            scale=1.0, tolerance=None) -> tuple:
    """Write a kernel file of a SYNTHETIC track (for tests and trials, not physics).

    One rail mass per wheel on a spring-damper to the ground (m_t, k_t, c_t = 2 zeta sqrt(k_t m_t)),
    the two masses of each bogie joined by a spring k_c: a 4-DOF LTI system whose exact ZOH step
    responses (force held over one step, displacement at the end of step n + l) are the rail
    kernels; ballast = 0.5 rail; soil: a Gaussian in xi (width 3 m) times the rail kernel of a
    wheel, times ``soil_ratio`` / (1 + 0.1 |y|/m); every kernel times ``scale``; ``tolerance``: the kernel file's
    trimming tolerance (default the file's default; 0 keeps every lag, float32 rounding only).

    ``rails`` = 2: a two-rail track (contacts: the left wheels, then the right ones at the same
    positions) with two such systems as its modes: heave (the system above: each rail's response
    to unit forces on both rails) and roll (the same with ``roll_stiffness``: each rail's response
    to +1 on its own and -1 on the other rail); a rail per unit force on one rail is
    (heave +- roll) / 2. Soil: (heave +- sgn(y) roll) / 2 for left / right contacts, with the
    roll soil row half the heave row (y > 0 on the left).

    Returns (kernels dict, (M, C, K) of the heave system).
    """
    x0 = np.asarray(wheel_positions, dtype=float)
    n_mem = int(round(memory / dt))
    args = (x0, dt, n_mem, rail_mass)
    heave, mck = _zoh_kernels(*args, track_stiffness, damping_ratio, coupling_stiffness)
    xi = np.linspace(-10.0, 10.0, 81)
    order = np.argsort(x0)
    no = len(observer_x)

    def soil_of(kernels, ratio):
        w1 = kernels[:, order[0], order[0]]
        return (np.stack([ratio / (1 + 0.1 * abs(y)) * np.exp(-(xi[:, None] / 3.0) ** 2) * w1[None, :]
                          for y in observer_y]) if no else np.zeros((0, xi.size, n_mem)))

    from ..fmu.kernel_file import KERNEL_FORMAT_VERSION, load_kernels, write_kernel_file
    data = dict(format_version=KERNEL_FORMAT_VERSION, dt=dt, speed=speed, n_mem=n_mem, wheel_position=x0,
                observer_x=np.asarray(observer_x, float), observer_y=np.asarray(observer_y, float), soil_xi=xi)
    if rails == 1:
        rail, soil = scale * heave, scale * soil_of(heave, soil_ratio)
        data.update(rail=rail, ballast=0.5 * rail, soil=soil)
    elif rails == 2:
        roll, _ = _zoh_kernels(*args, roll_stiffness, damping_ratio, coupling_stiffness)
        rail = scale * _sides(heave, roll)
        sh, sr = soil_of(heave, soil_ratio), soil_of(roll, 0.5 * soil_ratio)
        sgn = np.sign(np.asarray(observer_y, float))[:, None, None]
        data.update(wheel_position=np.concatenate([x0, x0]), rails=np.array(2),
                    contact_side=np.repeat(np.array([0, 1]), x0.size), rail=rail, ballast=0.5 * rail,
                    soil=scale * 0.5 * (sh + sgn * sr), soil_right=scale * 0.5 * (sh - sgn * sr))
    else:
        raise ValueError(f"rails = {rails!r} must be 1 or 2")
    write_kernel_file(path, data, **({} if tolerance is None else {"tolerance": tolerance}))
    stored = load_kernels(path)     # the kernels the FMU computes with (float32, trimmed)
    data.update(rail=stored.rail, ballast=stored.ballast, soil_xi=stored.soil_xi, soil=stored.soil)
    if rails == 2:
        data["soil_right"] = stored.soil_right
    return data, mck
