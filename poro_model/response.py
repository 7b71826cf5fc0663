"""Moving-load responses of the ground surface (no track): u_z along the line y = 0.

Conventions: moving frame x = x1 - c t, time factor exp(i omega t), displacement positive
down. The methods are those of :mod:`poro_model.transforms`:
``line`` (fast: ky quadrature + direct kx sum), ``fft2`` (the seed paper's 2-D FFT), and
``auto`` (= ``line``).

Numerics keys (case file [numerics]): ``kmax`` [rad/m] (|kx| range; |ky| range scaled by a/b
on the line path, the same square on fft2), ``nk`` (fft2 grid size), ``method``,
``ky_nodes`` (unused by the adaptive line path; accepted for compatibility), ``tolerance``
(relative, default 1e-4).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from . import transforms as T
from .direct_sum import fft_module
from .footprint import roll_flexibility, roll_line_flexibility
from .ground.materials import ParameterError
from .parallel import parallel_map
from .track import track_response, two_rail_modes, two_rail_sides
from .transforms import ResolutionWarning

__all__ = ["MovingLoadResponse", "SweepResult", "moving_load_response", "sweep", "ResolutionWarning",
           "line_response", "fft2_response"]

METHODS = ("auto", "line", "fft2")


@dataclass(frozen=True)
class MovingLoadResponse:
    """Surface displacement u_z(x, y = 0) in the moving frame (amplitude of exp(i omega t)).

    x [m]; u_z complex [m] along y = 0; speed [m/s]; frequency [Hz]; omega [rad/s];
    method ('line' or 'fft2'); grid (dict of the numerics used, and the G evaluation count).
    """

    x: np.ndarray
    u_z: np.ndarray
    y: float
    speed: float
    frequency: float
    omega: float
    method: str
    grid: dict = field(default_factory=dict)
    u_origin: complex = 0j
    rail: np.ndarray | None = None
    sleeper: np.ndarray | None = None
    ballast: np.ndarray | None = None
    #: located maxima {name: (max |value| [m], x [m])} for 'u_z', 'rail', 'sleeper',
    #: 'ballast' (two rails: the side lines 'rail_left', ...) over the window (line path);
    #: empty: the maxima are read on x (fft2)
    maxima: dict = field(default_factory=dict)
    #: the line path's result (its ``evaluate(x)`` gives every line at any x); None for fft2
    line_result: object = field(default=None, repr=False, compare=False)
    #: two-rail track: the side lines 'rail_left', ..., 'ballast_right' along x [m]
    sides: dict | None = None
    #: two-rail track: the loaded rails ('both', 'left', 'right')
    rails: str | None = None

    def _max(self, name):
        if self.sides is not None and name in ("rail", "sleeper", "ballast"):
            return max(self.side_max(name + "_left"), self.side_max(name + "_right"))
        if name in self.maxima:
            return float(self.maxima[name][0])
        v = getattr(self, name)
        return None if v is None else float(np.max(np.abs(v)))

    def side_max(self, key: str) -> float:
        """max over x of |line| [m] of a two-rail side line ('rail_left', ..., 'ballast_right'):
        located like the other maxima (line path on its window), else read on x."""
        if key in self.maxima:
            return float(self.maxima[key][0])
        return float(np.max(np.abs(self.sides[key])))

    @property
    def rail_max(self) -> float | None:
        """max over x of |w_R| [m] (track cases; two rails: of both; None without a track)."""
        return self._max("rail")

    @property
    def sleeper_max(self) -> float | None:
        """max over x of |w_S| [m] (track cases; two rails: of the sleeper under both rails)."""
        return self._max("sleeper")

    @property
    def ballast_max(self) -> float | None:
        """max over x of |w_B| [m] (track cases; two rails: of the ballast base under both rails)."""
        return self._max("ballast")

    @property
    def u_max(self) -> float:
        """max over x of |u_z(x, 0)| [m]: line path without given x, located over the window
        (its accuracy is that of the quadrature); with given x, the largest of those points;
        fft2: the largest grid value."""
        return self._max("u_z")

    @property
    def x_at_max(self) -> float:
        """x [m] of u_max."""
        if "u_z" in self.maxima:
            return float(self.maxima["u_z"][1])
        return float(self.x[int(np.argmax(np.abs(self.u_z)))])


@dataclass(frozen=True)
class SweepResult:
    """u_max [m] against speed [m/s] at one frequency [Hz], normalised by ``u_max_reference``:
    u_max at c = 0 (``normalize = 'zero'``) or its limit c -> 0+ ('limit'). With hysteretic
    (sgn Omega) losses and a constant load the two differ (``u_max_at_zero_speed_limit``,
    computed then; None where they coincide); ``note`` says so."""
    speed: np.ndarray
    u_max: np.ndarray
    u_max_normalized: np.ndarray
    frequency: float
    u_max_at_zero_speed: float = 0.0
    method: str = "line"
    evaluations: int = 0
    normalize: str = "zero"
    u_max_at_zero_speed_limit: float | None = None
    note: str | None = None

    @property
    def u_max_reference(self) -> float:
        if self.normalize == "limit" and self.u_max_at_zero_speed_limit is not None:
            return self.u_max_at_zero_speed_limit
        return self.u_max_at_zero_speed


NORMALIZATIONS = ("zero", "limit")
#: c -> 0+ is evaluated at this fraction of the slowest shear speed: the moving response
#: differs from its limit by O(c / c_S) ~ 1e-6 there (every kx != 0 already sees the loss
#: sign of Omega = -kx c)
ZERO_PLUS_FRACTION = 1e-6


def has_sign_jump(ground, load, track=None) -> bool:
    """True when u(c -> 0+) differs from u(c = 0): a constant load (f = 0) and a hysteretic
    (sgn Omega) loss somewhere (a soil loss factor, or the track's hysteretic pad/ballast
    loss). At c = 0 the static load sees no loss (sgn 0 = 0); at any c > 0 every kx != 0
    sees Omega = -kx c != 0 and so the full loss factor."""
    if load.frequency != 0:
        return False
    soil = any(getattr(m, "loss_factor", 0.0) > 0 for m in ground.media)
    tr = track is not None and track.damping == "hysteretic" and (track.pad_loss > 0 or track.ballast_loss > 0)
    return bool(soil or tr)


def _zero_plus_speed(ground) -> float:
    speeds = [m.shear_speed for m in ground.media if hasattr(m, "shear_speed")]
    return ZERO_PLUS_FRACTION * (min(speeds) if speeds else 100.0)


def _numerics(numerics):
    num = dict(numerics or {})
    unknown = set(num) - {"kmax", "nk", "method", "ky_nodes", "tolerance"}
    if unknown:
        raise ValueError(f"unknown numerics keys: {', '.join(sorted(unknown))}")
    return num


def _check_fft2_resolution(ground, load, n, kmax, tol, window):
    """Warn (ResolutionWarning) when a user's fft2 grid under-resolves the case."""
    reasons = []
    size = min(load.half_length, load.half_width)
    need_k = T._truncation_number(tol) / size
    if kmax < need_k:
        reasons.append(f"kmax = {kmax:g} rad/m truncates the load spectrum: kmax*min(a,b) = "
                       f"{kmax * size:.3g} < {need_k * size:.3g} (relative error ~ "
                       f"{0.6 / (kmax * size) ** 2:.1e} > tolerance {tol:g})")
    dk = 2 * kmax / n
    period = 2 * math.pi / dk
    if period < 2 * window:
        reasons.append(f"dk = {dk:.3g} rad/m gives periodic images every {period:.3g} m, "
                       f"closer than twice the {window:.3g} m window")
    if load.omega > 0:
        # attenuation of the slowest (S / Rayleigh) waves: images at the period must decay
        att = []
        for med in T._media(ground):
            kS = np.asarray(med.body_wavenumbers(load.omega)["S"])
            att.append(abs(float(np.imag(kS))))
        if att:
            alpha = max(min(att), 1e-300)
            decay = math.exp(-min(alpha * period, 700.0))
            if decay > 10 * tol:
                reasons.append(f"the shear waves decay only by {decay:.3g} over the image "
                               f"distance {period:.3g} m (attenuation {alpha:.2e} Np/m): "
                               f"the periodic images pollute u (use method='line')")
    if reasons:
        warnings.warn("fft2 grid under-resolves the case: " + "; ".join(reasons),
                      ResolutionWarning, stacklevel=3)


