"""Body and surface waves of each medium of a ground at a frequency (``poro-model waves``).

Speeds are phase speeds Omega / Re k [m/s]; attenuations -Im k [Np/m] (exp(i Omega t - i k x)).

The Rayleigh wave of each medium is that of a half-space of it, found as the peak of
|G(kr, Omega)| over real kr (the pole of the surface flexibility, which is nearly real for
the weak damping of soils). For a Biot medium it lies between the drained frame's and the
undrained (lambda_u = lambda0 + m beta^2) Rayleigh speeds, and depends on frequency; at
f = 0 the low-frequency limits are reported (fast P and Rayleigh undrained, slow P with zero
speed: diffusive).

Note: the seed paper (section 4.1) lists v_P1 = 19 m/s and v_P2 = 2006 m/s: its P1 is the
slow wave and P2 the fast one. Its v_R = 243 m/s is the drained frame's Rayleigh speed
(242.3 m/s); the saturated half-space at 64 Hz has its Rayleigh pole near the undrained
value (see ``media_waves``).
"""

from __future__ import annotations

import math

import numpy as np

from .layers import Ground, Rigid
from .materials import BiotMedium, rayleigh_speed_elastic

__all__ = ["media_waves", "rayleigh_wavenumber", "medium_waves"]


def rayleigh_wavenumber(medium, omega: float) -> float:
    """Real kr [rad/m] at which |G| of a half-space of ``medium`` peaks at Omega > 0 [rad/s]."""
    from .stiffness import surface_flexibility

    g = Ground((), medium)
    if isinstance(medium, BiotMedium):
        c_lo = 0.8 * min(medium.drained().rayleigh_speed(), medium.undrained().rayleigh_speed())
        c_hi = 1.0 * medium.shear_speed
    else:
        c_lo, c_hi = 0.8 * medium.rayleigh_speed(), medium.shear_speed
    k_lo, k_hi = omega / c_hi, omega / c_lo
    for _ in range(4):  # scan, then zoom on the peak
        k = np.linspace(k_lo, k_hi, 401)
        a = np.abs(surface_flexibility(g, k, omega))
        i = int(np.argmax(a))
        i0, i1 = max(i - 2, 0), min(i + 2, len(k) - 1)
        k_lo, k_hi = k[i0], k[i1]
    return float(0.5 * (k_lo + k_hi))


def _wave(omega, k):
    return {"speed": float(omega / k.real) if k.real > 0 else 0.0, "attenuation": float(-k.imag)}


def medium_waves(medium, frequency: float) -> dict:
    """Waves of one medium at ``frequency`` [Hz] as a JSON-ready dict."""
    if isinstance(medium, Rigid):
        return {"model": "rigid"}
    omega = 2 * math.pi * frequency
    out = {"model": medium.model}
    if frequency == 0:
        if isinstance(medium, BiotMedium):
            u = medium.undrained()
            out["P_fast"] = {"speed": u.p_speed, "attenuation": 0.0}
            out["P_slow"] = {"speed": 0.0, "attenuation": 0.0}
            out["S"] = {"speed": medium.shear_speed, "attenuation": 0.0}
            out["rayleigh"] = {"speed": u.rayleigh_speed(),
                               "drained": medium.drained().rayleigh_speed(),
                               "undrained": u.rayleigh_speed()}
        else:
            out["P_fast"] = {"speed": medium.p_speed, "attenuation": 0.0}
            out["S"] = {"speed": medium.shear_speed, "attenuation": 0.0}
            out["rayleigh"] = {"speed": medium.rayleigh_speed()}
        return out
    kb = medium.body_wavenumbers(omega)
    if isinstance(medium, BiotMedium):
        out["P_fast"] = _wave(omega, complex(kb["P_fast"]))
        out["P_slow"] = _wave(omega, complex(kb["P_slow"]))
        out["S"] = _wave(omega, complex(kb["S"]))
        out["rayleigh"] = {"speed": omega / rayleigh_wavenumber(medium, omega),
                           "drained": medium.drained().rayleigh_speed(),
                           "undrained": medium.undrained().rayleigh_speed()}
    else:
        out["P_fast"] = _wave(omega, complex(kb["P"]))
        out["S"] = _wave(omega, complex(kb["S"]))
        if medium.loss_factor == 0:
            out["rayleigh"] = {"speed": rayleigh_speed_elastic(medium.lam, medium.mu, medium.rho)}
        else:
            out["rayleigh"] = {"speed": omega / rayleigh_wavenumber(medium, omega)}
    return out


def media_waves(ground: Ground, frequency: float) -> list:
    """Waves of every medium, layers top first, then the base (as the CLI's ``media``)."""
    return [medium_waves(m, frequency) for m in ground.media]
