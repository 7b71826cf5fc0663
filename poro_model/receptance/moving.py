"""Variable-speed discrete convolution: the reference (numpy) implementation of what the FMU
runtimes run when ``speed`` is an input.

The method
----------
Steps m = 0, 1, ... span [m dt, (m + 1) dt]; the speed c_m and the wheel forces F_i(m) are
held over step m. The train position s (distance travelled since t = 0) is the integrated
speed, s_{m+1} = s_m + c_m dt (piecewise linear in time), and every wheel moves with it,
x_i(t) = x_i0 + s(t). Referring each step's force to its mid-step position
X_i(m) = x_i0 + s_m + c_m dt / 2, the displacements at the end of step n are

    u_j(n) = sum_i sum_{l=0}^{n_mem-1} g_c(x_j(t_{n+1}) - X_i(n-l), l) F_i(n-l),  c = c_{n-l},

with g_c = sum_p c^p g_p the Green's function of :mod:`poro_model.receptance.greens` (the
pulse's own motion during its step as a series in its speed). The wheels j, i being of one
train, x_j(t_{n+1}) - X_i(m) = d_ji + s_{n+1} - s_m - c_m dt / 2 (d_ji = x_j0 - x_i0). A
fixed soil observer o sees the wheels at their true positions: xi = x_o - X_i(m), with the
soil row of its offset |y_o|. At a constant speed c the track argument is d + c (l + 1/2) dt,
the fixed-speed kernel's moving-frame sample (tested to 0.5 %).

Precursor: with a non-causal loss law (the soil's hysteretic loss factor) g has values at
t <= 0; the response at the end of the current step to the pulses still to come along the
path is folded into the current step at its speed, Q(c, d) tabulated like R below (the
fixed-speed kernels fold it the same way). It enters the compliance.

Memory tail (static residual): the fixed-speed kernels make sum_l r[l] equal the static
moving deflection H_c(d, 0) by spreading the truncation residual over the last tenth of the
taps. Here the residual depends on the speed: R(c, d) = H_c(d, 0) - sum_l g_c(d + c (l+1/2)
dt, l) is tabulated on a speed grid (step <= 2.5 m/s, linear in c) for the layout's distances
and applied with the same window w(l) at the pulse's speed:
u_j += sum_i sum_l w(l) R(c_{n-l}, d_ji) F_i(n-l). At a constant speed this is exactly the
fixed-speed kernel's correction; with a changing speed it replaces the tail beyond the memory
by its steady value at each old pulse's speed (an approximation of the tail's small share).

Implicit contact: ``predict(c)`` gives, for the step about to be taken at speed c, the free
displacement (all forces zero over it) and the compliance C_jk = g_c(d_jk + c dt / 2, 0)
+ Q(c, d_jk) (+ the window term when lag 0 is in it); ``step(c, F)`` returns exactly free + C F. In an FMU
these outputs depend on the speed input (direct feedthrough): the runtime evaluates them when
read after the speed is set.

Interpolation in xi: Catmull-Rom cubic on the uniform grid of the Green's function (ghost nodes
by parity); error O((k h)^3), measured in :mod:`poro_model.receptance.greens` (0.09 % of g_0 at
lag 0, 0.3 % of its largest value at any lag, at the grid rule's step).

Cost per step (what a C runtime pays)
-------------------------------------
Track (gather; the future positions are not known, so no scatter): per lag l < n_mem one
argument Delta_l = s_{n+1} - X(n-l) (shared by all pairs), per (lag, pair) one Catmull-Rom
evaluation of (order + 1) rows for rail and ballast: ~ n_mem nw^2 (2 (order+1) 4 + 12) flops;
nw = 4, n_mem = 2000, order 2: ~1.2 Mflop, ~0.3-0.6 ms in C. The soil is a scatter (as the
fixed-speed runtime does): each new pulse adds its g_c(x_o - X_i(n), l) to the observer's
next n_mem outputs, no nw n_mem (order+1) 4 flops. Memory: g rows (order+1) n_mem n_xi doubles
per quantity (sizes in :func:`layout_bytes`).

Kernel file v2 (proposal for the runtimes; ``speed`` an input in [speed_min, speed_max])::

    format_version  ()                  int, = 2
    dt              ()                  [s]
    speed_min, speed_max ()             [m/s] the validity range; a speed outside it -> fmi2Error
    n_mem           ()                  int
    order           ()                  int P - 1 (moving-pulse series order, 0..2)
    wheel_position  (nw,)               [m] at t = 0
    observer_x, observer_y (no,)        [m]
    xi_step         ()                  [m] h of the track rows; node k at xi = k h, k >= 0
    lag_xi_count    (n_mem,)            int n_l: nodes stored for lag l (the wedge:
                                        n_l = ceil((d_max + speed_max (l + 1/2) dt + 2 m) / h) + 1)
    lag_offset      (n_mem + 1,)        int start of lag l's nodes in the packed rows
    rail, ballast   (P, sum n_l)        [m/N] g_p(k h, l) packed by lag; g_p(-xi) = (-1)^p g_p(xi)
    residual_speed  (n_c,)              [m/s] speed grid of the static residual
    residual_rail, residual_ballast (n_c, nw, nw)  [m/N] R(c, d_ji)
    residual_window (n_mem,)            [-] w(l)
    precursor_rail, precursor_ballast (n_c, nw, nw)  [m/N] Q(c, d_ji) on residual_speed
    soil_xi_step    ()                  [m]
    soil            (no, P, n_mem, n_xs)[m/N] g_p of the observer's offset at xi = k h_s, k >= 0

A v1 file (fixed speed) stays readable: the runtime branches on format_version; a v2 runtime
asked for a speed input with a v1 file refuses it naming the version.
"""