def _check_line_resolution(load, kmax, tol):
    size = load.half_length
    need = T._truncation_number(tol) / size
    if kmax < need:
        warnings.warn(f"line path: kmax = {kmax:g} rad/m truncates the load spectrum "
                      f"(kmax*a = {kmax * size:.3g} < {need * size:.3g}; relative error ~ "
                      f"{0.6 / (kmax * size) ** 2:.1e} > tolerance {tol:g})",
                      ResolutionWarning, stacklevel=3)


TRACK_LINES = ("rail", "sleeper", "ballast")

#: sampling and zooming of the maxima search (see ``locate_maxima``)
MAX_SAMPLES, MAX_ZOOM_POINTS, MAX_ZOOMS, MAX_CANDIDATES = 801, 9, 8, 3
#: a local maximum of the samples more than this below the largest sample cannot be the
#: maximum (between samples a peak rises by ~ (pi dx / lambda)^2 / 2 < 2 % for >= 16
#: samples per wavelength, which the window's 801 points give down to ~0.8 m waves)
MAX_MARGIN = 0.05


def locate_maxima(evaluate, X: float, samples=None) -> list:
    """max over [-X, X] of |f_i(x)| and where, for functions given by evaluate(x) ->
    (n_out, len(x)) (the line path's direct sum, exact at any x).

    Sampled at MAX_SAMPLES points (or ``samples``, (n_out, MAX_SAMPLES) on that grid); around
    each of the MAX_CANDIDATES largest local maxima of the samples (those within MAX_MARGIN
    of the largest sample), the bracket
    [x_{j-1}, x_{j+1}] is resampled at MAX_ZOOM_POINTS points and narrowed to the best
    point's neighbours MAX_ZOOMS times (by 4 each time: the step ends at ~1e-5 of the sample
    spacing), all brackets in one call per level. The located value then differs from the
    true maximum by ~ |f''| dx^2 / 2, far below the quadrature's tolerance. Returns
    [(value, x)] per output.
    """
    xs = np.linspace(-X, X, MAX_SAMPLES)
    a = np.abs(evaluate(xs) if samples is None else np.asarray(samples))
    best, owner, lo, hi = [], [], [], []
    for i, v in enumerate(a):
        inner = np.flatnonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:])) + 1
        cand = np.unique(np.concatenate([inner, [int(np.argmax(v))]]))
        cand = cand[v[cand] >= (1.0 - MAX_MARGIN) * v.max()]   # only these can be the maximum
        cand = cand[np.argsort(v[cand])[::-1][:MAX_CANDIDATES]]
        best.append((float(v.max()), float(xs[int(np.argmax(v))])))
        for j in cand:
            owner.append(i)
            lo.append(xs[max(j - 1, 0)])
            hi.append(xs[min(j + 1, xs.size - 1)])
    owner, lo, hi = np.array(owner), np.array(lo), np.array(hi)
    s = np.linspace(0.0, 1.0, MAX_ZOOM_POINTS)
    rows = np.arange(owner.size)
    for _ in range(MAX_ZOOMS):
        t = lo[:, None] + (hi - lo)[:, None] * s[None, :]           # (n_cand, P)
        f = np.abs(evaluate(t.ravel()))[owner].reshape(owner.size, -1, s.size)[rows, rows]
        m = np.argmax(f, axis=1)
        for c in rows:
            if f[c, m[c]] > best[owner[c]][0]:
                best[owner[c]] = (float(f[c, m[c]]), float(t[c, m[c]]))
        lo = t[rows, np.maximum(m - 1, 0)]
        hi = t[rows, np.minimum(m + 1, s.size - 1)]
    return best


