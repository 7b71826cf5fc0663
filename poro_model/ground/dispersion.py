"""Dispersion curves: phase velocities of the ground's surface-wave modes and of the track's free wave.

Ground modes
------------
A surface-wave mode of the layered ground at frequency Omega is a pole of the surface
flexibility G(kr, Omega) in kr; its phase velocity is c = Omega / kr.

* Undamped elastic grounds: along real kr with c below the base's shear speed no wave
  radiates, and the modes are the real zeros of the secular determinant D = det K_global
  (:func:`poro_model.ground.stiffness.secular_determinant`), the Rayleigh modes of
  Haskell-Thomson theory (what ``disba`` computes). D is used rather than 1/G because a mode
  trapped in a buried soft layer barely moves the surface: its pole in G nearly cancels
  against a zero of G (3e-6 apart in c at 50 Hz in the tests' velocity-inversion profile),
  while it is a clean zero of D. D's poles (single layers resonating between clamped faces)
  are told from zeros by |D| rising towards them.
* Damped grounds (loss factors > 0, and every Biot medium: its viscous fluid flow
  dissipates) have complex poles kr_p. Here D is not usable (its zeros sit next to the
  now complex clamped-layer poles), and the modes are read from G: the local maxima of
  |G(kr, Omega)| over real kr (prominence test on ln|1/G|), refined by golden section, then
  the complex zero of 1/G is extrapolated from three real samples by a quadratic, and
  **Omega / Re kr_p** is reported. Verified against the exact scaling kr_p = kr_0 /
  sqrt(1 + i eta) of a profile with one loss factor eta. Limits: a damped mode that makes no
  peak of |G| on the real axis (trapped modes; two modes osculating, as modes 0 and 1 of the
  tests' soft-over-stiff profile at 6-12 Hz) is missed or mislocated; a higher mode whose
  peak fades below ``prominence`` is dropped and the modes above it are renumbered; poles
  with |Im kr| > ``max_damping`` Re kr, or whose extrapolated Re kr leaves the peak's scan
  bracket, are not reported.

The scan is uniform in kr from Omega / c_max to Omega / c_min for every frequency at once
(one vectorised call), the candidates are refined by golden-section searches vectorised over
all of them (60 steps shrink the bracket by 3e-13). Modes are numbered by increasing phase
velocity at each frequency: mode 0 is the fundamental (the slowest), as in Haskell-Thomson
codes. Defaults: c_min = 0.7 x the smallest Rayleigh speed of the media (drained or
undrained for Biot media); c_max = the base's shear speed at Omega (faster modes leak into
the half-space: they are not poles on the real axis) or, on a rigid base, the largest P speed
of the layers (undrained for Biot layers); modes faster than c_max are not reported.

References
----------
Haskell (1953) Bull. Seism. Soc. Am. 43, 17-34. Mezher, Connolly, Woodward, Laghrouche,
Pombo, Costa (2016) Transp. Geotech. 6, 84-96 (railway critical speed from the track and
ground dispersion curves). Sheng, Jones, Petyt (1999) J. Sound Vib. 225, 3-28.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .layers import Ground, Rigid
from .materials import BiotMedium, ParameterError

__all__ = ["DispersionCurves", "ground_dispersion", "speed_range"]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
MAX_SCAN = 20000          # scan points per frequency, cap
MAX_POINTS = 4_000_000    # scan points in all, cap (about 12 s of G evaluations)


@dataclass(frozen=True)
class DispersionCurves:
    """Phase velocities of modes against frequency.

    frequency [Hz] (n_f,); omega [rad/s] (n_f,); phase_velocity [m/s] (n_f, n_modes), NaN
    where a mode does not exist (or lies outside the scanned speed range); wavenumber
    [rad/m] = omega / phase_velocity; kind 'ground' or 'track'; c_range [m/s] (n_f, 2) the
    scanned speeds (ground).
    """

    frequency: np.ndarray
    phase_velocity: np.ndarray
    kind: str
    c_range: np.ndarray | None = None

    @property
    def omega(self) -> np.ndarray:
        return 2 * math.pi * self.frequency

    @property
    def wavenumber(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.omega[:, None] / self.phase_velocity

    @property
    def n_modes(self) -> int:
        return self.phase_velocity.shape[1]


def _rayleigh_speeds(medium) -> list[float]:
    if isinstance(medium, BiotMedium):
        return [medium.drained().rayleigh_speed(), medium.undrained().rayleigh_speed()]
    return [medium.rayleigh_speed()]


def _p_speed(medium) -> float:
    return medium.undrained().p_speed if isinstance(medium, BiotMedium) else medium.p_speed


def speed_range(ground: Ground, omega) -> tuple[np.ndarray, np.ndarray]:
    """Default scanned phase speeds (c_min, c_max) [m/s] at each Omega > 0 [rad/s] (module doc)."""
    omega = np.atleast_1d(np.asarray(omega, float))
    media = [m for m in ground.media if not isinstance(m, Rigid)]
    c_min = 0.7 * min(c for m in media for c in _rayleigh_speeds(m))
    if isinstance(ground.base, Rigid):
        c_max = np.full(omega.shape, max(_p_speed(l.medium) for l in ground.layers))
    else:
        ks = np.asarray(ground.base.body_wavenumbers(omega)["S"])
        c_max = omega / ks.real * (1.0 - 1e-9)   # just below the branch point
    return np.full(omega.shape, c_min), c_max


def _scan_size(ground: Ground, k_lo, k_hi) -> int:
    """Points per frequency: 32 per pi / H of the widest kr range (modes are ~ pi / H apart)."""
    depth = max(ground.depth, 1e-12)
    n = int(math.ceil(32.0 / math.pi * depth * float(np.max(k_hi - k_lo))))
    return int(min(max(n, 800), MAX_SCAN))


def _secular(ground, kr, omega, lossless):
    """The secular function as (log|h|, h/|h|): h = det K_global (lossless), else 1/G."""
    from .stiffness import secular_determinant, surface_flexibility

    if lossless:
        return secular_determinant(ground, kr, omega)
    with np.errstate(all="ignore"):
        h = 1.0 / surface_flexibility(ground, kr, omega)
    a = np.abs(h)
    return np.log(np.maximum(a, 1e-300)), np.where(a > 0, h / np.where(a > 0, a, 1.0), 1.0)


def _zero_crossings(logd, sign):
    """Scan intervals [j, j+1] where the real D changes sign through zero: |D| falls towards
    the interval from its outer neighbours (where they exist; it rises towards a pole)."""
    j = np.nonzero(sign[:-1] * sign[1:] < 0)[0]
    n = logd.size
    left = (j == 0) | (logd[np.maximum(j - 1, 0)] > logd[j])
    right = (j + 2 >= n) | (logd[np.minimum(j + 2, n - 1)] > logd[j + 1])
    j = j[left & right]
    return j, j + 1


def _lossless_ground(ground: Ground) -> bool:
    """True when every medium is elastic without loss (then D is real along real kr)."""
    return all(isinstance(m, Rigid) or (not isinstance(m, BiotMedium) and m.loss_factor == 0)
               for m in ground.media)


def _golden_min(f, a, b, steps=60):
    """Vectorised golden-section minimisation of f on the brackets [a, b] (arrays)."""
    a, b = a.copy(), b.copy()
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(steps):
        left = fc < fd                     # minimum in [a, d]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        new = np.where(left, b - _GOLDEN * (b - a), a + _GOLDEN * (b - a))
        fn = f(new)
        d, fd, c, fc = (np.where(left, c, new), np.where(left, fc, fn),
                        np.where(left, new, d), np.where(left, fn, fd))
    return 0.5 * (a + b)


def ground_dispersion(ground: Ground, frequencies, modes: int = 1, *, c_min=None, c_max=None,
                      n_scan: int | None = None, prominence: float = 0.02,
                      max_damping: float = 0.1) -> DispersionCurves:
    """Phase velocities of the first ``modes`` surface-wave modes of ``ground``.

    Parameters
    ----------
    ground : Ground
        Layers over a half-space or a rigid base; elastic or Biot media.
    frequencies : array_like
        Frequencies [Hz], > 0.
    modes : int
        Number of modes to report (>= 1), mode 0 the fundamental (slowest).
    c_min, c_max : float or None
        Scanned phase speeds [m/s] (default: :func:`speed_range`).
    n_scan : int or None
        Scan points per frequency (default: 32 per pi / H of the kr range, 800 to 20000).
    prominence : float
        Smallest dip of ln|1/G| (relative to its surroundings) accepted as a mode (default
        0.02); undamped modes are zeros and pass any value.
    max_damping : float
        Largest |Im kr| / Re kr of a reported pole of a damped ground (default 0.1: the
        amplitude falls by at most a factor e^(2 pi 0.1) = 1.9 per wavelength); more damped
        poles are not surface waves one would read a speed from.

    Returns
    -------
    DispersionCurves with phase_velocity (n_f, modes) [m/s], NaN where a mode is absent.
    """
    from ..peaks import find_peaks

    f = np.atleast_1d(np.asarray(frequencies, float))
    if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ParameterError(f"frequencies must be finite and > 0 [Hz], got {f.tolist()}")
    if int(modes) < 1:
        raise ParameterError(f"modes = {modes} must be an integer >= 1")
    if not ground.layers and isinstance(ground.base, Rigid):
        raise ParameterError("a rigid base without layers has no surface waves")
    omega = 2 * math.pi * f
    lo, hi = speed_range(ground, omega)
    if c_min is not None:
        lo = np.full(f.shape, float(c_min))
    if c_max is not None:
        hi = np.minimum(hi, float(c_max)) if not isinstance(ground.base, Rigid) else np.full(f.shape, float(c_max))
    if np.any(lo <= 0) or np.any(lo >= hi):
        raise ParameterError(f"speed range [{float(np.min(lo)):g}, {float(np.max(hi)):g}] m/s is empty "
                             "(need 0 < c_min < c_max)")
    k_lo, k_hi = omega / hi, omega / lo
    n = int(n_scan) if n_scan is not None else _scan_size(ground, k_lo, k_hi)
    if n * f.size > MAX_POINTS:
        raise ParameterError(f"{f.size} frequencies x {n} scan points = {n * f.size} exceeds the cap "
                             f"{MAX_POINTS}: use fewer frequencies")
    t = np.linspace(0.0, 1.0, n)
    kr = k_lo[:, None] + (k_hi - k_lo)[:, None] * t[None, :]        # (n_f, n)
    lossless = _lossless_ground(ground)
    logd, phase = _secular(ground, kr, omega[:, None], lossless)
    rows, a, b = [], [], []
    for i in range(f.size):
        if lossless:   # D is real: a mode is a sign change through zero (a pole is one through infinity)
            lo_i, hi_i = _zero_crossings(logd[i], phase[i].real)
        else:
            peaks = find_peaks(-logd[i], prominence)
            lo_i, hi_i = peaks - 1, peaks + 1
        rows += [i] * len(lo_i)
        a += list(kr[i, lo_i])
        b += list(kr[i, hi_i])
    c = np.full((f.size, int(modes)), np.nan)
    if rows:
        rows = np.asarray(rows)
        om_r = omega[rows]
        k_min = _golden_min(lambda k: _secular(ground, k, om_r, lossless)[0], np.asarray(a), np.asarray(b))
        k_pole = k_min + 0j if lossless else _complex_zero(ground, k_min, om_r)
        # a nearly real pole has Re kr_p within O((Im kr_p)^2 / scale) of the peak: farther
        # than |Im kr_p| (or the scan bracket) means the peak is not that of a nearly real pole
        near = np.abs(k_pole.real - k_min) <= np.maximum(np.asarray(b) - np.asarray(a), np.abs(k_pole.imag))
        keep = near & (np.abs(k_pole.imag) <= max_damping * k_pole.real)
        for i in range(f.size):
            kp = k_pole[(rows == i) & keep]
            kp = kp[np.argsort(-kp.real)][:int(modes)]           # slowest first
            c[i, :kp.size] = omega[i] / kp.real
    return DispersionCurves(frequency=f, phase_velocity=c, kind="ground",
                            c_range=np.stack([lo, hi], axis=1))


def quadratic_root(v, delta):
    """The root t nearest 0 of the quadratic through (-delta, v0), (0, v1), (delta, v2), per row
    of v (n, 3) [same unit as delta]: v1 + b t + g t^2 = 0 with b = (v2 - v0) / 2 delta,
    g = (v2 - 2 v1 + v0) / 2 delta^2, as t = -2 v1 / (b +- sqrt(b^2 - 4 v1 g)) with the larger
    denominator (no cancellation); complex; inf/NaN where the quadratic has no root."""
    alpha = v[:, 1]
    beta = (v[:, 2] - v[:, 0]) / (2 * delta)
    gamma = (v[:, 2] - 2 * v[:, 1] + v[:, 0]) / (2 * delta ** 2)
    sq = np.sqrt(beta * beta - 4 * alpha * gamma + 0j)
    den = np.where(np.abs(beta + sq) >= np.abs(beta - sq), beta + sq, beta - sq)
    with np.errstate(all="ignore"):
        return -2 * alpha / den


def _complex_zero(ground, k0, omega):
    """The complex zero of h = 1/G near the real minima k0, from a quadratic through 3 real samples.

    h is analytic in kr near a simple pole of G, so h(k0 + t) = alpha + beta t + gamma t^2 + O(t^3) on the real axis
    and off it; the root t of the quadratic nearest 0 is the zero to O(max(delta, |Im t|)^3).
    Two passes: delta = 1e-4 k0, then delta = max(|Im t|, 1e-4 k0). Only Re of the zero is
    reported: its Im (the attenuation) is not accurate enough to publish (off by up to 2.6x
    where 1/G varies on the scale of Im kr, measured on the tests' damped profile).
    """
    delta = 1e-4 * k0
    centre = k0
    for _ in range(2):
        pts = centre[:, None] + delta[:, None] * np.array([-1.0, 0.0, 1.0])[None, :]
        la, ph = _secular(ground, pts, omega[:, None], False)
        tt = quadratic_root(ph * np.exp(la - np.max(la, axis=1, keepdims=True)), delta)
        ok = np.isfinite(tt) & (np.abs(tt) < 0.5 * k0)   # else keep the real minimum
        root = centre + np.where(ok, tt, 0.0)
        centre = root.real
        delta = np.maximum(np.abs(root.imag), 1e-4 * k0)
    return root
