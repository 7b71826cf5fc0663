"""Loss laws: how a real stiffness or modulus X becomes complex at the frequency Omega.

Used by the media of the ground (frame moduli) and by the track (pad and ballast springs).

Three laws, chosen by a ``damping`` key of the track and of each medium (time factor
exp(i Omega t); Omega may be negative, and every law gives X(-Omega) = conj X(Omega), so real
signals stay real):

* ``'hysteretic'`` (the seed's): X (1 + i eta sgn Omega). A constant loss factor, but not
  causal: the jump of Im X at Omega = 0 puts part of every response before its cause.
* ``'viscous'``: X (1 + i eta Omega / Omega_ref). Causal (a spring and a dashpot), equal to the
  hysteretic law at Omega_ref only; the loss grows in proportion to frequency.
* ``'constant-loss'``: a generalized Maxwell (standard linear solid) body, a spring in
  parallel with n Maxwell (spring-dashpot) arms,

      X(Omega) = X s(Omega),   s(Omega) = m_0 + sum_l m_l i Omega tau_l / (1 + i Omega tau_l),

  with m_0, m_l >= 0 fitted so that its loss factor Im s / Re s stays at eta over a band
  [f_min, f_max]. Each term is the modulus of a Maxwell arm (stiffness m_l X, dashpot
  m_l X tau_l), so the law is causal and passive: s has its poles at Omega = i / tau_l, in the
  upper half plane, and is analytic in the lower one, which is what causality means for
  exp(i Omega t) (the inverse transform of a t < 0 response closes there). Re s and Im s are
  then a Kramers-Kronig pair.

The constant-loss fit
---------------------
A loss factor that is the same at every frequency, kept causal, forces the modulus to rise
with frequency: the Kramers-Kronig consistent constant-Q law (Kjartansson 1979) is
s_K(Omega) = (i Omega / Omega_c)^(2 g) with tan(pi g) = eta, so Re s grows as
Omega^(2 g) = Omega^((2/pi) atan eta) (a factor 1.09 per two decades at eta = 0.03, 1.79 at
0.2, 10 at 1). The Maxwell body is fitted to s_K over the band (Emmerich and Korn 1987 fit the same form
to a constant Q): relaxation frequencies 1/(2 pi tau_l) log-spaced, ``MECHANISMS_PER_DECADE``
(2) a decade, from f_min / 10^0.5 to 10 f_max (``EXTENSION_DECADES``, so the band's edges
see flanking mechanisms; 8 arms for 1-100 Hz); weights from a bounded linear least squares
(m >= 0, scipy's BVLS) on the relative errors of Re s and of Im s at
``FIT_POINTS_PER_DECADE`` log-spaced frequencies across the band. The achieved loss factor
is checked on a four-times denser grid, edges included; a fit off by more than
``FIT_TOLERANCE`` (2 %) or with a static ratio m_0 < ``MIN_RELAXED_RATIO`` is refused.
Measured on 1-100 Hz: max |eta_fit/eta - 1| = 0.09 % (eta = 0.03), 0.23 % (0.2), 0.17 % (1),
0.40 % (2).

Normalisation: s is scaled so that Re s(Omega_ref) = 1, Omega_ref = 2 pi f_ref, f_ref in
the band: at f_ref the law equals the hysteretic X (1 + i eta) (to the fit's error in eta).
Elsewhere in the band the stiffness follows the causal rise, softer below f_ref and stiffer
above; the static stiffness is X m_0 (``relaxed_ratio``), the stiffness at infinite
frequency X (m_0 + sum m_l) (``unrelaxed_ratio``). On 1-100 Hz with f_ref = 64 Hz: m_0 =
0.88, 0.44, 0.037 and m_0 + sum m_l = 1.08, 1.70, 8.4 for eta = 0.03, 0.2, 1; Re s at 1 Hz
is 0.92, 0.59, 0.125. So a large loss factor held over a wide band makes the static stiffness
small (the price of causality, not of the fit): choose the band where the loss matters.
Outside the band the loss factor falls off (at f_min/100 and 100 f_max it is 5-15 % of eta
for eta <= 1) and the law tends to the real relaxed (static) and unrelaxed moduli: no loss
at Omega = 0, as in the hysteretic law.

References
----------
Kjartansson, E. (1979). Constant Q-wave propagation and attenuation. J. Geophys. Res. 84,
4737-4748.
Emmerich, H., Korn, M. (1987). Incorporation of attenuation into time-domain computations
of seismic wave fields. Geophysics 52, 1252-1264.
Nowick, A. S., Berry, B. S. (1972). Anelastic relaxation in crystalline solids. Academic
Press (the standard linear solid and its relaxation spectrum).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .validation import ParameterError, _check

__all__ = ["DampingLaw", "DAMPING_LAWS", "ConstantLoss", "modulus_factor", "check_band", "check_law",
           "MAX_CONSTANT_LOSS", "MAX_BAND_RATIO", "DEFAULT_BAND", "DEFAULT_REFERENCE"]

DampingLaw = Literal["hysteretic", "viscous", "constant-loss"]
DAMPING_LAWS = ("hysteretic", "viscous", "constant-loss")

#: default band [f_min, f_max] [Hz] and reference frequency [Hz] of the constant-loss law
DEFAULT_BAND = (1.0, 100.0)
DEFAULT_REFERENCE = 64.0
#: largest loss factor the constant-loss law accepts
MAX_CONSTANT_LOSS = 2.0
#: smallest static stiffness ratio s(0) a constant-loss fit may have
MIN_RELAXED_RATIO = 1.0e-3
#: widest band f_max / f_min (six decades: 25 mechanisms)
MAX_BAND_RATIO = 1.0e6
MECHANISMS_PER_DECADE = 2
#: decades the relaxation frequencies extend below f_min and above f_max
EXTENSION_DECADES = (0.5, 1.0)
FIT_POINTS_PER_DECADE = 24
#: largest relative error |eta_fit / eta - 1| over the band a fit may have
FIT_TOLERANCE = 0.02


def check_band(name: str, band) -> tuple[float, float]:
    """Validate a band [f_min, f_max] [Hz]: two finite numbers, 0 < f_min < f_max,
    f_max / f_min <= MAX_BAND_RATIO. Returns it as a tuple of floats."""
    try:
        lo, hi = band
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {band!r} must be two frequencies [f_min, f_max] [Hz]") from None
    for v in (lo, hi):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"{name} = {list(band)!r} must be two finite numbers [f_min, f_max] [Hz]")
    lo, hi = float(lo), float(hi)
    if not 0.0 < lo < hi:
        raise ParameterError(f"{name} = [{lo:g}, {hi:g}] must satisfy 0 < f_min < f_max [Hz]")
    if hi / lo > MAX_BAND_RATIO:
        raise ParameterError(f"{name} = [{lo:g}, {hi:g}] spans more than f_max/f_min = {MAX_BAND_RATIO:g}")
    return lo, hi


def check_law(law, allowed, band, f_ref, losses: dict) -> tuple[float, float]:
    """Validate a loss law's keys: ``damping`` in ``allowed``, ``damping_band`` (see
    :func:`check_band`), ``damping_frequency`` > 0 [Hz] and, for 'constant-loss', inside the
    band, with every loss factor in ``losses`` (name -> eta) in [0, MAX_CONSTANT_LOSS].
    Returns the band as a tuple."""
    if law not in allowed:
        raise ParameterError(f"damping = {law!r} must be one of {', '.join(map(repr, allowed))}")
    lo, hi = check_band("damping_band", band)
    _check("damping_frequency", f_ref, 0.0, None, lo_open=True)
    if law == "constant-loss":
        if not lo <= f_ref <= hi:
            raise ParameterError(f"damping_frequency = {f_ref!r} must lie in damping_band "
                                 f"[{lo:g}, {hi:g}] [Hz] for damping = 'constant-loss'")
        for name, eta in losses.items():
            if not 0.0 <= eta <= MAX_CONSTANT_LOSS:
                raise ParameterError(f"{name} = {eta!r} is outside the allowed range "
                                     f"[0, {MAX_CONSTANT_LOSS:g}] for damping = 'constant-loss'")
            try:
                ConstantLoss(float(eta), lo, hi, float(f_ref))
            except ParameterError as exc:
                raise ParameterError(f"{name} = {eta!r} (damping = 'constant-loss'): {exc}") from None
    return lo, hi


@dataclass(frozen=True)
class ConstantLoss:
    """Causal law with a nearly constant loss factor over a band (generalized Maxwell body).

    Parameters
    ----------
    eta : float
        Loss factor to hold over the band [-], in [0, MAX_CONSTANT_LOSS].
    f_min, f_max : float
        The band [Hz], 0 < f_min < f_max, f_max / f_min <= MAX_BAND_RATIO.
    f_ref : float
        Reference frequency [Hz] in [f_min, f_max], where Re s = 1.
    n_mechanisms : int or None
        Number of Maxwell arms, in [1, 200]; default: MECHANISMS_PER_DECADE a decade over
        the band widened by EXTENSION_DECADES on each side.

    Notes
    -----
    The fit is computed once per parameter set (cached) and checked: a ParameterError names
    the parameters if its loss factor misses eta by more than FIT_TOLERANCE in the band.
    """

    eta: float
    f_min: float
    f_max: float
    f_ref: float
    n_mechanisms: int | None = None

    def __post_init__(self) -> None:
        _check("eta", self.eta, 0.0, MAX_CONSTANT_LOSS)
        check_band("band", (self.f_min, self.f_max))
        _check("f_ref", self.f_ref, self.f_min, self.f_max)
        n = self.n_mechanisms
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 200):
            raise ParameterError(f"n_mechanisms = {n!r} must be an integer in [1, 200]")
        err = self._fit[3]
        if err > FIT_TOLERANCE:
            raise ParameterError(
                f"constant-loss fit of eta = {self.eta:g} over [{self.f_min:g}, {self.f_max:g}] Hz "
                f"misses eta by {100 * err:.1f} % (> {100 * FIT_TOLERANCE:g} %): use more mechanisms "
                "or a smaller loss factor")
        if self._fit[1] < MIN_RELAXED_RATIO:
            raise ParameterError(
                f"constant-loss eta = {self.eta:g} over [{self.f_min:g}, {self.f_max:g}] Hz leaves a "
                f"static stiffness of {self._fit[1]:.1e} x the nominal (< {MIN_RELAXED_RATIO:g}): "
                "narrow the band or lower the loss factor")

    @property
    def _fit(self):
        return _fit(float(self.eta), float(self.f_min), float(self.f_max), float(self.f_ref),
                    self.n_mechanisms)

    @property
    def relaxation_frequencies(self) -> np.ndarray:
        """1 / (2 pi tau_l) of the Maxwell arms [Hz] (empty for eta = 0)."""
        return 1.0 / (2 * math.pi * self._fit[0])

    @property
    def weights(self) -> np.ndarray:
        """m_l of the Maxwell arms [-] (relative to the nominal X)."""
        return self._fit[2].copy()

    @property
    def relaxed_ratio(self) -> float:
        """s(0) = m_0: the static stiffness relative to the nominal X [-]."""
        return float(self._fit[1])

    @property
    def unrelaxed_ratio(self) -> float:
        """s(inf) = m_0 + sum m_l: the instantaneous stiffness relative to X [-]."""
        return float(self._fit[1] + self._fit[2].sum())

    @property
    def band_error(self) -> float:
        """max |eta_fit / eta - 1| over the band, on the check grid [-] (0 for eta = 0)."""
        return float(self._fit[3])

    def factor(self, omega) -> np.ndarray:
        """s(Omega) [-] (complex, the shape of omega [rad/s]); X(Omega) = X s(Omega)."""
        tau, m0, m, _ = self._fit
        return _maxwell(np.asarray(omega, float), tau, m0, m)

    def loss_factor(self, omega) -> np.ndarray:
        """Im s / Re s at Omega [rad/s] [-] (odd in Omega)."""
        s = self.factor(omega)
        return s.imag / s.real


_BLOCK = 1 << 14


def _maxwell(omega, tau, m0, m):
    """m0 + sum_l m_l i Omega tau_l / (1 + i Omega tau_l) in real arithmetic: with
    d_l = m_l / (1 + Omega^2 tau_l^2), Re = m0 + sum (m_l - d_l), Im = Omega sum tau_l d_l.
    This runs on the large (kx, Omega) arrays of the kernels: in place, in cache-sized blocks."""
    omega = np.asarray(omega, float)
    flat = omega.ravel()
    out = np.empty(flat.size, complex)
    m_u = m0 + float(np.sum(m))
    t2 = tau * tau
    for s in range(0, flat.size, _BLOCK):
        w = flat[s:s + _BLOCK]
        w2 = w * w
        sum_d, sum_td, d = np.zeros(w.size), np.zeros(w.size), np.empty(w.size)
        for t, tt, ml in zip(tau, t2, m):
            np.multiply(w2, tt, out=d)
            d += 1.0
            np.divide(ml, d, out=d)
            sum_d += d
            d *= t
            sum_td += d
        out.real[s:s + _BLOCK] = m_u - sum_d
        out.imag[s:s + _BLOCK] = w * sum_td
    return out.reshape(omega.shape)


@functools.lru_cache(maxsize=256)
def _fit(eta: float, f_min: float, f_max: float, f_ref: float, n: int | None):
    """(tau [s], m0, m, band error) of the Maxwell body fitted to the constant-Q law."""
    from scipy.optimize import lsq_linear

    if eta == 0.0:
        return np.zeros(0), 1.0, np.zeros(0), 0.0
    lo = math.log10(f_min) - EXTENSION_DECADES[0]
    hi = math.log10(f_max) + EXTENSION_DECADES[1]
    if n is None:
        n = int(math.ceil(MECHANISMS_PER_DECADE * (hi - lo))) + 1
    f_l = np.logspace(lo, hi, n) if n > 1 else np.array([math.sqrt(f_min * f_max)])
    tau = 1.0 / (2 * math.pi * f_l)
    decades = math.log10(f_max / f_min)
    f_k = np.logspace(math.log10(f_min), math.log10(f_max),
                      max(int(math.ceil(FIT_POINTS_PER_DECADE * decades)) + 1, 8))
    two_g = 2.0 / math.pi * math.atan(eta)                 # Kjartansson: tan(pi g) = eta
    target = (f_k / f_ref) ** two_g * np.exp(0.5j * math.pi * two_g)
    x = 1j * 2 * math.pi * f_k[:, None] * tau[None, :]
    basis = np.concatenate([np.ones((f_k.size, 1)), x / (1 + x)], axis=1)
    A = np.concatenate([basis.real / target.real[:, None], basis.imag / target.imag[:, None]])
    sol = lsq_linear(A, np.ones(2 * f_k.size), bounds=(0.0, np.inf), method="bvls", tol=1e-12).x
    m0, m = float(sol[0]), sol[1:]
    scale = 1.0 / _maxwell(np.array(2 * math.pi * f_ref), tau, m0, m).real
    m0, m = m0 * scale, m * scale
    f_chk = np.logspace(math.log10(f_min), math.log10(f_max),
                        max(int(math.ceil(4 * FIT_POINTS_PER_DECADE * decades)) + 1, 32))
    s = _maxwell(2 * math.pi * f_chk, tau, m0, m)
    err = float(np.max(np.abs(s.imag / s.real / eta - 1.0)))
    tau.setflags(write=False)
    m.setflags(write=False)
    return tau, m0, m, err


def modulus_factor(law: str, eta: float, omega, band=DEFAULT_BAND,
                   f_ref: float = DEFAULT_REFERENCE) -> np.ndarray:
    """X(Omega) / X under a loss law (complex, the shape of omega [rad/s]).

    'hysteretic': 1 + i eta sgn Omega (sgn 0 = 0); 'viscous': 1 + i eta Omega / Omega_ref;
    'constant-loss': s(Omega) of :class:`ConstantLoss` (eta, band, f_ref). f_ref [Hz].
    """
    omega = np.asarray(omega, float)
    if law == "hysteretic":
        return 1.0 + 1j * eta * np.sign(omega)
    if law == "viscous":
        return 1.0 + 1j * eta * omega / (2 * math.pi * f_ref)
    if law == "constant-loss":
        return ConstantLoss(eta, band[0], band[1], f_ref).factor(omega)
    raise ParameterError(f"damping = {law!r} must be one of {', '.join(map(repr, DAMPING_LAWS))}")