def _track_integrand(track, load):
    """The kx-integrands of the track coupling: soil = (F/q) J sinc(kx a), and the rail,
    sleeper and ballast lines (w/q) q(kx), from the track equations with the ground's line
    flexibility A6(kx, Omega) = 2 pi J0(kx) / Q0 (J0: the ky integral on y = 0)."""
    omega, c = load.omega, load.speed

    def integrand(kx, J, J0):
        s = load.spectrum(kx, 0.0) / load.spectrum(0.0, 0.0)
        tr = track_response(track, kx, omega - kx * c, 2.0 * math.pi * J0 / load.amplitude)
        q = load.amplitude * s / (2.0 * math.pi)
        return np.stack([tr["force"] * J * s, tr["rail"] * q, tr["sleeper"] * q, tr["ballast"] * q])
    return integrand


RAIL_SIDES = {"both": (1.0, 1.0), "left": (1.0, 0.0), "right": (0.0, 1.0)}
SIDE_LINES = tuple(f"{n}_{s}" for n in TRACK_LINES for s in ("left", "right"))


def _rail_loads(rails: str):
    if rails not in RAIL_SIDES:
        raise ValueError(f"rails = {rails!r} is not one of {', '.join(map(repr, RAIL_SIDES))}")
    return RAIL_SIDES[rails]


