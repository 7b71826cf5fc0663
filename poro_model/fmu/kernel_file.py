"""The FMU's kernel file: made from a receptance table, written and validated in one place.

``make_kernels`` turns a :class:`~poro_model.receptance.ReceptanceTable` into the kernel arrays
for one speed, step and wheel/observer layout; ``write_kernel_file`` validates them, encodes them
in the binary format (float32, trimmed below a tolerance) and checks the bytes with the runtime's
own reader (``poro_model.fmu.runtime.kernels``, numpy only, whose docstring is the format's
specification). Every kernel file - the builder's, the tests' synthetic ones, the benchmarks' -
goes through ``write_kernel_file``.

Trimming (``tolerance``, relative to each kernel's largest |value|: rail, ballast, and each
observer's soil kernel): rail and ballast are stored up to the last lag where either exceeds it;
each soil row from its first to its last lag above it; the xi grid from one row before the first
to one row after the last non-zero row. Measured on the demo's kernels (default case, 2 s at
1 kHz, one observer), the default 1e-5 changes a passage's outputs by at most 1.7e-5 of their
maximum (soil; rail 1.1e-6) and float32 storage alone by 2.6e-8 (README, "The FMU").
"""

from __future__ import annotations

import os

import numpy as np

from ..receptance import ReceptanceTable, observer_kernels, zoh_kernels
from .runtime.kernels import (
    _HEADER,
    _VS_HEADER,
    _VS_RESIDUALS,
    HEADER_SIZE,
    HEADER_SIZE_RAILS,
    KERNEL_FILE_NAME,
    KERNEL_FORMAT_VERSION,
    KERNEL_MAGIC,
    VS_FORMAT_VERSION,
    VS_HEADER_SIZE,
    VS_HEADER_SIZE_RAILS,
    KernelFileError,
    Kernels,
    VariableSpeedKernels,
    decode_kernels,
    decode_variable_kernels,
    load_kernels,
)

__all__ = ["check_speed_range", "make_kernels", "make_variable_speed_kernels", "write_kernel_file",
           "encode_kernels", "load_kernels", "Kernels", "KernelFileError",
           "KERNEL_FILE_NAME", "KERNEL_FORMAT_VERSION", "DEFAULT_TOLERANCE", "VS_DEFAULT_TOLERANCE"]

#: default trimming tolerance of the kernel file (relative to each kernel's largest |value|)
DEFAULT_TOLERANCE = 1e-5
#: default of the variable-speed file (v3): at 1e-5 the trimmed band edges, summed over a long
#: memory, changed the soft track's rail by 3.4e-5 of its maximum (0.7 s memory), at 1e-6 by
#: 9e-9 (the float32 rounding alone) for a 20 % larger file (tests/test_fmu_variable_speed.py)
VS_DEFAULT_TOLERANCE = 1e-6
#: the speed series' terms p >= 1 of a lag are dropped where c_max^p |g_p| < this x max |g_0|: at
#: 1e-6 the default case's rail changed by 3.4e-6 of its maximum (2 wheels, 0.3 s memory), at 1e-7
#: by 9e-8 (float32 alone: 2e-8; tests/test_fmu_variable_speed.py); the native step skips them
ORDER_TOLERANCE = 1e-7


def _layout(table, speed, dt, wheels, observers, memory):
    """The checked layout of a build: wheel positions, their distances d[j, i] = x_j - x_i, the
    observers (x, y), the memory in steps and the distinct distances (with the inverse map)."""
    wheels = np.asarray(wheels, float)
    d = wheels[:, None] - wheels[None, :]
    obs = np.asarray(observers, float).reshape(-1, 2)
    table.check_envelope(speed=speed, spacing=float(np.max(np.abs(d))), offsets=obs[:, 1])
    n_mem = int(round(memory / dt))
    if n_mem < 1:
        raise ValueError(f"memory = {memory:g} s must be at least one step dt = {dt:g} s")
    uniq, inv = np.unique(np.round(d, 9), return_inverse=True)
    return wheels, d, obs, n_mem, uniq, inv


