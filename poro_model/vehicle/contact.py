"""Wheel-rail contact: the Hertz law (or its linearisation) and the implicit contact solve."""

from __future__ import annotations

import numpy as np

__all__ = ["ContactLaw", "solve_contact"]


class ContactLaw:
    """Hertz ``F = C_H max(delta, 0)^1.5`` or its linearisation about the static load F0:
    ``F = max(F0 + k_H (delta - delta_0), 0)``, ``k_H = 1.5 C_H^(2/3) F0^(1/3)``,
    ``delta_0 = (F0 / C_H)^(2/3)``."""

    def __init__(self, kind, hertz_constant, static_loads):
        if kind not in ("hertz", "linear"):
            raise ValueError(f"contact must be 'hertz' or 'linear', got {kind!r}")
        self.kind = kind
        self.CH = float(hertz_constant)
        F0 = np.asarray(static_loads, dtype=float)
        self.F0 = F0
        self.delta0 = (F0 / self.CH) ** (2.0 / 3.0)
        self.kH = 1.5 * self.CH ** (2.0 / 3.0) * F0 ** (1.0 / 3.0)

    def __call__(self, delta):
        """(F, dF/ddelta) for an array of compressions."""
        if self.kind == "hertz":
            d = np.maximum(delta, 0.0)
            s = np.sqrt(d)
            return self.CH * d * s, 1.5 * self.CH * s
        F = self.F0 + self.kH * (delta - self.delta0)
        on = F > 0.0
        return np.where(on, F, 0.0), np.where(on, self.kH, 0.0)


def _lapack_solve():
    try:
        from scipy.linalg.lapack import dgesv
    except ImportError:  # pragma: no cover
        return np.linalg.solve

    def solve(A, b):
        x, info = dgesv(A, b)[2:]
        if info != 0:
            raise np.linalg.LinAlgError("singular contact Jacobian")
        return x
    return solve


_solve = _lapack_solve()   # small dense solves: LAPACK directly (numpy's solve costs ~15 us)


def solve_contact(law, a, S, guess, tol=1e-13, max_iter=60) -> tuple:
    """Solve ``delta + S F(delta) = a`` for the compressions (Newton from ``guess``).

    Converged when the residual is below ``tol * max(delta_0)``; returns (delta, F, iterations).
    """
    d = guess.copy()
    eye = np.eye(a.size)
    scale = tol * float(np.max(law.delta0))
    for it in range(max_iter):
        F, dF = law(d)
        g = d + S @ F - a
        if np.max(np.abs(g)) <= scale:
            return d, F, it
        d -= _solve(eye + S * dF, g)
    raise RuntimeError(f"contact Newton did not converge in {max_iter} iterations (residual "
                       f"{np.max(np.abs(g)):.3g} m)")