from __future__ import annotations

import math

import numpy as np

from .greens import GreensFunction, interp_lag_rows
from .kernels import _transfer_matrix
from .table import ReceptanceTable

__all__ = ["VariableSpeedTrack", "static_residual", "precursor_fold", "residual_window", "layout_bytes", "simulate"]

RESIDUAL_SPEED_STEP = 2.5   # [m/s]


def residual_window(n_mem: int) -> np.ndarray:
    """w(l): the fixed-speed kernels' window of the memory residual (last tenth, normalised)."""
    m = max(1, n_mem // 10)
    w = np.zeros(n_mem)
    w[-m:] = np.hanning(2 * m + 2)[1:m + 1][::-1] if m > 1 else 1.0
    return w / w.sum()


def _g_track(greens: GreensFunction, q, xi, lags, speed):
    rows = getattr(greens, q)
    out = 0.0
    for p in range(rows.shape[0]):
        out = out + np.asarray(speed, float) ** p * interp_lag_rows(rows[p], greens.grid.xi_step, xi, lags,
                                                                     (-1) ** p)
    return out


def precursor_fold(greens: GreensFunction, q: str, speeds, distances) -> np.ndarray:
    """Q(c, d) = sum_{m >= 0} g_c,pre(d - c (m + 1/2) dt, t = -m dt): the response at the end
    of the current step to the pulses of the steps still to come along the path at speed c
    (the precursor of a non-causal law), folded into the current step: (n_c, n_d) [m/N]."""
    rows = getattr(greens, q + "_pre")
    d = np.asarray(distances, float)
    out = np.zeros((len(speeds), d.size))
    if rows is None:
        return out
    m = np.arange(rows.shape[1])
    h = greens.grid.xi_step
    for a, c in enumerate(speeds):
        xi = d[None, :] - c * (m[:, None] + 0.5) * greens.grid.dt
        acc = 0.0
        for p in range(rows.shape[0]):
            acc = acc + c ** p * interp_lag_rows(rows[p], h, xi, m[:, None], (-1) ** p)
        out[a] = acc.sum(axis=0)
    return out


def static_residual(table: ReceptanceTable, greens: GreensFunction, q: str, speeds, distances) -> np.ndarray:
    """R(c, d) = H_c(d, 0) - sum_l g_c(d + c (l + 1/2) dt, l) - Q(c, d): (n_c, n_d) [m/N]."""
    g = greens.grid
    lags = np.arange(g.n_mem)
    d = np.asarray(distances, float)
    out = np.zeros((len(speeds), d.size))
    pre = precursor_fold(greens, q, speeds, d)
    for a, c in enumerate(speeds):
        static = _transfer_matrix(table, q, float(c), np.array([0.0]), d)[0].real
        xi = d[None, :] + c * (lags[:, None] + 0.5) * g.dt
        out[a] = static - _g_track(greens, q, xi, lags[:, None], c).sum(axis=0) - pre[a]
    return out


def layout_bytes(greens_grid, nw: int, no: int, speed_max: float, spacing: float) -> dict:
    """Bytes of the kernel file v2 arrays (float64) for a layout: the wedge-packed track rows
    against the rectangle the reference implementation holds."""
    g = greens_grid
    P = g.order + 1
    lags = np.arange(g.n_mem)
    n_l = np.ceil((spacing + speed_max * (lags + 0.5) * g.dt + 2.0) / g.xi_step) + 1
    track = 2 * P * int(n_l.sum()) * 8
    rect = 2 * P * g.n_mem * g.n_xi * 8
    soil = no * P * g.n_mem * g.soil_n_xi * 8
    n_c = 1 + int(math.ceil(speed_max / RESIDUAL_SPEED_STEP))
    resid = 2 * n_c * nw * nw * 8 + g.n_mem * 8
    return {"track_wedge": track, "track_rectangle": rect, "soil": soil, "residual": resid,
            "total": track + soil + resid}


class VariableSpeedTrack:
    """The variable-speed convolution for one wheel/observer layout.

    Parameters
    ----------
    greens : GreensFunction
        g_p rows (its grid fixes dt and the memory).
    wheels : sequence of float
        Wheel positions at t = 0 [m]; the wheels move together towards +x.
    observers : sequence of (x, y)
        Fixed ground-surface observers [m]; |y| must be one of the Green's function's offsets.
    speed_range : (float, float)
        [c_min, c_max] [m/s] the model is valid for; a speed outside is refused (ValueError).
    table : ReceptanceTable, optional
        For the speed-dependent static residual of the memory tail (module docstring); without
        it no residual is applied.

    mode : {'heave', 'roll'}
        Of a two-rail Green's function: 'heave' (default): a force F at a wheel is a load F on
        each rail (q_L = q_R = F), the outputs are the heave response (rail, ballast, the soil's
        heave rows); 'roll': F is an antisymmetric load (q_L = -q_R = F), the outputs are the
        left rail's roll, the ballast's under it and the soil's roll rows times sgn(y). A load
        F_L, F_R then gives heave((F_L + F_R)/2) +- roll((F_L - F_R)/2) on the left/right side.
        ``precursor`` and ``residual`` hold both modes' tables (the two-rail kernel file
        combines them into its side blocks, :func:`poro_model.fmu.kernel_file.
        make_variable_speed_kernels`).
    """

    def __init__(self, greens: GreensFunction, wheels, observers=(), speed_range=(0.0, math.inf),
                 table: ReceptanceTable | None = None, mode: str = "heave"):
        if mode not in ("heave", "roll") or (mode == "roll" and "rail_roll" not in greens.quantities):
            raise ValueError(f"mode = {mode!r} must be 'heave' or, of a two-rail Green's function, 'roll'")
        suffix = "_roll" if mode == "roll" else ""
        self._q = {"rail": "rail" + suffix, "ballast": "ballast" + suffix}
        self.greens = greens
        g = greens.grid
        self.dt, self.n_mem = g.dt, g.n_mem
        self.wheels = np.asarray(wheels, float)
        self.nw = self.wheels.size
        self.d = self.wheels[:, None] - self.wheels[None, :]          # d[j, i] = x_j - x_i
        obs = np.asarray(observers, float).reshape(-1, 2)
        self.observer_x = obs[:, 0].copy()
        self.observer_row = []
        for y in obs[:, 1]:
            hit = np.flatnonzero(np.abs(greens.offsets - abs(y)) <= 1e-9 * max(1.0, abs(y)))
            if hit.size == 0:
                raise ValueError(f"observer offset |y| = {abs(y):g} m is not among the Green's function's "
                                 f"offsets {greens.offsets.tolist()}")
            self.observer_row.append(greens.soil_row(int(hit[0]), roll=mode == "roll"))
        # the roll rows are at y = +offset, odd in y
        self.observer_sign = np.sign(obs[:, 1]) if mode == "roll" else np.ones(obs.shape[0])
        self.c_min, self.c_max = (float(v) for v in speed_range)
        if not (0 <= self.c_min <= self.c_max):
            raise ValueError(f"speed range {self.c_min:g}:{self.c_max:g} m/s must satisfy 0 <= MIN <= MAX")
        span = float(np.max(np.abs(self.d))) + self.c_max * self.n_mem * self.dt
        if math.isfinite(span) and span > g.xi_max * (1 + 1e-9):
            raise ValueError(f"the Green's function's xi range {g.xi_max:g} m is shorter than the layout "
                             f"needs ({span:g} m: spacing + speed_max x memory)")
        self.window = residual_window(self.n_mem)
        uniq, inv = np.unique(np.round(self.d, 9), return_inverse=True)
        n_c = max(2, 1 + int(math.ceil((self.c_max - self.c_min) / RESIDUAL_SPEED_STEP)))
        self.residual_speed = np.linspace(self.c_min, self.c_max, n_c)
        shape = self.d.shape
        self.precursor = {q: precursor_fold(greens, q, self.residual_speed, uniq)[:, inv.reshape(shape)]
                          for q in greens.quantities}                          # (n_c, nw, nw)
        self.residual = None
        if table is not None:
            self.residual = {q: static_residual(table, greens, q, self.residual_speed, uniq)[:, inv.reshape(shape)]
                             for q in greens.quantities}
        self.reset()

    # ---- state -------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to t = 0: no history, train position 0."""
        self.n = 0
        self.s = 0.0
        self._F = np.zeros((self.n_mem, self.nw))        # newest first: row l = step n-1-l
        self._X = np.zeros(self.n_mem)                   # mid-step train position of that step
        self._c = np.zeros(self.n_mem)

    @property
    def train_position(self) -> float:
        """Distance travelled since t = 0 [m] (end of the last step)."""
        return self.s

    def _check_speed(self, speed: float) -> float:
        c = float(speed)
        if not (math.isfinite(c) and self.c_min * (1 - 1e-12) <= c <= self.c_max * (1 + 1e-12)):
            raise ValueError(f"speed = {speed!r} m/s is outside the model's range "
                             f"[{self.c_min:g}, {self.c_max:g}] m/s")
        return c

    def _resid(self, q, speeds, which="residual"):
        """R(c, d) (or the precursor fold Q) at an array of speeds: (..., nw, nw), linear in c."""
        cs = self.residual_speed
        u = np.clip(np.interp(speeds, cs, np.arange(cs.size)), 0, cs.size - 1)
        i = np.minimum(np.floor(u).astype(np.intp), cs.size - 2)
        f = (np.asarray(u) - i)[..., None, None]
        R = getattr(self, which)[q]
        return (1 - f) * R[i] + f * R[i + 1]

    # ---- outputs -----------------------------------------------------------------------
    def _history_sum(self, q, s_end, skip_new: bool):
        """sum over the stored past pulses (lags l = 1.. relative to a step ending at s_end)."""
        k = min(self.n, self.n_mem - 1)
        if k == 0:
            return np.zeros(self.nw)
        lags = np.arange(1, k + 1)
        X, c, F = self._X[:k], self._c[:k], self._F[:k]
        xi = self.d[None, :, :] + (s_end - X)[:, None, None]
        q = self._q[q]
        G = _g_track(self.greens, q, xi, lags[:, None, None], c[:, None, None])      # (k, nw, nw)
        if self.residual is not None:
            G = G + self.window[lags][:, None, None] * self._resid(q, c)
        return np.einsum("lji,li->j", G, F)

    def _compliance(self, q, c):
        q = self._q[q]
        G = _g_track(self.greens, q, self.d + 0.5 * c * self.dt, 0, c) + self._resid(q, np.array(c), "precursor")
        if self.residual is not None:
            G = G + self.window[0] * self._resid(q, np.array(c))
        return G

    def predict(self, speed: float) -> dict:
        """For the step about to be taken at ``speed`` [m/s]: 'rail_free' and 'ballast_free'
        (nw,) [m] (end-of-step displacements if all forces are zero over it), 'rail_compliance'
        and 'ballast_compliance' (nw, nw) [m/N] (C[j, k]: per unit force at wheel k)."""
        c = self._check_speed(speed)
        s_end = self.s + c * self.dt
        return {"rail_free": self._history_sum("rail", s_end, True),
                "ballast_free": self._history_sum("ballast", s_end, True),
                "rail_compliance": self._compliance("rail", c),
                "ballast_compliance": self._compliance("ballast", c)}

    def _soil(self):
        """Soil at the observers at the end of the step just taken (the history includes it)."""
        out = np.zeros(len(self.observer_row))
        k = min(self.n, self.n_mem)
        if k == 0 or not self.observer_row:
            return out
        lags = np.arange(k)
        X, c, F = self._X[:k], self._c[:k], self._F[:k]
        h = self.greens.grid.soil_xi_step
        for o, row in enumerate(self.observer_row):
            rows = self.greens.soil[row]
            xi = self.observer_x[o] - self.wheels[None, :] - X[:, None]              # (k, nw)
            G = 0.0
            for p in range(rows.shape[0]):
                G = G + c[:, None] ** p * interp_lag_rows(rows[p], h, xi, lags[:, None], (-1) ** p)
            out[o] = self.observer_sign[o] * np.sum(G * F)
        return out

    def step(self, speed: float, forces) -> dict:
        """Take one step at ``speed`` [m/s] with the wheel ``forces`` [N] (downward) held over
        it; returns the end-of-step 'rail', 'ballast' (nw,), 'soil' (no,) [m],
        'train_position' [m], and the 'free'/'compliance' used (u = free + C F)."""
        F = np.asarray(forces, float).reshape(self.nw)
        if not np.all(np.isfinite(F)):
            raise ValueError("wheel forces must be finite")
        pred = self.predict(speed)
        c = float(speed)
        rail = pred["rail_free"] + pred["rail_compliance"] @ F
        ballast = pred["ballast_free"] + pred["ballast_compliance"] @ F
        X_new = self.s + 0.5 * c * self.dt
        # push the pulse (newest first); keep n_mem - 1 old pulses plus the new one
        self._F = np.roll(self._F, 1, axis=0)
        self._X = np.roll(self._X, 1)
        self._c = np.roll(self._c, 1)
        self._F[0], self._X[0], self._c[0] = F, X_new, c
        self.s = self.s + c * self.dt
        self.n += 1
        soil = self._soil()
        return {"rail": rail, "ballast": ballast, "soil": soil, "train_position": self.s,
                "rail_free": pred["rail_free"], "rail_compliance": pred["rail_compliance"]}


def simulate(model: VariableSpeedTrack, speeds, forces) -> dict:
    """Run ``model`` from its current state over speeds (n,) [m/s] and forces (n, nw) [N]:
    arrays 'rail', 'ballast' (n, nw), 'soil' (n, no), 'train_position' (n,)."""
    speeds = np.asarray(speeds, float)
    forces = np.broadcast_to(np.asarray(forces, float), (speeds.size, model.nw))
    out = {"rail": [], "ballast": [], "soil": [], "train_position": []}
    for c, F in zip(speeds, forces):
        r = model.step(c, F)
        for key in out:
            out[key].append(r[key])
    return {k: np.asarray(v) for k, v in out.items()}
