"""The fixed-frame space-time Green's function g(xi, tau) of the track-ground system, from a
stationary :class:`~poro_model.receptance.table.ReceptanceTable`.

Definition
----------
g_q(xi, l): quantity q (rail, ballast, or the soil surface at a table offset y) at the end of
step l, i.e. at t = (l + 1) dt, at the point xi ahead (along the track) of a unit rail force
held during step 0, [0, dt], at x = 0. It is the zero-order-hold (ZOH) pulse of one FMU step,
the same pulse as the fixed-speed kernels, so that for a constant speed c

    k_c(d, l) = g(d + c (l + 1/2) dt, l)    (the force referred to its mid-step position)

up to the force's motion during its own step, which is kept as a series in the speed c_p of
that step (order ``order``, default 2):

    g_c(xi, l) = sum_p c^p g_p(xi, l),
    g_p(xi, l) = (1/4 pi^2) int dW e^{i W (l+1) dt} M_p(W) int dk T(k, W) (-i k)^p e^{i k xi} / p!,
    M_p(W)     = int_0^dt (s - dt/2)^p e^{-i W s} ds,

from the pulse exp(-i k c (s - dt/2)) of a force at c (s - dt/2) during the step. g_0 is the
pulse at rest at its mid-step position; g_1 (odd in xi) and g_2 (even) carry the motion. The
series is exact for a constant speed to O((k c dt)^3): its relative truncation error at the
rail's wavenumber beta is (beta c dt / 2)^3 / 6, 4e-5 for beta = 1.4 rad/m, c = 150 m/s,
dt = 1 ms; tests/test_variable_speed.py measures it against the exact moving pulse of
:func:`~poro_model.receptance.kernels.zoh_kernels`.

By symmetry (T even in kx) g_p(-xi) = (-1)^p g_p(xi): only xi >= 0 is stored.

Two rails (a table with track rails = 2): the heave and the roll of the track are computed
separately as the table stores them (table.py, "Two-rail tables"): rail and ballast heave per
unit load on each rail, ``rail_roll`` and ``ballast_roll`` per unit antisymmetric load at the left
rail, and each offset's heave and roll soil rows. Each mode's rail has its own rigid-track part
T_rigid = 1 / (EI k^4 + s(W)) in closed form (:func:`_support_stiffness`); a load on one rail
is (heave +- roll)/2 (:mod:`poro_model.fmu.kernel_file` combines them into the FMU's side blocks).

How it is computed
------------------
* Rail, rigid part: the track on rigid ground has T_rigid = 1 / (EI k^4 + s(W)) with the
  support stiffness s(W) = k_P - m_R W^2 + k_P^2 / A3 (eqs. (19)-(20) with A6 = 0). Its k
  integral is closed: (1/2 pi) int (-i k)^p e^{i k xi} / (EI k^4 + s) dk
  = i sum_{Im k_m > 0} (-i k_m)^p e^{i k_m xi} / (4 EI k_m^3), k_m^4 = -s / EI, xi >= 0
  (residues; Jordan's lemma holds for p <= 2). Frequencies up to W_hf = oversample pi / dt
  (the ZOH pulse and T_rigid together decay like W^-5/2 beyond it).
* The tabulated parts (dT of rail and ballast, the soil rows): the k integral by one FFT per
  frequency over a uniform k grid (trapezoid; the table's Catmull-Rom interpolant), step
  h_k = min(dk / 4, 2 pi / (n_fft h_xi)) so that the FFT's periodic images lie beyond
  4 xi_max; frequencies up to the table's Omega range.
* Time: a folded DFT over a frequency grid of period P = period_factor n_mem dt (exact at the
  step ends t = m dt up to the aliasing of the response beyond P; 2 for the track, 8 for the
  soil, as the fixed-speed kernels).
* Causality: the response before t = 0 is kept as rows at t = 0, -dt, ... (``rail_pre``,
  ``ballast_pre``): zero for the causal viscous track on rigid ground up to the truncation of
  the frequency sum, but not on a ground with a hysteretic (sgn Omega) loss factor (the
  default case's soil has 0.03), whose precursor is a few % of the static deflection. The
  fixed-speed kernels fold the precursor met along the moving path into the current step;
  :mod:`poro_model.receptance.moving` folds it the same way at the step's speed. The track's
  hysteretic law is not causal either: use 'viscous'.

Grid rules (:func:`greens_grid`)
--------------------------------
For a speed range [c_min, c_max], the largest wheel spacing d_max and a memory of n_mem steps:

* track rows: xi in [0, d_max + c_max n_mem dt + margin], margin = 2 m (the cubic
  interpolant's support and the wheel's own step);
* soil rows: xi in [0, xi_soil] (default 60 m, as the fixed-speed observer kernels; the
  contribution of a wheel farther than that from the observer is dropped);
* xi step h = min(0.35 l_0, pi / (4 kx_max)) for the track, with l_0 = (EI / m_R)^(1/4) dt^(1/2)
  the rail's bending length after one step (the narrowest feature: the rail's reply to its own
  step), and pi / (4 kx_max) for the soil (kx_max the table's range). The interpolation is
  cubic (Catmull-Rom) in xi, error O((k h)^3). Measured against a grid of half the step (soft
  track of tests/test_variable_speed.py on rigid ground, dt = 1 ms, h = 0.095 m): g_0 within
  0.09 % of its largest value at lag 0 and 0.3 % at any lag (1.3 % of that lag's own largest
  value, on the short bending waves near the frequency cut 8 pi / dt, far ahead of the wheel);
  g_1, g_2 (which carry < 1 % of the response) within 1 % and 4 %.
* The memory is the caller's (the FMU's --memory). The tail beyond it is corrected at every
  speed by :mod:`poro_model.receptance.moving` (speed-dependent static residual).

Array sizes are estimated before anything is allocated (:func:`greens_sizes`); a computation
above ``max_bytes`` is refused with a ValueError naming the sizes.

References
----------
Sheng, X., Jones, C. J. C., Thompson, D. J. (2004). A theoretical model for ground vibration
from trains generated by vertical track irregularities. J. Sound Vib. 272, 937-965.
Graff, K. F. (1975). Wave Motion in Elastic Solids, section 3.4 (beam on a foundation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..track import track_coefficients, track_springs
from .table import ReceptanceTable, TablePlan

__all__ = ["GreensGrid", "GreensFunction", "greens_grid", "greens_sizes", "check_greens_size", "greens_function",
           "pulse_moments", "rigid_rail_line", "interp_lag_rows"]

TRACK_MARGIN = 2.0          # [m]
DEFAULT_SOIL_XI = 60.0      # [m]
#: cap of the working arrays of one computation [bytes]
DEFAULT_MAX_BYTES = 3 * 2 ** 30
#: the track rows' shortest frequency period [s] on a flexible ground, here and in the fixed-speed
#: kernels' ground part (kernels.zoh_kernels): the soil's loss law (e.g. hysteretic) may be
#: non-causal, and the precursor's slow 1/t tails alias over the period: on the default case
#: (0.3 s memory, 25 m/s) the ballast differed from converged fixed-speed kernels by 7 % at a
#: 0.6 s period, 1.5 % at 2.4 s, 0.28 % at 9.6 s (rail 0.9 %, 0.2 %, 0.05 %)
MIN_PERIOD = 10.0


@dataclass(frozen=True)
class GreensGrid:
    """The (xi, lag) grid of a Green's function: ``dt`` [s], ``n_mem`` lags, the track rows'
    ``xi_max``, ``xi_step`` [m], the soil rows' ``soil_xi_max``, ``soil_xi_step`` [m],
    ``order`` of the moving-pulse series and the frequency periods ``period_factor`` (track)
    and ``soil_period_factor`` (soil) in units of the memory."""

    dt: float
    n_mem: int
    xi_max: float
    xi_step: float
    soil_xi_max: float
    soil_xi_step: float
    order: int = 2
    period_factor: float = 2.0
    soil_period_factor: float = 8.0
    oversample: int = 8

    def __post_init__(self) -> None:
        for name in ("dt", "xi_max", "xi_step", "soil_xi_max", "soil_xi_step", "period_factor",
                     "soil_period_factor"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"greens grid {name} = {v!r} must be a finite number > 0")
        if int(self.n_mem) != self.n_mem or self.n_mem < 1:
            raise ValueError(f"greens grid n_mem = {self.n_mem!r} must be an integer >= 1")
        if self.order not in (0, 1, 2):
            raise ValueError(f"greens grid order = {self.order!r} must be 0, 1 or 2")

    @property
    def n_xi(self) -> int:
        return int(math.ceil(self.xi_max / self.xi_step)) + 1

    @property
    def soil_n_xi(self) -> int:
        return int(math.ceil(self.soil_xi_max / self.soil_xi_step)) + 1


def greens_grid(table: ReceptanceTable | TablePlan, dt: float, memory: float, speed_range, spacing: float,
                soil_xi: float = DEFAULT_SOIL_XI, order: int = 2, period_factor: float | None = None
                ) -> GreensGrid:
    """The grid rule of the module docstring for a step ``dt`` [s], ``memory`` [s], speeds
    ``speed_range`` = (c_min, c_max) [m/s] and the largest wheel spacing ``spacing`` [m], of a
    table or of its plan (:meth:`ReceptanceTable.plan`, before the table is computed).

    ``period_factor``: the track rows' frequency period in units of the memory; default 2, and
    on a flexible ground at least MIN_PERIOD [s]. A two-rail table's heave and roll rows share
    the grid (the roll's rail has the heave's bending length)."""
    c_min, c_max = (float(v) for v in speed_range)
    if not (0 <= c_min <= c_max):
        raise ValueError(f"speed range {c_min:g}:{c_max:g} m/s must satisfy 0 <= MIN <= MAX")
    table.check_envelope(speed=c_max, spacing=spacing)
    n_mem = int(round(memory / dt))
    if n_mem < 1:
        raise ValueError(f"memory = {memory:g} s must be at least one step dt = {dt:g} s")
    t = table.track
    l0 = (t.EI / max(t.rail_mass, 1e-9)) ** 0.25 * math.sqrt(dt)
    h = min(0.35 * l0, math.pi / (4 * table.kx_max))
    xi_max = spacing + c_max * n_mem * dt + TRACK_MARGIN
    hs = math.pi / (4 * table.kx_max)
    if period_factor is None:
        period_factor = 2.0 if table.rigid_ground else max(2.0, MIN_PERIOD / (n_mem * dt))
    return GreensGrid(dt=float(dt), n_mem=n_mem, xi_max=xi_max, xi_step=h, soil_xi_max=float(soil_xi),
                      soil_xi_step=hs, order=order, period_factor=float(period_factor))


# ----------------------------------------------------------------------------------------
# building blocks
# ----------------------------------------------------------------------------------------
def pulse_moments(omega, dt: float, order: int) -> np.ndarray:
    """M_p(W) / p! = (1/p!) int_0^dt (s - dt/2)^p e^{-i W s} ds for p = 0..order: (order+1, n).

    Gauss-Legendre with 48 nodes (exact to round-off for |W| dt <= 8 pi: the phase over the
    step is then <= 25 rad)."""
    w = np.asarray(omega, float)
    x, wt = np.polynomial.legendre.leggauss(48)
    u = 0.5 * dt * x                                  # s - dt/2
    E = np.exp(-1j * np.outer(w, u + 0.5 * dt)) * (0.5 * dt * wt)
    return np.stack([E @ (u ** p) / math.factorial(p) for p in range(order + 1)])


def _support_stiffness(track, omega, quantity: str = "rail"):
    """s(W) [N/m2] of T_rigid = 1 / (EI k^4 + s) of ``quantity`` (rail, or two rails rail /
    rail_roll): one rail s = k_P - m_R W^2 + k_P^2 / A3; two rails (poro_model.track, a6 = 0 and
    a_roll = 0) heave s_h = k_P - m_R W^2 + 2 k_P^2 / (A3 - k_P) (two pads on the sleeper), roll
    s_a = k_P - m_R W^2 + 2 (k_P d)^2 / B3, d half the rail spacing, B3 the sleeper's and the
    ballast's roll dynamic stiffness (two_rail_roll)."""
    A1, A3, A4, _, kp = track_coefficients(track, 0.0, omega)
    if track.rails == 1:
        return A1 + kp ** 2 / A3
    if quantity == "rail":
        return A1 + 2.0 * kp ** 2 / (A3 - kp)
    _, kb = track_springs(track, omega)
    w2 = np.asarray(omega, float) ** 2
    d = 0.5 * track.rail_spacing
    B3 = (track.roll_inertia * w2 + track.ballast_half_width ** 2 / 3.0 * (track.ballast_mass * w2 / 3.0 - kb)
          - 2.0 * kp * d ** 2)
    return A1 + 2.0 * (kp * d) ** 2 / B3


