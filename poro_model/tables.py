"""Stationary receptance tables T(kx, Omega) of a track on a layered ground (model spec section 6).

Every track-ground equation depends on (kx, Omega) only, so one stationary table serves
every load speed: the moving-frame response at speed c is T evaluated at Omega = omega - kx c
(poro_model.receptance). This module computes tables with the solver; reading and using
them needs numpy only.

Validity envelope and grid (the stated rule)
--------------------------------------------
An envelope is a frequency band f_band [Hz] (what the wheels see, |omega| <= 2 pi f_band), a
maximum speed c_max [m/s], a maximum wheel spacing d_max [m] and the soil offsets y [m].

* kx range: K = max(1.5 omega_band / max(c_S - c_max, c_S / 4), 4 beta_P), with c_S the
  smallest shear speed of the ground and beta_P = (k_P / EI)^(1/4) the rail-on-pads
  wavenumber: beyond it the soil's waves are evanescent and the rail's bending makes
  T - T_rigid negligible (the tabulated part decays like kx^-8).
* Omega range: W = omega_band + K c_max, the largest Doppler-shifted frequency.
* Both axes extend by 1/(1 - 0.15) so that the 15 % taper of the table edges (receptance
  module) lies outside the envelope.
* Spacing: nodes uniform in u = x/d + 4 asinh(x/s) (poro_model.receptance.axis_map), with
  d = dk = 0.1 rad/m, s = 0.01 rad/m in kx and d = dW = 2 pi * 1.5 Hz, s = 1e-3 rad/s in
  Omega by default: uniform far out, about 9 nodes per decade near 0 (the wheel spacing sets the
  kx quadrature of the moving-frame transforms, which interpolates the table, not the table
  grid); the benchmark (benchmarks/receptance_table.py) reports the change when both are
  halved.
* Each entry's ky integral (the ground's A6) is converged to a relative tolerance of 1e-3.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from .layers import Ground, Rigid
from .materials import BiotMedium, ElasticMedium
from .receptance import FORMAT, FORMAT_VERSION, TAPER, TRACK_QUANTITIES, axis_nodes, sheng_transfer
from .track import Track

__all__ = ["Envelope", "table_grid", "compute_table"]

#: (a, s) of the axis maps u = x/d + a asinh(x/s): ~9 nodes per decade of kx below 0.1 rad/m
#: and ~9 per decade of Omega below dW, down to 1e-2 rad/m and 1e-3 rad/s
MAP_K = (4.0, 0.01)
MAP_W = (4.0, 1e-3)


class Envelope(dict):
    """Validity envelope: band_hz, max_speed [m/s], max_spacing [m], offsets [m] (soil y)."""

    def __init__(self, band_hz=250.0, max_speed=100.0, max_spacing=20.0, offsets=(5.0, 10.0)):
        for name, v, lo in (("band_hz", band_hz, 0.0), ("max_speed", max_speed, -1e-300),
                            ("max_spacing", max_spacing, 0.0)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > lo):
                raise ValueError(f"envelope {name} = {v!r} must be a finite number > {max(lo, 0):g}")
        offs = tuple(float(y) for y in offsets)
        if any((not math.isfinite(y)) or y < 0 for y in offs):
            raise ValueError(f"envelope offsets {offsets!r} must be finite and >= 0")
        super().__init__(band_hz=float(band_hz), max_speed=float(max_speed),
                         max_spacing=float(max_spacing), offsets=list(offs))


def _min_shear_speed(ground: Ground) -> float:
    speeds = [m.shear_speed for m in ground.media if isinstance(m, (BiotMedium, ElasticMedium))]
    return min(speeds) if speeds else math.inf


def table_grid(ground: Ground, track: Track, envelope: Envelope, dk=None, dw=None):
    """The table's axes (kx, omega) for an envelope (rule in the module docstring)."""
    wb = 2 * math.pi * envelope["band_hz"]
    cs = _min_shear_speed(ground)
    cmax = envelope["max_speed"]
    beta_p = (track.pad_stiffness / track.EI) ** 0.25
    K = 4 * beta_p
    if math.isfinite(cs):
        K = max(K, 1.5 * wb / max(cs - cmax, cs / 4))
    W = wb + K * cmax
    K /= (1 - TAPER)
    W /= (1 - TAPER)
    dk = float(dk) if dk else 0.1
    dw = float(dw) if dw else 2 * math.pi * 1.5
    return axis_nodes(K, dk, *MAP_K), axis_nodes(W, dw, *MAP_W), (dk, dw)


