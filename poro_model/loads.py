"""Loads: a uniform rectangular pressure, harmonic in time, moving along the track.

Conventions: x along the track, y across; the load is
positive DOWNWARD; time factor exp(i omega t); Fourier pair
g(x, y) = int int g^(kx, ky) exp(i kx x + i ky y) dkx dky,
g^ = (1/4 pi^2) int int g exp(-i kx x - i ky y) dx dy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .ground.materials import _check

__all__ = ["RectangularLoad"]


@dataclass(frozen=True)
class RectangularLoad:
    """Uniform pressure Q0/(4ab) on |x| < a, |y| < b, harmonic at f, moving at c along x.

    Parameters
    ----------
    amplitude : float
        Total force Q0 [N], > 0, downward.
    half_length : float
        a [m], along the track (x), > 0.
    half_width : float
        b [m], across the track (y), > 0.
    frequency : float
        f [Hz], >= 0; 0 is a constant load.
    speed : float
        c [m/s], >= 0; 0 is a stationary load.
    """

    amplitude: float
    half_length: float
    half_width: float
    frequency: float = 0.0
    speed: float = 0.0

    def __post_init__(self) -> None:
        _check("amplitude", self.amplitude, 0.0, None, lo_open=True)
        _check("half_length", self.half_length, 0.0, None, lo_open=True)
        _check("half_width", self.half_width, 0.0, None, lo_open=True)
        _check("frequency", self.frequency, 0.0, None)
        _check("speed", self.speed, 0.0, None)

    @property
    def omega(self) -> float:
        """Circular frequency 2 pi f [rad/s]."""
        return 2.0 * math.pi * self.frequency

    @property
    def pressure(self) -> float:
        """Uniform pressure Q0/(4ab) [Pa]."""
        return self.amplitude / (4.0 * self.half_length * self.half_width)

    #: spectrum(0, ky) is an entire function of ky, given for complex ky too (the line path's
    #: ky arc through the complex plane may be taken with this load)
    complex_ky = True

    def spectrum(self, kx, ky) -> np.ndarray:
        """q^(kx, ky) = Q0/(4 pi^2) sinc(kx a) sinc(ky b), sinc(u) = sin(u)/u, sinc(0) = 1.

        [Pa m^2 per (rad/m)^2 = N m^2]; broadcasts over kx and ky [rad/m]. A complex ky (a
        ky integration contour off the real axis) gives the entire function's continuation.
        """
        kx = np.asarray(kx, dtype=float)
        ky = np.asarray(ky)
        ky = ky if np.iscomplexobj(ky) else ky.astype(float)
        return (self.amplitude / (4.0 * math.pi ** 2)
                * np.sinc(kx * self.half_length / math.pi)
                * np.sinc(ky * self.half_width / math.pi))