def make_kernels(table: ReceptanceTable, speed: float, dt: float, wheels, observers, memory: float,
                 xi_range: float = 60.0, xi_step: float = 0.1) -> tuple[dict, dict]:
    """The kernel file's in-memory arrays (full float64) from a table; returns (arrays, info).

    rail[l, j, i] / ballast[l, j, i]: ZOH responses at wheel j to wheel i (d = x_j - x_i);
    soil[o, k, l]: the observer kernel on xi in [-xi_range, xi_range] (xi = x_obs - x_wheel),
    step xi_step: the FMU interpolates it linearly, and the soil's content up to the table's
    kx range (~10 rad/m) needs ~0.1 m (0.25 m left ~3 % ripples on a passage).

    Parameters
    ----------
    table : ReceptanceTable
    speed : float
        Train speed [m/s], inside the table's envelope.
    dt : float
        Communication step [s].
    wheels : sequence of float
        Wheel positions at t = 0 [m].
    observers : sequence of (x, y)
        Fixed ground-surface observers [m]; |y| must be one of the table's offsets.
    memory : float
        Kernel memory [s], >= dt.

    A two-rail table (track rails = 2) gives 2 nw contacts, the left wheels then the right
    wheels at the same positions (``rails`` = 2, ``contact_side`` = 0 left / 1 right):
    rail[l, j, i] over the 2 nw contacts is (heave + roll)/2 between contacts on the same
    side and (heave - roll)/2 across; ``soil`` is the observers' kernel for left contacts and
    ``soil_right`` for right contacts: (heave(|y|) +- sgn(y) roll(|y|))/2 (y > 0 on the left).
    """
    if table.track.rails == 2:
        return _make_two_rail_kernels(table, speed, dt, wheels, observers, memory, xi_range, xi_step)
    wheels, d, obs, n_mem, uniq, inv = _layout(table, speed, dt, wheels, observers, memory)
    arrays = {"format_version": np.array(KERNEL_FORMAT_VERSION), "dt": np.array(float(dt)),
              "speed": np.array(float(speed)), "n_mem": np.array(n_mem), "wheel_position": wheels}
    info = {}
    for q in ("rail", "ballast"):
        r, inf = zoh_kernels(table, speed, dt, uniq, n_mem, quantity=q)
        arrays[q] = r[:, inv.reshape(d.shape)]               # (n_mem, nw, nw)
        info[q] = {"precursor": inf["precursor"], "residual": inf["residual"],
                   "hf_tail": inf.get("hf_tail"), "distances": uniq.tolist()}
    arrays["observer_x"] = obs[:, 0].copy()
    arrays["observer_y"] = obs[:, 1].copy()
    xi = np.arange(-xi_range, xi_range + xi_step / 2, xi_step)
    arrays["soil_xi"] = xi
    soil = np.zeros((obs.shape[0], xi.size, n_mem))
    done = {}
    for o, (_, y) in enumerate(obs):
        j = table.offset_index(y)
        if j not in done:            # observers at the same offset share their kernel
            done[j] = observer_kernels(table, speed, dt, j, xi, n_mem)
        soil[o] = done[j]
    arrays["soil"] = soil
    return arrays, info


def _row_range(row, threshold):
    """(start, count) of the lags of ``row`` from the first to the last |value| > threshold."""
    big = np.flatnonzero(np.abs(row) > threshold)
    return (0, 0) if big.size == 0 else (int(big[0]), int(big[-1] - big[0] + 1))


