"""Inverse wavenumber transforms of the surface displacement under a moving rectangular load.

Conventions: moving frame x = x1 - c t, time factor
exp(i omega t), Fourier pair g(x, y) = int int g^(kx, ky) exp(i kx x + i ky y) dkx dky. The
surface displacement amplitude (down) is

    u_z(x, y) = int int G(kr, Omega) q^(kx, ky) exp(i kx x + i ky y) dkx dky,
    kr = sqrt(kx^2 + ky^2),  Omega = omega - kx c,

with G = surface_flexibility (m/Pa) and q^ = load.spectrum (Q0/(4 pi^2) sinc(kx a) sinc(ky b)).

Two paths:

* :func:`fft2_surface_field` -- the seed paper's brute force: G on an n x n grid over
  |kx|, |ky| < kmax and one inverse 2-D FFT (periodic images every 2 pi / dk).
* :func:`line_response` -- the fast path along a line y = y0:
  u_z(x, y0) = int dkx e^{i kx x} I(kx),  I(kx) = 2 int_0^inf G q^ cos(ky y0) dky.
  The ky integral is done per kx line with adaptive, vectorised Gauss-Kronrod (G7-K15)
  panels on the "dynamic" range kr < K_dyn(Omega) (body-wave branch points and nearly real
  mode poles), and beyond K_dyn, where G is smooth, by sampling kr*G on coarse geometric
  panels and interpolating it onto fine panels that resolve the oscillation of
  sinc(ky b) cos(ky y0) (no extra G evaluations). The dynamic range is integrated along an
  arc into the complex ky plane (:func:`_contour`, on the side where a passive ground has no
  singularity), which keeps the quadrature a distance ~ 0.3 K_dyn away from the nearly real
  mode poles: measured on the seed's 18 m Biot layer (K = 1e-9, 64 Hz, 165 lines), 2.6x
  fewer G evaluations at tolerance 1e-4 and an error 5e-8 instead of 6e-5 (of max |J|).
  Lines whose G cannot be continued (a user's or a store's G, Omega = 0) stay on the axis
  (panels with breakpoints at sqrt(k_f^2 - kx^2) and the one-pole fit). The kx
  integral is the same construction one level up: adaptive G7-K15 panels on the dynamic kx
  range (error measured on u(x) at check points of the x window), coarse sampling of the
  smooth J(kx) = I(kx)/sinc(kx a) plus interpolation beyond it, then a direct sum at the
  requested x.  All G evaluations of one refinement pass go in one batched call.
  Three substitutions keep the adaptive rules off their worst cases: the first arc panel in
  t = h u^2 (a mode's pole pair pinches ky = 0 next to a singular point of J), the kx panels
  next to a sharp singular point in kx = kx* +- W u^2 (or, between two, a cosine map), and on
  each kx panel the smooth ky range's part of J integrated at the 7 Gauss nodes only and
  interpolated to the 8 Kronrod nodes (:func:`_panel_lines`; |K15 - G7| sees that error).

Structure: planners (:func:`_ky_plan` the ky panels of many kx lines, :func:`_line_plan`
the kx panels), one adaptive rule (:func:`adaptive_gk`, used by the ky and the kx level), the
integrands (:func:`_ky_integrals`; the kx integrand is J sinc(kx a), or a coupling's, e.g.
the track's in :mod:`poro_model.response`), and one interpolate-onto-fine-panels step for
both smooth ranges (:func:`_fine_groups`). This module is numerics only.

Implementation notes (speed; none of them changes the criterion below):

* No Python loops over kx lines or panels: the panels of all lines (smooth-range geometric
  panels, dynamic-range breakpoints) are built by ragged array expansion; the interpolation
  from the _NC coarse nodes to m fine sub-panels depends on m only and is cached per m
  (``_sub_rule``), and a group of panels with the same m is one matrix product giving
  effective weights W with  int interp(kr G) w(ky)/kr dky = W . (kr G)(coarse nodes).
* The one-pole fit of ``_pole_subtracted`` solves its least-squares problem in closed form
  (fixed projector off the polynomials, then a 1-D problem for the pole), not by batched
  SVDs; an accepted fit is still judged by |K15 - G7| of its remainder.
* Symmetry in kx: when Omega does not depend on kx (c = 0), I(-kx) = I(kx); when omega = 0,
  I(-kx) = conj(I(kx)) (real input, real output). Then only kx >= 0 is integrated (half
  the G evaluations) and the nodes are mirrored for the sum. The check points are symmetric
  (-X..X), so the per-panel check bounds the error of a panel and of its mirror alike: the
  same criterion as the two-sided integral.
* Not done: starting the ky bisection from wider panels (K_dyn/6 instead of K_dyn/12) saves
  ~9 % of the G evaluations but lets |K15 - G7| accept falsely converged panels (A6 at
  tol 1e-4 then misses by 4e-4, tests/test_track.py); the initial widths stay as they were.

Convergence criterion (stated once, used by the automatic choice): every adaptive panel
meets |K15 - G7| <= tol * scale (scale = the largest panel-sum magnitude of that integral
level), and the truncation of the k-range at kmax = N/a (N/b across) keeps the neglected
sinc tail below tol; with the default tol = 1e-4 u_max is converged to about 0.1 %.

Where that criterion is not to be trusted is read from the kx integrand's singular points
(:mod:`poro_model.line_singularities`: where the Doppler line Omega = omega - c kx meets a
surface-wave mode of the layered ground, J ~ (k_n^2 - kx^2)^(-1/2)). The planner puts kx
breakpoints at them; :func:`check_mode` then runs a convergence check where a point lies on the
real axis (tolerance check) or reaches beyond kx_max, or |J| decays slower than 1/kx there
(truncation check: the sinc-tail rule assumes G ~ 1/kr beyond kx_max). Measured
(benchmarks/line_singularities.py): where the old damping-threshold trigger ran or was missed,
the coarse solve's error was the kx truncation, not the quadrature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .direct_sum import MIN_NODE_RUN, NodeRun, direct_sum
from .ground.layers import Ground, Rigid
from .ground.stiffness import complex_surface_flexibility, surface_flexibility
from .line_singularities import LineSingularities, graded_breakpoints, line_singularities

__all__ = [
    "ResolutionWarning",
    "CountingFlexibility",
    "fft2_surface_field",
    "line_response",
    "feature_wavenumbers",
    "auto_fft2_grid",
    "DEFAULT_TOLERANCE",
    "line_flexibility",
    "adaptive_gk",
    "fft2_wavenumbers",
    "fft1_line",
]

DEFAULT_TOLERANCE = 1e-4


class ResolutionWarning(UserWarning):
    """The user's numerics (nk, kmax, ky_nodes) under-resolve the case."""


class CountingFlexibility:
    """Wraps a flexibility function and counts its point evaluations (``.count``)."""

    def __init__(self, func):
        self.func = func
        self.count = 0
        self.calls = 0

    def __call__(self, ground, kr, omega):
        kr, omega = np.broadcast_arrays(np.asarray(kr, float), np.asarray(omega, float))
        self.count += kr.size
        self.calls += 1
        return self.func(ground, kr, omega)


# ----------------------------------------------------------------------------------------
# quadrature rules
# ----------------------------------------------------------------------------------------
_XGK = np.array([0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
                 0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
                 0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
                 0.207784955007898467600689403773245, 0.0])
_WGK = np.array([0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
                 0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
                 0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
                 0.204432940075298892414161999234649, 0.209482141084727828012999174891714])
_WG7 = np.array([0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
                 0.381830050505118944950369775488975, 0.417959183673469387755102040816327])
# 15 nodes on [-1, 1], ascending; Kronrod weights; Gauss-7 weights (0 at Kronrod-only nodes)
GK_NODES = np.concatenate([-_XGK[:-1], _XGK[::-1]])
GK_WK = np.concatenate([_WGK[:-1], _WGK[::-1]])
_wg_half = np.zeros(8)
_wg_half[[1, 3, 5, 7]] = _WG7
GK_WG = np.concatenate([_wg_half[:-1], _wg_half[::-1]])


def _gl(n):
    x, w = np.polynomial.legendre.leggauss(n)
    return x, w


def _bary_weights(nodes):
    d = nodes[:, None] - nodes[None, :]
    np.fill_diagonal(d, 1.0)
    return 1.0 / d.prod(axis=1)


def _interp_matrix(src, dst):
    """Lagrange (barycentric) interpolation matrix from nodes src to points dst on [-1, 1]."""
    w = _bary_weights(src)
    d = dst[:, None] - src[None, :]
    exact = np.isclose(d, 0.0, atol=1e-15)
    d = np.where(exact, 1.0, d)
    t = w[None, :] / d
    M = t / t.sum(axis=1, keepdims=True)
    rows = exact.any(axis=1)
    if rows.any():
        M[rows] = exact[rows].astype(float)
    return M


# coarse (G-sampling) and fine (oscillation) rules of the smooth ranges
_NC = 8
_XC, _WC = _gl(_NC)
_NF = 8
_XF, _WF = _gl(_NF)


# ----------------------------------------------------------------------------------------
# features of the ground
# ----------------------------------------------------------------------------------------
def _media(ground):
    return [m for m in ground.media if not isinstance(m, Rigid)]


def feature_wavenumbers(ground: Ground, omega) -> np.ndarray:
    """Real wavenumbers [rad/m] where G(kr, Omega) has structure, shape (nf, *omega.shape).

    Re k of every body wave of every medium (the slow Biot wave only where it propagates,
    |Im k| < Re k / 2) and a Rayleigh estimate k_S c_S / c_R per medium. Mode poles of a
    layered ground lie between these. NaN where a feature does not exist.
    """
    om = np.abs(np.atleast_1d(np.asarray(omega, float)))
    feats = []
    for med in _media(ground):
        bw = med.body_wavenumbers(om)
        for key, k in bw.items():
            k = np.asarray(k, complex)
            re = np.abs(k.real)
            if key == "P_slow":
                re = np.where(np.abs(k.imag) < 0.5 * re, re, np.nan)
            feats.append(re)
        ratio = med.shear_speed / med.rayleigh_speed()
        feats.append(np.abs(np.asarray(bw["S"]).real) * ratio)
    if not feats:  # rigid only (no ground)
        return np.full((1,) + om.shape, np.nan)
    f = np.array(feats, float)
    f[f <= 0] = np.nan
    return f


def _feature_speeds(ground: Ground, omega: float):
    """Phase speeds |omega| / Re k_f [m/s] of the features at omega (for Doppler points)."""
    if omega == 0:
        om = 1.0  # the speeds of the static limit are those at low frequency
    else:
        om = abs(omega)
    k = feature_wavenumbers(ground, om)[:, 0]
    k = k[np.isfinite(k)]
    return om / k


def _kdyn(ground, omega, load):
    """Upper end of the dynamic kr range per Omega: 1.5 x the largest feature (>= small)."""
    f = feature_wavenumbers(ground, omega)
    with np.errstate(invalid="ignore"):
        fmax = np.nanmax(np.where(np.isfinite(f), f, -1.0), axis=0)
    fmax = np.where(fmax > 0, fmax, 0.0)
    # layer structure scale: 1/h of the thinnest layer matters little beyond ~ 3/h
    floor = 0.5 / max(load.half_length, load.half_width) * 0.02
    return np.maximum(1.5 * fmax, floor)


# ----------------------------------------------------------------------------------------
# 2-D FFT path (the seed paper's brute force)
# ----------------------------------------------------------------------------------------
def _static_singular_coefficient(flex, ground, dk):
    """C = lim_{kr->0} kr G(kr, 0) for a static ground on a half-space."""
    L = max(ground.depth, 1.0)
    ks = min(dk, 1.0 / L) * 1e-4
    return float(np.real(ks * flex(ground, np.array([ks]), np.array([0.0]))[0]))