def rigid_rail_line(track, xi, omega, p: int = 0, quantity: str = "rail") -> np.ndarray:
    """(1/2 pi) int (-i k)^p e^{i k xi} T_rigid(k, W) dk for xi >= 0: (n_omega, n_xi) complex.

    T_rigid = 1 / (EI k^4 + s(W)) of ``quantity`` ('rail'; two rails also 'rail_roll');
    residues at the two roots of k^4 = -s/EI in Im k > 0."""
    k, E = _rigid_roots_exp(track, xi, omega, quantity)
    coef = 1j * (-1j * k) ** p / (4 * track.EI * k ** 3)    # (n, 2)
    return np.einsum("nm,nmx->nx", coef, E)


def _rigid_roots_exp(track, xi, omega, quantity: str = "rail"):
    """The two roots k_m (Im k_m > 0) of EI k^4 + s(W) = 0, (n, 2), and exp(i k_m xi), (n, 2, n_xi)."""
    om = np.atleast_1d(np.asarray(omega, float))
    xi = np.atleast_1d(np.asarray(xi, float))
    s = _support_stiffness(track, om, quantity).astype(complex)
    base = (-s / track.EI) ** 0.25                    # principal root
    roots = base[:, None] * np.array([1, 1j, -1, -1j])[None, :]
    # exactly two roots lie in the upper half plane when Im s != 0 or s > 0
    k = np.take_along_axis(roots, np.argsort(-roots.imag, axis=1)[:, :2], axis=1)
    return k, np.exp(1j * k[:, :, None] * xi[None, None, :])


