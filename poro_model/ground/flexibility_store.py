"""A store of the ground's surface flexibility G(kr, Omega), sampled once per Omega along kr.

At one frequency Omega every (kx, ky) node of a transform needs the same function of one
variable, G(kr, Omega) with kr = sqrt(kx^2 + ky^2); so do all kx lines of a receptance table
column, and every offset y. The store samples g(kr) = kr G(kr, Omega) (finite at kr = 0 also
for a static ground on a half-space, where G ~ C / kr) once per Omega on adaptive panels and
interpolates between the samples (Green's-function stores of seismology, e.g. pyrocko's, rest
on the same idea).

Sampling (per Omega, all panels of a pass in one batched G call):

* breakpoints at the structure of G: 0, the real parts of every body wave of every medium (the
  branch points k_P, k_S, ... of the half-space, the points where a layer's waves turn from
  propagating to evanescent), the Rayleigh estimates, the dynamic edge K_dyn = 1.5 x the
  largest of them; panels no wider than K_dyn / 6 below K_dyn and geometric panels (ratio 2)
  from K_dyn to kr_max;
* on each panel the 17 Chebyshev points of the second kind (endpoints included); the error of
  the interpolant is estimated by the tail of its Chebyshev series, |c_14| + |c_15| + |c_16|
  (for a function analytic in a Bernstein ellipse the coefficients decay geometrically, so
  the tail bounds the neglected rest to within a small factor); a panel whose estimate exceeds
  eps x S is bisected, S = max |g| on the panel at K_dyn (the scale of the ky integrals' own
  tolerance), eps = ``tolerance`` x STORE_SAFETY, or is accepted at the samples' round-off
  (1e-11 of its largest |g|); all columns of one call are refined together (one G call per
  pass);
* the poles of the layered ground (its surface-wave modes, the ridges of T(kx, Omega)) are
  thereby located: bisection concentrates there, down to a width comparable to the distance
  of the pole from the real axis; ``poles(omega)`` lists the deepest-refined panels.

Evaluation: the panel by ``searchsorted``, then the panel's interpolant (its 17 Chebyshev
coefficients from the samples, turned into a power series in t) by Horner's rule, G = g / kr.
Points outside [0, kr_max] and kr = 0 are evaluated directly (counted in ``direct``). The store
is a drop-in ``flexibility`` callable, flex(ground, kr, omega) -> G, for the ground it was made
for.

References
----------
L. N. Trefethen (2013), Approximation Theory and Approximation Practice, SIAM (chapters 2-4:
Chebyshev points, series and their coefficients' decay).
C. W. Clenshaw (1955), A note on the summation of Chebyshev series, Mathematical Tables and
Other Aids to Computation 9, 118-120.
S. Heimann et al. (2019), On the use of Green's function databases for the computation of
seismograms, Solid Earth 10, 1921-1935 (pyrocko's stores).
"""

from __future__ import annotations

import math

import numpy as np

from .layers import Ground
from .stiffness import surface_flexibility

__all__ = ["FlexibilityStore", "STORE_SAFETY"]

#: store tolerance relative to the ky integrals' tolerance (interpolation error << quadrature)
STORE_SAFETY = 0.1
_N = 17                                               # Chebyshev points per panel
_T = -np.cos(np.pi * np.arange(_N) / (_N - 1))         # ascending on [-1, 1]
_MAX_LEVEL = 48
_MAX_PANELS = 4000   # per Omega; beyond it the column is left to direct evaluation
_NOISE = 1e-11       # interpolation cannot beat the round-off of the samples themselves
_FIRST_DIV = 6.0     # first panels below K_dyn: width <= K_dyn / _FIRST_DIV


# Chebyshev coefficients from the values at the 17 points: c = _CHEB @ f (f ascending in t)
_CHEB = np.linalg.inv(np.cos(np.outer(np.arccos(_T), np.arange(_N))))
# power-series coefficients in t from the Chebyshev ones: a = _POW @ c (column k: T_k in powers)
_POW = np.stack([np.pad(np.polynomial.chebyshev.cheb2poly(np.eye(_N)[k]), (0, _N - 1 - k)) for k in range(_N)],
                axis=1)


