"""Receptance table files.

Format (NumPy ``.npz``, no pickled objects), version 1:

| entry | shape, dtype | meaning |
| --- | --- | --- |
| ``meta`` | 0-d str | JSON: ``format`` = "poro-model receptance table", ``format_version`` = 1, ``package_version``, ``created`` (UTC ISO time), ``case_text`` (the case file as given), ``track`` (the track parameters), ``envelope`` (band_hz, max_speed, max_spacing, offsets), ``grid`` (n_kx, dk, kx_max, n_omega, domega, omega_max, taper, tolerance), ``quantities`` (what each array is), ``seconds``, ``evaluations`` |
| ``kx`` | (n_kx,) float | kx = j dk >= 0 [rad/m] |
| ``omega`` | (n_omega,) float | Omega = m dW >= 0 [rad/s] |
| ``d_rail``, ``d_sleeper``, ``d_ballast`` | (n_kx, n_omega) complex | T - T_rigid per unit rail point force [m/N] |
| ``soil`` | (n_offsets, n_kx, n_omega) complex | soil surface u_z at the offsets per unit rail force [m/N] |
| ``offsets`` | (n_offsets,) float | y of the soil rows [m] |

T(-kx, Omega) = T(kx, Omega) and T(kx, -Omega) = conj T(kx, Omega). T_rigid is the same track
on rigid ground, in closed form from ``meta['track']`` (poro_model.receptance.sheng_transfer).
Reading checks ``format`` and ``format_version`` (poro_model.receptance.load_table).
"""

from __future__ import annotations

import json
import os

import numpy as np

from .receptance import TRACK_QUANTITIES, TableFormatError, load_table

__all__ = ["save_table", "load_table", "TableFormatError"]


def save_table(path, table: dict) -> str:
    """Write a table dict (from poro_model.tables.compute_table) atomically; returns the path."""
    path = os.fspath(path)
    tmp = path + ".part.npz"
    arrays = {"meta": np.array(json.dumps(table["meta"])), "kx": table["kx"], "omega": table["omega"],
              "soil": table["soil"], "offsets": table["offsets"]}
    for q in TRACK_QUANTITIES:
        arrays["d_" + q] = table["delta"][q]
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    os.replace(tmp, path)
    return path