# ----------------------------------------------------------------------------------------
# sizes
# ----------------------------------------------------------------------------------------
def _freq_plan(dt, n_mem, period_factor, w_max):
    n_fold = int(round(period_factor * n_mem))
    dw = 2 * math.pi / (n_fold * dt)
    n_w = int(math.floor(w_max / dw)) + 1
    return n_fold, dw, n_w


def _k_plan(table, h_xi, xi_max):
    """FFT length n and k step h_k with h_k n h_xi = 2 pi, period n h_xi >= 4 xi_max,
    h_k <= dk / 4, and n h_k / 2 >= kx_max."""
    n = 1 << max(4, int(math.ceil(math.log2(max(4 * xi_max / h_xi, 2 * math.pi / (h_xi * table.dk / 4),
                                                    2 * table.kx_max / (2 * math.pi / (4 * xi_max)))))))
    return n, 2 * math.pi / (n * h_xi)


def greens_sizes(table: ReceptanceTable | TablePlan, grid: GreensGrid, n_soil: int) -> dict:
    """Bytes of the result and of the largest working array of :func:`greens_function` for
    ``n_soil`` soil offsets; a two-rail table counts its roll functions too (rail_roll,
    ballast_roll and a roll row per offset: twice the rows)."""
    P = grid.order + 1
    modes = table.track.rails                       # heave (and roll) of rail and ballast
    track_out = 2 * modes * P * grid.n_mem * grid.n_xi * 8
    soil_out = modes * n_soil * P * grid.n_mem * grid.soil_n_xi * 8
    n_fold_t = int(round(grid.period_factor * grid.n_mem))
    n_fold_s = int(round(grid.soil_period_factor * grid.n_mem))
    work_t = P * n_fold_t * grid.n_xi * 16
    work_s = P * n_fold_s * grid.soil_n_xi * 16 if n_soil else 0
    n_fft, _ = _k_plan(table, grid.xi_step, grid.xi_max)
    fft_chunk = 64 * n_fft * 16 * 2
    return {"track_bytes": track_out, "soil_bytes": soil_out, "result_bytes": track_out + soil_out,
            "work_bytes": max(work_t, work_s) + fft_chunk + track_out + soil_out}