def encode_kernels(arrays: dict, tolerance: float = DEFAULT_TOLERANCE) -> bytes:
    """The kernel file's bytes (format v2) of validated in-memory ``arrays`` (see the module)."""
    if not (np.isfinite(tolerance) and 0.0 <= tolerance < 1.0):
        raise ValueError(f"tolerance = {tolerance!r} must be in [0, 1)")
    K = Kernels(arrays)
    nw, no, n_mem = K.nw, K.no, K.n_mem
    f32 = {q: getattr(K, q).astype("<f4") for q in ("rail", "ballast", "soil")}
    for q, a in f32.items():
        if not np.all(np.isfinite(a)):
            raise KernelFileError(f"'{q}' has values beyond the float32 range")
    keep = np.zeros(n_mem, bool)
    for q in ("rail", "ballast"):
        a = np.abs(f32[q])
        keep |= (a > tolerance * a.max()).any(axis=(1, 2))
    n_track = int(np.flatnonzero(keep)[-1]) + 1 if keep.any() else 1
    # soil rows (s, j, k): kernel set s (two rails: the contact's side), observer j, xi point k
    soil = f32["soil"] if K.rails == 1 else np.concatenate([f32["soil"], K.soil_right.astype("<f4")])
    if not np.all(np.isfinite(soil)):
        raise KernelFileError("'soil_right' has values beyond the float32 range")
    ranges = np.zeros((soil.shape[0], K.n_xi, 2), np.int64)
    for j in range(soil.shape[0]):
        threshold = tolerance * float(np.abs(soil[j]).max())
        for k in range(K.n_xi):
            ranges[j, k] = _row_range(soil[j, k], threshold)
    nonzero = np.flatnonzero((ranges[:, :, 1] > 0).any(axis=0))
    k0, k1 = (max(0, nonzero[0] - 1), min(K.n_xi - 1, nonzero[-1] + 1)) if nonzero.size else (0, 1)
    k1 = max(k1, k0 + 1)
    ranges = ranges[:, k0:k1 + 1]
    xi = K.soil_xi[k0:k1 + 1]
    rows = [soil[j, k0 + k, s0:s0 + c] for j in range(soil.shape[0]) for k, (s0, c) in enumerate(ranges[j])]
    values = np.concatenate([f32["rail"][:n_track].ravel(), f32["ballast"][:n_track].ravel(), *rows])
    header = np.zeros((), _HEADER)
    header["magic"] = KERNEL_MAGIC
    header_size = HEADER_SIZE if K.rails == 1 else HEADER_SIZE_RAILS
    for key, value in (("format_version", KERNEL_FORMAT_VERSION), ("header_size", header_size), ("nw", nw),
                       ("no", no), ("n_mem", n_mem), ("n_track", n_track), ("n_xi", xi.size),
                       ("n_soil", int(ranges[:, :, 1].sum())), ("dt", K.dt), ("speed", K.speed),
                       ("tolerance", tolerance)):
        header[key] = value
    planes = values.astype("<f4").view("u1").reshape(-1, 4).T
    rails = [] if K.rails == 1 else [np.array([K.rails, 0], "<u4").tobytes()]
    side = [] if K.rails == 1 else [K.contact_side.astype("<i4").tobytes()]
    parts = [header.tobytes(), *rails, *(np.asarray(a, "<f8").tobytes() for a in
                                         (K.wheel_position, K.observer_x, K.observer_y, xi)),
             *side, ranges[:, :, 0].astype("<i4").tobytes(), ranges[:, :, 1].astype("<i4").tobytes(),
             np.ascontiguousarray(planes).tobytes()]
    return b"".join(parts)


def write_kernel_file(path, arrays: dict, tolerance: float | None = None) -> str:
    """Validate ``arrays`` (raises KernelFileError), write them as a kernel file; returns the path.
    ``tolerance``: the trimming tolerance (default DEFAULT_TOLERANCE, VS_DEFAULT_TOLERANCE for a
    variable-speed file).

    The bytes are read back with the runtime's reader before anything is written.
    """
    path = os.fspath(path)
    if int(np.asarray(arrays.get("format_version", 0))) == VS_FORMAT_VERSION:
        data = encode_variable_kernels(arrays, VS_DEFAULT_TOLERANCE if tolerance is None else tolerance)
        VariableSpeedKernels(decode_variable_kernels(data, path), path)
    else:
        data = encode_kernels(arrays, DEFAULT_TOLERANCE if tolerance is None else tolerance)
        Kernels(decode_kernels(data, path), path)
    tmp = path + ".part"
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)
    return path


def _side_blocks(heave, roll):
    """(n_mem, 2n, 2n) contact kernels from heave and roll (n_mem, n, n): left then right."""
    same, cross = 0.5 * (heave + roll), 0.5 * (heave - roll)
    top = np.concatenate([same, cross], axis=2)
    return np.concatenate([top, np.concatenate([cross, same], axis=2)], axis=1)