def fft2_wavenumbers(n: int, kmax: float) -> np.ndarray:
    """The 2-D FFT grid axis k_j = (j - n/2) dk, dk = 2 kmax / n [rad/m] (k = 0 is a node)."""
    n = int(n)
    if n < 2 or n % 2:
        raise ValueError(f"nk = {n} must be an even integer >= 2")
    return (np.arange(n) - n // 2) * (2.0 * kmax / n)


def fft1_line(k: np.ndarray, values: np.ndarray) -> np.ndarray:
    """f(x_m) = dk sum_j values_j exp(i k_j x_m) on the grid of :func:`fft2_wavenumbers`."""
    n = k.size
    dk = k[1] - k[0]
    return dk * n * np.fft.fftshift(np.fft.ifft(np.fft.ifftshift(values)))


def fft2_surface_field(ground: Ground, load, n: int, kmax: float, flexibility=None,
                       rows_per_batch: int | None = None, kx_factor=None) -> tuple:
    """Surface displacement u_z(x, y) by one n x n inverse 2-D FFT (seed paper, section 4).

    The grid is k_j = (j - n/2) dk, j = 0..n-1, dk = 2 kmax / n (so |kx|, |ky| <= kmax and
    k = 0 is a node). Then x_m = (m - n/2) dx with dx = 2 pi / (n dk) and

        u(x_m, y_l) = dk^2 sum_j sum_i F(kx_j, ky_i) exp(i kx_j x_m + i ky_i y_l),

    F = G q^ [x kx_factor(kx)], evaluated as dk^2 n^2 fftshift(ifft2(ifftshift(F))). It is
    the field of a periodic array of loads spaced 2 pi / dk (Poisson summation).

    Static ground on a half-space: the cell kr = 0 (G = +inf, an integrable 1/kr
    singularity) takes the cell average C <1/kr>, C = lim kr G, with the exact mean of 1/kr
    over the square cell of side dk: <1/kr> = (1/dk^2) int int 1/r = 4 ln(1 + sqrt 2) / dk.

    ``kx_factor`` (n,) multiplies the load spectrum per kx row (a coupling such as the track's
    force ratio F/q, computed on :func:`fft2_wavenumbers`).

    Returns
    -------
    x, y : 1-D arrays [m]; u : complex (n, n) array indexed [ix, iy]; info : dict with
    ``evaluations`` (G points), ``dk``, ``period`` (2 pi / dk).
    """
    flex = flexibility if flexibility is not None else surface_flexibility
    k = fft2_wavenumbers(n, kmax)
    n = k.size
    dk = 2.0 * kmax / n
    omega, c = load.omega, load.speed
    if rows_per_batch is None:
        rows_per_batch = max(1, 2 ** 20 // n)   # ~1M points per G call
    F = np.empty((n, n), complex)
    qy = load.spectrum(0.0, k) / load.spectrum(0.0, 0.0)
    evals = 0
    for r0 in range(0, n, rows_per_batch):
        kx = k[r0:r0 + rows_per_batch, None]
        kr = np.sqrt(kx ** 2 + k[None, :] ** 2)
        Om = np.broadcast_to(omega - kx * c, kr.shape)
        Gv = flex(ground, kr, Om)
        evals += kr.size
        with np.errstate(invalid="ignore"):
            F[r0:r0 + rows_per_batch] = Gv * load.spectrum(kx, 0.0) * qy[None, :]
    bad = ~np.isfinite(F)
    if bad.any():
        j = n // 2
        if bad.sum() != 1 or not bad[j, j]:
            raise FloatingPointError("non-finite flexibility away from kr = 0")
        C = _static_singular_coefficient(flex, ground, dk)
        F[j, j] = C * 4.0 * math.log(1.0 + math.sqrt(2.0)) / dk * load.spectrum(0.0, 0.0)
    if kx_factor is not None:
        F *= np.asarray(kx_factor)[:, None]
    u = dk * dk * n * n * np.fft.fftshift(np.fft.ifft2(np.fft.ifftshift(F)))
    dx = 2.0 * math.pi / (n * dk)
    x = (np.arange(n) - n // 2) * dx
    info = {"evaluations": evals, "dk": dk, "period": n * dx, "kmax": kmax, "nk": n}
    return x, x.copy(), u, info


def auto_fft2_grid(ground: Ground, load, tolerance: float = DEFAULT_TOLERANCE, window=None) -> tuple[int, float]:
    """(n, kmax) for the 2-D FFT: kmax = N/min(a, b) with the sinc-tail rule, dk from the window.

    The spatial period 2 pi / dk must hold the window twice (the field of the neighbouring
    images must not reach the observed region); n is rounded up to a power of two.
    """
    N = _truncation_number(tolerance)
    kmax = N / min(load.half_length, load.half_width)
    X = window if window is not None else default_window(ground, load)
    dk = 2.0 * math.pi / (4.0 * X)
    n = 2 ** int(math.ceil(math.log2(2 * kmax / dk)))
    return n, kmax


# ----------------------------------------------------------------------------------------
# truncation and window rules
# ----------------------------------------------------------------------------------------
def _truncation_number(tol):
    """N such that kmax = N/a leaves the sinc tail below tol (relative, on u_max).

    The neglected tail of int sinc(k a) g(k) dk with g ~ 1/k decays like cos(kmax a)/(kmax a)^2;
    measured on a damped half-space (64 Hz, 0.3 m square) the relative error in u_max at an
    arbitrary kmax is up to ~0.6/(kmax a)^2, so N = sqrt(0.6/tol), at least 20. (The line path
    also ends the range where cos(kmax a) = 0, which removes the leading term.)
    """
    return max(20.0, math.sqrt(0.6 / tol))


def default_window(ground: Ground, load) -> float:
    """Half-length X [m] of the x window of the line path: 40 load sizes or one S wavelength."""
    size = max(load.half_length, load.half_width)
    lam = 0.0
    if load.omega > 0:
        f = feature_wavenumbers(ground, load.omega)
        with np.errstate(invalid="ignore"):
            kmin = np.nanmin(f) if np.isfinite(f).any() else np.nan
        if np.isfinite(kmin) and kmin > 0:
            lam = 2 * math.pi / np.nanmax(f)  # shortest S/Rayleigh wavelength
    return float(min(max(40.0 * size, 1.0 * lam), 60.0))


# ----------------------------------------------------------------------------------------
# the ky integral on many kx lines at once
# ----------------------------------------------------------------------------------------
class _Stats:
    def __init__(self):
        self.pole_fits = 0
        self.passes = 0
        self.panels = 0
        self.max_level = 0


_T = GK_NODES
_POLY = 8  # polynomial terms of the smooth part in the one-pole fit
_POLY_V = _T[:, None] ** np.arange(_POLY)[None, :]
_POLY_PINV = np.linalg.pinv(_POLY_V)                 # (POLY, 15)
_POLY_PERP = np.eye(_T.size) - _POLY_V @ _POLY_PINV   # projector off the polynomials


def _pole_subtracted(v, half):
    """Panel integrals with one nearly real pole taken out analytically.

    On each panel (in t in [-1, 1]) fit f(t) ~ alpha/(t - tau) + p(t), p of degree _POLY - 2,
    by linear least squares on f t = tau f + sum_j d_j t^j (j < _POLY) at the 15 K15 nodes;
    alpha = sum_j d_j tau^j. The pole integrates exactly, alpha [log(1 - tau) - log(-1 - tau)]
    (principal logs: the segment never crosses the cut of log(t - tau) for Im tau != 0, and
    the limit Im tau -> 0+- is the principal value -+ i pi alpha), the remainder by K15 with
    |K15 - G7| of the remainder as the error. Returns (integrals, error estimates).
    """
    scale = np.abs(v).max(axis=1)
    scale = np.where(scale > 0, scale, 1.0)
    f = v / scale[:, None]
    b = f * _T[None, :]
    with np.errstate(all="ignore"):
        # the least-squares problem in closed form: project the polynomial part out (fixed
        # matrices), tau from the 1-D problem left, then the polynomial coefficients
        fr = f @ _POLY_PERP.T
        br = b @ _POLY_PERP.T
        tau = np.einsum("pn,pn->p", fr.conj(), br) / np.einsum("pn,pn->p", fr.conj(), fr).real
        d = (b - tau[:, None] * f) @ _POLY_PINV.T
        alpha = (d * tau[:, None] ** np.arange(_POLY)[None, :]).sum(axis=1)
        r = f - alpha[:, None] / (_T[None, :] - tau[:, None])
        rk = (GK_WK[None, :] * r).sum(axis=1)
        rg = (GK_WG[None, :] * r).sum(axis=1)
        pole = alpha * (np.log(1.0 - tau) - np.log(-1.0 - tau))
        total = (pole + rk) * half * scale
        err = np.abs(rk - rg) * half * scale
        # the fit must describe a pole near the panel, away from the nodes' round-off
        bad = ~np.isfinite(total) | ~np.isfinite(err) | (np.abs(tau) > 4.0) | (np.abs(tau.imag) < 1e-12)
    err = np.where(bad, np.inf, err)
    return np.where(bad, 0.0, total), err


@dataclass
class Accepted:
    """The accepted panels of :func:`adaptive_gk`: K15 sums (P[, m]) and the integral index of
    each (line, P); with ``keep`` also the nodes and Kronrod weights (P, 15) and the extra
    values (n, P, 15) the integrand returned; ``levels``: the number of passes."""
    sums: np.ndarray
    line: np.ndarray
    nodes: np.ndarray | None = None
    weights: np.ndarray | None = None
    extra: np.ndarray | None = None
    levels: int = 0


def adaptive_gk(fun, lo, hi, line, tol, *, norm=None, pole_fit=False, max_level=40,
                keep=False, stats=None, mapping=None) -> Accepted:
    """Vectorised adaptive G7-K15 over many panels of many integrals (the one adaptive rule).

    fun(line (P,), k (P, 15)) -> values (P, 15) of a scalar integrand or (P, 15, m) of m
    check values [, extra (n, P, 15) when ``keep``]. A panel is accepted when its error
    estimate is <= tol[line]: |K15 - G7| for a scalar integrand, max_m |K15 - G7|_m / norm_m
    for check values, with norm_m = ``norm``(K15 sums of the first pass) (None: 1), fixed
    after the first pass. Otherwise it is bisected. ``pole_fit`` (scalar integrands): a
    failing panel is retried with one nearly real pole subtracted (:func:`_pole_subtracted`).
    Panels are also accepted at ``max_level``, when narrower than 1e-13 |mid|, or when the
    estimate is not finite. All panels of a pass are evaluated in one call. ``mapping``
    (origin, scale[, two_sided]), per panel: where origin is finite, (lo, hi) is a range of u
    and the integrand is taken at k = origin + scale u^2 with the weight |dk/du| = 2 |scale| u,
    or where ``two_sided`` at k = origin + scale (1 - cos(pi u)) / 2, |dk/du| = scale (pi / 2)
    sin(pi u) (u in [0, 1]: quadratic at both ends; the nodes returned with ``keep`` are those
    k); elsewhere k = u.
    """
    tol = np.asarray(tol, float)
    acc = {"s": [], "l": [], "k": [], "w": [], "x": []}
    scale = None
    level = 0
    origin, mscale, mcos = (None, None, None) if mapping is None else (tuple(mapping) + (None,))[:3]
    while lo.size:
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        k = mid[:, None] + half[:, None] * GK_NODES[None, :]
        jac = None
        if origin is not None:     # k = origin + scale u^2 on mapped panels (u: the panel's variable)
            mapped = np.isfinite(origin)[:, None]
            jac = np.where(mapped, 2.0 * np.abs(mscale)[:, None] * k, 1.0)   # |dk/du|: u runs from k* outwards
            ku = k
            k = np.where(mapped, origin[:, None] + mscale[:, None] * k * k, k)
            if mcos is not None and mcos.any():   # origin + scale (1 - cos(pi u)) / 2
                two = (mapped & mcos[:, None])
                jac = np.where(two, mscale[:, None] * (0.5 * np.pi) * np.sin(np.pi * ku), jac)
                k = np.where(two, origin[:, None] + mscale[:, None] * 0.5 * (1.0 - np.cos(np.pi * ku)), k)
        v, extra = fun(line, k) if keep else (fun(line, k), None)
        wk = (half[:, None] * GK_WK[None, :])
        wg = (half[:, None] * GK_WG[None, :])
        if jac is not None:        # integrate v |dk/du| in u (the pole fit too)
            v = v * (jac[:, :, None] if v.ndim == 3 else jac)
        if v.ndim == 3:
            sk = np.einsum("pn,pnm->pm", wk, v)
            sg = np.einsum("pn,pnm->pm", wg, v)
            if scale is None:
                scale = np.ones(v.shape[2]) if norm is None else norm(sk)
            err = (np.abs(sk - sg) / scale).max(axis=1)
        else:
            sk = (wk * v).sum(axis=1)
            sg = (wg * v).sum(axis=1)
            err = np.abs(sk - sg)
            if pole_fit:
                fail = np.flatnonzero(~(err <= tol[line]) & np.isfinite(err))
                if fail.size:
                    pk, perr = _pole_subtracted(v[fail], half[fail])
                    good = perr <= tol[line[fail]]
                    sk[fail[good]] = pk[good]
                    err[fail[good]] = perr[good]
                    if stats is not None:
                        stats.pole_fits += int(good.sum())
        ok = (err <= tol[line]) | (level >= max_level) | (half <= 1e-13 * np.maximum(1.0, np.abs(mid)))
        ok |= ~np.isfinite(err)
        acc["s"].append(sk[ok])
        acc["l"].append(line[ok])
        if keep:
            acc["k"].append(k[ok])
            acc["w"].append(wk[ok] if jac is None else (wk * jac)[ok])
            acc["x"].append(extra[:, ok])
        bad = ~ok
        lo, hi, line, midb = lo[bad], hi[bad], line[bad], mid[bad]
        lo, hi, line = (np.concatenate([lo, midb]), np.concatenate([midb, hi]),
                        np.concatenate([line, line]))
        if origin is not None:
            origin, mscale = np.tile(origin[bad], 2), np.tile(mscale[bad], 2)
            if mcos is not None:
                mcos = np.tile(mcos[bad], 2)
        level += 1
        if stats is not None:
            stats.passes += 1
            stats.panels += k.shape[0]
            stats.max_level = max(stats.max_level, level)
    out = Accepted(np.concatenate(acc["s"]), np.concatenate(acc["l"]), levels=level)
    if keep:
        out.nodes = np.concatenate(acc["k"])
        out.weights = np.concatenate(acc["w"])
        out.extra = np.concatenate(acc["x"], axis=1)
    return out


def _panels_between(bps, hmax):
    """Split sorted breakpoints into panels no wider than hmax."""
    lo, hi = [], []
    for a, b in zip(bps[:-1], bps[1:]):
        if b <= a:
            continue
        m = max(1, int(math.ceil((b - a) / hmax)))
        e = np.linspace(a, b, m + 1)
        lo.extend(e[:-1])
        hi.extend(e[1:])
    return lo, hi


def _geometric_edges(a, b, ratio=1.6):
    if b <= a:
        return np.array([a])
    m = max(1, int(math.ceil(math.log(b / a) / math.log(ratio))))
    return a * (b / a) ** (np.arange(m + 1) / m)


def _sub_rule(m):
    """Fine rule of the smooth ranges: m equal sub-panels of [-1, 1], _NF Gauss nodes each.

    Returns (t, w, M): nodes t (m _NF,), weights w on [-1, 1], and the Lagrange matrix M
    (m _NF, _NC) from the coarse nodes _XC to t. Cached per m (it depends on m only).
    """
    r = _SUB_RULES.get(m)
    if r is None:
        c = -1.0 + (2.0 * np.arange(m) + 1.0) / m
        t = (c[:, None] + _XF[None, :] / m).ravel()
        w = np.tile(_WF, m) / m
        r = (t, w, _interp_matrix(_XC, t))
        _SUB_RULES[m] = r
    return r


_SUB_RULES = {}
_KY_DIV = 12.0  # first ky panels of the dynamic range: width <= min(osc, kd / _KY_DIV)
_KY_TOL = 0.25  # ky panels: abs tolerance tol * scale * _KY_TOL
#: the smooth ky range's geometric panels: ratio of their edges. Measured against tolerance
#: 1e-9 (245 lines to kx = -300): the error of J at tolerance 1e-4 is the same for ratios 1.6
#: and 3 on y0 = 0 (<= 1.3e-7 of max |J|: seed 4.1 K = 1e-9 at 0.9 v_S and K = 1e-7 at
#: 1.075 v_S, the default case under a 1.5 m footprint, the soft site), 6.3e-7 against 2e-9 on
#: an offset line y0 = 6 m (2.4e-6 at ratio 4), with 30-37 % fewer G evaluations than at 1.6
_KY_TAIL_RATIO = 3.0


def _ragged(counts):
    """(owner, rank) for a ragged expansion: row r repeated counts[r] times, rank 0..counts[r]-1."""
    counts = np.asarray(counts, int)
    owner = np.repeat(np.arange(counts.size), counts)
    start = np.cumsum(counts) - counts
    return owner, np.arange(owner.size) - start[owner]


def _split_intervals(bp, h):
    """Panels of width <= h between consecutive breakpoints of each row of bp (NaN: none).

    bp (L, nb) sorted per row (NaN last), h (L,). Returns lo, hi, line (panels in row order,
    ascending within a row), as the loop ``np.linspace(a, b, m + 1)`` per interval would.
    """
    a, b = bp[:, :-1], bp[:, 1:]
    d = b - a
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.where(d > 0, np.ceil(d / h[:, None]), 0.0)
    m = np.maximum(m, np.where(d > 0, 1.0, 0.0)).astype(int).ravel()
    iv, j = _ragged(m)
    af, bf, mf = a.ravel()[iv], b.ravel()[iv], m[iv]
    step = (bf - af) / mf
    lo = af + j * step
    hi = np.where(j + 1 == mf, bf, af + (j + 1) * step)
    line = iv // a.shape[1]
    return lo, hi, line


def _fine_groups(mid, half, osc):
    """The interpolate-onto-fine-panels step of the smooth ranges (ky and kx alike).

    A coarse panel (mid, half) carries _NC Gauss samples of a smooth function; it is cut into
    m = ceil(2 half / osc) equal sub-panels with _NF Gauss nodes each, which resolve the
    oscillating weight. Yields, per distinct m (a few dozen), (sel, kf, wf, M): the panels
    sel, their fine nodes kf and weights wf (len(sel), m _NF), and the Lagrange matrix M
    (m _NF, _NC) from the coarse samples to the fine nodes (values at kf = samples @ M.T).
    """
    m = np.maximum(1, np.ceil(2.0 * half / osc)).astype(int)
    for mm in np.unique(m):
        sel = np.flatnonzero(m == mm)
        t, wt, M = _sub_rule(int(mm))
        yield sel, mid[sel, None] + half[sel, None] * t[None, :], half[sel, None] * wt[None, :], M


def _bincount_complex(idx, v, n):
    return np.bincount(idx, weights=v.real, minlength=n) + 1j * np.bincount(idx, weights=v.imag, minlength=n)


# ----------------------------------------------------------------------------------------
# the ky integral on many kx lines at once: planner and integrand
# ----------------------------------------------------------------------------------------
@dataclass
class _KyPlan:
    """Panels of the ky integrals of L lines: the smooth range [kcore, ky_max] as coarse
    panels (mid, half, line ``pl``), the dynamic range [0, kcore] as first adaptive panels
    (lo, hi, line), and ``osc``, the quarter period of the oscillating weight."""
    kd: np.ndarray
    osc: float
    pl: np.ndarray
    mid: np.ndarray
    half: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    line: np.ndarray
    kcore: np.ndarray


def _ky_plan(ground, load, kx, Om, y0, ky_max, kcore=None) -> _KyPlan:
    """Plan the ky panels of every kx line (array operations, no loop over lines).

    Dynamic range [0, kcore], kcore = sqrt(K_dyn^2 - kx^2) (or the given ``kcore`` per line
    where larger: a split shared by the lines of a kx panel): breakpoints 0, kcore,
    sqrt(k_f^2 - kx^2) of the features above |kx|, and |kx|, |kx|/4 (kx != 0), then panels
    no wider than min(osc, K_dyn / _KY_DIV). Smooth range [kcore, ky_max]: one panel
    [kcore, e1] then geometric panels (ratio <= 1.6) from e1 to ky_max.
    """
    L = kx.size
    b = load.half_width
    kd = _kdyn(ground, Om, load)
    own = np.sqrt(np.maximum(kd ** 2 - kx ** 2, 0.0))
    kcore = np.minimum(own if kcore is None else np.maximum(own, kcore), ky_max)
    feats = feature_wavenumbers(ground, Om)  # (nf, L)
    osc = math.pi / (2.0 * max(b, abs(y0)))  # quarter period of the oscillating weight
    kxa = np.abs(kx)

    tl = np.flatnonzero(kcore < ky_max)
    s1 = kcore[tl]
    e1 = s1 + np.maximum.reduce([0.5 * s1, 0.5 * kxa[tl], 0.05 * kd[tl], np.full(tl.size, 1e-9)])
    one = e1 >= ky_max
    with np.errstate(divide="ignore", invalid="ignore"):
        mg = np.where(one, 0, np.maximum(1, np.ceil(np.log(ky_max / e1) / math.log(_KY_TAIL_RATIO)))).astype(int)
    owner, j = _ragged(mg + 1)
    s1o, e1o, mgo = s1[owner], e1[owner], mg[owner]
    first = j == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = ky_max / e1o
        ea = e1o * ratio ** ((j - 1) / np.maximum(mgo, 1))
        eb = e1o * ratio ** (j / np.maximum(mgo, 1))
    pa = np.where(first, s1o, ea)
    pb = np.where(first, np.where(one[owner], ky_max, e1o), eb)

    with np.errstate(invalid="ignore"):
        fb = np.where(np.isfinite(feats) & (feats > kxa[None, :]),
                      np.sqrt(np.maximum(feats ** 2 - kx[None, :] ** 2, 0.0)), np.nan)
    nz = np.where(kx != 0, 1.0, np.nan)
    bp = np.concatenate([np.zeros((L, 1)), kcore[:, None], fb.T, (kxa * nz)[:, None],
                         (0.25 * kxa * nz)[:, None]], axis=1)
    bp = np.minimum(np.maximum(bp, 0.0), kcore[:, None])  # NaN stays NaN
    bp[kcore <= 0] = np.nan
    bp.sort(axis=1)
    lo, hi, line = _split_intervals(bp, np.minimum(osc, kd / _KY_DIV))
    return _KyPlan(kd, osc, tl[owner], 0.5 * (pa + pb), 0.5 * (pb - pa), lo, hi, line, kcore)


# ----------------------------------------------------------------------------------------
# the dynamic ky range on a contour through the complex ky plane
# ----------------------------------------------------------------------------------------
#: take the dynamic ky range off the real axis where G allows it (False: always on the axis)
KY_CONTOUR = True
#: the contour's height: delta = CONTOUR_HEIGHT x kcore ...
CONTOUR_HEIGHT = 0.3
#: ... but at most CONTOUR_GROWTH / max(b, |y0|): the weight sinc(ky b) cos(ky y0) grows like
#: exp(delta max(b, |y0|)) off the axis, and the integral is that much smaller than its integrand
CONTOUR_GROWTH = 1.0
#: first panels along the contour (then adaptive, like the axis' panels) ...
CONTOUR_PANELS = 2
#: ... or, at tolerance <= MAP_TOLERANCE, the whole arc in t = kcore u^2: next to a singular
#: point of the kx integrand the pole pair +-ky_p of a mode lies |ky_p| << kcore from the arc's
#: start (the pinch of ky = 0), and the adaptive rule bisected towards t = 0 down to |ky_p|; in
#: u the pair is sqrt(|ky_p| / kcore) away, half the levels ...
ARC_MAP = True
#: ... split at these u from the start (nearly every line's first panel failed its first pass).
#: Measured (G evaluations, the singular-point cache emptied before each solve; u_max the same
#: to 7 digits) at tolerance 1e-4, two plain panels -> this: six sweep speeds of the seed 4.1
#: case 1.052e6 -> 0.751e6, eight other cases 0.929e6 -> 0.751e6 (none more), the seed's 4.2
#: case (b = 0.8 m) at 0.925 v_S 6.62e6 -> 5.67e6. Not at 1e-3: there
#: the plain panels mostly pass at once, and on a low arc (height capped at 1/b) with many
#: modes the map's sparse far end failed, 2x the evaluations (the 4.2 case near c_R)
ARC_SPLIT = (0.0, 0.25, 0.55, 1.0)


def _contour_lines(flex, ground, load, Om, p) -> np.ndarray:
    """Lines whose dynamic ky range [0, kcore] goes on the contour (:func:`_contour`): the
    package's own G (analytic in kr, continued by ``complex_surface_flexibility``; not a store
    or a user's function), a load whose ky spectrum is given for complex ky (``complex_ky``),
    Omega != 0 (the side of the contour is Omega's) and a dynamic range
    kcore >= 1 / max(depth of the layers, b): below it the layers hold no mode (their cutoffs
    need k h ~ 1) and the arc gains nothing; there the quasi-static Biot layer (slow-wave
    diffusion, |k_slow| h ~ 0.3) is where the continuation was measured off by 1.6e-3 (the
    default case, Omega = 2.5e-4 rad/s)."""
    func = flex.func if isinstance(flex, CountingFlexibility) else flex
    if (not KY_CONTOUR or func is not surface_flexibility or not _media(ground)
            or not getattr(load, "complex_ky", False)):
        return np.zeros(Om.shape, bool)
    return (p.kcore * max(ground.depth, load.half_width) >= 1.0) & (Om != 0)


def _contour(t, kc, delta, sign):
    """ky(t) = t + i sign delta sin(pi t / kc) on t in [0, kc], and dky/dt.

    G(sqrt(kx^2 + ky^2), Omega) is analytic in ky between [0, kc] and this arc when the arc
    bends to the side sign = sign(Omega): there Im ky^2 has Omega's sign, where a passive
    ground has neither poles (its modes' k_n^2 lie on the other side: e^{i(Omega t - k x)}
    decays along x > 0 for Omega > 0 when Im k_n < 0) nor the cut of its half-space's
    sqrt(kr^2 - k^2) (Im k^2 also on the other side). So the integral along the arc equals the
    axis' (Cauchy), and the arc keeps a distance ~ delta from the nearly real poles that make
    the axis' integrand peaked (an undamped ground's poles on the axis: the arc gives the
    limit of vanishing damping, the causal one). At t = 0 and t = kc the arc meets the axis:
    the integral starts at ky = 0 (J = 2 int_0) and continues on the axis' smooth range."""
    ph = np.pi * t / kc
    ky = t + 1j * sign * delta * np.sin(ph)
    return ky, 1.0 + 1j * sign * delta * (np.pi / kc) * np.cos(ph)


def _ky_integrals(flex, ground, load, kx, y0, tol, ky_max, stats, Om=None, kcore=None, smooth=None,
                  parts=False):
    """J(kx) = 2 int_0^ky_max G(kr, Omega) s(ky) cos(ky y0) dky, s = sinc(ky b) Q0/4pi^2,
    Omega = omega - kx c (or the given ``Om`` per kx).

    ``kcore``: the split between the dynamic and the smooth range per line, where larger than
    the line's own; ``smooth``: the smooth range's part per line, given (not integrated);
    ``parts``: return (J, smooth part) (:func:`_panel_lines`).

    (So I(kx) = J(kx) sinc(kx a).) Returns J (L,) complex. The smooth range: coarse samples
    of kr G (one G call for all lines) interpolated onto fine panels, i.e. effective weights W
    with int interp(kr G) w(ky) / kr dky = W . (kr G)(coarse nodes); the dynamic range:
    :func:`adaptive_gk` with the one-pole fit, tolerance tol * scale * _KY_TOL, along the
    arc of :func:`_contour` (lines of :func:`_contour_lines`) or on the axis (the others, and
    lines where the continuation of G fails at a point).
    """
    kx = np.asarray(kx, float)
    L = kx.size
    Om = load.omega - kx * load.speed if Om is None else np.broadcast_to(np.asarray(Om, float), kx.shape)
    s0 = load.spectrum(0.0, 0.0)
    p = _ky_plan(ground, load, kx, Om, y0, ky_max, kcore)

    def weight(ky):
        if y0 == 0.0:                  # cos(0) = 1: skip it on the (many) fine nodes
            return 2.0 * load.spectrum(0.0, ky)
        return 2.0 * load.spectrum(0.0, ky) * np.cos(ky * y0)

    Jt = np.zeros(L, complex)
    if smooth is not None:
        Jt = np.asarray(smooth, complex)
    elif p.pl.size:
        nodes = p.mid[:, None] + p.half[:, None] * _XC[None, :]
        kr = np.sqrt(kx[p.pl][:, None] ** 2 + nodes ** 2)
        Gc = flex(ground, kr, np.broadcast_to(Om[p.pl][:, None], kr.shape)) * kr
        tot = np.empty(p.pl.size, complex)
        for sel, ky, w, M in _fine_groups(p.mid, p.half, p.osc):
            krf = np.sqrt(kx[p.pl[sel]][:, None] ** 2 + ky ** 2)
            tot[sel] = np.einsum("pj,pj->p", (w * weight(ky) / krf) @ M, Gc[sel])
        Jt = _bincount_complex(p.pl, tot, L)

    on_arc = _contour_lines(flex, ground, load, Om, p)
    kc = np.where(on_arc, p.kcore, 1.0)
    delta = np.where(on_arc, np.minimum(CONTOUR_HEIGHT * p.kcore, CONTOUR_GROWTH / max(load.half_width, abs(y0))),
                     0.0)
    sign = np.sign(Om)
    failed = np.zeros(L, bool)

    def fun(ln, t):
        out = np.zeros(t.shape, complex)
        axis = ~on_arc[ln]
        if axis.any():
            la, ky = ln[axis], t[axis]
            kr = np.sqrt(kx[la][:, None] ** 2 + ky ** 2)
            g = flex(ground, kr, np.broadcast_to(Om[la][:, None], kr.shape))
            out[axis] = np.where(np.isfinite(g), g, 0.0) * weight(ky)
        if not axis.all():
            lc = ln[~axis]
            ky, jac = _contour(t[~axis], kc[lc][:, None], delta[lc][:, None], sign[lc][:, None])
            g, ok = complex_surface_flexibility(ground, np.sqrt(kx[lc][:, None] ** 2 + ky ** 2), Om[lc])
            if isinstance(flex, CountingFlexibility):
                flex.count += g.size
            failed[lc[~ok.all(axis=1)]] = True
            out[~axis] = g * weight(ky) * jac
        return out

    # tolerance: relative to a scale of |J| from the smooth part and a static estimate
    g_ref = np.abs(flex(ground, np.maximum(p.kd, 1e-6), Om)) * p.kd  # |G| kr at the dynamic edge
    scale = np.maximum(np.abs(Jt), 2.0 * s0 * g_ref)
    if p.lo.size == 0:
        return (Jt, Jt) if parts else Jt
    lo, hi, line, mapping = _arc_panels(p, on_arc, ARC_MAP and tol <= MAP_TOLERANCE)
    r = adaptive_gk(fun, lo, hi, line, tol * scale * _KY_TOL, pole_fit=True, stats=stats, mapping=mapping)
    Jd = _bincount_complex(r.line, r.sums, L)
    if failed.any():   # a point the continuation does not reach: those lines on the axis
        on_arc &= ~failed
        sel = failed[p.line]
        r = adaptive_gk(fun, p.lo[sel], p.hi[sel], p.line[sel], tol * scale * _KY_TOL, pole_fit=True, stats=stats)
        Jd[failed] = _bincount_complex(r.line, r.sums, L)[failed]
    return (Jd + Jt, Jt) if parts else Jd + Jt


#: the kx panels' Kronrod-only nodes take the smooth ky range's part of J interpolated from the
#: panel's Gauss nodes (:func:`_panel_lines`)
SMOOTH_FROM_GAUSS = True
_GAUSS = np.flatnonzero(GK_WG != 0)
_KRONROD = np.flatnonzero(GK_WG == 0)
_GAUSS_TO_KRONROD = _interp_matrix(GK_NODES[_GAUSS], GK_NODES[_KRONROD])   # (8, 7)


#: ... except on panels whose kx range comes closer than this many widths to the Doppler point
#: kx = omega / c (Omega = 0): there G is not analytic in Omega (a Biot medium's diffusion
#: sqrt(Omega), a hysteretic law's sign(Omega), a relaxation law's poles at Omega = i omega_k),
#: measured 5e-4 of max |J| on the panels next to it
DOPPLER_WIDTHS = 2.0


def _near_doppler(load, kxn):
    """Panels (rows of kxn, their nodes) within DOPPLER_WIDTHS widths of kx = omega / c."""
    if load.speed == 0:
        return np.zeros(kxn.shape[0], bool)
    d = load.omega / load.speed
    a, b = kxn.min(axis=1), kxn.max(axis=1)
    w = DOPPLER_WIDTHS * (b - a)
    return (d > a - w) & (d < b + w)


def _panel_lines(ky_integrals, kdyn, kxn):
    """J at the 15 nodes kxn (P, 15) of adaptive kx panels, the smooth ky range integrated at
    the 7 Gauss nodes only.

    J = J_dyn + J_smooth, split at ky = K per panel (the largest kcore of its nodes: a split
    the same for the panel's lines). With K fixed, J_smooth(kx) = int_K^ky_max G(sqrt(kx^2 +
    ky^2), omega - c kx) w(ky) dky is analytic in kx on the panel (kr >= K_dyn > 1.5 x every
    feature there; the panel's ends hold the Doppler and singular points), so it is taken at
    the Kronrod nodes by the degree-6 interpolant in the panel's variable (u, the GK nodes,
    also on a mapped panel). The adaptive rule's estimate |K15 - G7| sees the interpolation's
    error: G7 uses the Gauss nodes alone, where J is integrated in full.
    ``ky_integrals(kx, kcore, smooth)`` -> (J, J_smooth); ``kdyn(kx)`` -> K_dyn at the lines.
    """
    P = kxn.shape[0]
    kd = kdyn(kxn.ravel()).reshape(kxn.shape)
    K = np.sqrt(np.maximum(kd ** 2 - kxn ** 2, 0.0)).max(axis=1)
    kg, kk = kxn[:, _GAUSS], kxn[:, _KRONROD]
    Jg, Sg = ky_integrals(kg.ravel(), np.repeat(K, _GAUSS.size), None)
    Sk = Sg.reshape(P, _GAUSS.size) @ _GAUSS_TO_KRONROD.T
    Jk, _ = ky_integrals(kk.ravel(), np.repeat(K, _KRONROD.size), Sk.ravel())
    J = np.empty(kxn.shape, complex)
    J[:, _GAUSS] = Jg.reshape(P, -1)
    J[:, _KRONROD] = Jk.reshape(P, -1)
    return J


def _arc_panels(p, on_arc, mapped):
    """First panels of the dynamic ky range: the axis' (p.lo, p.hi) for lines on the axis; on
    the arc, CONTOUR_PANELS equal panels in t over [0, kcore], or (``mapped``) the panels of
    ARC_SPLIT in u with t = kcore u^2. Returns (lo, hi, line, mapping)."""
    axis = ~on_arc[p.line]
    arc = np.flatnonzero(on_arc)
    kc = p.kcore[arc]
    na = int(axis.sum())
    if mapped:
        ue = np.asarray(ARC_SPLIT, float)
        n = ue.size - 1
        lo_a, hi_a = np.tile(ue[:-1], arc.size), np.tile(ue[1:], arc.size)
        org = np.concatenate([np.full(na, np.nan), np.zeros(arc.size * n)])
        scl = np.concatenate([np.ones(na), np.repeat(kc, n)])
    else:
        n = CONTOUR_PANELS
        j = np.arange(n)
        lo_a = (j[None, :] * (kc / n)[:, None]).ravel()
        hi_a = ((j[None, :] + 1) * (kc / n)[:, None]).ravel()
    lo = np.concatenate([p.lo[axis], lo_a])
    hi = np.concatenate([p.hi[axis], hi_a])
    line = np.concatenate([p.line[axis], np.repeat(arc, n)])
    return lo, hi, line, ((org, scl) if mapped and arc.size else None)


def _use_store(store, n_nodes, n_omega):
    """The automatic choice: a FlexibilityStore pays when many nodes share each Omega."""
    return bool(store) if store is not None else n_nodes >= STORE_MIN_SHARE * n_omega


#: automatic store use: at least this many nodes per distinct Omega (a column costs ~ 2-7e3
#: G evaluations, a ky integral ~ 150-1000)
STORE_MIN_SHARE = 16


def line_flexibility(ground: Ground, kx, omega, half_width: float, y: float = 0.0, *,
                     tolerance: float = DEFAULT_TOLERANCE, ky_max: float | None = None,
                     flexibility=None, store=None) -> tuple[np.ndarray, dict]:
    """Line flexibility A(kx, Omega) = (1/2 pi) int G(sqrt(kx^2 + ky^2), Omega) sinc(ky L) e^{i ky y} dky.

    The ground's vertical displacement on the line y [m] per unit line force [N/m]
    spread uniformly over |y'| < L (the seed's A6 at y = 0, eq. (25) with our Fourier pair),
    at wavenumber kx [rad/m] and frequency Omega [rad/s] (arrays, broadcast); the same
    adaptive ky quadrature as the line path. Unit: m per (N/m), i.e. m^2/N.

    ``store``: a :class:`poro_model.ground.flexibility_store.FlexibilityStore` to take G from
    (reused across calls, e.g. for several offsets y), True/False to use a new one or not,
    None (default) to use one when at least STORE_MIN_SHARE nodes share each Omega.

    Returns (values, info) with info {'evaluations' (G points solved), 'ky_max', 'lookups'
    (points interpolated from the store)}.
    """
    from .ground.flexibility_store import FlexibilityStore
    from .loads import RectangularLoad

    kx_b, om_b = np.broadcast_arrays(np.asarray(kx, float), np.asarray(omega, float))
    load = RectangularLoad(amplitude=2.0 * math.pi, half_length=half_width, half_width=half_width)
    kym = float(ky_max) if ky_max is not None else _half_pi_truncation(_truncation_number(tolerance), half_width)
    if not isinstance(store, FlexibilityStore) and _use_store(store, kx_b.size, np.unique(om_b).size):
        kr_max = 1.001 * math.hypot(float(np.max(np.abs(kx_b), initial=0.0)), kym)
        store = FlexibilityStore(ground, kr_max, tolerance, flexibility, size_scale=half_width)
    if isinstance(store, FlexibilityStore):
        ev0, lk0 = store.evaluations, store.lookups
        J = _ky_integrals(store, ground, load, kx_b.ravel(), y, tolerance, kym, _Stats(), Om=om_b.ravel())
        return J.reshape(kx_b.shape), {"evaluations": store.evaluations - ev0, "ky_max": kym,
                                       "lookups": store.lookups - lk0}
    flex = CountingFlexibility(flexibility if flexibility is not None else surface_flexibility)
    J = _ky_integrals(flex, ground, load, kx_b.ravel(), y, tolerance, kym, _Stats(), Om=om_b.ravel())
    return J.reshape(kx_b.shape), {"evaluations": flex.count, "ky_max": kym, "lookups": 0}


# ----------------------------------------------------------------------------------------
# line path: planner, integrand, transform
# ----------------------------------------------------------------------------------------
@dataclass
class LineResult:
    """Line-path result: x [m], u(x, y0) of the first kx integrand [m] (the soil), info, and
    the further integrands' lines along x by name (``lines``; with a track coupling the rail,
    sleeper and ballast deflections [m])."""
    x: np.ndarray
    u: np.ndarray
    info: dict
    lines: dict = None
    nodes: np.ndarray = None     # kx nodes [rad/m] of the direct sum (both signs)
    weights: np.ndarray = None   # (n_out, n_nodes) weights times integrands
    runs: list = ()              # uniform runs among the nodes (direct_sum.NodeRun)

    @property
    def track_lines(self):
        return self.lines

    def evaluate(self, x) -> np.ndarray:
        """Every output (n_out, len(x)) at any points x [m] of the line, by the same direct
        kx sum as ``u`` (no new G evaluation; the accuracy of the quadrature holds on the
        window [-info['window'], info['window']])."""
        return direct_sum(self.nodes, self.weights, x, self.runs)


def _doppler_points(ground, load):
    """kx where a feature meets the kx axis after the Doppler shift, and omega/c."""
    omega, c = load.omega, load.speed
    pts = [0.0]
    if c > 0 and omega > 0:
        pts.append(omega / c)
    if omega > 0:
        for v in _feature_speeds(ground, omega):
            pts.append(omega / (v + c))
            pts.append(-omega / (v + c))
            if c > 0 and abs(c - v) > 1e-9 * v:
                pts.append(omega / (c - v))
    return np.array(pts)


#: breakpoints at the line's singular points: 'graded' (geometric towards each), 'points'
#: (at Re kx* only) or 'off'
SINGULAR_BREAKPOINTS = "points"
#: the singular-point scan goes on geometrically out to FAR_SCAN x kx_max (modes met beyond)
FAR_SCAN = 16.0


def _singular_breakpoints(sing, h, tol):
    if SINGULAR_BREAKPOINTS == "off":
        return np.zeros(0)
    if SINGULAR_BREAKPOINTS == "points":
        return sing.kx[np.isfinite(sing.kx)]
    return graded_breakpoints(sing, h, h * tol ** 2)


def _singular_points(ground, load, k_lo, k_hi, flexibility, k_far) -> tuple[LineSingularities, bool]:
    """The kx integrand's singular points on (k_lo, k_hi) (:mod:`poro_model.line_singularities`)
    and whether they were computed now (else: cached per ground, load, range and G function;
    the check's re-solves plan the same line). A counter's function is used (its count is the
    solve's; the scan's is reported apart); a store's G (fixed Omega) is not the line's."""
    from .ground.flexibility_store import FlexibilityStore

    if not _media(ground):   # a rigid ground: G = 0, no modes
        return LineSingularities(np.zeros(0), np.zeros(0), 0), False
    func = flexibility.func if isinstance(flexibility, CountingFlexibility) else flexibility
    if func is None or isinstance(func, FlexibilityStore):
        func = surface_flexibility
    key = (ground, load.omega, load.speed, float(k_lo), float(k_hi), float(k_far), id(func))
    hit = _SINGULAR_CACHE.get(key)
    if hit is not None and hit[0] is func:
        return hit[1], False
    sing = line_singularities(ground, load, k_lo, k_hi, func, k_far=k_far)
    if len(_SINGULAR_CACHE) >= 16:
        _SINGULAR_CACHE.pop(next(iter(_SINGULAR_CACHE)))
    _SINGULAR_CACHE[key] = (func, sing)
    return sing, True


_SINGULAR_CACHE: dict = {}


def _half_pi_truncation(N, size):
    """kmax = (n + 1/2) pi / size >= N / size: the leading term of the sinc tail,
    ~ cos(kmax size) / (kmax size)^2, vanishes there (the error is then O((kmax size)^-3))."""
    return (math.ceil(N / math.pi - 0.5) + 0.5) * math.pi / size


@dataclass
class _LinePlan:
    """Plan of the kx integral: output points xs, window X, truncations kx_max and ky_lim,
    dynamic kx range KA with its first panels (lo, hi), the smooth range's coarse panels
    (cmid, chalf; empty when KA = kx_max) with their fine-panel width oscx, the symmetry
    ``mirror`` ('even', 'conj' or None), the check points xcheck."""
    xs: np.ndarray
    X: float
    kx_max: float
    ky_lim: float
    KA: float
    lo: np.ndarray
    hi: np.ndarray
    cmid: np.ndarray
    chalf: np.ndarray
    oscx: float
    mirror: str | None
    xcheck: np.ndarray
    sing: LineSingularities
    plan_evaluations: int
    k_lo: float = 0.0
    reused_panels: int = 0

    @property
    def signs(self):
        return (1.0,) if self.mirror else (1.0, -1.0)

    def full(self, S):
        """Values at the (symmetric) check points of a one-sided sum plus its mirror image."""
        if self.mirror == "even":
            return S + S[..., ::-1]
        if self.mirror == "conj":
            return S + np.conj(S)
        return S


def _line_plan(ground, load, x, tolerance, kmax, ky_max, window, nx, flexibility=None, inner=None) -> _LinePlan:
    """The kx panels: the dynamic range |kx| < KA (Doppler points, the dynamic kr range at
    omega, 2/X) split at the Doppler points into panels of width <= min(6/X, KA/8, pi/2a)
    (6/X keeps G7-K15 exact on exp(i kx x) over the window), and geometric coarse panels
    from KA to kx_max. Symmetry: with Omega independent of kx (c = 0) I(-kx) = I(kx); with
    omega = 0 (real input) I(-kx) = conj(I(kx)); then only kx > 0 is planned.

    ``inner``: the plan of the previous solve of a truncation check (same tolerance and
    ky_max, smaller kx_max); its first dynamic panels are kept as they were on its range
    [inner.k_lo, inner.KA] (:func:`_nested_panels`), so that the re-solve meets the same kx
    lines again there."""
    a, b = load.half_length, load.half_width
    omega, c = load.omega, load.speed
    N = _truncation_number(tolerance)
    kx_max = float(kmax) if kmax is not None else _half_pi_truncation(N, a)
    ky_lim = float(ky_max) if ky_max is not None else (kx_max * a / b if kmax is not None
                                                      else _half_pi_truncation(N, b))
    X = float(window) if window is not None else default_window(ground, load)
    if x is None:
        xs = np.linspace(-X, X, nx)
    else:
        xs = np.atleast_1d(np.asarray(x, float))
        X = max(X, float(np.max(np.abs(xs)))) if xs.size else X
    dop = _doppler_points(ground, load)
    kd0 = float(_kdyn(ground, np.array([omega]), load)[0])
    KA = max(1.5 * np.max(np.abs(dop[np.abs(dop) < 0.5 * kx_max])) if dop.size else 0.0, kd0, 2.0 / X)
    KA = min(KA, kx_max)
    hx = min(6.0 / X, KA / 8.0, math.pi / (2 * a))
    mirror = "even" if c == 0 else ("conj" if omega == 0 else None)
    k_lo = 0.0 if mirror else -KA
    sing, fresh = _singular_points(ground, load, k_lo, KA, flexibility, FAR_SCAN * kx_max)
    bp = np.concatenate([[k_lo, KA], dop[(dop > k_lo) & (dop < KA)], _singular_breakpoints(sing, hx, tolerance)])
    bp = np.unique(bp[(bp >= k_lo) & (bp <= KA)])
    if inner is not None and inner.mirror == mirror and k_lo <= inner.k_lo and inner.KA <= KA:
        lo, hi, reused = _nested_panels(inner, bp, k_lo, KA, hx)
    else:
        (lo, hi), reused = _panels_between(bp, hx), 0
    if KA < kx_max:
        e = _geometric_edges(KA, kx_max)
        cmid, chalf = 0.5 * (e[:-1] + e[1:]), 0.5 * (e[1:] - e[:-1])
    else:
        cmid = chalf = np.zeros(0)
    return _LinePlan(xs, X, kx_max, ky_lim, KA, np.array(lo), np.array(hi), cmid, chalf,
                     min(6.0 / X, math.pi / (2 * a)), mirror, np.linspace(-X, X, 9), sing,
                     sing.evaluations if fresh else 0, k_lo, reused)


#: panels next to a singular point of J go through k = k* +- W u^2 (:func:`_singular_maps`)
SINGULAR_MAP = True
#: ... when the point is sharp: its distance d from the axis below this fraction of the panel
MAP_SHARPNESS = 0.1
#: ... and the tolerance at most this: measured at 1e-4 (the seed 4.1 sweep) 22 % fewer G
#: evaluations, at 1e-3 (the paper's figures) 10-15 % more at 64 Hz (there the end panel needs
#: few bisections, and the map halves the far end's resolution of exp(i kx x))
MAP_TOLERANCE = 1e-4
#: a panel with a sharp point at both ends in kx = a + (b - a)(1 - cos(pi u)) / 2 (quadratic at
#: both ends) instead of halved into two one-sided maps: measured 7 % fewer kx lines at 0.5 v_S
#: (1225 against 1315), 3 % fewer G evaluations over seven sweep speeds, the same error
TWO_SIDED_MAP = True


def _singular_maps(p):
    """The first dynamic kx panels with the ones next to a singular point k* of J (an inverse
    square-root branch point, J ~ (kx - kx*)^(-1/2) at d -> 0) in the variable u of
    kx = k* + W u^2 (k* at the left end) or kx = k* - W u^2 (at the right end), u in [0, 1]:
    J dkx = 2 W u J du is smooth in u (the branch point's 1/sqrt becomes a constant), so the
    adaptive rule needs no geometric refinement towards k*. A panel with a singular point at
    both ends goes through kx = lo + (hi - lo)(1 - cos(pi u)) / 2 (TWO_SIDED_MAP; else it is
    halved first). Only sharp points are mapped, d < MAP_SHARPNESS x the panel's
    width: a broad one (d ~ W, e.g. Biot K = 1e-7) leaves J smooth on the panel, where the map
    would only crowd the nodes at k* (measured: 16 % more kx lines at K = 1e-7, 0.5 v_S).
    Returns (lo, hi, (origin, scale, two_sided)) for :func:`adaptive_gk`."""
    ok = np.isfinite(p.sing.kx) & np.isfinite(p.sing.distance)
    sk, sd = p.sing.kx[ok], p.sing.distance[ok]
    lo, hi = p.lo, p.hi

    def ends(lo, hi):
        """Whether each panel's left / right end is a sharp singular point (sk ascending)."""
        w = hi - lo
        if sk.size == 0:
            return np.zeros(lo.shape, bool), np.zeros(lo.shape, bool)
        out = []
        for e in (lo, hi):
            i = np.minimum(np.searchsorted(sk, e), sk.size - 1)
            out.append((sk[i] == e) & (sd[i] < MAP_SHARPNESS * w))
        return tuple(out)

    left, right = ends(lo, hi)
    both = left & right
    if both.any() and not TWO_SIDED_MAP:
        m = 0.5 * (lo[both] + hi[both])
        lo = np.concatenate([lo[~both], lo[both], m])
        hi = np.concatenate([hi[~both], m, hi[both]])
        left, right = ends(lo, hi)
        both = left & right
    origin = np.where(left, lo, np.where(right, hi, np.nan))
    scale = np.where(left, hi - lo, np.where(right, lo - hi, 0.0))
    mapped = left | right
    return np.where(mapped, 0.0, lo), np.where(mapped, 1.0, hi), (origin, scale, both)


def _nested_panels(inner, bp, k_lo, KA, hx):
    """First dynamic panels of a re-solve whose dynamic range [k_lo, KA] contains the previous
    plan's [inner.k_lo, inner.KA]: the previous panels there, unchanged, and new panels (width
    <= hx, split at the new breakpoints ``bp``) on the parts outside. Returns (lo, hi, the
    number of panels kept)."""
    left = np.unique(np.concatenate([[k_lo, inner.k_lo], bp[bp < inner.k_lo]]))
    right = np.unique(np.concatenate([[inner.KA, KA], bp[bp > inner.KA]]))
    lo_l, hi_l = _panels_between(left, hx)
    lo_r, hi_r = _panels_between(right, hx)
    lo = np.concatenate([lo_l, inner.lo, lo_r])
    hi = np.concatenate([hi_l, inner.hi, hi_r])
    return lo, hi, int(inner.lo.size)


class _LineMemo:
    """The kx lines' quantities (J on y0, J0 on y = 0, the coupling's aux) by exact kx, kept
    over the solves of one truncation check, with the last solve's plan.

    The check re-solves with a larger kx_max at the same tolerance and ky_max, so J(kx) --
    each line's own adaptive ky integral, independent of the other lines of a batch -- is the
    same function; with the previous dynamic panels kept (:func:`_nested_panels`) the
    re-solve meets most of its kx nodes again and solves only the new ones. ``key``: (tol,
    ky_max, y0, needs_y0) of the solves it serves (another key clears the lines; the plan's
    panels are a valid start at any tolerance)."""

    def __init__(self):
        self.plan = None
        self.key = None
        self.k = np.zeros(0)
        self.v = None
        self.hits = 0

    def values(self, key, kxs, compute):
        """compute(kxs) -> (n_q, L) complex, from the memo where kx was met before."""
        return self._lookup(key, np.asarray(kxs, float), 1, compute)

    def panels(self, key, kxn, compute):
        """compute(kxn (P, n)) -> (n_q, P n), from the memo for the panels whose nodes were all
        met before (a re-solve keeps the previous panels whole)."""
        n = kxn.shape[1]
        return self._lookup(key, kxn.ravel(), n, lambda k: compute(k.reshape(-1, n)))

    def _lookup(self, key, k, n, compute):
        """The values at the points k (groups of n consecutive points, taken from the memo only
        where the whole group was met before); compute(the other groups' points) for the rest."""
        if key != self.key:
            self.key, self.k, self.v = key, np.zeros(0), None
        if self.v is None or k.size == 0:
            out = compute(k)
            self._add(k, out)
            return out
        i = np.minimum(np.searchsorted(self.k, k), self.k.size - 1)
        hit = np.repeat((self.k[i] == k).reshape(-1, n).all(axis=1), n)
        miss = np.flatnonzero(~hit)
        out = np.empty((self.v.shape[0], k.size), complex)
        out[:, hit] = self.v[:, i[hit]]
        if miss.size:
            new = compute(k[miss])
            out[:, miss] = new
            self._add(k[miss], new)
        self.hits += int(hit.sum())
        return out

    def _add(self, k, v):
        if k.size == 0:
            return
        k_all = np.concatenate([self.k, k])
        v_all = v if self.v is None else np.concatenate([self.v, v], axis=1)
        self.k, first = np.unique(k_all, return_index=True)
        self.v = v_all[:, first]


def line_response(ground: Ground, load, x=None, y=0.0, *, flexibility=None, kmax=None,
                  tolerance: float = DEFAULT_TOLERANCE, window: float | None = None,
                  nx: int = 801, ky_max=None, integrand=None, n_out: int = 1,
                  needs_y0: bool = False, names=None, store=None, check=None, aux=None,
                  memo: _LineMemo | None = None) -> LineResult:
    """u_z(x, y0) along a line y = y0 by ky quadrature and a direct kx sum (see module doc).

    By default the kx integrand is the soil's, I(kx) = J(kx) sinc(kx a). A coupling (the
    track, :func:`poro_model.response.line_response`) passes ``integrand``(kx, J, J0) ->
    (n_out, len(kx)) kx-integrands built from J (the ky integral on y0) and J0 (on y = 0,
    computed only with ``needs_y0``); the first is returned as ``u``, the others as
    ``lines`` by ``names``. ``aux``(kx) -> (n_aux, len(kx)), optional: further kx-smooth
    quantities of the coupling (e.g. other ky integrals), evaluated where J is and
    interpolated like J on the smooth kx range; the integrand is then called as
    ``integrand``(kx, J, J0, X) with X = aux's values.

    Parameters
    ----------
    x : array_like or None
        Points [m]; None: nx points uniformly over [-window, window].
    y : float
        The line y = y0 [m].
    kmax : float or None
        Truncation of |kx| (and of |ky|, scaled by a/b); None: the automatic rule
        kmax = N/a, N = sqrt(0.6/tol) (>= 20), rounded up to (n + 1/2) pi / a.
    tolerance : float
        Adaptive tolerance (relative), default 1e-4.
    store : FlexibilityStore, bool or None
        Take G from a :class:`poro_model.ground.flexibility_store.FlexibilityStore` (True: a
        new one); None (default): when Omega is the same on every kx line (c = 0).
    check : bool, str or None
        None (default): a plain solve, then the check that its diagnosis asks for
        (:func:`check_mode`: from the line's singular points and the tail of J), if any;
        True or 'tolerance': the check in tolerance (:func:`_checked`); 'truncation': the
        check in kx_max (:func:`_checked_truncation`); False: none.
    memo : _LineMemo or None
        Internal to the truncation check: the kx lines' ky integrals and the plan of the
        previous solve, reused by the next (see :class:`_LineMemo`).

    Returns
    -------
    LineResult(x, u, info, lines) with info keys ``evaluations`` (G points, the singular-point
    scan's ``plan_evaluations`` included), ``kmax_x``, ``kmax_y``, ``kx_nodes``, ``window``,
    ``tolerance``, ``kx_singularities`` (located points), ``kx_singular_reach``,
    ``kx_axis_singularities``, ``kx_tail_decay``, ``check_reason``; after a check also
    ``check``, ``error_estimate``, ``tolerance_used`` (and ``check_kmax``, ``kmax_used``).
    """
    from .ground.flexibility_store import FlexibilityStore

    if check is None or check:
        memo = _LineMemo()

        def solve(t, km=kmax, kym=ky_max, memo=None):
            return line_response(ground, load, x, y, flexibility=flexibility, kmax=km, tolerance=t,
                                 window=window, nx=nx, ky_max=kym, integrand=integrand, n_out=n_out,
                                 needs_y0=needs_y0, names=names, store=store, check=False, aux=aux,
                                 memo=memo)

        first = solve(tolerance, memo=memo)
        mode = check_mode(first.info) if check is None else (check if isinstance(check, str) else "tolerance")
        first.info["check_reason"] = first.info.get("check_reason") if check is None else f"asked ({mode})"
        if mode == "truncation" and kmax is not None and check is None:
            first.info["check_reason"] += " (kmax given: not checked)"
            mode = None
        if mode is None:
            return first
        edges = (-load.half_length, load.half_length)
        if mode == "truncation":
            return _checked_truncation(lambda t, km, kym: solve(t, km, kym, memo=memo), first, tolerance, edges)
        res = _checked(solve, tolerance, edges=edges, first=first)
        res.info["check_reason"] = first.info["check_reason"]
        return res
    p = _line_plan(ground, load, x, tolerance, kmax, ky_max, window, nx, flexibility,
                   inner=memo.plan if memo is not None else None)
    hits0 = 0
    if memo is not None:
        memo.plan, hits0 = p, memo.hits
    if store is None:
        store = load.speed == 0 and not isinstance(flexibility, FlexibilityStore)
    if store is True:
        flexibility = FlexibilityStore(ground, 1.001 * math.hypot(p.kx_max, p.ky_lim), tolerance,
                                       flexibility, size_scale=max(load.half_length, load.half_width))
    elif isinstance(store, FlexibilityStore):
        flexibility = store
    flex = CountingFlexibility(flexibility if flexibility is not None else surface_flexibility)
    stats = _Stats()
    tol = tolerance
    if integrand is None:
        def integrand(kx, J, J0):
            return (J * load.spectrum(kx, 0.0) / load.spectrum(0.0, 0.0))[None]

    def call(kx, J, J0, X):
        return integrand(kx, J, J0) if aux is None else integrand(kx, J, J0, X)

    def solved_lines(kxs):
        """(n_q, L): J on y0, J0 on y = 0 and aux's rows at kx lines (the ky integrals)."""
        J = _ky_integrals(flex, ground, load, kxs, y, tol, p.ky_lim, stats)
        J0 = J if (not needs_y0 or y == 0.0) else _ky_integrals(flex, ground, load, kxs, 0.0, tol, p.ky_lim, stats)
        rows = [J[None], J0[None]] + ([] if aux is None else [np.asarray(aux(kxs), complex).reshape(-1, kxs.size)])
        return np.concatenate(rows)

    def lines(kxs):
        """(J, J0, X) at kx lines, from the memo where a truncation check's re-solve meets a line again."""
        V = solved_lines(kxs) if memo is None else memo.values((tol, p.ky_lim, y, needs_y0), kxs, solved_lines)
        return V[0], V[1], (None if aux is None else V[2:])

    def kx_integrand(kxs):
        """The kx-integrands (n_out, L) at kx nodes: the ky integral(s), then ``integrand``."""
        return call(kxs, *lines(kxs))

    def kdyn(kxs):
        return _kdyn(ground, load.omega - kxs * load.speed, load)

    def solved_panels(kxn):
        """(n_q, P 15) as ``solved_lines`` at the nodes of kx panels (P, 15), the smooth ky
        range from the Gauss nodes (:func:`_panel_lines`) except on the panels near the
        Doppler point (:func:`_near_doppler`), which are solved at every node."""
        near = _near_doppler(load, kxn)
        if near.all():
            return solved_lines(kxn.ravel())
        good = kxn[~near]

        def at(yy):
            return _panel_lines(lambda k, kc, sm: _ky_integrals(flex, ground, load, k, yy, tol, p.ky_lim, stats,
                                                                kcore=kc, smooth=sm, parts=True), kdyn, good).ravel()
        J = at(y)
        J0 = J if (not needs_y0 or y == 0.0) else at(0.0)
        rows = [J[None], J0[None]] + ([] if aux is None else
                                      [np.asarray(aux(good.ravel()), complex).reshape(-1, good.size)])
        V = np.concatenate(rows).reshape(-1, good.shape[0], kxn.shape[1])
        out = np.empty((V.shape[0],) + kxn.shape, complex)
        out[:, ~near] = V
        if near.any():
            out[:, near] = solved_lines(kxn[near].ravel()).reshape(V.shape[0], -1, kxn.shape[1])
        return out.reshape(V.shape[0], -1)

    def panel_integrand(kxn):
        """The kx-integrands (n_out, P, 15) at the nodes of adaptive kx panels."""
        if not (SMOOTH_FROM_GAUSS and kxn.shape[1] == GK_NODES.size and flex.func is surface_flexibility):
            return kx_integrand(kxn.ravel()).reshape((n_out,) + kxn.shape)
        V = solved_panels(kxn) if memo is None else memo.panels((tol, p.ky_lim, y, needs_y0), kxn, solved_panels)
        X = None if aux is None else V[2:]
        return call(kxn.ravel(), V[0], V[1], X).reshape((n_out,) + kxn.shape)

    # --- smooth kx range: coarse samples of J, interpolated to fine nodes ----------------
    fine_k, fine_w = np.zeros(0), np.zeros((n_out, 0), complex)
    fine_runs = []
    n_tail_lines = 0
    decay = None
    if p.cmid.size:
        cnodes = p.cmid[:, None] + p.chalf[:, None] * _XC[None, :]
        ck = np.concatenate([s * cnodes.ravel() for s in p.signs])
        J, J0, X = lines(ck)
        X = None if X is None else X.reshape(-1, len(p.signs), p.cmid.size, _NC)
        J = J.reshape(len(p.signs), p.cmid.size, _NC)
        J0 = J0.reshape(len(p.signs), p.cmid.size, _NC)
        fk, fJ, fJ0, fX, fw = [], [], [], [], []
        off = 0
        for sel, kf, w, M in _fine_groups(p.cmid, p.chalf, p.oscx):
            for si, s in enumerate(p.signs):
                fine_runs += _fine_node_runs(off, s * kf, s * 2.0 * p.chalf[sel])
                off += kf.size
                fk.append((s * kf).ravel())
                fJ.append((J[si, sel] @ M.T).ravel())
                fJ0.append((J0[si, sel] @ M.T).ravel())
                if X is not None:
                    fX.append((X[:, si, sel] @ M.T).reshape(X.shape[0], -1))
                fw.append(w.ravel())
        fine_k = np.concatenate(fk)
        fine_X = None if X is None else np.concatenate(fX, axis=1)
        fine_w = np.concatenate(fw)[None] * call(fine_k, np.concatenate(fJ), np.concatenate(fJ0), fine_X)
        n_tail_lines = ck.size
        decay = _tail_decay(cnodes, np.abs(J))

    # --- dynamic kx range: adaptive G7-K15 on u at check points ---------------------------
    # check values: every output at the check points; errors relative to each output's
    # magnitude estimated from the first pass (plus the smooth range)
    xc = p.xcheck
    tail_check = p.full(direct_sum(fine_k, fine_w, xc, fine_runs)) if fine_k.size else np.zeros((n_out, xc.size))
    n_lines = [0]

    def funx(line, kxn):
        I = panel_integrand(kxn)
        n_lines[0] += kxn.size
        v = I[:, :, :, None] * np.exp(1j * kxn[:, :, None] * xc[None, None, :])[None]
        return np.moveaxis(v, 0, 2).reshape(kxn.shape + (n_out * xc.size,)), I

    def norm(sk):
        est = np.abs(p.full(sk.sum(axis=0).reshape(n_out, xc.size)) + tail_check).max(axis=1)
        return np.repeat(np.where(est > 0, est, 1.0), xc.size)

    # with a mirror the check points are symmetric, so the per-panel bound holds for the
    # panel and for its mirror image alike
    lo, hi, mapping = _singular_maps(p) if SINGULAR_MAP and tol <= MAP_TOLERANCE else (p.lo, p.hi, None)
    r = adaptive_gk(funx, lo, hi, np.zeros(lo.size, int), np.array([tol / 4.0]),
                    norm=norm, max_level=30, keep=True, mapping=mapping)
    kn = np.concatenate([r.nodes.ravel(), fine_k])
    wI = np.concatenate([r.weights.ravel()[None] * r.extra.reshape(n_out, -1), fine_w], axis=1)
    runs = [NodeRun(u.idx + r.nodes.size, u.k0, u.dk) for u in fine_runs]
    if p.mirror:  # the nodes of kx < 0: I(-kx) = I(kx) (c = 0) or conj(I(kx)) (omega = 0)
        runs += [NodeRun(u.idx + kn.size, -u.k0, -u.dk) for u in runs]
        kn = np.concatenate([kn, -kn])
        wI = np.concatenate([wI, wI if p.mirror == "even" else np.conj(wI)], axis=1)
    xs = p.xs
    res = LineResult(xs, None, {}, None, kn, wI, runs)
    u = res.evaluate(xs)
    solved = flexibility.evaluations if isinstance(flexibility, FlexibilityStore) else flex.count
    info = {"evaluations": solved + p.plan_evaluations, "plan_evaluations": p.plan_evaluations,
            "kx_singularities": int(p.sing.kx.size), "lookups": flex.count if solved != flex.count else 0,
            "kmax_x": p.kx_max, "kmax_y": p.ky_lim,
            "kx_nodes": int(kn.size), "kx_lines_evaluated": int(n_lines[0] + n_tail_lines),
            "kx_dynamic": p.KA, "window": p.X, "tolerance": tol, "kx_levels": r.levels - 1,
            "kx_lines_reused": 0 if memo is None else memo.hits - hits0, "kx_panels_kept": p.reused_panels,
            "kx_mirror": p.mirror or "none", "kx_tail_decay": decay, "half_length": load.half_length,
            "kx_singular_reach": _reach(p.sing), "kx_axis_singularities": _on_axis(p),
            "ky_passes": stats.passes, "pole_fits": stats.pole_fits, "ky_max_level": stats.max_level}
    names = tuple(names) if names is not None else tuple(f"out{i}" for i in range(1, n_out))
    return LineResult(xs, u[0], info, {n: u[i] for i, n in enumerate(names, start=1)}, kn, wI, runs)


def _fine_node_runs(off, kf, width):
    """The uniform runs of a group of smooth-range panels' fine nodes kf (P, m _NF), laid out
    panel by panel from ``off`` in the node array, sub-panel-major: node j of the m equal
    sub-panels of panel i is k0 + q dk, dk = width_i / m. Only runs of >= MIN_NODE_RUN."""
    P, n = kf.shape
    m = n // _NF
    if m < MIN_NODE_RUN:
        return []
    base = np.arange(m)[None, :] * _NF + np.arange(_NF)[:, None]       # (NF, m)
    return [NodeRun(off + i * n + base, kf[i, :_NF].copy(), float(width[i]) / m) for i in range(P)]


# ----------------------------------------------------------------------------------------
# convergence check: when it runs (from the line's singular points) and how
# ----------------------------------------------------------------------------------------
#: the sinc-tail truncation rule (:func:`_truncation_number`) holds where |J| decays like 1/kx
#: or faster beyond kx_max (G ~ 1/kr there); a slower measured decay means the tail is still in
#: a singular regime (a mode crossing beyond, or a Mach-cone tail) and the truncation is checked
TAIL_DECAY_MIN = 0.9
#: reach of a singular point: |kx*| + REACH_WIDTHS x its distance d from the axis (its bump)
REACH_WIDTHS = 2.0
#: a singular point is on the axis for the planner when d < AXIS_FRACTION x the scan step: its
#: breakpoint (grid section to (2/9)^13 ~ 3e-9 of the step, then the quadratic's Re kx*) is
#: then not known to within d, so the panels next to it need not straddle it
AXIS_FRACTION = 1e-6
#: the check accepts when two solves a step apart agree within CHECK_FACTOR x tol
CHECK_FACTOR = 10.0
#: the tolerance check refines the tolerance down to this, then warns
CHECK_TOL_MIN = 1e-6
#: the truncation check raises kx_max by sqrt(10) per step, at most this many steps, then warns
CHECK_KMAX_STEPS = 4


def _tail_decay(cnodes, aJ):
    """Decay exponents p = -d ln|J| / d ln kx (one per sign) over the last two coarse panels of
    the smooth kx range (nodes cnodes (P, _NC) ascending, |J| (signs, P, _NC)); None with one."""
    if cnodes.shape[0] < 2:
        return None
    k1, k0 = cnodes[-1, -1], cnodes[-2, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        p = -np.log(aJ[:, -1, -1] / aJ[:, -2, -1]) / math.log(k1 / k0)
    return [float(v) for v in p]


def _reach(sing) -> float:
    """max |kx*| + REACH_WIDTHS d over the singular points [rad/m] (d unknown: 2 |kx*|); 0 if none."""
    if sing.kx.size == 0:
        return 0.0
    d = np.where(np.isfinite(sing.distance), sing.distance, np.abs(sing.kx))
    return float(np.max(np.abs(sing.kx) + REACH_WIDTHS * d))


def _on_axis(p) -> int:
    """Singular points of the dynamic kx range closer to the axis than AXIS_FRACTION x the
    scan step (their breakpoints cannot be trusted to straddle them)."""
    inside = np.abs(p.sing.kx) < p.KA
    d = np.nan_to_num(p.sing.distance, nan=np.inf)
    return int(np.sum(inside & (d < AXIS_FRACTION * p.sing.step)))


def check_mode(info) -> str | None:
    """Which convergence check a plain line solve needs (from its ``info``), or None.

    * 'tolerance' -- a singular point of the kx integrand J lies on the real kx axis as far as
      the planner can tell (``kx_axis_singularities`` > 0: distance d below AXIS_FRACTION of the
      scan step, e.g. an undamped ground): the per-panel |K15 - G7| of the panels around it is not
      to be trusted, so solve a decade tighter until two tolerances agree (:func:`_checked`).
    * 'truncation' -- the premise of the kx truncation fails: a singular point reaches beyond
      kx_max (``kx_singular_reach`` = max |kx*| + 2 d > kx_max: the line meets a mode beyond
      the truncation, e.g. the Biot medium's high-frequency Rayleigh wave at c ~ 1.08 v_S), or
      |J| decays slower than kx^-TAIL_DECAY_MIN over the last coarse panels before kx_max
      (``kx_tail_decay``: the sinc-tail rule assumes ~1/kx; slower where the load moves faster
      than a surface wave, whose Mach-cone tail is lightly damped). Then the solve is repeated
      with kx_max raised by sqrt(10) until two agree (:func:`_checked_truncation`).

    Measured (benchmarks/line_singularities.py): at the points where the damping-threshold
    trigger ran or failed, the error of the coarse solve was the kx truncation (the same
    tolerance with the tight solve's kx_max agrees with it to <= 3e-5), not the quadrature.
    """
    if info.get("kx_axis_singularities", 0):
        info["check_reason"] = "singular point on the axis"
        return "tolerance"
    if info.get("kx_singular_reach", 0.0) > info["kmax_x"]:
        info["check_reason"] = "singular point beyond kx_max"
        return "truncation"
    decay = info.get("kx_tail_decay")
    if decay is not None and min(decay) < TAIL_DECAY_MIN:
        info["check_reason"] = "slow tail decay"
        return "truncation"
    info["check_reason"] = None
    return None


def near_real_pole(ground: Ground, load, tolerance: float = DEFAULT_TOLERANCE) -> bool:
    """The a-priori part of :func:`check_mode` (no solve, only the plan's singular-point scan,
    a few thousand G evaluations): True when a singular point of the kx integrand is on the axis
    or reaches beyond kx_max. (The tail-decay part needs the solve's J samples.) Used to
    schedule the slow speeds of a sweep first."""
    if load.speed <= 0 or load.omega <= 0 or not _media(ground):
        return False
    p = _line_plan(ground, load, None, tolerance, None, None, None, 9)
    return bool(_on_axis(p) or _reach(p.sing) > p.kx_max)


def _change(cur, prev, edges) -> float:
    """max |u_cur - u_prev| / max |u_cur| over the line's points, leaving out those within
    pi / kmax of a load edge x = e (kmax: the coarser solve's kx truncation). At an edge itself
    the truncated kx integral converges only like 1 / (kmax a) (the footprint's jump: the tail
    of sinc(kx a) e^{i kx a} G has a non-oscillating part ~ 1/kx^2), a truncation term that
    shrinks with the tolerance (kmax ~ tol^-1/2) whether or not poles are near; a band of one
    truncation wavelength keeps it out of the test of the quadrature. (All points when the
    band would leave none.) The change of the line's maximum counts wherever it lies
    (:func:`_peak`: a sweep reports it, and near c_R it can be a sharp peak just inside an edge,
    between the samples)."""
    x = np.asarray(cur.x, float)
    keep = np.ones(x.shape, bool)
    kmax = prev.info.get("kmax_x") if prev.info else None
    if kmax and len(edges) and x.size == np.size(cur.u):
        band = math.pi / kmax
        for e in edges:
            keep &= np.abs(x - e) >= band
        if not keep.any():
            keep[:] = True
    else:
        keep = slice(None)
    du = np.abs(np.asarray(cur.u) - np.asarray(prev.u))
    dense = _peak_points(x, edges, math.pi / kmax if kmax else 0.0, np.abs(np.asarray(cur.u)))
    top, top_prev = _peak(cur, dense), _peak(prev, dense)
    return float(max(np.max(du[keep]), abs(top - top_prev)) / max(top, 1e-300))


def _peak_points(x, edges, band, au, n: int = 81) -> np.ndarray:
    """Points where the line's maximum can hide between its samples x: n points across one
    sample spacing on each side of the largest sample, and across each load edge's band
    (+- max(band, spacing))."""
    if x.size < 2:
        return np.zeros(0)
    h = float(np.max(np.diff(np.sort(x))))
    i = int(np.argmax(au))
    parts = [np.linspace(x[i] - h, x[i] + h, n)]
    w = max(band, h)
    parts += [np.linspace(e - w, e + w, n) for e in edges]
    return np.concatenate(parts)


def _peak(res, dense) -> float:
    """max |u| of a line result over its samples and the points ``dense`` (evaluated by its kx
    sum; samples only for a result without one)."""
    top = float(np.max(np.abs(res.u)))
    if dense.size and res.nodes is not None and res.weights is not None:
        top = max(top, float(np.max(np.abs(res.evaluate(dense)[0]))))
    return top


def _refined(first, steps, tol, edges):
    """The loop both checks share: re-solve with ``steps`` (pairs (tolerance of the solve,
    () -> LineResult), each a step finer than the last) until two successive results differ by no more than
    CHECK_FACTOR x tol (:func:`_change`, relative to max |u|, away from the load's ``edges``)
    or the steps run out. Returns (last result, last change, whether it converged, the history
    [(tolerance of the solve, u_max), ...] from ``first`` (solved at tol) on, the summed G
    evaluations)."""
    prev, evals = first, first.info["evaluations"]
    hist = [(tol, float(np.max(np.abs(first.u))))]
    for t, step in steps:
        cur = step()
        evals += cur.info["evaluations"]
        hist.append((t, float(np.max(np.abs(cur.u)))))
        change = _change(cur, prev, edges)
        if change <= CHECK_FACTOR * tol:
            return cur, change, True, hist, evals
        prev = cur
    return cur, change, False, hist, evals


def _checked(solve, tol, edges=(), first=None):
    """The convergence check in tolerance: solve at tol and tol/10; while the two differ by
    more than CHECK_FACTOR x tol (:func:`_refined`), the per-panel estimate was optimistic:
    go a decade further (down to CHECK_TOL_MIN, then a ResolutionWarning). Returns the
    tightest result, with info['error_estimate'] = the last change (an estimate of the error of
    the returned result's coarser neighbour, so an upper estimate of its own), and the
    history ``check`` [(tol, u_max), ...]. ``first``: the solve at tol, if done already."""
    import warnings

    first = solve(tol) if first is None else first
    tols = [tol / 10.0]                    # decades down to CHECK_TOL_MIN (at least one)
    while tols[-1] > CHECK_TOL_MIN * (1 + 1e-9):
        tols.append(tols[-1] / 10.0)
    cur, change, ok, hist, evals = _refined(first, [(t, lambda t=t: solve(t)) for t in tols], tol, edges)
    t = hist[-1][0]
    if not ok:
        warnings.warn(f"line path not converged in tolerance: u changes by {change:.2g} "
                      f"between tolerances {10 * t:g} and {t:g} (asked {tol:g})", ResolutionWarning,
                      stacklevel=3)
    cur.info.update({"evaluations": evals, "error_estimate": change, "check": hist,
                     "tolerance_used": t, "tolerance": tol})
    return cur


def _checked_truncation(solve, first, tol, edges):
    """The convergence check in the kx truncation: solve(tol, kmax, ky_max) with kx_max raised
    by sqrt(10) a step (rounded to (n + 1/2) pi / a; ky_max kept) until two solves differ by no
    more than CHECK_FACTOR x tol (:func:`_refined`), at most CHECK_KMAX_STEPS steps, then a
    ResolutionWarning. At fixed tolerance the quadrature does not change, so each step costs
    about one solve plus the new tail (far less than a decade of tolerance). Returns the last
    result with info 'error_estimate' (the last change), 'check' [(tol, u_max), ...],
    'check_kmax' [kx_max, ...], 'kmax_used', 'tolerance_used' (= tol) and the total
    'evaluations'."""
    import warnings

    a = first.info.get("half_length") or None
    kym = first.info["kmax_y"]
    km0 = first.info["kmax_x"]
    kms = [km0 * 10.0 ** (0.5 * j) for j in range(1, CHECK_KMAX_STEPS + 1)]
    if a:
        kms = [_half_pi_truncation(km * a, a) for km in kms]
    cur, change, ok, hist, evals = _refined(first, [(tol, lambda km=km: solve(tol, km, kym)) for km in kms],
                                            tol, edges)
    used = [km0] + kms[:len(hist) - 1]      # the kx_max of each solve (a given kmax is kept exactly)
    if not ok:
        warnings.warn(f"line path truncation not converged: u changes by {change:.2g} between kx_max "
                      f"{used[-2]:.4g} and {used[-1]:.4g} 1/m (tolerance {tol:g})", ResolutionWarning,
                      stacklevel=3)
    cur.info.update({"evaluations": evals, "error_estimate": change, "check": hist, "check_kmax": used,
                     "kmax_used": used[-1], "tolerance_used": tol, "tolerance": tol,
                     "check_reason": first.info.get("check_reason")})
    return cur