def check_greens_size(table: ReceptanceTable | TablePlan, grid: GreensGrid, n_soil: int,
                      max_bytes: int = DEFAULT_MAX_BYTES) -> dict:
    """:func:`greens_sizes`, or ValueError naming them when the working memory exceeds ``max_bytes``."""
    sizes = greens_sizes(table, grid, n_soil)
    if sizes["work_bytes"] > max_bytes:
        raise ValueError(f"the Green's function needs ~{sizes['work_bytes'] / 2 ** 20:.0f} MiB of working "
                         f"memory (result {sizes['result_bytes'] / 2 ** 20:.0f} MiB: n_mem = {grid.n_mem}, "
                         f"n_xi = {grid.n_xi} track, {grid.soil_n_xi} soil, frequency period "
                         f"{grid.period_factor * grid.n_mem * grid.dt:.3g} s), above the cap of "
                         f"{max_bytes / 2 ** 20:.0f} MiB: shorten the memory or the speed range")
    return sizes


# ----------------------------------------------------------------------------------------
# the Green's function
# ----------------------------------------------------------------------------------------
@dataclass
class GreensFunction:
    """g_p(xi, l) on the grid: ``rail``, ``ballast`` (order+1, n_mem, n_xi) at xi = k xi_step,
    ``soil`` (n_rows, order+1, n_mem, soil_n_xi) at xi = k soil_xi_step, for the table's
    ``offsets`` [m]; [m/N]. ``rail_pre``, ``ballast_pre`` (order+1, n_pre, n_xi): the track
    rows at t = 0, -dt, -2 dt, ... (the precursor; the moving convolution folds it into the
    current step along the path at the current speed, as the fixed-speed kernels do).
    ``info`` holds the precursor's energy share and the sizes.

    Two rails (the table's ``track.rails`` = 2): ``rail``, ``ballast`` are the heave (per unit
    load on each rail), ``rail_roll``, ``ballast_roll`` (and their ``_pre``) the roll (per unit
    antisymmetric load, at the left rail; ballast_roll = psi d, the ballast base under it), and
    ``soil`` holds the heave rows of the offsets then their roll rows (y = +offset), n_rows =
    2 n_offsets, as the table's soil rows (table.soil_row)."""

    grid: GreensGrid
    rail: np.ndarray
    ballast: np.ndarray
    soil: np.ndarray
    offsets: np.ndarray
    track: object
    rail_pre: np.ndarray | None = None
    ballast_pre: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    rail_roll: np.ndarray | None = None
    ballast_roll: np.ndarray | None = None
    rail_roll_pre: np.ndarray | None = None
    ballast_roll_pre: np.ndarray | None = None

    @property
    def quantities(self) -> tuple:
        """The track quantities held: rail, ballast (and two rails: rail_roll, ballast_roll)."""
        return ("rail", "ballast") + (() if self.rail_roll is None else ("rail_roll", "ballast_roll"))

    def soil_row(self, j: int, roll: bool = False) -> int:
        """Row of ``soil`` of offset index j: its heave row, or (two rails, ``roll``) its roll row."""
        if roll and self.rail_roll is None:
            raise ValueError("a single-rail Green's function has no roll rows")
        return int(j) + (self.offsets.size if roll else 0)

    def rows(self, q) -> tuple:
        """(order+1, n_mem, n_xi) rows of 'rail', 'ballast' or a soil offset index, and their step."""
        if isinstance(q, (int, np.integer)):
            return self.soil[int(q)], self.grid.soil_xi_step
        return getattr(self, q), self.grid.xi_step

    def __call__(self, q, xi, lags, speed=0.0):
        """g_c(xi, l) = sum_p c^p g_p(xi, l) at arrays xi [m], lags (int) and pulse speeds c
        [m/s] (broadcast together); zero beyond the stored xi range and for lags >= n_mem."""
        rows, h = self.rows(q)
        xi, lags, c = np.broadcast_arrays(np.asarray(xi, float), np.asarray(lags), np.asarray(speed, float))
        ok = (lags >= 0) & (lags < self.grid.n_mem)
        li = np.where(ok, lags, 0).astype(np.intp)
        out = np.zeros(xi.shape)
        for p in range(rows.shape[0]):
            out = out + c ** p * interp_lag_rows(rows[p], h, xi, li, (-1) ** p)
        return np.where(ok, out, 0.0)