def _make_two_rail_kernels(table, speed, dt, wheels, observers, memory, xi_range, xi_step):
    wheels, d, obs, n_mem, uniq, inv = _layout(table, speed, dt, wheels, observers, memory)
    nw = wheels.size
    arrays = {"format_version": np.array(KERNEL_FORMAT_VERSION), "dt": np.array(float(dt)),
              "speed": np.array(float(speed)), "n_mem": np.array(n_mem),
              "wheel_position": np.concatenate([wheels, wheels]), "rails": np.array(2),
              "contact_side": np.repeat(np.array([0, 1]), nw)}
    info = {}
    for q in ("rail", "ballast"):
        parts = {}
        for mode in (q, q + "_roll"):
            r, inf = zoh_kernels(table, speed, dt, uniq, n_mem, quantity=mode)
            parts[mode] = r[:, inv.reshape(d.shape)]          # (n_mem, nw, nw)
            info[mode] = {"precursor": inf["precursor"], "residual": inf["residual"],
                          "hf_tail": inf.get("hf_tail"), "distances": uniq.tolist()}
        arrays[q] = _side_blocks(parts[q], parts[q + "_roll"])
    arrays["observer_x"] = obs[:, 0].copy()
    arrays["observer_y"] = obs[:, 1].copy()
    xi = np.arange(-xi_range, xi_range + xi_step / 2, xi_step)
    arrays["soil_xi"] = xi
    left = np.zeros((obs.shape[0], xi.size, n_mem))
    right = np.zeros_like(left)
    done = {}
    for o, (_, y) in enumerate(obs):
        j = table.offset_index(y)
        if j not in done:
            done[j] = (observer_kernels(table, speed, dt, table.soil_row(j), xi, n_mem),
                       observer_kernels(table, speed, dt, table.soil_row(j, roll=True), xi, n_mem))
        heave, roll = done[j]
        sgn = float(np.sign(y))
        left[o] = 0.5 * (heave + sgn * roll)
        right[o] = 0.5 * (heave - sgn * roll)
    arrays["soil"] = left
    arrays["soil_right"] = right
    return arrays, info


# ---------------------------------------------------------------------------------------------
# variable speed (format v3)
# ---------------------------------------------------------------------------------------------
def check_speed_range(speed_range) -> tuple[float, float]:
    """(MIN, MAX) [m/s] of a variable-speed FMU, checked: two finite speeds, 0 <= MIN < MAX
    (ValueError); ``speed_range`` a pair or the text 'MIN:MAX'."""
    try:
        lo, hi = (float(v) for v in (speed_range.split(":") if isinstance(speed_range, str) else speed_range))
    except (TypeError, ValueError):
        raise ValueError(f"speed range {speed_range!r} must be two speeds MIN:MAX [m/s]") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi):
        raise ValueError(f"speed range {lo:g}:{hi:g} m/s must satisfy 0 <= MIN < MAX (finite)")
    return lo, hi


def variable_speed_grid(table, speed_range, dt: float, wheels, observers, memory: float, order: int = 2,
                        period_factor: float | None = None):
    """The Green's function grid of a variable-speed build of a table or of its plan
    (:meth:`~poro_model.receptance.table.ReceptanceTable.plan`), its working memory checked
    against the cap (ValueError naming the sizes): called before the table is computed, the
    refusal costs nothing."""
    return _variable_speed_plan(table, speed_range, dt, wheels, observers, memory, order, period_factor)[-1]


def _variable_speed_plan(table, speed_range, dt, wheels, observers, memory, order, period_factor):
    """(c_min, c_max, the checked layout of :func:`_layout`, the size-checked Green's grid)."""
    from ..receptance.greens import check_greens_size, greens_grid

    c_min, c_max = check_speed_range(speed_range)
    layout = _layout(table, c_max, dt, wheels, observers, memory)
    _, d, obs, n_mem, _, _ = layout
    grid = greens_grid(table, dt, n_mem * dt, (c_min, c_max), max(float(np.max(np.abs(d))), 1e-3),
                       order=order, period_factor=period_factor)
    check_greens_size(table, grid, table.offsets.size if obs.shape[0] else 0)
    return c_min, c_max, layout, grid


