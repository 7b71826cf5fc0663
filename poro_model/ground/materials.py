"""Materials: elastic (viscoelastic) and Biot poroviscoelastic media.

Each medium is a frozen dataclass in SI units, validated on construction. The wave
quantities are evaluated at a (possibly negative) circular frequency ``omega`` = Omega, the
frequency seen by the material in the fixed frame (Omega = omega - kx c for a moving load).

Conventions
-----------
The frame loss follows the medium's ``damping`` law (:mod:`poro_model.ground.damping`):
'hysteretic' (default, the seed's) X (1 + i eta sgn Omega), or the causal 'constant-loss'
Maxwell body X s(Omega), whose loss factor is eta over ``damping_band``; both give
X(-Omega) = conj X(Omega), so that real signals give real responses,
H(kx, -omega) = conj H(-kx, omega). Wavenumbers k returned
here satisfy Re k >= 0 and describe a plane wave exp(i Omega t - i k x); for Omega > 0 a
damped wave has Im k < 0 and its attenuation is -Im k [Np/m].

References
----------
Biot, M. A. (1956). Theory of propagation of elastic waves in a fluid-saturated porous
solid. J. Acoust. Soc. Am. 28, 168-191.
Seed paper eqs. (1), (14)-(17), with the corrections noted in :class:`BiotMedium`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal, Union

import numpy as np

from .damping import DEFAULT_BAND, DEFAULT_REFERENCE, check_law, modulus_factor
from .validation import ParameterError, _check

__all__ = [
    "ElasticMedium",
    "BiotMedium",
    "Medium",
    "ParameterError",
    "loss_sign",
]


def loss_sign(omega) -> np.ndarray:
    """sgn(Omega) for hysteretic damping, with sgn(0) = 0 (a static load sees no loss)."""
    return np.sign(np.real(omega))


_MEDIUM_LAWS = ("hysteretic", "constant-loss")


def _check_law(medium) -> None:
    """Validate the damping keys of a medium and store its band as a tuple."""
    band = check_law(medium.damping, _MEDIUM_LAWS, medium.damping_band, medium.damping_frequency,
                     {"loss_factor": medium.loss_factor})
    object.__setattr__(medium, "damping_band", band)


def _loss(medium, omega):
    """X(Omega)/X of the frame moduli under the medium's damping law."""
    return modulus_factor(medium.damping, medium.loss_factor, np.real(omega), medium.damping_band,
                          medium.damping_frequency)


def _sqrt_pos(z):
    """Square root with Re >= 0 (ties on the cut resolved to Im >= 0)."""
    s = np.sqrt(np.asarray(z, dtype=complex))
    return np.where(s.real < 0, -s, s)


@dataclass(frozen=True)
class ElasticMedium:
    """Isotropic (visco)elastic medium.

    Parameters
    ----------
    lam : float
        Lame constant lambda [Pa]; lam + 2/3 mu > 0 (positive bulk modulus).
    mu : float
        Shear modulus [Pa], > 0.
    rho : float
        Density [kg/m3], > 0.
    loss_factor : float
        Loss factor eta on lam and mu [-], in [0, 1); default 0.
    damping : {'hysteretic', 'constant-loss'}
        Loss law of the frame moduli: 'hysteretic' X (1 + i eta sgn Omega) (default, not
        causal) or 'constant-loss' X s(Omega), causal, loss factor within 2 % of eta over
        ``damping_band`` (:class:`~poro_model.ground.damping.ConstantLoss`).
    damping_band : (float, float)
        Band [f_min, f_max] [Hz] of the constant-loss law, 0 < f_min < f_max; default (1, 100).
    damping_frequency : float
        Reference frequency [Hz] of the constant-loss law, in the band: there X s = X (1 + i eta);
        default 64.
    """

    lam: float
    mu: float
    rho: float
    loss_factor: float = 0.0
    damping: Literal["hysteretic", "constant-loss"] = "hysteretic"
    damping_band: tuple[float, float] = DEFAULT_BAND
    damping_frequency: float = DEFAULT_REFERENCE

    model = "elastic"

    def __post_init__(self) -> None:
        _check("mu", self.mu, 0.0, None, lo_open=True)
        _check("lambda", self.lam)
        if self.lam + 2.0 * self.mu / 3.0 <= 0.0:
            raise ParameterError(
                f"lambda = {self.lam!r} must exceed -2/3 mu = {-2 * self.mu / 3:g} (positive bulk modulus)")
        _check("rho", self.rho, 0.0, None, lo_open=True)
        _check("loss_factor", self.loss_factor, 0.0, 1.0, hi_open=True)
        _check_law(self)

    # --- moduli -------------------------------------------------------------------------
    def moduli(self, omega) -> tuple:
        """Complex (lambda, mu) [Pa] at frequency Omega under the damping law."""
        f = _loss(self, omega)
        return self.lam * f, self.mu * f

    @property
    def poisson_ratio(self) -> float:
        return self.lam / (2.0 * (self.lam + self.mu))

    @property
    def shear_speed(self) -> float:
        """Undamped shear wave speed sqrt(mu/rho) [m/s]."""
        return math.sqrt(self.mu / self.rho)

    @property
    def p_speed(self) -> float:
        """Undamped compressional wave speed sqrt((lam + 2 mu)/rho) [m/s]."""
        return math.sqrt((self.lam + 2.0 * self.mu) / self.rho)

    # --- waves --------------------------------------------------------------------------
    def wavenumbers_squared(self, omega) -> tuple:
        """(kP^2, kS^2) [rad^2/m^2] at Omega (complex with damping)."""
        omega = np.asarray(omega, dtype=float)
        lam, mu = self.moduli(omega)
        w2 = omega ** 2
        return self.rho * w2 / (lam + 2.0 * mu), self.rho * w2 / mu

    def body_wavenumbers(self, omega) -> dict:
        """Body-wave wavenumbers {'P': kP, 'S': kS} [rad/m], Re k >= 0."""
        kp2, ks2 = self.wavenumbers_squared(omega)
        return {"P": _wavenumber(kp2, omega), "S": _wavenumber(ks2, omega)}

    def rayleigh_speed(self) -> float:
        """Rayleigh wave speed of the undamped medium [m/s] (root of the Rayleigh equation)."""
        return rayleigh_speed_elastic(self.lam, self.mu, self.rho)


