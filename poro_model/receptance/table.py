"""The stationary receptance table T(kx, Omega) of a track on a layered ground.

Every track-ground equation depends on (kx, Omega) only, so one stationary table serves every
load speed: the moving-frame response at speed c is T evaluated at Omega = omega - kx c
(:mod:`poro_model.receptance.kernels`). :class:`ReceptanceTable` computes a table with the
solver (:meth:`ReceptanceTable.compute`), writes and reads its own file format
(:meth:`~ReceptanceTable.save`, :meth:`~ReceptanceTable.load`), checks that a use lies inside
the envelope it was computed for (:meth:`~ReceptanceTable.check_envelope`) and interpolates it.

What is stored
--------------
T per unit rail point force on a grid kx >= 0, Omega >= 0 (T is even in kx and
T(kx, -Omega) = conj T(kx, Omega)). For the rail, sleeper and ballast the difference
dT = T - T_rigid from the same track on rigid ground, which has a closed form (the Sheng
algebra with A6 = 0) and carries the high-frequency behaviour (rail on pads on sleeper
masses): the table can end at its band while T_rigid goes on to any frequency. For the soil
surface at offsets y, T_soil = (F/q) A6(kx, Omega; y) (rebuilt at a query: "The ridges").

Validity envelope and grid (the stated rule)
--------------------------------------------
An envelope is a frequency band f_band [Hz] (what the wheels see, |omega| <= 2 pi f_band), a
maximum speed c_max [m/s], a maximum wheel spacing d_max [m] and the soil offsets y [m].

* kx range: K = max(1.5 omega_band / max(c_S - c_max, c_S / 4), 4 beta_P), with c_S the
  smallest shear speed of the ground and beta_P = (k_P / EI)^(1/4) the rail-on-pads
  wavenumber: beyond it the soil's waves are evanescent and the rail's bending makes
  T - T_rigid negligible (the tabulated part decays like kx^-8).
* Omega range: W = omega_band + K c_max, the largest Doppler-shifted frequency.
* Both axes extend by 1/(1 - 0.15) so that the 15 % taper of the table edges lies outside the
  envelope.
* Spacing: nodes uniform in u = x/d + 4 asinh(x/s), with d = dk = 0.1 rad/m, s = 0.01 rad/m
  in kx and d = dW = 2 pi * 1.5 Hz, s = 1e-3 rad/s in Omega by default: uniform far out, about
  9 nodes per decade near 0, where T has structure on ever smaller scales (the soil's ridges
  Omega = c kx meet at the origin, and a Biot soil passes from drained to undrained across
  Omega ~ c_v kx^2). A lightly damped ground (a layer with loss factor < LIGHT_LOSS = 0.01)
  gets half these spacings: its mode edges are sharper than any grid, and the error of the
  ridge treatment below comes from where the moving lines pass them between nodes (the seed's
  undamped 4.2 case, rail: 1.5 % at worst on the full spacing, 0.43 % on the half; damped
  grounds are within 0.3 % on the full spacing; tests/test_table_ridges.py and
  benchmarks/receptance_table.py).
* Each entry's ky integral (the ground's A6) is converged to a relative tolerance of 1e-3.

The static singularity at the origin
------------------------------------
On a half-space base the static flexibility is singular, G(kr, 0) -> C / kr (C = lim kr G, the
base's static coefficient), so A6 and with it the rail, sleeper and ballast T grow like
(C/pi) F(0, 0) ln(1/k) towards (kx, Omega) = (0, 0) (F(0, 0) the static ground force per
unit load: 1, two rails 2 per unit load on each rail), the point a constant moving load's path
Omega = -kx c runs through. The table interpolates the bounded remainder dT - F(0, 0) S with
the closed-form singular part

    S(kx, Omega) = (C/pi) K0(sqrt((l kx)^2 + (tau Omega)^2)),  l = 12/K, tau = 12/W

(K0 ~ ln(2/r) - gamma: the same logarithm in every direction; 12 puts S below 1e-5 of its
origin value at the table's edges). The heave soil rows F A_y carry F(0, 0) S too (A_y has
the same logarithm as A6), the roll quantities and rows none
(:meth:`ReceptanceTable.singular_factor`); the soil rows' origin node takes the remainder of
its kx neighbour (the static limit). Its moving-frame transform has a closed form
(:meth:`ReceptanceTable.singular_transfer`), so the kernels never sample the logarithm. The
origin node itself (kx = Omega = 0+, where A6 is infinite) takes the remainder of its Omega
neighbour. C is stored in ``grid.static_singular``; a table without it (or on a rigid base,
C = 0) has S = 0. Limitation: on a Biot half-space base C is the drained one (Omega = 0),
while along a moving path near the origin (Omega / kx^2 -> infinity) the base is undrained,
so there a smaller logarithm (the difference of the two C) stays in the remainder.

Interpolation: Catmull-Rom cubic in the mapped coordinates (u, v), with mirrored ghost nodes
(the maps are odd; T even in kx, conjugate in Omega); dT and T_soil are tapered to zero over the
last 15 % of each axis (outside the validity envelope).

The ridges of a lightly damped ground
-------------------------------------
Near a surface-wave mode of the ground, G(kr, Omega) ~ R / (kr - k_n(Omega)), so the line
flexibility A6 = (1/2 pi) int G sinc(ky L) dky has an inverse-square-root edge where kx
crosses k_n: A6 ~ a / sqrt(kx - k_n) + b (kr - k_n ~ (kx - k_n) + ky^2 / 2 k_n), as narrow as
the mode's loss (Im k_n). T, a Moebius function of A6 (the Sheng algebra, w = (alpha + beta
A6) / (gamma + delta A6) with closed-form coefficients), carries these ridges along
Omega = c_n(kx) kx; interpolating T across them missed it by up to 40 % of its peak between
nodes. The table therefore also stores A6 (and two-rail tables A_roll), and the track
quantities are rebuilt at each query point: the ground's line stiffness K = 1/A6 goes like
sqrt(kx - k_n) / a at an edge, so K^2 is linear across it (its next term ~ (kx - k_n)^(3/2));
K and K^2 are interpolated (Catmull-Rom, K, K^2 extrapolated linearly past the last node),
K = the root of the interpolated K^2 on the side of the interpolated K (near a zero, where
the two roots are close, it goes over continuously through K = 0), and T = track algebra
of A6 = 1/K in closed form: the track's own resonances (the coupled track-ground wave) are
then exact, and only the ground's edges are interpolated, in the form where they are
smooth. A passive ground has Im A6 != 0 (Omega > 0, lossy) or A6 > 0 (static), so K is
finite. Within ORIGIN_BLEND mapped cells of the origin (K -> 0 like 1/ln there) the value
blends into the interpolated nodes' dT - S. The kernels integrate the rebuilt T with a kx
step dk/8 on a lightly damped ground (dk/4 otherwise): it keeps sqrt-type cusps at the
edges, where the trapezoid rule converges like h^1.5. Measured against the direct moving-load
solution (tests/test_table_ridges.py): the soft site at 30 m/s and 10 Hz, rail from 2.15 %
to 0.30 % (default grid), 0.28 % (half), 0.030 % (quarter spacing); the seed's 4.2 case
(lightly damped: half spacing) within 0.43 % at 10-70 m/s and 0-100 Hz (1.5 % on the full
spacing).

The soil rows T_soil(y) = F A_y (two rails: heave F K0(y), roll M K1(y)) have the same edges:
near a mode A6 = S_n + s0 and A_y = c_y S_n + s_y with S_n ~ a / sqrt(kx - k_n). They are
rebuilt as T_soil = u_g rho with u_g = F A6 = w_B (roll: psi = M A_R) from the track algebra on
the interpolated K (exact at the point, like the rail) and the ratio rho = T_soil / u_g = A_y /
A6 interpolated; rho = c_y + (s_y - c_y s0) K has at most K's bounded sqrt-type edge, not the
1/sqrt peak. Its nodes are the stored soil / u_g (u_g by the algebra on the stored A6), so the
file format is unchanged. Far from the track a mode's part of A_y is ~ e^{-y gamma} / gamma
(gamma ~ sqrt(kx - k_n)), i.e. c_y = cosh(y gamma) varies on the scale 1 / (2 k_n y^2) in kx:
rho is interpolated in log form (Catmull-Rom of log rho, each tap's phase difference from the
cell's first node wrapped to (-pi, pi]; |rho| floored e^-LOG_RANGE below its largest node),
where e^{-y gamma} is linear in gamma. Nodes where u_g is below SOIL_TINY x its largest value
have no rho: points whose stencil holds one take the plain interpolation; within ORIGIN_BLEND
cells of the origin the rows blend into their interpolated nodes' T_soil - f S, as the track
quantities do. Measured on the stretch of the soft site's 30 m/s, 10 Hz line across its edges
(integral over kx 0.2-0.6 rad/m against the exact F A_y): 3 m 3.8 % (plain T_soil 23.5 %, rho
interpolated linearly 8.8 %), 7.5 m 6.1 % (28.8 %, 19.8 %); a local fit of rho or log rho
linear in K (c, d fitted on the stencil, K from its K^2) did not help (8.1 %, 4.1 % at 3 m;
20 %, 9.1 % at 7.5 m). Against the direct solution (tests/test_table_ridges.py): the soft site
(default grid) at 30 m/s, 3 and 7.5 m, 0.44 % and 2.7 % at 0 Hz, 2.3 % and 8.3 % at 5 Hz (a
ridge near a mode's cut-on, not resolved: 1.4 % and 4.4 % on a quarter spacing), 0.73 % and
2.5 % at 10 Hz (before: 22 % and 190 %, 2.4 % and 11 %, 4.5 % and 7.2 %); the seed's 4.2 case
(half spacing) at 10-70 m/s, 0-100 Hz, worst 18.5 % (3 m) and 28 % (7.5 m) (0 Hz 0.35 % and
1.5 %; before 65 % and 86 %; on a quarter spacing 16 % and 21 %): the lossless layer's many
modes each put their phase e^{i y ky0}, ky0 = sqrt(k_n^2 - kx^2), on A_y, which turns fast at
every edge in kx and in Omega near each mode's cut-on, below the grid's scales; the 1 % of the
rail is not reached there. Two further limits of the soil rows: the entries' ky integral
(tolerance 1e-3) leaves an error ~1e-4 |A6| nearly constant in kx (its truncation), large
against a far row's static value (the soft site at 7.5 m: 4e-12 against 5.5e-11 m/N); and the
remainder T_soil - f S has no limit at the origin (drained along Omega = 0, dynamic along kx =
0, undrained along a slow path: -1.8e-9, 0, -3.0e-9 m/N for the soft site's 7.5 m row): the
rows' origin node holds the kx axis's (static) value, which the fixed observers' W = 0 line
samples, and a 0 Hz moving path's node at kx = 0 takes it too (the soft site at 30 m/s, 3 and
7.5 m, 0 Hz, tolerance 1e-4: 1.0 % and 6.0 %; with tolerance 1e-3 the floor cancels part of it:
0.44 % and 2.7 %). The path's own limit on that node (the mean of its path neighbours, for w <
c h) measured 0.034 % and 1.1 %, but it parts the moving-frame rows from the FMU's
fixed-observer kernels, which sample the origin node (tests/test_fmu_physics.py, the observer
passed by a constant load: 3.2 % -> 5.3 % between the two), so it is not done.

File format (NumPy ``.npz``, no pickled objects), version 2
----------------------------------------------------------
* ``meta``, 0-d str: JSON with ``format`` = "poro-model receptance table",
  ``format_version`` = 2, ``package_version``, ``created`` (UTC ISO time), ``case_text`` (the
  case file as given), ``track`` (the track parameters), ``envelope`` (band_hz, max_speed,
  max_spacing, offsets), ``grid`` (n_kx, dk, map_k, kx_max, n_omega, domega, map_omega,
  omega_max, taper, tolerance, static_singular (C [m^2/N], optional, default 0),
  lightly_damped (bool, optional, default false: the ground has a loss factor < LIGHT_LOSS)),
  ``quantities``, ``seconds``, ``evaluations``, ``store``, ``rigid_ground`` (true: no ground
  entries, dT = 0);
* ``kx``, (n_kx,) float: kx nodes >= 0 [rad/m];
* ``omega``, (n_omega,) float: Omega nodes >= 0 [rad/s];
* ``d_rail``, ``d_sleeper``, ``d_ballast``, (n_kx, n_omega) complex: T - T_rigid per unit rail
  point force [m/N];
* ``soil``, (n_offsets, n_kx, n_omega) complex: soil surface u_z at the offsets per unit rail
  force [m/N];
* ``offsets``, (n_offsets,) float: y of the soil rows [m].
* ``a6``, (n_kx, n_omega) complex: the ground's line flexibility A6 at y = 0 [m^2/N] (new in
  version 2; absent when ``rigid_ground``); two-rail tables also ``a_roll``, the roll
  flexibility A_R [1/N] (poro_model.footprint.roll_flexibility).

Version 1 files (no ``a6``) are refused with a message to rebuild the table.

Two-rail tables (track rails = 2; meta ``quantities`` lists them): the track's heave and
roll modes separately (poro_model.track.two_rail_modes), so that any left/right transfer is
(heave +- roll)/2:

* ``d_rail``, ``d_sleeper``, ``d_ballast``: heave per unit load on each rail (q_L = q_R = 1):
  w_h, w_S, w_B, as T - T_rigid;
* ``d_rail_roll``, ``d_sleeper_roll``, ``d_ballast_roll``: roll per unit antisymmetric load
  (q_L = -q_R = 1) at the left rail's position: w_a, theta d, psi d, as T - T_rigid;
* ``soil``, (2 n_offsets, n_kx, n_omega): rows 0..n-1 the heave F K0(y), rows n..2n-1 the
  roll M K1(y) at y = +offset (the left rail's side; K1 is odd in y).

A unit force on the left rail then gives (heave + roll)/2 on the left side and
(heave - roll)/2 on the right side; soil at y: (heave(|y|) + sgn(y) roll(|y|))/2.

References
----------
Sheng, X., Jones, C. J. C., Thompson, D. J. (2004). A theoretical model for ground vibration
from trains generated by vertical track irregularities. J. Sound Vib. 272, 937-965.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..ground.layers import Ground, Rigid
from ..ground.materials import BiotMedium, ElasticMedium
from ..parallel import parallel_map
from ..track import Track, rigid_track_response, track_response, two_rail_heave, two_rail_roll
from .bessel import k0

__all__ = ["FORMAT", "FORMAT_VERSION", "TRACK_QUANTITIES", "ROLL_QUANTITIES", "TableFormatError", "TablePlan",
           "Envelope", "ReceptanceTable", "table_grid", "track_quantities", "track_transfer"]


def track_quantities(track: Track) -> tuple:
    """The stored track quantities of a table of this track (single rail: rail, sleeper,
    ballast; two rails: those (heave) and their roll counterparts)."""
    return TRACK_QUANTITIES + (ROLL_QUANTITIES if track.rails == 2 else ())


def track_transfer(track: Track, kx, omega, a6, a_roll=0.0, quantity: str | None = None) -> dict:
    """The table's track quantities at (kx, Omega) for given ground flexibilities; with two
    rails the heave (per q_L = q_R = 1) and the roll at the left rail (per q_L = -q_R = 1),
    and 'force' (F) and 'moment' (M) of the ground loads. ``quantity``: only the half (heave
    or roll) that holds it is computed (the kernels ask for one quantity at a time)."""
    if track.rails != 2:
        return track_response(track, kx, omega, a6)
    out = {}
    if quantity is None or quantity not in ROLL_QUANTITIES:
        out.update(two_rail_heave(track, kx, omega, a6))
    if quantity is None or quantity in ROLL_QUANTITIES:
        m = two_rail_roll(track, kx, omega, a_roll)
        d = 0.5 * track.rail_spacing
        out.update({"rail_roll": m["rail_roll"], "sleeper_roll": m["sleeper_roll"] * d,
                    "ballast_roll": m["ballast_roll"] * d, "moment": m["moment"]})
    return out

FORMAT = "poro-model receptance table"
FORMAT_VERSION = 2
TRACK_QUANTITIES = ("rail", "sleeper", "ballast")
ROLL_QUANTITIES = ("rail_roll", "sleeper_roll", "ballast_roll")
TAPER = 0.15
#: (a, s) of the axis maps u = x/d + a asinh(x/s): ~9 nodes per decade of kx below 0.1 rad/m
#: and ~9 per decade of Omega below dW, down to 1e-2 rad/m and 1e-3 rad/s
MAP_K = (4.0, 0.01)
MAP_W = (4.0, 1e-3)
DEFAULT_DK = 0.1                     # [rad/m]
DEFAULT_DW = 2 * math.pi * 1.5       # [rad/s]
#: a ground with a medium of smaller loss factor is lightly damped: its default spacing is
#: halved (its mode edges are sharper than any grid; see "The ridges")
LIGHT_LOSS = 0.01
#: relative tolerance of each ky integral (against 1e-4 it saves 16 % of the evaluations and
#: changes the moving rail receptance by 1.3e-5, far below the interpolation error of ~0.5 %)
DEFAULT_TOLERANCE = 1e-3


class TableFormatError(ValueError):
    """The file is not a receptance table of a supported format version."""


@dataclass(frozen=True)
class Envelope:
    """Validity envelope of a table.

    Parameters
    ----------
    band_hz : float
        Frequency band the wheels see [Hz], > 0.
    max_speed : float
        Largest load speed [m/s], >= 0.
    max_spacing : float
        Largest distance between two wheels [m], > 0.
    offsets : tuple of float
        Distances y [m] from the track centre line of the soil rows, >= 0.
    """

    band_hz: float = 250.0
    max_speed: float = 100.0
    max_spacing: float = 20.0
    offsets: tuple = field(default=(5.0, 10.0))

    def __post_init__(self) -> None:
        for name, lo in (("band_hz", 0.0), ("max_speed", None), ("max_spacing", 0.0)):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and math.isfinite(v) and (v >= 0 if lo is None else v > lo)
            if not ok:
                rel = ">= 0" if lo is None else "> 0"
                raise ValueError(f"envelope {name} = {v!r} must be a finite number {rel}")
            object.__setattr__(self, name, float(v))
        offs = tuple(float(y) for y in self.offsets)
        if any((not math.isfinite(y)) or y < 0 for y in offs):
            raise ValueError(f"envelope offsets {self.offsets!r} must be finite and >= 0")
        object.__setattr__(self, "offsets", offs)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["offsets"] = list(self.offsets)
        return d


# ----------------------------------------------------------------------------------------
# grid
# ----------------------------------------------------------------------------------------
def axis_map(x, d, a, s) -> np.ndarray:
    """Mapped coordinate u = x/d + a asinh(x/s) (odd, increasing)."""
    return np.asarray(x, float) / d + a * np.arcsinh(np.asarray(x, float) / s)


def axis_nodes(x_max, d, a, s) -> np.ndarray:
    """Nodes x_j with axis_map(x_j) = j, j = 0..N-1, N - 1 = ceil(axis_map(x_max))."""
    n = int(math.ceil(float(axis_map(x_max, d, a, s)))) + 1
    u = np.arange(n, dtype=float)
    lo, hi = np.zeros(n), np.full(n, max(x_max, d) * 2 + 1.0)
    for _ in range(200):  # bisection: robust for any (d, a, s)
        mid = 0.5 * (lo + hi)
        big = axis_map(mid, d, a, s) > u
        hi = np.where(big, mid, hi)
        lo = np.where(big, lo, mid)
    return 0.5 * (lo + hi)


def _min_shear_speed(ground: Ground) -> float:
    speeds = [m.shear_speed for m in ground.media if isinstance(m, (BiotMedium, ElasticMedium))]
    return min(speeds) if speeds else math.inf


def table_grid_size(ground: Ground, track: Track, envelope: Envelope, dk=None, dw=None) -> tuple[int, int]:
    """(n_kx, n_omega) of :func:`table_grid`, without making the axes (to cap a table's size)."""
    K, W, dk, dw = _grid_extent(ground, track, envelope, dk, dw)
    return (int(math.ceil(float(axis_map(K, dk, *MAP_K)))) + 1,
            int(math.ceil(float(axis_map(W, dw, *MAP_W)))) + 1)


def table_grid(ground: Ground, track: Track, envelope: Envelope, dk=None, dw=None) -> tuple[np.ndarray, np.ndarray]:
    """The table's axes (kx [rad/m], omega [rad/s]) and spacings for an envelope (the rule in
    the module docstring)."""
    K, W, dk, dw = _grid_extent(ground, track, envelope, dk, dw)
    return axis_nodes(K, dk, *MAP_K), axis_nodes(W, dw, *MAP_W), (dk, dw)


def _grid_extent(ground, track, envelope, dk, dw):
    wb = 2 * math.pi * envelope.band_hz
    cs = _min_shear_speed(ground)
    cmax = envelope.max_speed
    beta_p = (track.pad_stiffness / track.EI) ** 0.25
    K = 4 * beta_p
    if math.isfinite(cs):
        K = max(K, 1.5 * wb / max(cs - cmax, cs / 4))
    W = wb + K * cmax
    K /= (1 - TAPER)
    W /= (1 - TAPER)
    refine = 0.5 if lightly_damped(ground) else 1.0
    dk = float(dk) if dk else DEFAULT_DK * refine
    dw = float(dw) if dw else DEFAULT_DW * refine
    return K, W, dk, dw


def lightly_damped(ground: Ground) -> bool:
    """True if a layer's medium (Biot or elastic; a half-space alone: its own) has a loss
    factor below LIGHT_LOSS: the layers carry the surface-wave modes whose edges are the
    ridges (the default case's lossless stiff base does not make its modes undamped)."""
    media = [lay.medium for lay in ground.layers] or [ground.base]
    return any(m.loss_factor < LIGHT_LOSS for m in media if isinstance(m, (BiotMedium, ElasticMedium)))


def _catmull_rom(s):
    s2, s3 = s * s, s * s * s
    return ((-s3 + 2 * s2 - s) / 2, (3 * s3 - 5 * s2 + 2) / 2, (-3 * s3 + 4 * s2 + s) / 2, (s3 - s2) / 2)


def _taper(n):
    """1 on the first 85 % of n nodes, raised cosine to 0 at the last node."""
    x = np.arange(n) / max(n - 1, 1)
    w = np.ones(n)
    edge = x > 1 - TAPER
    w[edge] = 0.5 * (1 + np.cos(np.pi * (x[edge] - (1 - TAPER)) / TAPER))
    return w


def _taper_at(u, n):
    """The taper of :func:`_taper` at the mapped coordinate u (node index) of an n-node axis."""
    x = np.asarray(u, float) / max(n - 1, 1)
    t = np.clip((x - (1 - TAPER)) / TAPER, 0.0, 1.0)
    return 0.5 * (1 + np.cos(np.pi * t))


#: mapped radius (in cells) of the origin region where interp_regular blends from the
#: reconstruction into the interpolated nodes' dT - S (weight 1 below 1, 0 beyond ORIGIN_BLEND)
ORIGIN_BLEND = 3.0


#: |u_g| below SOIL_TINY x its largest node value: no ratio rho = T_soil / u_g at that node (the
#: soil row is interpolated as T_soil - f S near it; see "The ridges")
SOIL_TINY = 1e-12
#: the soil rows' |rho| is floored e^-LOG_RANGE below its largest node value (its log spline
#: then has no -inf; e^-30 = 1e-13)
LOG_RANGE = 30.0


#: |cos| between the root of K^2 and the interpolated K above which the root is taken as is
ROOT_SWITCH = 4.0


def _stiffness(k, k2):
    """The line stiffness K = 1/A from the interpolants of K and of K^2: the root of K^2
    nearest the interpolated K (K^2 is linear across a mode's edge, where K ~ sqrt(kx - k_n))."""
    r = np.sqrt(np.asarray(k2, complex))
    # cos of the angle between r and K; where they are near perpendicular (K's interpolation
    # error ~ |r|, next to a zero) the sign goes over continuously through K = 0 (T is a
    # smooth function of K there), instead of jumping between the two roots
    cos = (r.real * k.real + r.imag * k.imag) / np.maximum(np.abs(r) * np.abs(k), 1e-300)
    return r * np.clip(ROOT_SWITCH * cos, -1.0, 1.0)


def _origin_weight(u, v):
    r = np.hypot(u, v)
    t = np.clip((r - 1.0) / (ORIGIN_BLEND - 1.0), 0.0, 1.0)
    return 0.5 * (1 + np.cos(np.pi * t))


def _padded(a, extend: bool = False):
    """Two ghost nodes on each side: mirrored (even in kx, conj in Omega) low; zeros high, or
    (``extend``) the linear extrapolation of the last two nodes."""
    nk, nw = a.shape
    p = np.zeros((nk + 4, nw + 4), complex)
    p[2:-2, 2:-2] = a
    if extend and nk > 1 and nw > 1:
        p[-2, 2:-2], p[-1, 2:-2] = 2 * a[-1] - a[-2], 3 * a[-1] - 2 * a[-2]
        p[2:-2, -2], p[2:-2, -1] = 2 * a[:, -1] - a[:, -2], 3 * a[:, -1] - 2 * a[:, -2]
        p[-2:, -2:] = p[-2:, -3:-2] + (p[-2:, -3:-2] - p[-2:, -4:-3]) * np.array([1.0, 2.0])
        p[1], p[0] = p[3], p[4]
    else:
        p[1, 2:-2], p[0, 2:-2] = a[1], a[2]
    p[:, 1] = np.conj(p[:, 3])
    p[:, 0] = np.conj(p[:, 4])
    return p


#: l K and tau W of the singular part S (see the module docstring)
SINGULAR_DECAY = 12.0


def static_singular_coefficient(ground: Ground) -> float:
    """C = lim_{kr -> 0} kr G(kr, 0) [m^2/N] of a ground on a half-space (0 on a rigid base, where G(0, 0) is finite).

    Sampled at kr = 1e-9 / max(depth, 1 m): the next term of G = C/kr + D + ... changes it by
    D kr / C ~ kr depth ~ 1e-9 (the static modal basis is exact at small kr).
    """
    from ..ground.stiffness import surface_flexibility

    if isinstance(ground.base, Rigid):
        return 0.0
    kr = 1e-9 / max(ground.depth, 1.0)
    return float(np.real(kr * surface_flexibility(ground, np.array([kr]), np.array([0.0]))[0]))


def _a6_chunk(args):
    """Worker: A6 at y = 0 and at each offset for a chunk of (kx, Omega) nodes; with
    ``roll`` also A_R and K1 at each offset (rows 1 + n .. 2 + 2n).

    One FlexibilityStore serves the chunk: G(kr, Omega) is sampled once per Omega of the
    chunk and interpolated for every kx node and every offset (``store``: False for the
    direct path)."""
    from ..footprint import _ky_max, roll_flexibility, roll_line_flexibility
    from ..ground.flexibility_store import FlexibilityStore
    from ..transforms import _half_pi_truncation, _truncation_number, line_flexibility

    ground, kx, om, L, offsets, tol, store, roll = args
    if store:   # kr range: the heave integrals' ky range, and the roll integrals' (twice it)
        kym = _ky_max(L, tol) if roll else _half_pi_truncation(_truncation_number(tol), L)
        store = FlexibilityStore(ground, 1.001 * math.hypot(float(np.max(np.abs(kx))), kym), tol,
                                 size_scale=L)
    out = []
    evals = 0
    for y in (0.0,) + tuple(offsets):
        v, info = line_flexibility(ground, kx, om, L, y, tolerance=tol, store=store)
        out.append(v)
        evals += info["evaluations"]
    if roll:
        flex = store if store else None     # the roll weights integrate the same G(kr, Omega)
        ev0 = store.evaluations if store else 0
        rolls = [roll_flexibility(ground, kx, om, L, tolerance=tol, flexibility=flex)]
        rolls += [roll_line_flexibility(ground, kx, om, L, y, tolerance=tol, flexibility=flex)
                  for y in offsets]
        out += [v for v, _ in rolls]
        evals += store.evaluations - ev0 if store else sum(info["evaluations"] for _, info in rolls)
    return np.array(out), evals


# ----------------------------------------------------------------------------------------
# the table
# ----------------------------------------------------------------------------------------
class _TableAxes:
    """What a table and its plan share: the axes' ends ``kx_max``, ``omega_max`` and the
    envelope checks ``check_envelope`` / ``offset_index`` (from ``kx``, ``omega``, ``envelope``,
    ``offsets``)."""

    kx: np.ndarray
    omega: np.ndarray
    envelope: Envelope
    offsets: np.ndarray

    @property
    def kx_max(self) -> float:
        return float(self.kx[-1])

    @property
    def omega_max(self) -> float:
        return float(self.omega[-1])

    def check_envelope(self, *, speed: float | None = None, spacing: float | None = None,
                       offsets=()) -> None:
        """Raise ValueError naming what lies outside the envelope the table was computed for."""
        env = self.envelope
        if speed is not None and not (0 <= speed <= env.max_speed * (1 + 1e-9)):
            raise ValueError(f"speed = {speed:g} m/s is outside the table's envelope "
                             f"[0, {env.max_speed:g}] m/s")
        if spacing is not None and spacing > env.max_spacing * (1 + 1e-9):
            raise ValueError(f"wheel spacing {spacing:g} m exceeds the table's envelope "
                             f"max_spacing = {env.max_spacing:g} m")
        for y in offsets:
            self.offset_index(y)

    def offset_index(self, y: float) -> int:
        """Index of the soil row at |y| [m]; ValueError if the table has no such offset."""
        y = abs(float(y))
        offs = self.offsets
        if offs.size == 0 or np.min(np.abs(offs - y)) > 1e-9 * max(1.0, y):
            raise ValueError(f"observer offset |y| = {y:g} m is not among the table's offsets "
                             f"{offs.tolist()} (build the table with --offsets including it)")
        return int(np.argmin(np.abs(offs - y)))


@dataclass(frozen=True, eq=False)
class TablePlan(_TableAxes):
    """What a table will be, known before it is computed (:meth:`ReceptanceTable.plan`): the
    ``track``, ``envelope``, axes ``kx`` [rad/m] and ``omega`` [rad/s] with their spacings
    ``dk``, ``dw`` and whether the ground is rigid; so the sizes of what is built from the
    table (e.g. a variable-speed Green's function) are checked before the table's minutes."""

    track: Track
    envelope: Envelope
    kx: np.ndarray
    omega: np.ndarray
    dk: float
    dw: float
    rigid_ground: bool

    @property
    def offsets(self) -> np.ndarray:
        return np.asarray(self.envelope.offsets, float)


class ReceptanceTable(_TableAxes):
    """A receptance table: ``kx`` [rad/m] and ``omega`` [rad/s] axes, the rail, sleeper and
    ballast differences ``delta`` (dict of (n_kx, n_omega) arrays) [m/N], the ``soil`` rows
    (n_offsets, n_kx, n_omega) [m/N] at ``offsets`` [m], and ``meta`` (provenance, envelope,
    grid). Calling it interpolates T (see :meth:`__call__`)."""

    def __init__(self, meta: dict, kx, omega, delta: dict, soil, offsets, ground: dict | None = None):
        self.meta = meta
        self.kx = np.asarray(kx, float)
        self.omega = np.asarray(omega, float)
        self.offsets = np.asarray(offsets, float)
        try:
            self.track = Track(**meta["track"])
        except (KeyError, TypeError, ValueError) as exc:
            raise TableFormatError(f"table meta is incomplete or invalid ({exc})") from None
        self.quantities = track_quantities(self.track)
        self.delta = {q: np.asarray(delta[q]) for q in self.quantities}
        self.soil = np.asarray(soil)
        shape = (self.kx.size, self.omega.size)
        for q, a in self.delta.items():
            if a.shape != shape:
                raise TableFormatError(f"table d_{q} has shape {a.shape}, expected {shape}")
        rows = self.offsets.size * self.track.rails
        if self.soil.shape != (rows,) + shape:
            raise TableFormatError(f"table soil has shape {self.soil.shape}, expected "
                                   f"{(rows,) + shape}")
        try:
            self.envelope = Envelope(**meta["envelope"])
            g = meta["grid"]
            self.dk = float(g["dk"])
            self.dw = float(g["domega"])
            self.map_k = (self.dk, *g.get("map_k", [0.0, 1.0]))
            self.map_w = (self.dw, *g.get("map_omega", [0.0, 1.0]))
            self.static_singular = float(g.get("static_singular", 0.0))
            self.lightly_damped = bool(g.get("lightly_damped", False))
        except (KeyError, TypeError, ValueError) as exc:
            raise TableFormatError(f"table meta is incomplete or invalid ({exc})") from None
        if not math.isfinite(self.static_singular):
            raise TableFormatError("table grid.static_singular must be finite")
        taper = _taper(self.kx.size)[:, None] * _taper(self.omega.size)[None, :]
        # the logarithmic part at the origin is the heave quantities' and rows' F(0, 0) S: the
        # static ground force F(0, 0) (1 per unit rail force; two rails 2 per unit load on each
        # rail) on A6 ~ (C/pi) ln(1/k) (A_y alike); the roll quantities and rows are bounded
        f0 = float(np.real(track_transfer(self.track, 0.0, 0.0, 1.0)["force"]))
        self._heave_singular = f0
        self._pad = {q: _padded((self._regular_nodes(self.delta[q], self._heave_singular) if q in TRACK_QUANTITIES
                                 else self.delta[q]) * taper) for q in self.quantities}
        n_off = self.offsets.size
        self._soil_singular = [f0 if r < n_off else 0.0 for r in range(self.soil.shape[0])]
        self._pad_soil = [_padded(self._regular_nodes(s, f, along_kx=True) * taper)
                          for s, f in zip(self.soil, self._soil_singular)]
        self.ground = self._ground_entries(ground, shape)
        # the ground's line stiffnesses 1/A (no ridges: see "The ridges"), extrapolated past the edge
        self._pad_stiff = {n: (_padded(1.0 / a, extend=True), _padded(1.0 / a ** 2, extend=True))
                           for n, a in self.ground.items()}
        self._pad_ratio, self._pad_bad = self._soil_ratios()

    def _ground_entries(self, ground, shape) -> dict:
        """The ground line flexibilities ('a6', two rails also 'a_roll'), checked; {} when
        absent (a rigid ground, where dT = 0, or a table made without them: then dT itself is
        interpolated)."""
        if not ground:
            return {}
        names = ("a6", "a_roll") if self.track.rails == 2 else ("a6",)
        out = {}
        for n in names:
            a = np.asarray(ground.get(n) if n in ground else np.zeros(0))
            if a.shape != shape:
                raise TableFormatError(f"table ground entry {n!r} has shape {a.shape}, expected {shape}")
            if a.dtype.kind not in "fc" or not np.all(np.isfinite(a) & (a != 0)):
                raise TableFormatError(f"table ground entry {n!r} must be finite and nonzero")
            out[n] = a.astype(complex)
        return out

    def _soil_ratios(self) -> tuple[list, list]:
        """The soil rows' log ratios log rho = log(T_soil / u_g) at the nodes (see "The ridges"),
        padded (linear extrapolation past the edge, like the stiffnesses; the phase is the
        principal one, the query wraps its differences), and the padded marks of the nodes
        where u_g is too small to divide by (None for a row without one); ([], []) without
        ground entries. u_g: the ground's displacement under the track (the ballast base)
        w_B = F A6 for the heave rows, its rotation psi = M A_R for the roll rows, by the track
        algebra on the stored A6, A_R (so rho = A_y / A6, K1(y) / A_R to rounding)."""
        if not self.ground or self.soil.shape[0] == 0:
            return [], []
        K, W = np.meshgrid(self.kx, self.omega, indexing="ij")
        full = track_transfer(self.track, K, W, self.ground["a6"], self.ground.get("a_roll", 0.0))
        n_off = self.offsets.size
        logs, bad = [], []
        for r, s in enumerate(self.soil):
            ug = full["ballast"] if r < n_off else full["ballast_roll"] / (0.5 * self.track.rail_spacing)
            fin = np.isfinite(ug)
            tiny = ~fin | (np.abs(ug) <= SOIL_TINY * np.max(np.abs(ug[fin]), initial=0.0))
            rho = np.where(tiny, 1.0, s / np.where(tiny, 1.0, ug))
            # |rho| floored LOG_RANGE below its largest value (a zero node: no -inf in the spline)
            mag = np.maximum(np.abs(rho), np.exp(-LOG_RANGE) * np.max(np.abs(rho)))
            logs.append(_padded(np.log(mag) + 1j * np.angle(rho), extend=True))
            bad.append(_padded(tiny.astype(complex)).real != 0 if np.any(tiny) else None)
        return logs, bad

    # ---- computing -----------------------------------------------------------------------
    @staticmethod
    def plan(ground: Ground, track: Track, envelope: Envelope | None = None, dk=None, dw=None) -> TablePlan:
        """The :class:`TablePlan` of the table :meth:`compute` makes with these arguments."""
        env = envelope if envelope is not None else Envelope()
        kx, om, (dk, dw) = table_grid(ground, track, env, dk, dw)
        return TablePlan(track, env, kx, om, dk, dw, isinstance(ground.base, Rigid) and not ground.layers)

    @classmethod
    def compute(cls, ground: Ground, track: Track, envelope: Envelope | None = None, *,
                dk=None, dw=None, tolerance: float = DEFAULT_TOLERANCE, workers: int | None = None,
                case_text: str | None = None, progress=None, store: bool = True) -> "ReceptanceTable":
        """Compute a table with the solver.

        Parameters
        ----------
        ground, track : the case's ground and track
        envelope : Envelope (default: 250 Hz, 100 m/s, 20 m, offsets 5 and 10 m)
        dk, dw : table spacing [rad/m], [rad/s] (default: the stated rule)
        tolerance : relative tolerance of each ky integral
        workers : processes (default: all cores)
        case_text : the case file as given (stored as provenance)
        progress : called as progress(done, total) after each chunk of nodes
        store : take G(kr, Omega) from a FlexibilityStore, sampled once per Omega column
            (default; False: every node's ky integral evaluates G directly, the old path)
        """
        from .. import __version__
        from ..response import check_losses

        env = envelope if envelope is not None else Envelope()
        check_losses(ground, env.band_hz, env.max_speed)  # a lossless ground: fail at once
        t0 = time.perf_counter()
        plan = cls.plan(ground, track, env, dk, dw)
        kx, om, dk, dw = plan.kx, plan.omega, plan.dk, plan.dw
        K, W = np.meshgrid(kx, om, indexing="ij")
        kf, wf = K.ravel(), W.ravel()
        offsets = env.offsets
        roll = track.rails == 2
        a6 = np.zeros(((1 + len(offsets)) * (2 if roll else 1), kf.size), complex)
        evals = 0
        if not plan.rigid_ground:
            n_chunks = max(1, min(4 * (workers or os.cpu_count() or 1), kf.size // 256, om.size))
            # whole Omega columns per chunk (one store column serves all kx of a column),
            # interleaved so that chunks have similar cost (high Omega costs more)
            cols = np.arange(kf.size).reshape(K.shape)
            parts = [cols[:, i::n_chunks].ravel() for i in range(n_chunks)]
            jobs = [(ground, kf[p], wf[p], track.ballast_half_width, offsets, tolerance, store, roll)
                    for p in parts]
            for done, (i, (vals, ev)) in enumerate(parallel_map(_a6_chunk, jobs, workers), 1):
                a6[:, parts[i]] = vals
                evals += ev
                if progress:
                    progress(done, len(parts))
        n_off = len(offsets)
        full = track_transfer(track, kf, wf, a6[0], a6[1 + n_off] if roll else 0.0)
        rigid = track_transfer(track, kf, wf, 0.0, 0.0)
        shape = K.shape
        rigid_ground = plan.rigid_ground
        meta_store = {"store": bool(store), "rigid_ground": rigid_ground}
        delta = {q: (full[q] - rigid[q]).reshape(shape) for q in track_quantities(track)}
        rows = [(full["force"] * a6[1 + j]).reshape(shape) for j in range(n_off)]
        if roll:
            rows += [(full["moment"] * a6[2 + n_off + j]).reshape(shape) for j in range(n_off)]
        soil = np.stack(rows) if rows else np.zeros((0,) + shape, complex)
        meta = {
            "format": FORMAT, "format_version": FORMAT_VERSION, "package_version": __version__,
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "case_text": case_text, "track": track.as_dict(), "envelope": env.as_dict(),
            "grid": {"n_kx": int(kx.size), "dk": dk, "map_k": list(MAP_K), "kx_max": float(kx[-1]),
                     "n_omega": int(om.size), "domega": dw, "map_omega": list(MAP_W),
                     "omega_max": float(om[-1]), "taper": TAPER, "tolerance": tolerance,
                     "static_singular": static_singular_coefficient(ground),
                     "lightly_damped": lightly_damped(ground)},
            "quantities": {"rail": "w_R per unit rail point force [m/N], stored as T - T_rigid",
                           "sleeper": "w_S, same", "ballast": "w_B, same",
                           "soil": "soil surface u_z at offsets y per unit rail force [m/N]"}
            if not roll else {
                "rail": "heave w_h per unit force on each rail [m/N], stored as T - T_rigid",
                "sleeper": "heave w_S, same", "ballast": "heave w_B, same",
                "rail_roll": "roll w_a per unit antisymmetric force (q_L = -q_R = 1) [m/N], "
                             "T - T_rigid", "sleeper_roll": "roll theta d, same",
                "ballast_roll": "roll psi d, same",
                "soil": "rows 0..n-1: heave F K0(y); rows n..2n-1: roll M K1(y) at y = +offset [m/N]"},
            "seconds": time.perf_counter() - t0, "evaluations": int(evals), **meta_store,
        }
        flex = None if rigid_ground else {"a6": a6[0].reshape(shape)}
        if roll and flex:
            flex["a_roll"] = a6[1 + n_off].reshape(shape)
        return cls(meta, kx, om, delta, soil, np.asarray(offsets, float), flex)

    # ---- file ------------------------------------------------------------------------------
    def save(self, path) -> str:
        """Write the table atomically (a temporary file beside ``path``, then renamed)."""
        path = os.fspath(path)
        tmp = path + ".part.npz"
        arrays = {"meta": np.array(json.dumps(self.meta)), "kx": self.kx, "omega": self.omega,
                  "soil": self.soil, "offsets": self.offsets}
        for q in self.quantities:
            arrays["d_" + q] = self.delta[q]
        for n, a in self.ground.items():
            arrays[n] = a
        try:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays)
            os.replace(tmp, path)
        finally:
            Path(tmp).unlink(missing_ok=True)
        return path

    @classmethod
    def load(cls, path) -> "ReceptanceTable":
        """Read a table file; checks its format, version, entries and shapes."""
        try:
            z = np.load(path, allow_pickle=False)
        except Exception as exc:  # noqa: BLE001 - any unreadable file is a format error
            raise TableFormatError(f"{path}: not a readable table file ({exc})") from None
        try:
            with z:
                if "meta" not in z.files:
                    raise TableFormatError(f"{path}: no 'meta' entry: not a {FORMAT}")
                meta = json.loads(str(z["meta"]))
                if not isinstance(meta, dict) or meta.get("format") != FORMAT:
                    got = meta.get("format") if isinstance(meta, dict) else meta
                    raise TableFormatError(f"{path}: format {got!r} is not {FORMAT!r}")
                if meta.get("format_version") == 1:
                    raise TableFormatError(f"{path}: format_version 1 (no ground line flexibility "
                                           f"for the ridge treatment): rebuild the table with "
                                           f"'poro-model table'")
                if meta.get("format_version") != FORMAT_VERSION:
                    raise TableFormatError(f"{path}: format_version {meta.get('format_version')!r} "
                                           f"is not supported (this reader: {FORMAT_VERSION})")
                try:
                    quantities = track_quantities(Track(**meta["track"]))
                except (KeyError, TypeError, ValueError) as exc:
                    raise TableFormatError(f"{path}: table meta is incomplete or invalid ({exc})") from None
                rigid = bool(meta.get("rigid_ground", False))
                ground_names = [] if rigid else ["a6"] + (["a_roll"] if "rail_roll" in quantities else [])
                names = ["kx", "omega", "soil", "offsets"] + ["d_" + q for q in quantities] + ground_names
                missing = [n for n in names if n not in z.files]
                if missing:
                    raise TableFormatError(f"{path}: missing entries {', '.join(missing)}")
                arrays = {n: z[n] for n in names}
        except TableFormatError:
            raise
        except Exception as exc:  # noqa: BLE001 - corrupt zip members, bad JSON, object arrays
            raise TableFormatError(f"{path}: corrupt table file ({type(exc).__name__}: {exc})") from None
        for n, a in arrays.items():
            if a.dtype.kind not in "fc" or not np.all(np.isfinite(a)):
                raise TableFormatError(f"{path}: entry {n!r} must hold finite numbers")
        delta = {q: arrays["d_" + q] for q in quantities}
        ground = {n: arrays[n] for n in ground_names}
        try:
            return cls(meta, arrays["kx"], arrays["omega"], delta, arrays["soil"], arrays["offsets"], ground)
        except TableFormatError as exc:
            raise TableFormatError(f"{path}: {exc}") from None

    # ---- the static singular part -----------------------------------------------------------
    @property
    def singular_scales(self) -> tuple:
        """(l [m], tau [s]) of S(kx, Omega) = (C/pi) K0(sqrt((l kx)^2 + (tau Omega)^2))."""
        return SINGULAR_DECAY / self.kx_max, SINGULAR_DECAY / self.omega_max

    def singular(self, kx, omega, floor: bool = True) -> np.ndarray:
        """S(kx, Omega) [m/N], the logarithmic part of dT at the origin (0 without C).

        With ``floor`` (for :meth:`interp`) r is floored at l kx_1 (the first kx node), so a
        caller summing T over a grid through the origin gets a finite value of the size of its
        neighbours there; the moving-frame kernels never sample S (they use its closed-form
        transform, of the exact S)."""
        kx, omega = np.broadcast_arrays(np.asarray(kx, float), np.asarray(omega, float))
        if self.static_singular == 0.0:
            return np.zeros(kx.shape)
        l, tau = self.singular_scales
        r = np.hypot(l * kx, tau * omega)
        if floor:
            r = np.maximum(r, l * (self.kx[1] if self.kx.size > 1 else self.kx_max))
        with np.errstate(divide="ignore"):
            return self.static_singular / math.pi * k0(r)

    def singular_transfer(self, speed, omegas, distances) -> np.ndarray:
        """(1/2 pi) int S(kx, w - kx c) e^{i kx d} dkx in closed form, (n_w, n_d) [m/N].

        Along the path, (l kx)^2 + tau^2 (w - kx c)^2 = A ((kx - k0)^2 + b^2) with
        A = l^2 + tau^2 c^2, k0 = tau^2 c w / A, b = tau l |w| / A, and
        int K0(sqrt(A) sqrt(t^2 + b^2)) e^{i d t} dt = pi exp(-b R) / R, R = sqrt(A + d^2)
        (the cosine transform of K0(sqrt(t^2 + b^2)), scaled; checked by quadrature in the
        tests), so the transfer is
        (C / 2 pi) e^{i k0 d} exp(-b R) / R.
        """
        w = np.asarray(omegas, float)[:, None]
        d = np.asarray(distances, float)[None, :]
        if self.static_singular == 0.0:
            return np.zeros(np.broadcast(w, d).shape, complex)
        l, tau = self.singular_scales
        A = l * l + (tau * speed) ** 2
        k0 = tau * tau * speed * w / A
        b = tau * l * np.abs(w) / A
        R = np.sqrt(A + d * d)
        return self.static_singular / (2 * math.pi) * np.exp(1j * k0 * d - b * R) / R

    def _regular_nodes(self, a, factor: float = 1.0, along_kx: bool = False):
        """a - factor S at the nodes; the origin node (A6 infinite) takes its Omega neighbour's
        (``along_kx``: its kx neighbour's, the static limit)."""
        if self.static_singular == 0.0 or factor == 0.0:
            return a
        K, W = np.meshgrid(self.kx, self.omega, indexing="ij")
        with np.errstate(invalid="ignore"):
            r = a - factor * self.singular(K, W, floor=False)   # the exact S, as its transform
        if along_kx and r.shape[0] > 1:
            r[0, 0] = r[1, 0]
        elif r.shape[1] > 1:
            r[0, 0] = r[0, 1]
        return r

    # ---- evaluation ------------------------------------------------------------------------
    def _weights(self, kx, omega):
        """Catmull-Rom cells and weights at (|kx|, |Omega|): (i, j, wu, wv), the mask of points
        inside the table and the mapped coordinates (u, v)."""
        u = axis_map(np.abs(np.asarray(kx, float)), *self.map_k)
        v = axis_map(np.abs(np.asarray(omega, float)), *self.map_w)
        nk, nw = self.kx.size, self.omega.size
        inside = (u <= nk - 1) & (v <= nw - 1)
        u = np.where(inside, u, 0.0)
        v = np.where(inside, v, 0.0)
        i = np.minimum(np.floor(u).astype(int), nk - 2)
        j = np.minimum(np.floor(v).astype(int), nw - 2)
        return (i, j, _catmull_rom(u - i), _catmull_rom(v - j)), inside, u, v

    @staticmethod
    def _spline(pad, weights):
        """The Catmull-Rom sum of a padded node array (flat gathers: one index per tap)."""
        i, j, wu, wv = weights
        flat = pad.ravel()
        base = i * pad.shape[1] + j
        out = 0
        for p in range(4):
            for r in range(4):
                out = out + (wu[p] * wv[r]) * flat.take(base + ((1 + p) * pad.shape[1] + 1 + r))
        return out

    def singular_factor(self, q) -> float:
        """The multiple f of S in quantity q (interp = interp_regular + f S): the static
        ground force F(0, 0) for 'rail', 'sleeper', 'ballast' and a heave soil row (1; two rails
        2 per unit load on each rail); 0 for the roll quantities and rows (bounded)."""
        if isinstance(q, (int, np.integer)):
            return self._soil_singular[int(q)]
        return self._heave_singular if q in TRACK_QUANTITIES else 0.0

    def interp_regular(self, q, kx, omega) -> np.ndarray:
        """The interpolated bounded part: dT - f S for 'rail', 'sleeper', 'ballast'; T_soil - f S
        for a soil row (int; f = :meth:`singular_factor`). Zero outside the table.

        Track quantities of a table with its ground entries: the track algebra in closed form
        on the interpolated line stiffness 1/A6 (see "The ridges"), tapered like the nodes;
        soil rows: the ground displacement u_g of that algebra times the interpolated ratio
        rho = T_soil / u_g. Within ORIGIN_BLEND mapped cells of the origin both blend into the
        interpolated nodes' bounded part (1/A6 -> 0 there, like 1/ln)."""
        soil = isinstance(q, (int, np.integer))
        pad = self._pad_soil[int(q)] if soil else self._pad[q]
        kx, omega = np.broadcast_arrays(np.asarray(kx, float), np.asarray(omega, float))
        neg = omega < 0
        weights, inside, u, v = self._weights(kx, omega)
        if self.ground and (not soil or self._pad_ratio):
            out = (self._soil_rebuilt(int(q), kx, omega, weights, u, v) if soil
                   else self._reconstructed(q, kx, omega, weights, u, v))
            b = np.where(inside, _origin_weight(u, v), 0.0)
            if np.any(b > 0):
                out = b * self._spline(pad, weights) + (1.0 - b) * out
        else:
            out = self._spline(pad, weights)
        out = np.where(inside, out, 0.0)
        return np.where(neg, np.conj(out), out)

    def _rebuilt(self, q, kx, om, weights):
        """T of a track quantity by the track algebra on the interpolated ground stiffness, at
        (kx, Omega) >= 0 (untapered)."""
        need = "a_roll" if q in ROLL_QUANTITIES else "a6"     # the half of the algebra that holds q
        pk, pk2 = self._pad_stiff[need]
        a = 1.0 / _stiffness(self._spline(pk, weights), self._spline(pk2, weights))
        return track_transfer(self.track, kx, om, a if need == "a6" else 0.0,
                              a if need == "a_roll" else 0.0, q)[q]

    def _reconstructed(self, q, kx, omega, weights, u, v):
        """dT - F(0, 0) S of a track quantity from the interpolated ground stiffnesses, at
        (|kx|, |Omega|)."""
        kx = np.abs(kx)
        om = np.abs(omega)
        full = self._rebuilt(q, kx, om, weights)
        d = (full - self.rigid(q, kx, om)) * _taper_at(u, self.kx.size) * _taper_at(v, self.omega.size)
        if q in TRACK_QUANTITIES:
            d = d - self._heave_singular * self.singular(kx, om)
        return d

    def _soil_rebuilt(self, r, kx, omega, weights, u, v):
        """T_soil - f S of soil row r as u_g rho (see "The ridges"), at (|kx|, |Omega|): u_g by
        the track algebra on the interpolated ground stiffness (exact at the point, ridges and
        all), log rho interpolated (:meth:`_log_spline`); at points whose stencil holds a node
        without rho (u_g ~ 0 there), the interpolated T_soil - f S."""
        kx = np.abs(kx)
        om = np.abs(omega)
        if r < self.offsets.size:
            ug = self._rebuilt("ballast", kx, om, weights)                     # w_B = F A6
        else:
            ug = self._rebuilt("ballast_roll", kx, om, weights) / (0.5 * self.track.rail_spacing)  # psi
        out = ug * np.exp(self._log_spline(self._pad_ratio[r], weights))
        out = out * _taper_at(u, self.kx.size) * _taper_at(v, self.omega.size)
        f = self._soil_singular[r]
        if f:
            out = out - f * self.singular(kx, om)
        bad = self._pad_bad[r]
        if bad is not None:
            i, j, wu, wv = weights
            near = self._spline(bad.astype(float), (i, j, tuple(np.abs(w) for w in wu),
                                                   tuple(np.abs(w) for w in wv)))
            out = np.where(near > 0, self._spline(self._pad_soil[r], weights), out)
        return out

    @staticmethod
    def _log_spline(pad, weights):
        """The Catmull-Rom sum of a padded array of logarithms, taken relative to the cell's
        first node with each difference's phase wrapped to (-pi, pi] (the nodes hold principal
        phases; the phase may turn by up to pi between a stencil's nodes)."""
        i, j, wu, wv = weights
        flat = pad.ravel()
        n = pad.shape[1]
        base = i * n + j
        ref = flat.take(base + (2 * n + 2))
        out = ref
        for p in range(4):
            for q in range(4):
                d = flat.take(base + ((1 + p) * n + 1 + q)) - ref
                d = d.real + 1j * (np.mod(d.imag + math.pi, 2 * math.pi) - math.pi)
                out = out + (wu[p] * wv[q]) * d
        return out

    def interp(self, q, kx, omega) -> np.ndarray:
        """The tabulated part of quantity ``q`` at (kx, Omega): dT for 'rail', 'sleeper',
        'ballast' (the interpolated remainder plus S); T_soil for a soil row (int; the heave
        rows' remainder plus F(0, 0) S)."""
        out = self.interp_regular(q, kx, omega)
        f = self.singular_factor(q)
        return out + f * self.singular(kx, omega) if f else out

    def rigid(self, q, kx, omega) -> np.ndarray:
        """T_rigid: the track on rigid ground (closed form) for q in the table's quantities."""
        if self.track.rails == 1:
            return rigid_track_response(self.track, kx, omega, q)
        return track_transfer(self.track, kx, omega, 0.0, 0.0, q)[q]

    def soil_row(self, j: int, roll: bool = False) -> int:
        """Soil row of offset index j: the heave row, or (two rails, ``roll``) the roll row."""
        if roll and self.track.rails != 2:
            raise ValueError("a single-rail table has no roll rows")
        return int(j) + (self.offsets.size if roll else 0)

    def __call__(self, q, kx, omega):
        """T(kx, Omega) of quantity q: one of ``quantities`` or a soil row (int)."""
        if isinstance(q, (int, np.integer)):
            return self.interp(q, kx, omega)
        return self.rigid(q, kx, omega) + self.interp(q, kx, omega)


    @property
    def rigid_ground(self) -> bool:
        """True for a track on a rigid ground (no ground line flexibility stored)."""
        return not self.ground