def make_variable_speed_kernels(table: ReceptanceTable, speed_range, dt: float, wheels, observers,
                                memory: float, order: int = 2, period_factor: float | None = None,
                                progress=None) -> tuple[dict, dict]:
    """The in-memory arrays of a variable-speed kernel file (format v3) and an info dict.

    The fixed-frame Green's function of the table (:func:`~poro_model.receptance.greens.
    greens_function` on the grid rule of :func:`~poro_model.receptance.greens.greens_grid`) and
    the residual / precursor tables of :class:`~poro_model.receptance.moving.VariableSpeedTrack`.
    Track rows are kept only on the band of xi each lag l can reach with speeds in the range,
    [-d_max + c_min (l + 1/2) dt, d_max + c_max (l + 1/2) dt] (d_max the largest wheel spacing)
    plus the Catmull-Rom stencil: ``track_lo`` (n_mem,) the signed node of each lag's first
    value, ``rail``/``ballast`` (P, n_mem, width). Soil rows (no, P, n_xs, n_mem) per observer.

    Parameters
    ----------
    speed_range : (float, float)
        [MIN, MAX] [m/s], 0 <= MIN < MAX <= the table's speed envelope.
    dt, memory : float
        Step and memory [s]. wheels, observers: as :func:`make_kernels`.
    order : int
        Terms - 1 of the series of the pulse's own motion in its speed (0..2).
    period_factor : float, optional
        The track rows' frequency period in units of the memory; default: 2x the memory, and
        on a flexible ground at least MIN_PERIOD = 10 s (the soil's loss law, e.g. hysteretic,
        may be non-causal; see :data:`poro_model.receptance.greens.MIN_PERIOD`, the
        same floor as the fixed-speed kernels' ground part in :func:`zoh_kernels`).

    The working memory is checked before anything is computed (:func:`variable_speed_grid`).

    A two-rail table (track rails = 2): the heave and roll Green's functions combined into side
    blocks as :func:`make_kernels` does (2 nw contacts, the left wheels then the right wheels;
    ``rail``/``ballast`` between contacts on the same rail, ``rail_cross``/``ballast_cross``
    across, ``soil``/``soil_right`` the left/right contacts' soil; see
    :func:`_two_rail_variable_arrays`). Side blocks rather than heave and roll rows: the same
    storage (two row sets per quantity) and the same cost per step (each distinct distance
    evaluates two sets), but the runtimes only pick a pair's set, with no combination of modes
    in either of them.
    """
    import time

    from ..receptance.greens import greens_function
    from ..receptance.moving import VariableSpeedTrack

    t0 = time.perf_counter()
    c_min, c_max, layout, grid = _variable_speed_plan(table, speed_range, dt, wheels, observers, memory, order,
                                                      period_factor)
    wheels, d, obs, n_mem, uniq, inv = layout
    d_max = float(np.max(np.abs(d)))
    G = greens_function(table, grid, soil=obs.shape[0] > 0, progress=progress)
    model = VariableSpeedTrack(G, wheels, [tuple(o) for o in obs], (c_min, c_max), table=table)
    h = grid.xi_step
    lags = np.arange(n_mem)
    slack = 1e-9 * max(1.0, c_max)
    k_lo = np.floor((-d_max + (c_min - slack) * (lags + 0.5) * dt) / h).astype(np.int64) - 2
    k_hi = np.floor((d_max + (c_max + slack) * (lags + 0.5) * dt) / h).astype(np.int64) + 3
    width = int(np.max(k_hi - k_lo)) + 1
    k = k_lo[:, None] + np.arange(width)[None, :]                      # (n_mem, width) signed nodes
    inside = (np.abs(k) <= grid.n_xi - 1) & (k <= k_hi[:, None])
    band = _BandRows(k, inside, np.where(inside, np.abs(k), 0), lags)
    arrays = {"format_version": np.array(VS_FORMAT_VERSION), "dt": np.array(float(dt)),
              "speed_min": np.array(c_min), "speed_max": np.array(c_max), "n_mem": np.array(n_mem),
              "wheel_position": wheels, "observer_x": obs[:, 0].copy(), "observer_y": obs[:, 1].copy(),
              "xi_step": np.array(h), "soil_xi_step": np.array(grid.soil_xi_step), "track_lo": k_lo,
              "residual_speed": model.residual_speed.copy(), "window": model.window.copy()}
    if table.track.rails == 2:
        _two_rail_variable_arrays(arrays, G, model, band, obs)
    else:
        for q in ("rail", "ballast"):
            arrays[q] = band(getattr(G, q))
            arrays["residual_" + q] = model.residual[q].copy()
            arrays["precursor_" + q] = model.precursor[q].copy()
        soil = np.zeros((obs.shape[0], grid.order + 1, grid.soil_n_xi, n_mem))
        for o, row in enumerate(model.observer_row):
            soil[o] = np.swapaxes(G.soil[row], 1, 2)
        arrays["soil"] = soil
    info = {"grid": grid, "greens_info": G.info, "seconds": time.perf_counter() - t0,
            "precursor": [max(v) for v in G.info.get("precursor", {}).values()] or [0.0]}
    return arrays, info