def interp_lag_rows(rows, h: float, xi, lags, parity: int) -> np.ndarray:
    """rows[lags, :] (rows: (n_mem, n_xi) at xi_k = k h) interpolated at xi (same shape as
    lags): cubic Catmull-Rom, ghost nodes by the parity g(-xi) = parity g(xi), zero beyond
    the last node."""
    n_mem, n = rows.shape
    u = np.abs(xi) / h
    inside = u <= n - 1
    u = np.where(inside, u, 0.0)
    i = np.minimum(np.floor(u).astype(np.intp), n - 2)
    s = u - i
    s2, s3 = s * s, s * s * s
    w = ((-s3 + 2 * s2 - s) / 2, (3 * s3 - 5 * s2 + 2) / 2, (-3 * s3 + 4 * s2 + s) / 2, (s3 - s2) / 2)
    flat = rows.reshape(-1)
    base = lags * n
    out = 0.0
    for m in range(4):
        j = i - 1 + m
        val = flat[base + np.clip(np.abs(j), 0, n - 1)]
        val = np.where(j < 0, parity * val, val)
        val = np.where(j > n - 1, 0.0, val)
        out = out + w[m] * val
    sgn = np.where(xi < 0, float(parity), 1.0)
    return np.where(inside, out * sgn, 0.0)