class _Column:
    """The panels of one Omega: left edges ``lo`` (sorted), ``hi``, samples g (P, 17), their
    refinement ``levels``, and the error scale ``scale``; evaluated from the power series in
    t of each panel's Chebyshev interpolant (``pcoef``, (17, P)) by Horner's rule."""

    def __init__(self, lo, hi, g, levels, scale):
        order = np.argsort(lo)
        self.lo, self.hi, self.g, self.levels = lo[order], hi[order], g[order], levels[order]
        self.coef = np.ascontiguousarray((self.g @ _CHEB.T).T)   # c_k of each panel, k-major
        self.pcoef = np.ascontiguousarray(_POW @ self.coef)       # a_j: g = sum_j a_j t^j
        self.scale = float(scale)   # S: the error scale of the column

    def __call__(self, kr):
        """g(kr) = sum_j a_j t^j on kr's panel, t in [-1, 1], by Horner's rule (b = a_j + t b);
        one gather of N coefficients per j, no (N, 17) temporaries.

        The same polynomial as the Chebyshev series sum_k c_k T_k(t), in three passes per
        degree instead of Clenshaw's four. Its round-off is eps sum_k |c_k| ||T_k||_1 with
        ||T_k||_1 <= (1 + sqrt 2)^k / 2 the sum of T_k's power coefficients; on an accepted
        panel |c_14..16| <= 1e-5 S, so |c_k| <= S 2.27^-k and the sum stays below 14 S: a
        round-off under 3e-15 S, far below the samples' own (_NOISE = 1e-11); checked
        against Clenshaw's recurrence in tests/test_flexibility_store.py."""
        i = np.clip(np.searchsorted(self.lo, kr, side="right") - 1, 0, self.lo.size - 1)
        lo, hi = self.lo[i], self.hi[i]
        t = (2.0 * kr - (lo + hi)) / (hi - lo)
        b = self.pcoef[_N - 1].take(i)
        for j in range(_N - 2, -1, -1):
            b = self.pcoef[j].take(i) + t * b
        return b


def _row_groups(om_b):
    """(row values, points per row) when Omega is constant along the last axis (broadcast
    with stride 0), else (all values, 1)."""
    if om_b.ndim >= 2 and om_b.shape[-1] > 1 and om_b.strides[-1] == 0:
        return np.ascontiguousarray(om_b[..., 0]).ravel(), om_b.shape[-1]
    return om_b.ravel(), 1