def _two_rail_integrand(ground, track, load, rails, y, tolerance, counter):
    """The kx-integrands of the two-rail coupling: soil on the line y, then SIDE_LINES.

    Rail loads q_L, q_R = (1, 1), (1, 0) or (0, 1) times q(kx) (``rails``); the ground sees
    the force F and moment M of the ballast's footprint pressure: u(kx, y) = F K0(y) + M K1(y)
    with K0 = 2 pi J / Q0, A6 = 2 pi J0 / Q0 (the ky integrals of the line path) and the roll
    kernels A_R, K1 (poro_model.footprint), computed only when the load has a roll part.
    """
    omega, c, L = load.omega, load.speed, track.ballast_half_width
    qL, qR = _rail_loads(rails)
    roll = qL != qR
    kw = {"tolerance": tolerance, "flexibility": counter}

    def aux(kx):
        """(A_R, K1(y)) at kx: smooth in kx like J, so interpolated like J (0 without roll)."""
        out = np.zeros((2, np.size(kx)), complex)
        if roll:
            om = omega - kx * c
            out[0] = roll_flexibility(ground, kx, om, L, **kw)[0]
            if y != 0.0:
                out[1] = roll_line_flexibility(ground, kx, om, L, y, **kw)[0]
        return out

    def integrand(kx, J, J0, X):
        s = load.spectrum(kx, 0.0) / load.spectrum(0.0, 0.0)
        m = two_rail_modes(track, kx, omega - kx * c, 2.0 * math.pi * J0 / load.amplitude, X[0])
        q = load.amplitude * s / (2.0 * math.pi)
        sd = two_rail_sides(track, m, qL * q, qR * q)
        soil = sd["force"] * 2.0 * math.pi * J / load.amplitude + sd["moment"] * X[1]
        return np.stack([soil] + [sd[k] for k in SIDE_LINES])
    return integrand, aux


def line_response(ground, load, x=None, y=0.0, *, track=None, rails: str = "both",
                  **numerics) -> T.LineResult:
    """u_z(x, y0) by the line path (:func:`poro_model.transforms.line_response`), through a track.

    With a ``track`` (poro_model.track.Track) the load is a rail line load over |x| < a; the
    ground is loaded by the ballast over |y| < L with the force F(kx) = (F/q) q(kx) of the
    track equations; the rail, sleeper and ballast deflections along x come out of the same kx
    nodes (``lines``). ``numerics``: flexibility, kmax, tolerance, window, nx, ky_max.

    A two-rail ``track`` (rails = 2) takes the load on the rails given by ``rails``
    ('both', 'left', 'right'; the load on each loaded rail), the soil on the line y
    (y > 0 on the left rail's side), and the lines of each side (SIDE_LINES: 'rail_left',
    'rail_right', 'sleeper_left', ... , 'ballast_right').
    """
    if track is None:
        return T.line_response(ground, load, x, y, **numerics)
    load = replace(load, half_width=track.ballast_half_width)
    if track.rails == 2:
        tol = numerics.get("tolerance", T.DEFAULT_TOLERANCE)
        counter = T.CountingFlexibility(numerics.get("flexibility") or T.surface_flexibility)
        integ, aux = _two_rail_integrand(ground, track, load, rails, y, tol, counter)
        res = T.line_response(ground, load, x, y, integrand=integ, n_out=1 + len(SIDE_LINES),
                              needs_y0=True, names=SIDE_LINES, aux=aux, **numerics)
        res.info["evaluations"] += counter.count
        return res
    return T.line_response(ground, load, x, y, integrand=_track_integrand(track, load), n_out=4,
                           needs_y0=True, names=TRACK_LINES, **numerics)