def _wavenumber(k2, omega):
    """k from k^2 with Re k >= 0; for Omega < 0 the conjugate branch (Im k >= 0)."""
    k = _sqrt_pos(k2)
    return k


@functools.lru_cache(maxsize=256)
def rayleigh_speed_elastic(lam: float, mu: float, rho: float) -> float:
    """Rayleigh speed [m/s]: the root 0 < xi < 1 of the Rayleigh equation, xi = (cR/cS)^2.

    (2 - xi)^2 = 4 sqrt(1 - xi) sqrt(1 - gamma xi), gamma = mu/(lam + 2 mu).
    Solved by bisection on the exact (not cubed) equation, which has a single root in (0, 1).
    Cached: the line path's planners ask for it at every call (2 % of a sweep's time).
    """
    gamma = mu / (lam + 2.0 * mu)

    def f(xi):
        return (2.0 - xi) ** 2 - 4.0 * math.sqrt(1.0 - xi) * math.sqrt(1.0 - gamma * xi)

    lo, hi = 1e-12, 1.0
    # f(0+) -> 0 from below (f ~ -2 xi (1 - gamma) ... ) ; f(1) = 1 > 0.
    lo = 0.5  # cR/cS > 0.87 for any nu >= 0 and > 0.69 for nu = -1 ... start safely
    while f(lo) > 0:
        lo *= 0.5
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            hi = mid
        else:
            lo = mid
    return math.sqrt(0.5 * (lo + hi) * mu / rho)


