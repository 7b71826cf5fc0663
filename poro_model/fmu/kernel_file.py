"""The FMU's kernel file: made from a receptance table, written and validated in one place.

``make_kernels`` turns a :class:`~poro_model.receptance.ReceptanceTable` into the kernel arrays
for one speed, step and wheel/observer layout; ``write_kernel_file`` validates them with the
runtime's own reader (``poro_model.fmu.runtime.kernels``, numpy only, whose docstring is the
format's specification) and writes them. Every kernel file - the builder's, the tests'
synthetic ones, the benchmarks' - goes through ``write_kernel_file``.
"""

from __future__ import annotations

import os

import numpy as np

from ..receptance import ReceptanceTable, observer_kernels, zoh_kernels
from .runtime.kernels import KERNEL_FILE_NAME, KERNEL_FORMAT_VERSION, KernelFileError, Kernels, load_kernels

__all__ = ["make_kernels", "write_kernel_file", "load_kernels", "Kernels", "KernelFileError",
           "KERNEL_FILE_NAME", "KERNEL_FORMAT_VERSION"]


def make_kernels(table: ReceptanceTable, speed: float, dt: float, wheels, observers, memory: float,
                 xi_range: float = 60.0, xi_step: float = 0.1) -> tuple[dict, dict]:
    """Kernel arrays (format v1) from a table; returns (arrays, info).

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
    wheels = np.asarray(wheels, float)
    d = wheels[:, None] - wheels[None, :]                     # d[j, i] = x_j - x_i
    obs = np.asarray(observers, float).reshape(-1, 2)
    table.check_envelope(speed=speed, spacing=float(np.max(np.abs(d))), offsets=obs[:, 1])
    n_mem = int(round(memory / dt))
    if n_mem < 1:
        raise ValueError(f"memory = {memory:g} s must be at least one step dt = {dt:g} s")
    uniq, inv = np.unique(np.round(d, 9), return_inverse=True)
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


def write_kernel_file(path, arrays: dict) -> str:
    """Validate ``arrays`` as a kernel file (raises KernelFileError) and write it; returns the path."""
    Kernels(arrays, os.fspath(path))
    np.savez_compressed(path, **arrays)
    return os.fspath(path)


def _side_blocks(heave, roll):
    """(n_mem, 2n, 2n) contact kernels from heave and roll (n_mem, n, n): left then right."""
    same, cross = 0.5 * (heave + roll), 0.5 * (heave - roll)
    top = np.concatenate([same, cross], axis=2)
    return np.concatenate([top, np.concatenate([cross, same], axis=2)], axis=1)


def _make_two_rail_kernels(table, speed, dt, wheels, observers, memory, xi_range, xi_step):
    wheels = np.asarray(wheels, float)
    nw = wheels.size
    d = wheels[:, None] - wheels[None, :]
    obs = np.asarray(observers, float).reshape(-1, 2)
    table.check_envelope(speed=speed, spacing=float(np.max(np.abs(d))), offsets=obs[:, 1])
    n_mem = int(round(memory / dt))
    if n_mem < 1:
        raise ValueError(f"memory = {memory:g} s must be at least one step dt = {dt:g} s")
    uniq, inv = np.unique(np.round(d, 9), return_inverse=True)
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