def fft2_response(ground, load, n, kmax, *, flexibility=None, track=None,
                  tolerance: float = T.DEFAULT_TOLERANCE, rails: str = "both") -> tuple:
    """The 2-D FFT field (:func:`poro_model.transforms.fft2_surface_field`), through a track.

    With a ``track`` the track equations need A6(kx, Omega) on every kx of the grid, taken
    from the adaptive ky quadrature (:func:`poro_model.transforms.line_flexibility`, as the
    seed does with Gauss-Legendre); the soil field is that of the ballast force, and the rail,
    sleeper and ballast lines come from 1-D inverse FFTs on the same kx grid
    (info['track_lines']). A two-rail track takes symmetric loads only here (rails =
    'both': the soil field is the heave's, exactly); its lines are SIDE_LINES.
    """
    if track is None:
        return T.fft2_surface_field(ground, load, n, kmax, flexibility=flexibility)
    load = replace(load, half_width=track.ballast_half_width)
    k = T.fft2_wavenumbers(n, kmax)
    om = load.omega - k * load.speed
    a6, a6_info = T.line_flexibility(ground, k, om, load.half_width, 0.0, tolerance=tolerance,
                                     ky_max=kmax, flexibility=flexibility)
    if track.rails == 2:
        if _rail_loads(rails) != RAIL_SIDES["both"]:
            raise ValueError(f"method 'fft2' takes a two-rail track's load on both rails only "
                             f"(rails = {rails!r}); use method 'line'")
        tr = two_rail_sides(track, two_rail_modes(track, k, om, a6, 0.0), 1.0, 1.0)
        names = SIDE_LINES
    else:
        tr = track_response(track, k, om, a6)
        names = TRACK_LINES
    x, y, u, info = T.fft2_surface_field(ground, load, n, kmax, flexibility=flexibility,
                                         kx_factor=tr["force"])
    q = load.amplitude * load.spectrum(k, 0.0) / load.spectrum(0.0, 0.0) / (2.0 * math.pi)
    info["track_lines"] = {name: T.fft1_line(k, tr[name] * q) for name in names}
    info["evaluations"] += a6_info["evaluations"]
    return x, y, u, info


#: a lossless ground's moving constant load is accepted below this fraction of its slowest
#: Rayleigh speed (no wave pole reaches the path Omega = -kx c there)
LOSSLESS_SPEED_FRACTION = 0.9


def check_losses(ground, frequency: float, speed: float) -> None:
    """Raise ParameterError when the ground has no loss at all and its waves' poles lie on the
    integration path (a harmonic load, or a constant one near or above the slowest Rayleigh
    speed): there the wavenumber integrals have no value (and the adaptive quadrature would
    only bisect towards the poles). Biot media always dissipate (the viscous term 1/K), so
    only a ground of elastic media with loss_factor = 0 (and a rigid or elastic base) is
    lossless. The message names the loss factor to set: the softest medium's.
    """
    from .ground.materials import ElasticMedium

    media = [m for m in ground.media if hasattr(m, "shear_speed")]
    if not media or any(not isinstance(m, ElasticMedium) or m.loss_factor > 0 for m in media):
        return
    c_r = min(m.rayleigh_speed() for m in media)
    if frequency == 0 and speed < LOSSLESS_SPEED_FRACTION * c_r:
        return
    soft = min(range(len(media)), key=lambda i: media[i].shear_speed)
    key = f"layers[{soft}].loss_factor" if soft < len(ground.layers) else "base.loss_factor"
    raise ParameterError(
        f"the ground is lossless (every medium elastic with loss_factor = 0): at f = {frequency:g} Hz "
        f"and c = {speed:g} m/s the poles of its waves lie on the integration path and the "
        f"wavenumber integrals have no value; give it a loss factor, e.g. {key} = 0.01 (the "
        f"softest medium; results tend to the lossless limit as the loss factor tends to 0)")