def _fold_add(acc, n_idx, c):
    """acc[n mod N] += c and acc[-n mod N] += conj c (n > 0): the real-signal spectrum."""
    N = acc.shape[0]
    # within a chunk n is consecutive and shorter than N, so indices are unique
    acc[n_idx % N] += c
    pos = n_idx > 0
    acc[(-n_idx[pos]) % N] += np.conj(c[pos])


def _to_time(acc, dw):
    N = acc.shape[0]
    return (np.fft.ifft(acc, axis=0) * N * dw / (2 * math.pi)).real


def _taps(r_full, n_mem):
    """Taps l = 0..n_mem-1 (r at t = (l+1) dt), the precursor rows at t = 0, -dt, -2 dt, ...
    (the whole negative half of the period, N - N//2 rows: a hysteretic loss's precursor has
    slow 1/t tails) and the precursor's largest energy share."""
    N = r_full.shape[0]
    pre = np.concatenate([r_full[:1], r_full[N // 2 + 1:][::-1]])
    r = r_full[1:n_mem + 1].copy()
    tot = np.maximum(np.sum(r_full ** 2, axis=0), 1e-300)
    share = float(np.max(np.sum(pre ** 2, axis=0) / tot))
    return r, pre, share


def _chunk_rows(n_cols, target=2 ** 25):
    return max(8, min(4096, target // max(16 * n_cols, 1)))


def _rail_rigid(track, grid, xi, progress=None, quantity="rail"):
    """Rigid-track part of the rail rows of ``quantity`` (rail, rail_roll), (order+1, n_mem, n_xi)."""
    dt, P = grid.dt, grid.order + 1
    n_fold, dw, n_w = _freq_plan(dt, grid.n_mem, grid.period_factor, grid.oversample * math.pi / dt)
    acc = np.zeros((P, n_fold, xi.size), complex)
    ch = min(_chunk_rows(2 * xi.size), n_fold)
    for s in range(0, n_w, ch):
        n_idx = np.arange(s, min(s + ch, n_w))
        om = n_idx * dw
        M = pulse_moments(om, dt, grid.order)
        k, E = _rigid_roots_exp(track, xi, om, quantity)
        for p in range(P):
            coef = 1j * (-1j * k) ** p / (4 * track.EI * k ** 3)
            A = np.einsum("nm,nmx->nx", coef, E)
            _fold_add(acc[p], n_idx, A * M[p][:, None])
        if progress:
            progress(f"{quantity} (rigid track)", min(s + ch, n_w), n_w)
    return acc, dw


def _tabulated(table, q, grid, xi_step, n_xi, period_factor, progress=None, label=""):
    """Tabulated part (dT or soil row q) by FFT in k: (order+1, n_fold, n_xi) spectrum acc."""
    dt, P = grid.dt, grid.order + 1
    n_fold, dw, n_w = _freq_plan(dt, grid.n_mem, period_factor, table.omega_max)
    n_fft, hk = _k_plan(table, xi_step, n_xi * xi_step)
    nk = int(math.floor(table.kx_max / hk)) + 1
    k = hk * np.arange(nk)
    acc = np.zeros((P, n_fold, n_xi), complex)
    ch = max(1, min(64, n_w))
    for s in range(0, n_w, ch):
        n_idx = np.arange(s, min(s + ch, n_w))
        om = n_idx * dw
        T = table.interp(q, k[None, :], om[:, None])            # (ch, nk)
        M = pulse_moments(om, dt, grid.order)
        for p in range(P):
            a = np.zeros((om.size, n_fft), complex)
            fac = (-1j * k) ** p
            a[:, :nk] = T * fac
            # negative k: T even, (-ik)^p -> (-1)^p
            a[:, n_fft - nk + 1:] = ((-1) ** p * (T * fac)[:, 1:])[:, ::-1]
            A = np.fft.ifft(a, axis=1)[:, :n_xi] * (n_fft * hk / (2 * math.pi))
            _fold_add(acc[p], n_idx, A * M[p][:, None])
        if progress:
            progress(label, min(s + ch, n_w), n_w)
    return acc, dw


def greens_function(table: ReceptanceTable, grid: GreensGrid, *, soil: bool = True,
                    max_bytes: int = DEFAULT_MAX_BYTES, progress=None) -> GreensFunction:
    """g_p(xi, l) of rail, ballast and (with ``soil``) every soil row of the table on ``grid``;
    a two-rail table: heave and roll of each (:class:`GreensFunction`).

    ``progress(label, done, total)`` is called after each frequency chunk. Raises ValueError
    when the estimated working memory exceeds ``max_bytes``."""
    n_off = table.offsets.size if soil else 0
    sizes = check_greens_size(table, grid, n_off, max_bytes)
    xi = grid.xi_step * np.arange(grid.n_xi)
    P = grid.order + 1
    info = {"sizes": sizes}
    two = table.track.rails == 2
    rows, pres, info["precursor"] = {}, {}, {}
    for q in ("rail", "ballast") + (("rail_roll", "ballast_roll") if two else ()):
        # the rail's T = T_rigid (closed form, residues) + dT (tabulated); the ballast's T_rigid = 0
        acc_t, dw = _tabulated(table, q, grid, grid.xi_step, grid.n_xi, grid.period_factor, progress,
                               f"{q} (table)")
        if q.startswith("rail"):
            acc_r, dw_r = _rail_rigid(table.track, grid, xi, progress, q)
            assert abs(dw - dw_r) < 1e-12 * dw
            acc_t += acc_r
            del acc_r
        taps = [_taps(_to_time(acc_t[p], dw), grid.n_mem) for p in range(P)]
        rows[q] = np.stack([t[0] for t in taps])
        pres[q] = np.stack([t[1] for t in taps])
        info["precursor"][q] = [t[2] for t in taps]
        del acc_t
    n_rows = n_off * table.track.rails                   # two rails: heave rows, then roll rows
    soil_rows = np.zeros((n_rows, P, grid.n_mem, grid.soil_n_xi))
    for j in range(n_rows):
        label = f"soil y = {table.offsets[j % max(n_off, 1)]:g} m" + (" (roll)" if j >= n_off else "")
        acc_s, dws = _tabulated(table, j, grid, grid.soil_xi_step, grid.soil_n_xi, grid.soil_period_factor,
                                progress, label)
        for p in range(P):
            soil_rows[j, p] = _taps(_to_time(acc_s[p], dws), grid.n_mem)[0]
        del acc_s
    roll = {} if not two else {"rail_roll": rows["rail_roll"], "ballast_roll": rows["ballast_roll"],
                               "rail_roll_pre": pres["rail_roll"], "ballast_roll_pre": pres["ballast_roll"]}
    return GreensFunction(grid=grid, rail=rows["rail"], ballast=rows["ballast"], soil=soil_rows,
                          offsets=np.asarray(table.offsets[:n_off], float), track=table.track,
                          rail_pre=pres["rail"], ballast_pre=pres["ballast"], info=info, **roll)