class _BandRows:
    """The track rows (P, n_mem, n_xi) on xi >= 0 cut to each lag's band of signed nodes k
    (n_mem, width): g_p(k h) = (-1)^p g_p(|k| h) for k < 0 (the parity), zero outside."""

    def __init__(self, k, inside, col, lags):
        self.k, self.inside, self.col, self.lags = k, inside, col, lags

    def __call__(self, rows) -> np.ndarray:
        out = np.zeros((rows.shape[0],) + self.k.shape)
        for p in range(rows.shape[0]):
            sign = np.where(self.k < 0, float((-1) ** p), 1.0)
            out[p] = np.where(self.inside, rows[p][self.lags[:, None], self.col] * sign, 0.0)
        return out


def _two_rail_variable_arrays(arrays, G, model, band, obs):
    """The two-rail entries of a variable-speed kernel file from the heave and roll Green's
    functions, as the fixed-speed file's side blocks (:func:`_side_blocks`): contacts = the
    left wheels then the right wheels; track rows ``rail``/``ballast`` between contacts on the
    same rail, (heave + roll)/2, and ``rail_cross``/``ballast_cross`` across, (heave - roll)/2
    (the runtime picks a pair's rows by its sides, no arithmetic); residual and precursor
    tables (n_c, 2 nw, 2 nw) in blocks; soil (heave(|y|) +- sgn(y) roll(|y|))/2 of left
    (``soil``) and right (``soil_right``) contacts."""
    wheels = arrays["wheel_position"]
    nw = wheels.size
    arrays.update(wheel_position=np.concatenate([wheels, wheels]), rails=np.array(2),
                  contact_side=np.repeat(np.array([0, 1]), nw))
    for q in ("rail", "ballast"):
        heave, roll = band(getattr(G, q)), band(getattr(G, q + "_roll"))
        arrays[q], arrays[q + "_cross"] = 0.5 * (heave + roll), 0.5 * (heave - roll)
        for kind in ("residual_", "precursor_"):
            table = model.residual if kind == "residual_" else model.precursor
            arrays[kind + q] = _side_blocks(table[q], table[q + "_roll"])
    n_off = G.offsets.size
    shape = (obs.shape[0], G.grid.order + 1, G.grid.soil_n_xi, G.grid.n_mem)
    left, right = np.zeros(shape), np.zeros(shape)
    for o, row in enumerate(model.observer_row):
        heave, roll = np.swapaxes(G.soil[row], 1, 2), np.swapaxes(G.soil[row + n_off], 1, 2)
        sgn = float(np.sign(obs[o, 1]))
        left[o], right[o] = 0.5 * (heave + sgn * roll), 0.5 * (heave - sgn * roll)
    arrays["soil"], arrays["soil_right"] = left, right


def _lag_range(a, thresholds):
    """(first, count) of the columns of a (Q, width) block where any row exceeds its threshold."""
    big = np.flatnonzero((np.abs(a) > thresholds[:, None]).any(axis=0))
    return (0, 0) if big.size == 0 else (int(big[0]), int(big[-1] - big[0] + 1))