def moving_load_response(ground, load, *, method: str = "auto", x=None, numerics=None,
                         flexibility=None, track=None, rails: str = "both") -> MovingLoadResponse:
    """u_z(x, y = 0) of the ground surface under the moving harmonic rectangular load.

    Parameters
    ----------
    ground : Ground; load : RectangularLoad (its speed and frequency are used)
    method : 'auto' | 'line' | 'fft2'
    x : sequence of float or None
        Points [m] where u_z is returned; None: an automatic window (line: 801 points over
        [-X, X], X = max(40 max(a, b), one S wavelength), <= 60 m; fft2: the FFT grid).
    numerics : dict or None
        Keys kmax, nk, method, ky_nodes, tolerance (see the module doc).
    track : poro_model.track.Track or None
        With a track the load is a rail line load over |x| < a (its half_width unused), the
        ground is loaded through the ballast (width 2L), and the result also carries the
        rail, sleeper and ballast deflections along x. A two-rail track (rails = 2) gives
        ``sides`` {'rail_left', 'rail_right', 'sleeper_left', ..., 'ballast_right'} instead.
    rails : 'both' | 'left' | 'right'
        Two-rail track: the rails that carry the load (each loaded rail the whole load).
    """
    num = _numerics(numerics)
    check_losses(ground, float(load.frequency), float(load.speed))
    _rail_loads(rails)
    two = track is not None and track.rails == 2
    if method == "auto":
        method = num.get("method", "auto")
    if method == "auto":
        method = "line"
    if method not in METHODS:
        raise ValueError(f"method = {method!r} is not one of {', '.join(METHODS)}")
    tol = float(num.get("tolerance", T.DEFAULT_TOLERANCE))
    xs = None if x is None else np.atleast_1d(np.asarray(x, float))

    if method == "line":
        kmax = num.get("kmax")
        if kmax is not None:
            _check_line_resolution(load, float(kmax), tol)
        pts = xs
        if pts is not None and not np.any(pts == 0.0):
            pts = np.concatenate([pts, [0.0]])
        res = line_response(ground, load, x=pts, y=0.0, kmax=kmax, tolerance=tol,
                            flexibility=flexibility, track=track, rails=rails)
        xo, uo = res.x, res.u
        lines = dict(res.lines or {})
        u_origin = complex(uo[np.argmin(np.abs(xo))]) if np.any(xo == 0.0) else complex(
            line_response(ground, load, x=[0.0], kmax=kmax, tolerance=tol, flexibility=flexibility,
                          track=track, rails=rails).u[0])
        if xs is not None:
            uo = uo[:xs.size]
            lines = {k: v[:xs.size] for k, v in lines.items()}
            xo = xs
        grid = {"method": "line", **{k: (float(v) if isinstance(v, (np.floating,)) else v)
                                     for k, v in res.info.items()}}
        # located maxima on the automatic window (x not given: response, sweep); with given
        # x the maxima are those of the given points (locating them would cost a window's
        # worth of direct sums, large for point-like loads)
        maxima = {}
        if xs is None:
            names = ("u_z",) + (SIDE_LINES if two else TRACK_LINES if track is not None else ())
            samples = np.stack([res.u] + [res.lines[n] for n in names[1:]]) \
                if res.x.size == MAX_SAMPLES else None
            maxima = dict(zip(names, locate_maxima(res.evaluate, float(res.info["window"]), samples)))
    else:
        window = T.default_window(ground, load)
        if "nk" in num or "kmax" in num:
            n_auto, k_auto = T.auto_fft2_grid(ground, load, tol)
            n = int(num.get("nk", n_auto))
            kmax = float(num.get("kmax", k_auto))
            _check_fft2_resolution(ground, load, n, kmax, tol, window)
        else:
            n, kmax = T.auto_fft2_grid(ground, load, tol)
        gx, gy, u2, info = fft2_response(ground, load, n, kmax, flexibility=flexibility,
                                         track=track, tolerance=tol, rails=rails)
        j = n // 2
        line = u2[:, j]
        u_origin = complex(u2[j, j])
        lines = info.pop("track_lines", {})

        def _at(v):  # periodic field: interpolate Re and Im linearly between the FFT nodes
            return v if xs is None else np.interp(xs, gx, v.real) + 1j * np.interp(xs, gx, v.imag)
        xo = gx if xs is None else xs
        uo = _at(line)
        lines = {k: _at(v) for k, v in lines.items()}
        grid = {"method": "fft2", **info}
        maxima = {}
    return MovingLoadResponse(x=np.asarray(xo), u_z=np.asarray(uo), y=0.0, speed=float(load.speed),
                              frequency=float(load.frequency), omega=float(load.omega),
                              method=method, grid=grid, u_origin=u_origin,
                              rail=lines.get("rail"), sleeper=lines.get("sleeper"),
                              ballast=lines.get("ballast"), maxima=maxima,
                              line_result=res if method == "line" else None,
                              sides={k: lines[k] for k in SIDE_LINES} if two else None,
                              rails=rails if two else None)


