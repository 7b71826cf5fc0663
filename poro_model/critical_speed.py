"""Critical speed of a track on a ground: by dispersion intersection and by the coupled model.

Two estimates:

``dispersion_intersection``
    The speed and frequency where the track's free-wave dispersion curve on rigid ground
    (:func:`poro_model.track.track_dispersion`, its first branch, which falls from
    c = infinity at the cut-on to 0 at the sleeper-ballast resonance) crosses the ground's
    fundamental surface-wave mode (Mezher et al. 2016, the TrainCritSpeed method). A load
    moving at c excites the wavenumbers kx = Omega / c of its own frequency; at the
    intersection the track and the ground have a common free wave with the load's speed.
``moving_load_peak``
    The speed of the maximum of the rail deflection max_x |w_R(x)| under a constant
    (f = 0) moving load, from the full coupled track-ground model
    (:func:`poro_model.response.moving_load_response` with the track), found by a scan of
    speeds and a golden-section refinement around the largest value; with its amplification
    over the static (c = 0) deflection.

The two differ because the intersection ignores the coupling: the ground under the ballast
adds stiffness and mass to the track (the coupled free wave is not the rigid-ground one),
and the track loads the ground over a width 2L rather than at a point, so the coupled
dispersion curve crosses c = Omega / kx elsewhere; losses of the pads, the ballast and the
soil flatten and shift the peak. The intersection is a quick estimate; the coupled peak is
the model's answer.

References
----------
Mezher, S. B., Connolly, D. P., Woodward, P. K., Laghrouche, O., Pombo, J., Costa, P. A.
(2016) Railway critical velocity - analytical prediction and analysis. Transp. Geotech. 6,
84-96. Dieterman & Metrikine (1996) Eur. J. Mech. A 15, 67-90.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .ground.dispersion import ground_dispersion
from .parallel import ordered, parallel_map
from .track import track_branch, track_dispersion

__all__ = ["Intersection", "MovingLoadPeak", "dispersion_intersection", "moving_load_peak", "critical_speed"]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class Intersection:
    """speed [m/s] and frequency [Hz] of the crossing (None if the curves do not cross),
    with the curves sampled on the track's first branch: frequency [Hz], track and ground
    phase velocities [m/s]."""

    speed: float | None
    frequency: float | None
    curve_frequency: np.ndarray
    track_velocity: np.ndarray
    ground_velocity: np.ndarray


@dataclass(frozen=True)
class MovingLoadPeak:
    """speed [m/s] of the largest rail deflection, amplification over the static value, and
    the sampled curve: speeds [m/s] and rail_max [m] (scan and refinement points, sorted)."""

    speed: float
    amplification: float
    rail_static: float
    speeds: np.ndarray
    rail_max: np.ndarray


def dispersion_intersection(ground, track, n: int = 200) -> Intersection:
    """Crossing of the track's first branch (rigid ground) with the ground's fundamental mode.

    Sampled at ``n`` frequencies across the branch (log-spaced from the cut-on to the
    resonance, or to 20 x the cut-on without sleeper and ballast mass), then refined by
    bisection (to 1e-6 relative in frequency) on c_track(f) - c_ground(f); the first crossing
    from above is reported.
    """
    f_on, f_end = track_branch(track)
    if not math.isfinite(f_end):
        f_end = 20.0 * f_on
    f = np.geomspace(f_on * (1 + 1e-6), f_end * (1 - 1e-6), n)
    c_t = track_dispersion(track, f).phase_velocity[:, 0]
    c_g = ground_dispersion(ground, f, modes=1).phase_velocity[:, 0]
    diff = c_t - c_g
    idx = np.nonzero((diff[:-1] > 0) & (diff[1:] <= 0))[0]
    if idx.size == 0:
        return Intersection(None, None, f, c_t, c_g)
    lo, hi = float(f[idx[0]]), float(f[idx[0] + 1])

    def d(x):
        return float(track_dispersion(track, [x]).phase_velocity[0, 0]
                     - ground_dispersion(ground, [x], modes=1).phase_velocity[0, 0])

    for _ in range(60):
        mid = 0.5 * (lo + hi)
        dm = d(mid)
        if not math.isfinite(dm):
            break
        if dm > 0:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-6 * hi:
            break
    fx = 0.5 * (lo + hi)
    cx = float(track_dispersion(track, [fx]).phase_velocity[0, 0])
    return Intersection(cx, fx, f, c_t, c_g)


def _rail_max(job):
    """Worker: max_x |w_R| [m] under the constant load at one speed (module level: pickled)."""
    ground, load, track, numerics, c = job
    from .response import moving_load_response

    res = moving_load_response(ground, replace(load, speed=float(c), frequency=0.0),
                               numerics=numerics, track=track)
    return float(res.rail_max)


def moving_load_peak(ground, load, track, *, c_max: float, n_scan: int = 13, xtol: float = 0.5,
                     numerics=None, workers: int | None = None, progress=None) -> MovingLoadPeak:
    """Speed of the peak of the rail deflection under a constant moving load.

    Parameters
    ----------
    ground, load, track : the case (the load's amplitude and half-length are used; its
        frequency is set to 0)
    c_max : float
        Largest speed scanned [m/s] (> 0); the scan is ``n_scan`` speeds evenly from
        c_max / n_scan to c_max, plus c = 0 for the static value.
    xtol : float
        Golden-section tolerance on the speed [m/s].
    workers : int or None
        Processes for the scan (parallel_map).
    progress : callable or None
        progress(done, total) after each solve of the scan.

    A maximum at the last scanned speed is reported as it is (the search does not extend the
    range): the caller sees speed == c_max.
    """
    if not (c_max > 0 and math.isfinite(c_max)):
        raise ValueError(f"c_max = {c_max} must be finite and > 0 [m/s]")
    scan = [0.0] + list(np.linspace(c_max / n_scan, c_max, n_scan))
    jobs = [(ground, load, track, numerics, c) for c in scan]
    done = []

    def tick():
        done.append(1)
        if progress:
            progress(len(done), len(scan))

    results = []
    for item in parallel_map(_rail_max, jobs, workers):
        results.append(item)
        tick()
    values = ordered(results, len(scan))
    static = values[0]
    speeds, rails = list(scan[1:]), list(values[1:])
    i = int(np.argmax(rails))
    if 0 < i < len(rails) - 1:
        a, b = speeds[i - 1], speeds[i + 1]

        def f(c):
            v = _rail_max((ground, load, track, numerics, c))
            speeds.append(c)
            rails.append(v)
            return -v

        x1, x2 = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
        f1, f2 = f(x1), f(x2)
        while b - a > xtol:
            if f1 < f2:
                b, x2, f2 = x2, x1, f1
                x1 = b - _GOLDEN * (b - a)
                f1 = f(x1)
            else:
                a, x1, f1 = x1, x2, f2
                x2 = a + _GOLDEN * (b - a)
                f2 = f(x2)
    order = np.argsort(speeds)
    sp, rm = np.asarray(speeds)[order], np.asarray(rails)[order]
    j = int(np.argmax(rm))
    return MovingLoadPeak(speed=float(sp[j]), amplification=float(rm[j] / static), rail_static=float(static),
                          speeds=sp, rail_max=rm)


def _real(v):
    return None if v is None or not math.isfinite(v) else float(v)


def critical_speed(case, workers=None, n_scan: int = 13, progress=None) -> tuple:
    """Both estimates for a case with a track: (JSON-ready dict, Intersection, MovingLoadPeak).

    The moving-load scan runs up to 1.5 x the intersection speed (or, when the curves do not
    cross, 1.5 x the largest shear speed of the media), with the case's numerics.
    """
    inter = dispersion_intersection(case.ground, case.track, n=80)
    ref = inter.speed
    if ref is None:
        ref = max(m.shear_speed for m in case.ground.media if hasattr(m, "shear_speed"))
    peak = moving_load_peak(case.ground, case.load, case.track, c_max=1.5 * ref, n_scan=n_scan,
                            numerics=case.numerics, workers=workers, progress=progress)
    out = {"dispersion_intersection": {"speed": _real(inter.speed), "frequency": _real(inter.frequency)},
           "moving_load_peak": {"speed": _real(peak.speed), "amplification": _real(peak.amplification)},
           "rail_static": _real(peak.rail_static)}
    return out, inter, peak