def _a6_chunk(args):
    """Worker: A6 at y = 0 and at each offset for a chunk of (kx, Omega) nodes."""
    from .transforms import line_flexibility

    ground, kx, om, L, offsets, tol = args
    out = []
    evals = 0
    for y in (0.0,) + tuple(offsets):
        v, info = line_flexibility(ground, kx, om, L, y, tolerance=tol)
        out.append(v)
        evals += info["evaluations"]
    return np.array(out), evals


def compute_table(ground: Ground, track: Track, envelope: Envelope | None = None, *,
                  dk=None, dw=None, tolerance: float = 1e-3, workers: int | None = None,
                  case_text: str | None = None, progress=None) -> dict:
    """Compute a receptance table; returns the dict that poro_model.store.save_table writes.

    Parameters
    ----------
    ground, track : the case's ground and track
    envelope : Envelope (default: 250 Hz, 100 m/s, 20 m, offsets 5 and 10 m)
    dk, dw : table spacing [rad/m], [rad/s] (default: the stated rule)
    tolerance : relative tolerance of each ky integral (default 1e-3: against 1e-4 it saves
        16 % of the evaluations and changes the moving rail receptance by 1.3e-5, far below
        the table's interpolation error of ~0.5 %)
    workers : processes (default: all cores)
    case_text : the case file as given (stored as provenance)
    """
    from . import __version__

    env = envelope if envelope is not None else Envelope()
    t0 = time.perf_counter()
    kx, om, (dk, dw) = table_grid(ground, track, env, dk, dw)
    K, W = np.meshgrid(kx, om, indexing="ij")
    kf, wf = K.ravel(), W.ravel()
    L = track.ballast_half_width
    offsets = tuple(env["offsets"])
    if isinstance(ground.base, Rigid) and not ground.layers:
        a6 = np.zeros((1 + len(offsets), kf.size), complex)
        evals = 0
    else:
        workers = workers or os.cpu_count() or 1
        n_chunks = max(1, min(4 * workers, kf.size // 256))
        # interleave so that chunks have similar cost (high Omega costs more)
        order = np.arange(kf.size)
        parts = [order[i::n_chunks] for i in range(n_chunks)]
        jobs = [(ground, kf[p], wf[p], L, offsets, tolerance) for p in parts]
        a6 = np.empty((1 + len(offsets), kf.size), complex)
        evals = 0
        if workers <= 1:
            results = map(_a6_chunk, jobs)
        else:
            import concurrent.futures as cf
            import multiprocessing as mp

            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
            pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
            results = pool.map(_a6_chunk, jobs)
        for i, (p, (vals, ev)) in enumerate(zip(parts, results)):
            a6[:, p] = vals
            evals += ev
            if progress:
                progress(i + 1, len(parts))
        if workers > 1:
            pool.shutdown()
    tdict = track.as_dict()
    full = sheng_transfer(tdict, kf, wf, a6[0])
    rigid = sheng_transfer(tdict, kf, wf, 0.0)
    shape = K.shape
    delta = {q: (full[q] - rigid[q]).reshape(shape) for q in TRACK_QUANTITIES}
    soil = np.stack([(full["force"] * a6[1 + j]).reshape(shape) for j in range(len(offsets))]) \
        if offsets else np.zeros((0,) + shape, complex)
    seconds = time.perf_counter() - t0
    meta = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "package_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "case_text": case_text, "track": tdict, "envelope": dict(env),
        "grid": {"n_kx": int(kx.size), "dk": dk, "map_k": list(MAP_K), "kx_max": float(kx[-1]),
                 "n_omega": int(om.size), "domega": dw, "map_omega": list(MAP_W),
                 "omega_max": float(om[-1]), "taper": TAPER, "tolerance": tolerance},
        "quantities": {"rail": "w_R per unit rail point force [m/N], stored as T - T_rigid",
                       "sleeper": "w_S, same", "ballast": "w_B, same",
                       "soil": "soil surface u_z at offsets y per unit rail force [m/N]"},
        "seconds": seconds, "evaluations": int(evals),
    }
    return {"meta": meta, "kx": kx, "omega": om, "delta": delta, "soil": soil,
            "offsets": np.asarray(offsets, float)}
