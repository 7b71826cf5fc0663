"""The singular points of the line path's kx integrand: where the Doppler line meets a mode.

The line path (:func:`poro_model.transforms.line_response`) integrates over kx the ky integral

    J(kx) = 2 int_0^inf G(sqrt(kx^2 + ky^2), Omega) s(ky) dky,   Omega = omega - c kx.

A surface-wave mode of the layered ground is a (nearly real) pole of G at kr = k_n(Omega). In
ky it sits at ky_p = sqrt(k_n^2 - kx^2), a pole the ky quadrature handles; as a function of kx,
J is singular only where that pole pinches the end point ky = 0 against its mirror -ky_p, i.e.
where |kx| = k_n(omega - c kx): there J ~ (k_n^2 - kx^2)^(-1/2), an inverse-square-root branch
point. These are the points where the line Omega = omega - c kx meets a dispersion curve,
for every mode at once, and they are exactly the zeros of

    h(kx) = 1 / G(|kx|, omega - c kx)        (G on the line's ky = 0 edge),

a function of the one real variable kx. So they are found like the modes of
:func:`poro_model.ground.dispersion.ground_dispersion`, but along the Doppler line instead of at
fixed frequency: a uniform scan of ln|h| over the kx range, its dips (prominence test), refined
by a vectorised grid section (:func:`_section_min`), then the complex zero kx* of h from a
quadratic through three real samples (h is analytic near a simple pole of G, so h(k0 + t) =
alpha + beta t + gamma t^2 + O(t^3)). The distance of the singularity from the real kx axis is d
= |Im kx*|; for a lightly damped mode d ~ |Im k_n| / |1 -+ c / c_g| (c_g the mode's group
speed), larger near tangency where two zeros meet. Like the dispersion's Im kr_p, d is an
estimate: the quadratic is accurate to O(max(delta, d)^3) and, where 1/G varies on the scale of
d (a pole next to a zero of G), off by a factor of a few. Body-wave branch points are not zeros
of h; they are the planner's Doppler points already.

Far points: beyond the uniform range the scan goes on geometrically (FAR_DENSITY points per
factor e) out to k_far; there the zeros are typically broad (d ~ |kx|), e.g. Biot K = 1e-7 at
64 Hz, 1.075 v_S: kx* ~ -120 1/m, d ~ 140 1/m, beyond the line path's kx_max = 178 1/m once its
reach |kx*| + 2 d is counted; that is where the truncation, not the quadrature, fails.

Cost: the scan (32 points per pi / H over the range, H the depth of the layers, 400 to
MAX_SCAN, plus the far points) and SECTION_STEPS x SECTION_POINTS plus 3 - 12 evaluations per
dip, all at ky = 0, in SECTION_STEPS + 2 - 5 calls of G (few calls, not few points: a call for
a few dozen points costs ~1 ms, a point in a large call ~2 us): measured 9 000 - 25 000 G
evaluations on the seed's 18 m layer (KA = 17 - 103 1/m, far scan to 16 kx_max), against
1e5 - 4e6 of a line solve (1 - 8 %).

Not found: a mode that makes no dip of |1/G| on the line (its pole cancelled by a zero of G,
or a dip shallower than PROMINENCE); conversely a dip whose mode barely reaches the surface can
be located without a peak of |J| (one needless breakpoint; tests/test_line_singularities.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .ground.dispersion import quadratic_root
from .ground.stiffness import surface_flexibility
from .peaks import find_peaks

__all__ = ["LineSingularities", "line_singularities"]

#: scan points over the kx range, cap
MAX_SCAN = 20000
#: the grid section refining each dip: SECTION_POINTS interior points a step, each step shrinks
#: the bracket by 2 / (SECTION_POINTS + 1); 13 steps of 8 (2/9)^13 = 3.2e-9 place the minimum as
#: closely as 40 golden-section steps (0.618^40 = 4.3e-9) in 13 calls of G instead of 42
SECTION_POINTS = 8
SECTION_STEPS = 13
#: geometric scan beyond the uniform range: points per factor e in |kx|
FAR_DENSITY = 64
#: smallest dip of ln|h| (against its surroundings) taken for a zero of h
PROMINENCE = 0.02


@dataclass(frozen=True)
class LineSingularities:
    """Singular points of J along the line: kx = Re kx* [rad/m] (ascending), distance d =
    |Im kx*| [rad/m] from the real kx axis, the G ``evaluations`` spent locating them, and the
    uniform scan ``step`` [rad/m] (Re kx* is placed to ~1e-8 of it by the grid section)."""

    kx: np.ndarray
    distance: np.ndarray
    evaluations: int
    step: float = 0.0


def _h(flex, ground, load, kx):
    """(ln|h|, h / |h|) of h = 1/G(|kx|, omega - c kx) at real kx (array)."""
    kx = np.asarray(kx, float)
    with np.errstate(all="ignore"):   # G = 0 (a rigid ground) or G = inf (kr = 0, static)
        h = 1.0 / flex(ground, np.abs(kx), load.omega - load.speed * kx)
        a = np.abs(h)
        good = (a > 0) & np.isfinite(a)
        return np.log(np.maximum(a, 1e-300)), np.where(good, h / np.where(good, a, 1.0), 1.0)


def _section_min(f, a, b, points: int = SECTION_POINTS, steps: int = SECTION_STEPS):
    """Minima of f on the brackets [a, b] (arrays, f unimodal on each): at each step f at
    ``points`` equally spaced interior points of every bracket in one call, then the bracket
    the two neighbours of the lowest (width x 2 / (points + 1)). Returns the brackets' centres."""
    a, b = np.asarray(a, float).copy(), np.asarray(b, float).copy()
    frac = np.arange(1, points + 1) / (points + 1)
    rows = np.arange(a.size)
    for _ in range(steps):
        x = a[:, None] + (b - a)[:, None] * frac[None, :]
        v = f(x)
        best = x[rows, np.argmin(np.where(np.isnan(v), np.inf, v), axis=1)]
        h = (b - a) / (points + 1)
        a, b = best - h, best + h
    return 0.5 * (a + b)


