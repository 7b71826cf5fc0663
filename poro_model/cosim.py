"""Co-simulation kernels and the FMU of a track case (model spec section 6).

case file -> receptance table (poro_model.tables) -> zero-order-hold kernels for one speed,
step and wheel/observer layout (poro_model.receptance) -> kernel file -> FMU
(poro_model.fmu_build). The FMU's run time never imports the solver.

The built-in default case (``DEFAULT_CASE``) is the seed paper's section 4.2 track on its
18 m Biot layer (K = 1e-9 m3 s/kg) with a small-strain soil loss factor of 0.03 added: the
seed gives no skeleton damping, and the nearly undamped soil makes the (kx, Omega) table
ridges narrower than any practical grid (README, 'Receptance tables: accuracy').
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from .receptance import load_table, observer_kernels, zoh_kernels

__all__ = ["DEFAULT_CASE", "DEFAULT_WHEELS", "DEFAULT_OBSERVERS", "DEFAULT_SPEED", "DEFAULT_ENVELOPE",
           "make_kernels", "write_kernel_file", "build_case_fmu"]

DEFAULT_CASE = Path(__file__).resolve().parent / "data" / "default_track_case.toml"
#: wheel positions along the track at t = 0 [m]: two bogies (2.5 m wheelbase, 17.5 m apart)
DEFAULT_WHEELS = (20.0, 17.5, 2.5, 0.0)
#: fixed observers (x, y) on the ground surface [m]
DEFAULT_OBSERVERS = ((30.0, 7.5), (50.0, 7.5))
DEFAULT_SPEED = 30.0
#: table envelope of the default build: band [Hz], max speed [m/s], max spacing [m]
DEFAULT_ENVELOPE = {"band_hz": 120.0, "max_speed": 40.0, "max_spacing": 20.0}


def make_kernels(table, speed: float, dt: float, wheels, observers, memory: float,
                 xi_range: float = 60.0, xi_step: float = 0.1) -> tuple[dict, dict]:
    """Kernel arrays (the FMU's kernels.npz v1) from a table; returns (arrays, info).

    rail[l, j, i] / ballast[l, j, i]: ZOH responses at wheel j to wheel i (d = x_j - x_i);
    soil[o, k, l]: the observer kernel on xi in [-xi_range, xi_range] (xi = x_obs - x_wheel),
    step xi_step: the FMU interpolates it linearly, and the soil's content up to the table's
    kx range (~10 rad/m) needs ~0.1 m (0.25 m left ~3 % ripples on a passage).
    """
    env = table.meta["envelope"]
    if speed < 0 or speed > env["max_speed"] * (1 + 1e-9):
        raise ValueError(f"speed = {speed:g} m/s is outside the table's envelope [0, {env['max_speed']:g}] m/s")
    wheels = np.asarray(wheels, float)
    d = wheels[:, None] - wheels[None, :]                     # d[j, i] = x_j - x_i
    if np.max(np.abs(d)) > env["max_spacing"] * (1 + 1e-9):
        raise ValueError(f"wheel spacing {np.max(np.abs(d)):g} m exceeds the table's envelope "
                         f"max_spacing = {env['max_spacing']:g} m")
    n_mem = int(round(memory / dt))
    if n_mem < 1:
        raise ValueError(f"memory = {memory:g} s must be at least one step dt = {dt:g} s")
    uniq, inv = np.unique(np.round(d, 9), return_inverse=True)
    arrays = {"format_version": np.array(1), "dt": np.array(float(dt)), "speed": np.array(float(speed)),
              "n_mem": np.array(n_mem), "wheel_position": wheels}
    info = {}
    for q in ("rail", "ballast"):
        r, inf = zoh_kernels(table, speed, dt, uniq, n_mem, quantity=q)
        arrays[q] = r[:, inv.reshape(d.shape)]               # (n_mem, nw, nw)
        info[q] = {"precursor": inf["precursor"], "residual": inf["residual"],
                   "hf_tail": inf.get("hf_tail"), "distances": uniq.tolist()}
    obs = np.asarray(observers, float).reshape(-1, 2)
    arrays["observer_x"] = obs[:, 0].copy()
    arrays["observer_y"] = obs[:, 1].copy()
    xi = np.arange(-xi_range, xi_range + xi_step / 2, xi_step)
    arrays["soil_xi"] = xi
    soil = np.zeros((obs.shape[0], xi.size, n_mem))
    done = {}
    for o, (_, y) in enumerate(obs):
        j = _offset_index(table, abs(y))
        if j not in done:            # observers at the same offset share their kernel
            done[j] = observer_kernels(table, speed, dt, j, xi, n_mem)
        soil[o] = done[j]
    arrays["soil"] = soil
    return arrays, info


def _offset_index(table, y):
    offs = np.asarray(table.offsets, float)
    if offs.size == 0 or np.min(np.abs(offs - y)) > 1e-9 * max(1.0, y):
        raise ValueError(f"observer offset |y| = {y:g} m is not among the table's offsets "
                         f"{offs.tolist()} (build the table with --offsets including it)")
    return int(np.argmin(np.abs(offs - y)))


def write_kernel_file(path, arrays: dict) -> str:
    np.savez_compressed(path, **arrays)
    return os.fspath(path)


def _case_hash(case_text: str, settings: dict) -> str:
    h = hashlib.sha256(case_text.encode())
    h.update(json.dumps(settings, sort_keys=True).encode())
    return h.hexdigest()[:16]


def build_case_fmu(case_path, out_fmu, *, wheels=DEFAULT_WHEELS, observers=DEFAULT_OBSERVERS,
                   dt: float = 1e-3, memory: float = 2.0, speed: float | None = None, table=None,
                   envelope: dict | None = None, workers=None, log=print) -> Path:
    """Build the FMU of a track case: table (computed, or read from ``table``), kernels, FMU.

    Parameters
    ----------
    case_path : path of the case file (TOML, with a [track])
    out_fmu : the .fmu to write
    wheels : wheel positions at t = 0 [m] (they move towards +x at ``speed``)
    observers : (x, y) fixed ground points [m]
    dt : communication step [s]; memory : kernel memory [s]
    speed : [m/s]; default: the case's load speed if > 0, else DEFAULT_SPEED
    table : path of a table to reuse (its envelope must cover speed, spacings and offsets)
    envelope : dict for a new table (band_hz, max_speed, max_spacing); offsets = observers' |y|
    """
    from .case import load_case
    from .fmu_build import build_fmu
    from .store import save_table
    from .tables import Envelope, compute_table

    t0 = time.perf_counter()
    case = load_case(case_path)
    if case.track is None:
        raise ValueError(f"case '{case_path}' has no [track]: the FMU is of a track on the ground")
    if speed is None:
        speed = case.load.speed if case.load.speed > 0 else DEFAULT_SPEED
    obs = np.asarray(observers, float).reshape(-1, 2)
    with tempfile.TemporaryDirectory(prefix="poro_cosim_") as tmp:
        if table is None:
            env = dict(DEFAULT_ENVELOPE if envelope is None else envelope)
            wheels_a = np.asarray(wheels, float)
            env["max_spacing"] = max(env.get("max_spacing", 0.0), float(np.ptp(wheels_a)) or 1.0)
            env["max_speed"] = max(env.get("max_speed", 0.0), float(speed))
            offs = sorted(set(float(abs(y)) for y in obs[:, 1]))
            tab = compute_table(case.ground, case.track, Envelope(env["band_hz"], env["max_speed"],
                                                                  env["max_spacing"], offs),
                                workers=workers, case_text=Path(case_path).read_text())
            table = os.path.join(tmp, "table.npz")
            save_table(table, tab)
            log(f"table: {tab['kx'].size} x {tab['omega'].size} nodes in {tab['meta']['seconds']:.1f} s")
        t = load_table(table)
        arrays, info = make_kernels(t, float(speed), dt, wheels, obs, memory)
        kpath = os.path.join(tmp, "kernels.npz")
        write_kernel_file(kpath, arrays)
        pre = max(max(v["precursor"]) for v in info.values())
        log(f"kernels: {arrays['rail'].shape[0]} steps of {dt:g} s at {speed:g} m/s; "
            f"largest precursor energy fraction {pre:.2e}")
        out = build_fmu(kpath, out_fmu, model_name="PoroTrack")
    log(f"FMU: {out} ({time.perf_counter() - t0:.1f} s)")
    return Path(out)