@dataclass(frozen=True)
class BiotMedium:
    """Fluid-saturated poroviscoelastic medium (Biot), u-w formulation.

    Parameters
    ----------
    lambda0 : float
        Drained (frame) Lame constant [Pa]; lambda0 + 2/3 mu > 0.
    mu : float
        Frame shear modulus [Pa], > 0.
    rho_s : float
        Grain density [kg/m3], > 0.
    rho_f : float
        Pore-fluid density [kg/m3], > 0.
    porosity : float
        Connected porosity phi [-], in (0, 1).
    beta : float
        Biot coefficient [-], in [phi, 1] (alpha elsewhere).
    m : float
        Biot modulus [Pa], > 0 (M elsewhere).
    tortuosity : float
        a_inf [-], >= 1.
    permeability : float
        Hydraulic permeability K = kappa/eta [m3 s/kg], > 0 (the paper's K).
    loss_factor : float
        Loss factor on lambda0 and mu [-], in [0, 1); default 0 (the paper gives no skeleton
        loss).
    damping : {'hysteretic', 'constant-loss'}
        Loss law of the frame moduli: 'hysteretic' X (1 + i eta sgn Omega) (default, not
        causal) or 'constant-loss' X s(Omega), causal, loss factor within 2 % of eta over
        ``damping_band`` (:class:`~poro_model.ground.damping.ConstantLoss`).
    damping_band : (float, float)
        Band [f_min, f_max] [Hz] of the constant-loss law, 0 < f_min < f_max; default (1, 100).
    damping_frequency : float
        Reference frequency [Hz] of the constant-loss law, in the band: there X s = X (1 + i eta);
        default 64.

    Notes
    -----
    The seed paper prints K_P[0, 1] = "M beta" and C[1, 1] = "n/kappa"; the correct entries
    are m beta and eta/kappa = 1/K (the fluid viscosity over the intrinsic permeability; the
    derivation of Biot's relative-flow equation gives them, and the Gassmann and diffusive
    limits confirm them).
    """

    lambda0: float
    mu: float
    rho_s: float
    rho_f: float
    porosity: float
    beta: float
    m: float
    tortuosity: float
    permeability: float
    loss_factor: float = 0.0
    damping: Literal["hysteretic", "constant-loss"] = "hysteretic"
    damping_band: tuple[float, float] = DEFAULT_BAND
    damping_frequency: float = DEFAULT_REFERENCE

    model = "biot"

    def __post_init__(self) -> None:
        _check("mu", self.mu, 0.0, None, lo_open=True)
        _check("lambda0", self.lambda0)
        if self.lambda0 + 2.0 * self.mu / 3.0 <= 0.0:
            raise ParameterError(
                f"lambda0 = {self.lambda0!r} must exceed -2/3 mu = {-2 * self.mu / 3:g} "
                "(positive drained bulk modulus)")
        _check("rho_s", self.rho_s, 0.0, None, lo_open=True)
        _check("rho_f", self.rho_f, 0.0, None, lo_open=True)
        _check("porosity", self.porosity, 0.0, 1.0, lo_open=True, hi_open=True)
        _check("beta", self.beta, self.porosity, 1.0)
        _check("m", self.m, 0.0, None, lo_open=True)
        _check("tortuosity", self.tortuosity, 1.0, None)
        _check("permeability", self.permeability, 0.0, None, lo_open=True)
        _check("loss_factor", self.loss_factor, 0.0, 1.0, hi_open=True)
        _check_law(self)

    # --- derived constants ----------------------------------------------------------------
    @property
    def rho(self) -> float:
        """Bulk density (1 - phi) rho_s + phi rho_f [kg/m3]."""
        return (1.0 - self.porosity) * self.rho_s + self.porosity * self.rho_f

    @property
    def m_w(self) -> float:
        """Apparent fluid mass a_inf rho_f / phi [kg/m3]."""
        return self.tortuosity * self.rho_f / self.porosity

    @property
    def lambda_u(self) -> float:
        """Undrained Lame constant lambda0 + m beta^2 [Pa] (Gassmann)."""
        return self.lambda0 + self.m * self.beta ** 2

    @property
    def shear_speed(self) -> float:
        """Low-frequency shear speed sqrt(mu/rho) [m/s] (fluid locked to the frame)."""
        return math.sqrt(self.mu / self.rho)

    @property
    def consolidation_coefficient(self) -> float:
        """Diffusivity of the slow wave at low frequency, K m (lambda0 + 2 mu)/(lambda_u + 2 mu) [m2/s]."""
        return self.permeability * self.m * (self.lambda0 + 2 * self.mu) / (self.lambda_u + 2 * self.mu)

    def drained(self) -> ElasticMedium:
        """The drained frame as an elastic medium (lambda0, mu, rho)."""
        return ElasticMedium(self.lambda0, self.mu, self.rho, self.loss_factor, **self._law())

    def _law(self) -> dict:
        return {"damping": self.damping, "damping_band": self.damping_band,
                "damping_frequency": self.damping_frequency}

    def undrained(self) -> ElasticMedium:
        """The undrained limit K -> 0 as an elastic medium (lambda_u, mu, rho).

        Exact for loss_factor = 0. With a frame loss factor the K -> 0 limit has the loss on
        lambda0 and mu only, (lambda0 (1 + i eta) + m beta^2), which an ElasticMedium with one
        loss factor cannot express; this returns eta on the whole lambda_u (an approximation:
        e.g. 2.3 % in the kr = 0 surface flexibility at eta = 0.05, 64 Hz).
        """
        return ElasticMedium(self.lambda_u, self.mu, self.rho, self.loss_factor, **self._law())

    def rayleigh_speed(self) -> float:
        """Rayleigh speed of the drained frame [m/s] (the low-frequency, permeable limit).

        The frequency-dependent Rayleigh wave of the saturated half-space is computed by
        :func:`poro_model.ground.waves.rayleigh_wavenumber`.
        """
        return self.drained().rayleigh_speed()

    # --- moduli and wave numbers ------------------------------------------------------------
    def moduli(self, omega) -> tuple:
        """Complex frame moduli (lambda0, mu) [Pa] at Omega under the damping law."""
        f = _loss(self, omega)
        return self.lambda0 * f, self.mu * f

    def fluid_impedance(self, omega) -> np.ndarray:
        """B(Omega) = Omega^2 m_w - i Omega / K [kg/(m3 s^2)]: Darcy-Biot law -grad p = -Omega^2 rho_f u - B w."""
        omega = np.asarray(omega, dtype=float)
        return omega ** 2 * self.m_w - 1j * omega / self.permeability

    def wavenumbers_squared(self, omega) -> tuple:
        """(k_fast^2, k_slow^2, k_S^2) [rad^2/m^2] at Omega (seed eqs. (16), (17), corrected).

        The compressional pair solves det[k^2 K_P - Omega^2 M + i Omega C] = 0, a quadratic in
        k^2:  a2 k^4 - a1 k^2 + a0 = 0 with a2 = m (lambda0 + 2 mu),
        a1 = H B + Omega^2 m (rho - 2 beta rho_f), a0 = Omega^2 (rho B - Omega^2 rho_f^2),
        H = lambda0 + 2 mu + m beta^2 and B = Omega^2 m_w - i Omega/K. The roots are formed
        without cancellation (the small one as 2 a0 / (a1 + s sqrt(disc))). The fast wave is
        the root of smaller modulus. Shear: k_S^2 = (Omega^2 rho - Omega^4 rho_f^2 / B)/mu.
        At Omega = 0 all three vanish.
        """
        omega = np.asarray(omega, dtype=float)
        lam0, mu = self.moduli(omega)
        m, beta, rho, rf = self.m, self.beta, self.rho, self.rho_f
        w2 = omega ** 2
        B = self.fluid_impedance(omega)
        H = lam0 + 2 * mu + m * beta ** 2
        a2 = m * (lam0 + 2 * mu)
        a1 = H * B + w2 * m * (rho - 2 * beta * rf)
        a0 = w2 * (rho * B - w2 * rf ** 2)
        sq = np.sqrt(a1 * a1 - 4 * a2 * a0 + 0j)
        sq = np.where((np.conj(a1) * sq).real < 0, -sq, sq)
        big = a1 + sq
        k_big = big / (2 * a2)
        with np.errstate(divide="ignore", invalid="ignore"):
            k_small = np.where(big == 0, 0.0, 2 * a0 / np.where(big == 0, 1.0, big))
        with np.errstate(divide="ignore", invalid="ignore"):
            ks2 = np.where(omega == 0, 0.0, (w2 * rho - w2 * w2 * rf ** 2 / np.where(omega == 0, 1.0, B)) / mu)
        return k_small, k_big, ks2

    def body_wavenumbers(self, omega) -> dict:
        """Body-wave wavenumbers {'P_fast', 'P_slow', 'S'} [rad/m], Re k >= 0."""
        kf2, ksl2, ks2 = self.wavenumbers_squared(omega)
        return {"P_fast": _wavenumber(kf2, omega), "P_slow": _wavenumber(ksl2, omega),
                "S": _wavenumber(ks2, omega)}

    def mode_ratios(self, omega, k2) -> np.ndarray:
        """Fluid-to-solid potential ratio r = phi^r / phi of a compressional mode with k^2.

        From either row of (k^2 K_P - Omega^2 M + i Omega C)(1, r)^T = 0, taking for each
        element the row whose denominator is larger (both are exact on a root).
        """
        omega = np.asarray(omega, dtype=float)
        lam0, mu = self.moduli(omega)
        m, beta, rho, rf = self.m, self.beta, self.rho, self.rho_f
        w2 = omega ** 2
        B = self.fluid_impedance(omega)
        H = lam0 + 2 * mu + m * beta ** 2
        d1 = k2 * m * beta - w2 * rf           # row 1: (k2 H - w2 rho) + r d1 = 0
        d2 = k2 * m - B                        # row 2: (k2 m beta - w2 rf) + r d2 = 0
        use1 = np.abs(d1) >= np.abs(d2)
        with np.errstate(divide="ignore", invalid="ignore"):
            r1 = -(k2 * H - w2 * rho) / np.where(use1, d1, 1.0)
            r2 = -(k2 * m * beta - w2 * rf) / np.where(use1, 1.0, d2)
        return np.where(use1, r1, r2)

    def shear_ratio(self, omega) -> np.ndarray:
        """r_S = psi^r / psi = -Omega^2 rho_f / B for the shear mode (0 at Omega = 0)."""
        omega = np.asarray(omega, dtype=float)
        B = self.fluid_impedance(omega)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(omega == 0, 0.0, -omega ** 2 * self.rho_f / np.where(omega == 0, 1.0, B))


Medium = Union[ElasticMedium, BiotMedium]