def scan_size(ground, k_lo: float, k_hi: float) -> int:
    """Scan points over [k_lo, k_hi]: 32 per pi / H (modes lie ~ pi / H apart in kr at one
    frequency; along the line they lie farther apart where the line crosses them steeply),
    at least 400, at most MAX_SCAN."""
    n = int(math.ceil(32.0 / math.pi * max(ground.depth, 0.0) * (k_hi - k_lo)))
    return int(min(max(n, 400), MAX_SCAN))


def _complex_zero(hfun, k0, delta):
    """Complex zeros of h (``hfun``(kx) -> (ln|h|, h/|h|)) near the real minima k0 from a
    quadratic through k0 - delta, k0, k0 + delta (the root of the quadratic nearest k0); NaN
    where the root lies farther than 4 delta from k0 (the dip is not a simple zero of h there)."""
    pts = k0[:, None] + delta[:, None] * np.array([-1.0, 0.0, 1.0])[None, :]
    la, ph = hfun(pts)
    t = quadratic_root(ph * np.exp(la - np.max(la, axis=1, keepdims=True)), delta)
    ok = np.isfinite(t) & (np.abs(t) <= 4.0 * delta)
    return np.where(ok, k0 + t, np.nan)


def _zeros(hfun, k_min, step):
    """Complex zeros of h near the refined dips k_min (NaN where none is found).

    The quadratic's samples must straddle the zero: delta = step / 2 first (h is smooth on the
    step), then 4 and 32 steps for broad dips (|Im kx*| > 4 delta); then once more around each
    root with delta = max(d, step / 8) (<= the delta that found it), which the quadratic's
    O(max(delta, d)^3) error favours.
    """
    root = np.full(k_min.shape, np.nan + 0j)
    used = np.full(k_min.shape, np.nan)
    step = np.broadcast_to(np.asarray(step, float), k_min.shape)
    for m in (0.5, 4.0, 32.0):
        todo = ~np.isfinite(root)
        if not todo.any():
            break
        root[todo] = _complex_zero(hfun, k_min[todo], m * step[todo])
        used[todo] = m * step[todo]
    ok = np.flatnonzero(np.isfinite(root))
    if ok.size:
        d = np.minimum(np.maximum(np.abs(root[ok].imag), 0.125 * step[ok]), used[ok])
        again = _complex_zero(hfun, root[ok].real, d)
        root[ok] = np.where(np.isfinite(again), again, root[ok])
    return root


def scan_grid(ground, k_lo: float, k_hi: float, k_far: float = 0.0, n_scan: int | None = None) -> np.ndarray:
    """The scan's kx points [rad/m]: uniform on (k_lo, k_hi) (:func:`scan_size` points, offset
    by half a step so that kx = 0 is not one), then geometric (ratio 1 + 1/FAR_DENSITY) out to
    |kx| = k_far beyond each end (on the side of k_lo only if k_lo < 0)."""
    n = int(n_scan) if n_scan is not None else scan_size(ground, k_lo, k_hi)
    step = (k_hi - k_lo) / n
    parts = [k_lo + step * (np.arange(n) + 0.5)]
    ends = [k_hi] + ([-k_lo] if k_lo < 0 else [])
    for sign, e in zip((1.0, -1.0), ends):
        if k_far > e > 0:
            m = int(math.ceil(math.log(k_far / e) * FAR_DENSITY))
            parts.append(sign * e * (k_far / e) ** (np.arange(1, m + 1) / m))
    return np.sort(np.concatenate(parts))


