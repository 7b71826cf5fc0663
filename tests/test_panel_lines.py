"""The smooth ky range's part of J at the kx panels' Kronrod nodes, interpolated from the Gauss
nodes (poro_model.transforms._panel_lines, SMOOTH_FROM_GAUSS).

What must hold: with the split between the dynamic and the smooth ky range fixed per kx panel,
J_smooth(kx) is analytic on the panel, so its degree-6 interpolant from the 7 Gauss nodes is
exact to far below the tolerance at the 8 Kronrod nodes; the line path's answer is then the
same (against a tight solve, the same error at tolerance 1e-4, and agreement to ~tolerance at
1e-6) with fewer G evaluations. Cases: lightly damped Biot below and above v_S (the
truncation check's re-solves, which take whole panels from the memo), a viscoelastic layer
near c_R, the seed's 4.2 track (rail and soil) and the damped default case.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from poro_model import transforms as T
from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.ground.stiffness import surface_flexibility
from poro_model.response import moving_load_response


def _v_s(ground):
    m = ground.layers[0].medium
    return math.sqrt(m.mu / m.rho)


def _lossy(case, eta):
    top = case.ground.layers[0]
    return replace(case.ground, layers=(replace(top, medium=replace(top.medium, loss_factor=eta)),))


K9 = load_case("examples/cases/seed_4_1_K1e-9.toml")
K7 = load_case("examples/cases/seed_4_1_K1e-7.toml")
VISCO = load_case("examples/cases/seed_4_1_viscoelastic1.toml")
TRACK = load_case("examples/cases/seed_4_2_track_K1e-9.toml")
DEFAULT = load_case(DEFAULT_CASE)

CASES = {
    "Biot K = 1e-9, 0.5 v_S": (K9.ground, replace(K9.load, frequency=64.0, speed=0.5 * _v_s(K9.ground)), None),
    "Biot K = 1e-7, 1.075 v_S (truncation check)": (
        K7.ground, replace(K7.load, frequency=64.0, speed=1.075 * _v_s(K7.ground)), None),
    "viscoelastic, loss 1e-3, 0.8 v_S": (
        _lossy(VISCO, 1e-3), replace(VISCO.load, frequency=64.0, speed=0.8 * _v_s(VISCO.ground)), None),
    "seed 4.2 track, K = 1e-9, 10 Hz, 50 m/s": (TRACK.ground, replace(TRACK.load, frequency=10.0, speed=50.0),
                                               TRACK.track),
    "default case, 60 m/s": (DEFAULT.ground, replace(DEFAULT.load, speed=60.0), DEFAULT.track),
}


def _err(r, ref):
    out = [np.max(np.abs(r.u_z - ref.u_z)) / np.max(np.abs(ref.u_z))]
    if ref.rail is not None:
        out.append(np.max(np.abs(r.rail - ref.rail)) / np.max(np.abs(ref.rail)))
    return max(out)


@pytest.mark.parametrize("name", list(CASES))
def test_same_answer_with_fewer_evaluations(monkeypatch, name):
    # measured: the same error at tolerance 1e-4 against the full solve at 1e-6 (3.1e-4, 6.9e-5,
    # 4.3e-4, 1.3e-5, 3.3e-6, to two digits), agreement to <= 7e-9 at 1e-6, 10-24 % fewer G
    # evaluations at 1e-4 (each solve pays its own singular-point scan: the cache is emptied)
    ground, load, track = CASES[name]
    runs = {}
    for on in (False, True):
        monkeypatch.setattr(T, "SMOOTH_FROM_GAUSS", on)
        runs[on] = []
        for t in (1e-4, 1e-6):
            monkeypatch.setattr(T, "_SINGULAR_CACHE", {})
            runs[on].append(moving_load_response(ground, load, track=track, numerics={"tolerance": t}))
    ref = runs[False][1]
    e_off, e_on = _err(runs[False][0], ref), _err(runs[True][0], ref)
    assert e_on <= 1.1 * e_off + 1e-7              # the tolerance-1e-4 error is the quadrature's, not this
    assert _err(runs[True][1], ref) < 1e-7         # at 1e-6 the two agree far below the tolerance
    assert runs[True][0].grid["evaluations"] < 0.92 * runs[False][0].grid["evaluations"]


@pytest.mark.parametrize("name", ["Biot K = 1e-9, 0.5 v_S", "seed 4.2 track, K = 1e-9, 10 Hz, 50 m/s"])
def test_interpolated_smooth_part_is_exact_on_the_panels(name):
    # J at the nodes of the plan's first kx panels: the panel path against every node's ky
    # integral in full with the same split K (so the difference is the interpolation alone).
    # Measured 1.2e-7 of max |J| at most (3.6e-8 on the track case); the panels next to the
    # Doppler point, which the line path solves in full, 5e-4
    ground, load, _ = CASES[name]
    p = T._line_plan(ground, load, None, 1e-4, None, None, None, 801)
    kxn = 0.5 * (p.lo + p.hi)[:, None] + 0.5 * (p.hi - p.lo)[:, None] * T.GK_NODES[None, :]
    near = T._near_doppler(load, kxn)
    assert 0 < near.sum() < 0.2 * near.size
    kxn = kxn[~near]
    flex = T.CountingFlexibility(surface_flexibility)

    def kdyn(k):
        return T._kdyn(ground, load.omega - k * load.speed, load)

    def kyi(k, kc, smooth):
        return T._ky_integrals(flex, ground, load, k, 0.0, 1e-9, p.ky_lim, T._Stats(), kcore=kc, smooth=smooth,
                               parts=True)

    J = T._panel_lines(kyi, kdyn, kxn)
    kd = kdyn(kxn.ravel()).reshape(kxn.shape)
    K = np.repeat(np.sqrt(np.maximum(kd ** 2 - kxn ** 2, 0.0)).max(axis=1), kxn.shape[1])
    full, _ = kyi(kxn.ravel(), K, None)
    assert np.max(np.abs(J.ravel() - full)) < 1e-6 * np.max(np.abs(full))
