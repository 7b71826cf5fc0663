"""Rail roughness: the vertical profile of a rail's running surface along the track.

r(x) is the deviation of the running surface from its nominal level [m], DOWNWARD positive (a
dip has r > 0, a bump of height h has r = -h). One profile serves a single-rail track (all
wheels run over it); :class:`RailProfiles` gives the two rails of a two-rail track their own
profiles (a common profile plus a left/right difference).
"""

from __future__ import annotations

import numpy as np

__all__ = ["NoRoughness", "SineRoughness", "RandomRoughness", "RailProfiles", "roughness_at"]


class NoRoughness:
    """A smooth rail."""
    label = "smooth rail"

    def __call__(self, x):
        return np.zeros_like(np.asarray(x, dtype=float))

    def describe(self) -> dict:
        return {"kind": "none"}


class SineRoughness:
    """r(x) = amplitude * sin(2 pi x / wavelength + phase) [m], downward positive."""

    def __init__(self, amplitude=0.1e-3, wavelength=1.0, phase=0.0):
        self.amplitude, self.wavelength, self.phase = float(amplitude), float(wavelength), float(phase)
        self.label = f"sinusoid {amplitude * 1e3:g} mm, wavelength {wavelength:g} m"

    def __call__(self, x):
        return self.amplitude * np.sin(2 * np.pi * np.asarray(x, dtype=float) / self.wavelength + self.phase)

    def describe(self) -> dict:
        return {"kind": "sine", "amplitude_m": self.amplitude, "wavelength_m": self.wavelength,
                "phase_rad": self.phase}


class RandomRoughness:
    """Band-limited stationary Gaussian profile with the one-sided PSD (in wavenumber k [rad/m])

        S(k) = S0 (k / k0)^(-w)   [m^2/(rad/m)],  2 pi / lambda_max <= k <= 2 pi / lambda_min,

    defaults S0 = 1e-8 m^3, k0 = 1 rad/m, w = 3.5 (the power-law form used for track
    unevenness in railway ground-vibration studies, e.g. Lombaert et al.; the values are OUR
    CHOICE, a track in good condition), wavelengths 0.2-20 m (rms ~ 0.27 mm). Spectral
    representation: sum of cosines on the wavenumber grid 2 pi j / L of a profile of length
    ``length`` starting at ``x_start`` with independent uniform random phases (seeded), evaluated
    by one inverse FFT on a grid of spacing ``dx`` and linear interpolation between grid points.
    The variance is the integral of S over the band (the sum of S(k_j) dk).
    """

    def __init__(self, S0=1e-8, k0=1.0, w=3.5, lambda_min=0.2, lambda_max=20.0, seed=1,
                 x_start=-100.0, length=1000.0, dx=5e-3):
        if not (0 < lambda_min < lambda_max):
            raise ValueError("need 0 < lambda_min < lambda_max")
        self.S0, self.k0, self.w = float(S0), float(k0), float(w)
        self.lambda_min, self.lambda_max, self.seed = float(lambda_min), float(lambda_max), seed
        n = int(round(length / dx))
        n += n % 2
        self.x_start, self.dx, self.n = float(x_start), length / n, n
        L = self.dx * n
        j = np.arange(n // 2 + 1)
        k = 2 * np.pi * j / L
        dk = 2 * np.pi / L
        band = (k >= 2 * np.pi / lambda_max) & (k <= 2 * np.pi / lambda_min)
        S = np.zeros_like(k)
        S[band] = self.S0 * (k[band] / self.k0) ** (-self.w)
        amp = np.sqrt(2.0 * S * dk)
        phase = np.random.default_rng(seed).uniform(0.0, 2 * np.pi, size=k.size)
        X = 0.5 * n * amp * np.exp(1j * phase)
        X[0] = 0.0
        X[-1] = 0.0
        self.profile = np.fft.irfft(X, n=n)
        self.rms_theory = float(np.sqrt(np.sum(S * dk)))
        self.label = (f"random, PSD {S0:g} (k/{k0:g})^-{w:g} m^3, {lambda_min:g}-{lambda_max:g} m, "
                      f"rms {self.rms_theory * 1e3:.2f} mm, seed {seed}")

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        u = (x - self.x_start) / self.dx
        if np.any(u < 0) or np.any(u > self.n - 1):
            raise ValueError(f"random roughness defined on [{self.x_start}, "
                             f"{self.x_start + (self.n - 1) * self.dx}] m only")
        return np.interp(u, np.arange(self.n, dtype=float), self.profile)

    def describe(self) -> dict:
        return {"kind": "random", "S0_m3": self.S0, "k0_rad_per_m": self.k0, "w": self.w,
                "lambda_min_m": self.lambda_min, "lambda_max_m": self.lambda_max, "seed": self.seed,
                "rms_m": self.rms_theory}




class RailProfiles:
    """The two rails' profiles of a two-rail track: ``r_left = common + difference / 2``,
    ``r_right = common - difference / 2``.

    ``difference`` (the cross-level irregularity, left minus right) is a profile independent of
    ``common`` (another seed); None: both rails equal (then a symmetric vehicle's left and right
    wheel forces are equal). :meth:`random` builds the default pair.
    """

    def __init__(self, common, difference=None):
        self.common = common
        self.difference = difference if difference is not None else NoRoughness()
        self.equal = difference is None or isinstance(difference, NoRoughness)
        self.label = (f"{common.label}, both rails" if self.equal else
                      f"{common.label}; left - right: {self.difference.label}")

    @classmethod
    def random(cls, seed=1, difference_ratio=0.25, equal=False, **kwargs):
        """Common profile ``RandomRoughness(seed=seed, **kwargs)`` and an independent difference
        with the same spectral shape, ``difference_ratio`` times its PSD level S0 (default 0.25:
        half its rms, 0.13 mm for the default common profile) and the seed ``seed + 1000``."""
        common = RandomRoughness(seed=seed, **kwargs)
        if equal:
            return cls(common)
        kw = dict(kwargs, S0=difference_ratio * kwargs.get("S0", common.S0))
        return cls(common, RandomRoughness(seed=seed + 1000, **kw))

    def left(self, x) -> np.ndarray:
        return self.common(x) + 0.5 * self.difference(x)

    def right(self, x) -> np.ndarray:
        return self.common(x) - 0.5 * self.difference(x)

    def describe(self) -> dict:
        return {"kind": "two rails", "common": self.common.describe(),
                "left_minus_right": self.difference.describe()}


def roughness_at(roughness, x, sides=None) -> np.ndarray:
    """r [m] at the contact positions ``x`` (..., nc); ``sides`` (nc,) 0 left / 1 right (two
    rails): a :class:`RailProfiles` reads each contact's rail, a single profile serves both."""
    x = np.asarray(x, dtype=float)
    if sides is None or not isinstance(roughness, RailProfiles):
        return roughness(x)
    left = np.asarray(sides) == 0
    return np.where(left, roughness.left(x), roughness.right(x))