class FlexibilityStore:
    """G(kr, Omega) of one ground, sampled along kr once per Omega and interpolated.

    Parameters
    ----------
    ground : Ground
    kr_max : float
        Upper end [rad/m] of the stored kr range (beyond: direct evaluation).
    tolerance : float
        Relative tolerance of the transforms that use the store; the interpolation is held to
        ``tolerance * STORE_SAFETY`` of the scale |kr G| at K_dyn.
    flexibility : callable or None
        flex(ground, kr, omega) -> G (default: ``surface_flexibility``).
    size_scale : float
        A length [m] of the loaded area (sets the floor of K_dyn at Omega = 0).

    Attributes: ``evaluations`` (G points solved: samples and direct points), ``lookups``
    (points interpolated), ``direct`` (points evaluated directly: outside the store, or at an
    Omega in ``unconverged``, whose column would need more than _MAX_PANELS panels).
    """

    def __init__(self, ground: Ground, kr_max: float, tolerance: float, flexibility=None,
                 size_scale: float = 1.0):
        if not (kr_max > 0 and math.isfinite(kr_max)):
            raise ValueError(f"kr_max = {kr_max!r} must be a positive finite wavenumber [rad/m]")
        if not (0 < tolerance < 1):
            raise ValueError(f"tolerance = {tolerance!r} must lie in (0, 1)")
        self.ground = ground
        self.kr_max = float(kr_max)
        self.eps = float(tolerance) * STORE_SAFETY
        self.flex = flexibility if flexibility is not None else surface_flexibility
        self.size_scale = float(size_scale)
        self.columns: dict[float, _Column] = {}
        self.evaluations = 0
        self.lookups = 0
        self.direct = 0
        self.unconverged: list[float] = []

    # ---- sampling ----------------------------------------------------------------------
    def _first_panels(self, omegas):
        """Initial panels (lo, hi, column) and the dynamic edge K_dyn of every Omega."""
        from ..transforms import feature_wavenumbers  # the ground's wave features (no cycle at import)

        feats = feature_wavenumbers(self.ground, np.asarray(omegas, float))   # (nf, n)
        lo, hi, col, kds = [], [], [], []
        for j in range(len(omegas)):
            f = feats[:, j]
            f = f[np.isfinite(f) & (f > 0) & (f < self.kr_max)]
            fmax = float(f.max()) if f.size else 0.0
            kd = min(max(1.5 * fmax, 0.01 / self.size_scale), self.kr_max)
            bp = np.unique(np.concatenate([[0.0, kd], f[f < kd]]))
            e = [np.linspace(a, b, max(1, int(math.ceil((b - a) / (kd / _FIRST_DIV)))) + 1)
                 for a, b in zip(bp[:-1], bp[1:])]
            if kd < self.kr_max:
                m = max(1, int(math.ceil(math.log(self.kr_max / kd) / math.log(2.0))))
                e.append(kd * (self.kr_max / kd) ** (np.arange(m + 1) / m))
            lo.extend(np.concatenate([x[:-1] for x in e]))
            hi.extend(np.concatenate([x[1:] for x in e]))
            col.extend([j] * (len(lo) - len(col)))
            kds.append(kd)
        return np.array(lo), np.array(hi), np.array(col, int), np.array(kds)

    def _sample(self, lo, hi, om):
        """g = kr G at the 17 Chebyshev points of each panel (one G call for all panels)."""
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        kr = mid[:, None] + half[:, None] * _T[None, :]
        omb = np.broadcast_to(om[:, None], kr.shape)
        G = self.flex(self.ground, np.where(kr > 0, kr, 1.0), omb)
        self.evaluations += kr.size
        g = G * kr
        at0 = kr == 0
        if at0.any():   # g(0) = lim kr G: 0 for Omega != 0, C for a static half-space (G ~ C/kr)
            ks = np.maximum(hi[at0.any(axis=1)] * 1e-7, 1e-12)
            g[at0] = ks * self.flex(self.ground, ks, omb[at0])
            self.evaluations += ks.size
        return g

    def prepare(self, omegas) -> None:
        """Build the columns of all new Omega values [rad/s] together (batched G calls)."""
        new = np.array(sorted({float(w) for w in np.atleast_1d(omegas)} - set(self.columns)))
        if not new.size:
            return
        lo, hi, col, kd = self._first_panels(new)
        g = self._sample(lo, hi, new[col])
        # the scale S per column: max |g| on the panel starting at K_dyn (or the last one)
        S = np.full(new.size, 1e-300)
        at_kd = np.isclose(lo, kd[col]) | (hi >= self.kr_max)
        np.maximum.at(S, col[at_kd], np.abs(g[at_kd]).max(axis=1))
        acc = ([], [], [], [], [])
        level = 0
        n_panels = np.bincount(col, minlength=new.size)
        dead = np.zeros(new.size, bool)
        while lo.size:
            c = g @ _CHEB.T                                # Chebyshev coefficients (P, 17)
            err = np.abs(c[:, -3:]).sum(axis=1)            # the tail of the series
            ok = (err <= np.maximum(self.eps * S[col], _NOISE * np.abs(g).max(axis=1))) \
                | ~np.isfinite(err) | (level >= _MAX_LEVEL) | (hi - lo <= 1e-12 * np.maximum(hi, 1.0))
            for lst, v in zip(acc, (lo[ok], hi[ok], g[ok], np.full(int(ok.sum()), level), col[ok])):
                lst.append(v)
            lo, hi, col = lo[~ok], hi[~ok], col[~ok]
            n_panels += np.bincount(col, minlength=new.size)
            dead |= n_panels > _MAX_PANELS                 # not representable: direct evaluation
            keep = ~dead[col]
            lo, hi, col = lo[keep], hi[keep], col[keep]
            if not lo.size:
                break
            mid = 0.5 * (lo + hi)
            lo, hi, col = np.concatenate([lo, mid]), np.concatenate([mid, hi]), np.concatenate([col, col])
            g = self._sample(lo, hi, new[col])
            level += 1
        lo, hi, g, lev, cl = (np.concatenate(a) for a in acc)
        for j, w in enumerate(new):
            if dead[j]:
                self.columns[float(w)] = None
                self.unconverged.append(float(w))
            else:
                sel = cl == j
                self.columns[float(w)] = _Column(lo[sel], hi[sel], g[sel], lev[sel], S[j])

    def column(self, omega: float) -> _Column | None:
        """The sampled column at Omega [rad/s] (built on first use; None: not representable
        within _MAX_PANELS panels, e.g. an undamped ground's real poles; evaluated directly)."""
        w = float(omega)
        if w not in self.columns:
            self.prepare([w])
        return self.columns[w]

    def poles(self, omega: float, min_level: int | None = None) -> np.ndarray:
        """Centres [rad/m] of the panels refined at least ``min_level`` times at Omega (None:
        the deepest level of the column): where G has its nearly real poles (surface-wave
        modes) or sharp branch points."""
        col = self.column(omega)
        if col is None:
            return np.zeros(0)
        sel = col.levels >= (col.levels.max() if min_level is None else min_level)
        return np.unique(np.round(0.5 * (col.lo[sel] + col.hi[sel]), 9))

    # ---- evaluation --------------------------------------------------------------------
    def __call__(self, ground, kr, omega):
        """G(kr, Omega) [m/Pa] by interpolation (the signature of ``surface_flexibility``)."""
        if ground is not self.ground:
            raise ValueError("this FlexibilityStore was made for another ground")
        kr_b, om_b = np.broadcast_arrays(np.asarray(kr, float), np.asarray(omega, float))
        k = kr_b.ravel()
        out = np.empty(k.shape, complex)
        outside = (k <= 0) | (k > self.kr_max)
        any_out = bool(outside.any())
        if any_out:
            om = om_b.ravel()
            out[outside] = self.flex(self.ground, k[outside], om[outside])
            self.direct += int(outside.sum())
            self.evaluations += int(outside.sum())
            if outside.all():
                return out.reshape(kr_b.shape)
        # group the points by Omega: by rows when Omega is constant along the last axis (the
        # quadratures pass one Omega per panel, broadcast), so the sort is over rows, not points
        rows, m = _row_groups(om_b)
        oms, inv = np.unique(rows, return_inverse=True)
        self.prepare(oms)
        order = np.argsort(inv, kind="stable")
        bounds = np.searchsorted(inv[order], np.arange(oms.size + 1))
        k_rows, out_rows = k.reshape(-1, m), out.reshape(-1, m)
        for j, w in enumerate(oms):      # one interpolation per distinct Omega
            r = order[bounds[j]:bounds[j + 1]]
            if any_out:                  # the points of the rows r inside the stored range
                sel = (r[:, None] * m + np.arange(m)[None, :]).ravel() if m > 1 else r
                sel = sel[~outside[sel]]
                ks = k[sel]
            else:                        # all of them: whole rows
                ks = k_rows[r].ravel()
            if not ks.size:
                continue
            col = self.column(w)
            if col is None:
                g = self.flex(self.ground, ks, np.full(ks.shape, w))
                self.direct += ks.size
                self.evaluations += ks.size
            else:
                g = col(ks) / ks
                self.lookups += ks.size
            if any_out:
                out[sel] = g
            else:
                out_rows[r] = g.reshape(r.size, m)
        return out.reshape(kr_b.shape)