def encode_variable_kernels(arrays: dict, tolerance: float = VS_DEFAULT_TOLERANCE) -> bytes:
    """The bytes of a format-v3 kernel file from validated in-memory ``arrays``: float32 rows,
    the series terms p >= 1 of a lag set to zero where c_max^p |g_p| < ORDER_TOLERANCE x max |g_0|,
    each track lag trimmed to the nodes above ``tolerance`` x the largest |value| of its term
    (all track rows together: rail and ballast, two rails also their cross-side rows), the lags
    after the last such one dropped, each soil row (s, o, p, k) trimmed to its lags above
    tolerance x that observer's (kernel set's) term's largest |value|. One rail: the 104-byte
    header; two rails: the 112-byte header of the two-rail extension."""
    if not (np.isfinite(tolerance) and 0.0 <= tolerance < 1.0):
        raise ValueError(f"tolerance = {tolerance!r} must be in [0, 1)")
    K = VariableSpeedKernels(arrays)
    nw, no, n_mem, P, S = K.nw, K.no, K.n_mem, K.n_order, K.rails
    # track rows (rail sets, then ballast sets) and soil kernel sets in the file's order
    f32 = [a.astype("<f4") for a in K.track_rows]                     # 2 S x (P, n, width)
    soil32 = np.stack(K.soil_sets).astype("<f4")                      # (S, no, P, n_xs, n_mem)
    for q, a in zip(("track rows", "soil"), (np.stack(f32), soil32)):
        if not np.all(np.isfinite(a)):
            raise KernelFileError(f"'{q}' have values beyond the float32 range")
    # the series terms p >= 1 of a lag whose largest c_max^p |g_p| is below ORDER_TOLERANCE x the
    # largest |g_0| (each track row) are set to zero: the C runtime skips them (lower order)
    for rows in f32:
        top = float(np.abs(rows[0]).max())
        for p in range(1, P):
            small = K.speed_max ** p * np.abs(rows[p]).max(axis=1) < ORDER_TOLERANCE * top
            rows[p][small] = 0.0
    both = np.concatenate(f32)                                         # (2 S P, n, width)
    thr = tolerance * np.abs(both).reshape(2 * S * P, -1).max(axis=1)
    ranges = np.array([_lag_range(both[:, l, :], thr) for l in range(K.n_track)], np.int64).reshape(-1, 2)
    kept = np.flatnonzero(ranges[:, 1] > 0)
    n_track = int(kept[-1]) + 1 if kept.size else 1
    ranges = ranges[:n_track]
    lo = K.track_lo[:n_track] + ranges[:, 0]
    track_vals = [np.concatenate([rows[p, l, r0:r0 + c] for l, (r0, c) in enumerate(ranges)])
                  for rows in f32 for p in range(P)]
    soil = soil32.reshape(S * no * P * K.n_xs, n_mem)
    sranges = np.zeros((soil.shape[0], 2), np.int64)
    top = np.abs(soil32).reshape(S * no * P, -1).max(axis=1) if no else np.zeros(0)
    for r in range(soil.shape[0]):
        sranges[r] = _row_range(soil[r], tolerance * float(top[r // K.n_xs]))
    soil_rows = [soil[r, s0:s0 + c] for r, (s0, c) in enumerate(sranges)]
    values = np.concatenate([*track_vals, *soil_rows]).astype("<f4")
    header = np.zeros((), _VS_HEADER)
    header["magic"] = KERNEL_MAGIC
    n_band = int(ranges[:, 1].sum())
    for key, value in (("format_version", VS_FORMAT_VERSION), ("header_size", VS_HEADER_SIZE if S == 1 else
                                                                VS_HEADER_SIZE_RAILS), ("nw", nw),
                       ("no", no), ("n_mem", n_mem), ("n_track", n_track), ("n_order", P),
                       ("n_c", K.residual_speed.size), ("n_xs", K.n_xs), ("n_band", n_band),
                       ("n_soil", int(sranges[:, 1].sum())), ("dt", K.dt), ("speed_min", K.speed_min),
                       ("speed_max", K.speed_max), ("xi_step", K.xi_step), ("soil_xi_step", K.soil_xi_step),
                       ("tolerance", tolerance)):
        header[key] = value
    planes = values.view("u1").reshape(-1, 4).T
    f8 = [np.asarray(a, "<f8").tobytes() for a in (K.wheel_position, K.observer_x, K.observer_y,
                                                   K.residual_speed, K.window,
                                                   *(getattr(K, k) for k in _VS_RESIDUALS))]
    rails = [] if S == 1 else [np.array([S, 0], "<u4").tobytes()]
    side = [] if S == 1 else [K.contact_side.astype("<i4").tobytes()]
    i4 = [a.astype("<i4").tobytes() for a in (lo, ranges[:, 1], sranges[:, 0], sranges[:, 1])]
    return b"".join([header.tobytes(), *rails, *f8, *side, *i4, np.ascontiguousarray(planes).tobytes()])