def line_singularities(ground, load, k_lo: float, k_hi: float, flexibility=None,
                       n_scan: int | None = None, k_far: float = 0.0) -> LineSingularities:
    """The singular points of the line's kx integrand J on k_lo < kx < k_hi and out to
    |kx| = k_far (module doc).

    Parameters
    ----------
    ground : Ground
    load : the moving load (``omega`` [rad/s], ``speed`` [m/s])
    k_lo, k_hi : float
        The kx range [rad/m] scanned uniformly, k_lo < k_hi.
    flexibility : callable or None
        G(ground, kr, Omega) (default :func:`poro_model.ground.stiffness.surface_flexibility`).
    n_scan : int or None
        Uniform scan points (default :func:`scan_size`).
    k_far : float
        Scan geometrically beyond the range out to |kx| = k_far [rad/m] (0: not).

    Returns
    -------
    LineSingularities (kx [rad/m], distance [rad/m], evaluations).
    """
    if not (np.isfinite(k_lo) and np.isfinite(k_hi) and k_lo < k_hi):
        raise ValueError(f"kx range [{k_lo}, {k_hi}] must be finite with k_lo < k_hi [rad/m]")
    flex = flexibility if flexibility is not None else surface_flexibility
    count = [0]

    def f(kx):
        count[0] += np.size(kx)
        return _h(flex, ground, load, kx)

    kx = scan_grid(ground, k_lo, k_hi, k_far, n_scan)
    step = (k_hi - k_lo) / (int(n_scan) if n_scan is not None else scan_size(ground, k_lo, k_hi))
    la, _ = f(kx)
    if not np.all(np.isfinite(la)):
        la = np.where(np.isfinite(la), la, np.nanmax(np.where(np.isfinite(la), la, -np.inf)))
    peaks = find_peaks(-la, PROMINENCE)
    if peaks.size == 0:
        return LineSingularities(np.zeros(0), np.zeros(0), count[0], step)
    a, b = kx[peaks - 1], kx[peaks + 1]
    k_min = _section_min(lambda k: f(k)[0], a, b)
    root = _zeros(f, k_min, 0.5 * (b - a))
    ok = np.isfinite(root)
    # no simple zero found (NaN distance): the dip's real minimum, location known to the step
    kr, dist = np.where(ok, root.real, k_min), np.where(ok, np.abs(root.imag), np.nan)
    order = np.argsort(kr)
    return LineSingularities(kr[order], dist[order], count[0], step)


#: ratio of the geometric grading towards a singularity: a panel [d r^j, d r^(j+1)] from it
#: (distance d off the axis) has the singularity 2.5 half-widths from its centre (r = 4), a
#: Bernstein ellipse parameter rho ~ 3, so K15's error ~ rho^-30 ~ 1e-14 of the panel's scale
#: and G7's ~ rho^-14 ~ 1e-7: |K15 - G7| is then a safe (pessimistic) estimate of K15's error
GRADING = 4.0


def graded_breakpoints(sing: LineSingularities, h: float, floor: float) -> np.ndarray:
    """Breakpoints [rad/m] grading the kx panels geometrically towards each singularity.

    At kx_s and at kx_s +- w GRADING^j, j = 0, 1, ... while w GRADING^j < h, w = max(d / 2,
    floor) (d the distance from the axis; where it is unknown, NaN, w = h / 8: the dip is
    broad). ``h`` [rad/m] is the planner's panel width (beyond it the panels are uniform),
    ``floor`` [rad/m] the narrowest panel it places (a singularity closer than that is on the
    axis as far as the planner is concerned: the adaptive rule bisects further).
    """
    if sing.kx.size == 0:
        return np.zeros(0)
    w = np.where(np.isfinite(sing.distance), np.maximum(0.5 * sing.distance, floor), h / 8.0)
    w = np.minimum(w, h)
    n = np.maximum(1, np.ceil(np.log(h / w) / math.log(GRADING))).astype(int)
    j = np.concatenate([np.arange(m) for m in n])
    ws = np.repeat(w, n) * GRADING ** j
    ks = np.repeat(sing.kx, n)
    return np.concatenate([sing.kx, ks - ws, ks + ws])