def _sweep_one(args):
    """Worker: u_max (and the G evaluation count) at one speed (module-level for pickling)."""
    ground, load, c, method, numerics, track, rails, flexibility = args
    res = moving_load_response(ground, replace(load, speed=float(c)), method=method,
                               numerics=numerics, track=track, flexibility=flexibility, rails=rails)
    return res.u_max, int(res.grid.get("evaluations", 0)), res.method


def sweep(ground, load, speeds, method: str = "auto", numerics=None, flexibility=None,
          track=None, workers: int | None = None, progress=None,
          normalize: str = "zero", rails: str = "both") -> SweepResult:
    """u_max at each speed, normalised by u_max at c = 0 (computed even if 0 is not listed)
    or by its limit c -> 0+.

    With hysteretic damping and a constant load, c -> 0+ is not c = 0 (``has_sign_jump``):
    the seed's ballast loss 1.0 puts the rail at 1 m/s ~2 % below c = 0. Then u_max at
    c -> 0+ (evaluated at ZERO_PLUS_FRACTION x the slowest shear speed) is computed too and
    reported, and ``note`` says so.

    Parameters
    ----------
    speeds : sequence of float
        Load speeds [m/s].
    normalize : {'zero', 'limit'}
        Normalise by u_max at c = 0 (the seed's figures) or by its limit c -> 0+ (continuous
        in c; equal to c = 0 without a sign jump).
    workers : int or None
        Processes to use (None: the machine's cores, at most the number of distinct speeds;
        1: in this process). Each speed is independent, so the sweep scales with cores.
    progress : callable or None
        Called as progress(done, total) after each speed.
    """
    if normalize not in NORMALIZATIONS:
        raise ValueError(f"normalize = {normalize!r} is not one of {', '.join(NORMALIZATIONS)}")
    speeds = np.asarray(list(speeds), float)
    for c in speeds:   # before any work: a lossless ground fails at once, not in a worker
        check_losses(ground, float(load.frequency), float(c))
    jump = has_sign_jump(ground, load, track)
    c_plus = _zero_plus_speed(ground)
    todo = sorted(set([0.0] + [float(c) for c in speeds] + ([c_plus] if jump else [])))
    if workers is None:
        workers = min(os.cpu_count() or 1, len(todo))
    if flexibility is not None:   # a user's flexibility function: evaluated in this process
        workers = 1
    # the costliest speeds first (longest job first keeps the workers busy to the end): the
    # fastest (more kx panels near the Doppler points, and where the check re-solves: near and
    # above c_R). Not by the check's a-priori trigger: its singular-point scan costs ~0.1 s a
    # speed in this process before any worker starts (5 s of a 47 s sweep), more than the order
    # gains now that a checked speed costs 3-5x an unchecked one
    todo_run = sorted(todo, key=lambda c: -c)
    jobs = [(ground, load, c, method, numerics, track, rails, flexibility) for c in todo_run]
    results = {}
    fft_module()    # the line path's chirp sums: imported once here, not in every forked worker
    for done, (i, res) in enumerate(parallel_map(_sweep_one, jobs, workers), 1):
        results[todo_run[i]] = res
        if progress:
            progress(done, len(jobs))
    u0 = results[0.0][0]
    u = np.array([results[float(c)][0] for c in speeds])
    evals = sum(v[1] for v in results.values())
    used = results[0.0][2]
    u_plus = results[c_plus][0] if jump else None
    note = None
    if jump:
        note = (f"hysteretic (sgn Omega) damping with a constant load: u_max(c -> 0+) = "
                f"{u_plus:.6e} m differs from u_max(c = 0) = {u0:.6e} m by "
                f"{100 * (u_plus / u0 - 1):+.2f} % (at c = 0 the static load sees no loss); "
                f"normalised by {'c -> 0+' if normalize == 'limit' else 'c = 0'}")
    ref = u_plus if (normalize == "limit" and jump) else u0
    return SweepResult(speed=speeds, u_max=u, u_max_normalized=u / ref, frequency=float(load.frequency),
                       u_max_at_zero_speed=u0, method=used, evaluations=evals, normalize=normalize,
                       u_max_at_zero_speed_limit=u_plus, note=note)
