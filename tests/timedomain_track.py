"""An independent time-domain solution of a ballasted track on rigid ground under a moving
constant force whose speed changes: the reference for the variable-speed convolution.

It never imports poro_model: plain floats in, numpy/scipy only.

Model (downward positive; viscous pads and ballast, the causal law
k (1 + i eta Omega / Omega_ref) <-> k w + (k eta / Omega_ref) dw/dt):

    m_R w_R'' + EI w_R'''' + c_P (w_R' - w_S') + k_P (w_R - w_S) = P delta(x - x_F(t))
    M w_S''   + c_P (w_S' - w_R') + k_P (w_S - w_R) + c_B w_S' + k_B w_S = 0,   M = m_S + m_B/3

(' on w is d/dt; the rail's x derivative is the 4th order finite difference). The sleeper and
the ballast top move together; the ballast is Suiker's consistent-mass layer with its bottom
fixed (rigid ground), whose top mass is m_B / 3.

Discretisation: uniform nodes, central 4th difference (w = 0 beyond the ends: the domain is long
enough that the ends see nothing: damping and distance, checked by the caller); the point force
spread on the two nodes around x_F by linear (hat) weights / dx; the rail deflection under the
force by linear interpolation. Time: Newmark average acceleration (gamma = 1/2, beta = 1/4,
unconditionally stable, second order), one sparse LU factorisation for the whole run.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu


def track_matrices(EI, m_R, k_P, c_P, M, k_B, c_B, n, dx):
    """Mass, damping and stiffness (2n x 2n, sparse): DOFs [w_R (n), w_S (n)]."""
    d4 = sp.diags([1.0, -4.0, 6.0, -4.0, 1.0], [-2, -1, 0, 1, 2], shape=(n, n)) * (EI / dx ** 4)
    eye = sp.identity(n)
    K = sp.bmat([[d4 + k_P * eye, -k_P * eye], [-k_P * eye, (k_P + k_B) * eye]])
    C = sp.bmat([[c_P * eye, -c_P * eye], [-c_P * eye, (c_P + c_B) * eye]])
    Mm = sp.bmat([[m_R * eye, None], [None, M * eye]])
    return Mm.tocsc(), C.tocsc(), K.tocsc()


def _hat(x, x0, dx, n):
    u = (x - x0) / dx
    i = int(np.floor(u))
    f = u - i
    if not (0 <= i < n - 1):
        raise ValueError(f"the force at x = {x:g} m left the domain")
    return i, f


def moving_force_response(params: dict, force: float, positions, dt: float, x0: float, length: float,
                          dx: float, n_sub: int = 1):
    """Rail deflection under a constant force ``force`` [N] at x_F(t).

    Parameters
    ----------
    params : dict
        EI [N m2], m_R, m_S, m_B [kg/m], k_P, k_B [N/m2], eta_P, eta_B [-], f_ref [Hz].
    positions : (n_steps + 1,) array
        x_F at t = m dt [m] (piecewise linear in between).
    dt : float
        Output step [s]; the integrator takes n_sub steps per output step.
    x0, length, dx : float
        Domain start, length and node spacing [m].

    Returns (n_steps,) the rail deflection under the force at t = (m + 1) dt [m].
    """
    w_ref = 2 * np.pi * params["f_ref"]
    c_P = params["k_P"] * params["eta_P"] / w_ref
    c_B = params["k_B"] * params["eta_B"] / w_ref
    M_s = params["m_S"] + params["m_B"] / 3.0
    n = int(round(length / dx)) + 1
    Mm, C, K = track_matrices(params["EI"], params["m_R"], params["k_P"], c_P, M_s, params["k_B"], c_B, n, dx)
    h = dt / n_sub
    gam, bet = 0.5, 0.25
    Keff = (K + (gam / (bet * h)) * C + (1.0 / (bet * h * h)) * Mm).tocsc()
    lu = splu(Keff)
    pos = np.asarray(positions, float)

    def load(x):
        f = np.zeros(2 * n)
        i, w = _hat(x, x0, dx, n)
        f[i] += force * (1 - w) / dx
        f[i + 1] += force * w / dx
        return f

    def under(u, x):
        i, w = _hat(x, x0, dx, n)
        return (1 - w) * u[i] + w * u[i + 1]

    u = np.zeros(2 * n)
    v = np.zeros(2 * n)
    a = splu(Mm).solve(load(pos[0]))         # the force acts from t = 0+
    out = np.empty(pos.size - 1)
    for m in range(pos.size - 1):
        for s in range(1, n_sub + 1):
            x = pos[m] + (pos[m + 1] - pos[m]) * s / n_sub
            rhs = load(x) + Mm @ (u / (bet * h * h) + v / (bet * h) + (0.5 / bet - 1) * a) \
                + C @ (gam / (bet * h) * u + (gam / bet - 1) * v + h * (0.5 * gam / bet - 1) * a)
            u_new = lu.solve(rhs)
            a_new = (u_new - u) / (bet * h * h) - v / (bet * h) - (0.5 / bet - 1) * a
            v = v + h * ((1 - gam) * a + gam * a_new)
            u, a = u_new, a_new
        out[m] = under(u, pos[m + 1])
    return out
