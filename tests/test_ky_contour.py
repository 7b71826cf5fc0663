"""The dynamic ky range along an arc into the complex ky plane (poro_model.transforms._contour).

Cauchy: between the real segment [0, kcore] and the arc bent to the side of sign(Omega), G of a
passive ground has no pole (its modes' k_n^2 lie on the other side) and its half-space's
sqrt(kr^2 - k^2) no cut, so both paths give the same J. What must hold: J on the arc equals J
on the axis for grounds of every kind (lightly and strongly damped, Biot and elastic, a layer
on a half-space, Omega < 0 lines, a wide load and an offset line y0, whose weight grows off
the axis); an undamped ground gets the limit of vanishing damping (the causal answer); and the
arc costs fewer evaluations, because it stays away from the nearly real poles.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from poro_model import transforms as T
from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.ground.stiffness import surface_flexibility

SEED = load_case("examples/cases/seed_4_1_K1e-9.toml")
VISCO = load_case("examples/cases/seed_4_1_viscoelastic1.toml")
SOFT = load_case("examples/cases/soft_site_track.toml")
DAMPED = load_case(DEFAULT_CASE)


def _with_loss(case, eta):
    top = case.ground.layers[0]
    return replace(case.ground, layers=(replace(top, medium=replace(top.medium, loss_factor=eta)),))


def _J(monkeypatch, ground, load, kx, y0, tol, arc, ky_max=300.0):
    monkeypatch.setattr(T, "KY_CONTOUR", arc)
    flex = T.CountingFlexibility(surface_flexibility)
    J = T._ky_integrals(flex, ground, load, kx, y0, tol, ky_max, T._Stats())
    return J, flex.count


def _v_s(ground):
    m = ground.layers[0].medium
    return math.sqrt(m.mu / m.rho)


CASES = {
    # name: (ground, load, kx, y0)
    "Biot K = 1e-9, 0.9 v_S (Omega < 0 beyond kx = 1.7)": (
        SEED.ground, replace(SEED.load, frequency=64.0, speed=0.9 * _v_s(SEED.ground)), np.linspace(-10, 10, 81), 0.0),
    "viscoelastic, loss 1e-3, 0.5 v_S": (
        _with_loss(VISCO, 1e-3), replace(VISCO.load, frequency=64.0, speed=0.5 * _v_s(VISCO.ground)),
        np.linspace(-6, 6, 49), 0.0),
    "soft clay on sand, 1.6 m wide, y0 = 3 m": (
        SOFT.ground, replace(SOFT.load, frequency=20.0, speed=40.0), np.linspace(-4, 4, 41), 3.0),
    "default case, loss 0.03, 30 Hz": (
        DAMPED.ground, replace(DAMPED.load, frequency=30.0, speed=60.0), np.linspace(-2, 2, 21), 0.0),
}


@pytest.mark.parametrize("name", list(CASES))
def test_arc_equals_axis(monkeypatch, name):
    ground, load, kx, y0 = CASES[name]
    ref, _ = _J(monkeypatch, ground, load, kx, y0, 1e-9, False)
    arc, _ = _J(monkeypatch, ground, load, kx, y0, 1e-7, True)
    p = T._ky_plan(ground, load, kx, load.omega - kx * load.speed, y0, 300.0)
    assert T._contour_lines(T.CountingFlexibility(surface_flexibility), ground, load,
                            load.omega - kx * load.speed, p).sum() >= kx.size // 2   # the arc is used
    # tolerance 1e-7 of the arc, 1e-9 of the reference: agreement to ~1e-7 of max |J| (a pole
    # crossed by the arc would leave its residue, of the order of |J| itself)
    assert np.max(np.abs(arc - ref)) < 1e-6 * np.max(np.abs(ref))


def test_arc_gives_the_limit_of_vanishing_damping(monkeypatch):
    # the lossless layer: its modes are real poles on the axis; the arc passes them on the
    # causal side. Against the axis with loss 1e-4 and 1e-5: the difference shrinks with the
    # loss (O(eta) moves of the poles), and is small at 1e-5
    load = replace(VISCO.load, frequency=64.0, speed=0.5 * _v_s(VISCO.ground))
    kx = np.linspace(-5, 5, 21)
    lossless, _ = _J(monkeypatch, VISCO.ground, load, kx, 0.0, 1e-8, True)
    scale = np.max(np.abs(lossless))
    d = [np.max(np.abs(_J(monkeypatch, _with_loss(VISCO, eta), load, kx, 0.0, 1e-8, False)[0] - lossless)) / scale
         for eta in (1e-4, 1e-5)]
    assert d[1] < 0.3 * d[0] and d[1] < 1e-3


def test_arc_needs_fewer_evaluations_and_is_more_accurate(monkeypatch):
    # the seed's 4.1 case at tolerance 1e-4: measured 2.6x fewer G evaluations (with the smooth
    # range's wider panels) and an error 5e-8 instead of 6e-5 of max |J|
    ground, load, kx, _ = CASES["Biot K = 1e-9, 0.9 v_S (Omega < 0 beyond kx = 1.7)"]
    ref, _ = _J(monkeypatch, ground, load, kx, 0.0, 1e-9, False)
    axis, n_axis = _J(monkeypatch, ground, load, kx, 0.0, 1e-4, False)
    arc, n_arc = _J(monkeypatch, ground, load, kx, 0.0, 1e-4, True)
    assert n_arc < 0.6 * n_axis
    assert np.max(np.abs(arc - ref)) < 0.1 * np.max(np.abs(axis - ref))


def test_the_quasi_static_and_the_store_stay_on_the_axis():
    flex = T.CountingFlexibility(surface_flexibility)
    load = replace(DAMPED.load, frequency=0.0, speed=0.0)
    om = np.array([0.0, 2.5e-4, 100.0])
    p = T._ky_plan(DAMPED.ground, load, np.zeros(3), om, 0.0, 100.0)
    assert T._contour_lines(flex, DAMPED.ground, load, om, p).tolist() == [False, False, True]
    other = T.CountingFlexibility(lambda g, kr, w: surface_flexibility(g, kr, w))
    assert not T._contour_lines(other, DAMPED.ground, load, om, p).any()


def _near_singular_lines(ground, load, n=6):
    """kx lines at geometric distances 1e-1 .. 1e-5 rad/m from the line's singular points
    (where a mode's pole pair +-ky_p pinches ky = 0)."""
    from poro_model.line_singularities import line_singularities

    sing = line_singularities(ground, load, -10.0, 10.0)
    ks = sing.kx[np.isfinite(sing.kx)][:n]
    off = np.geomspace(1e-5, 1e-1, 5)
    return np.sort(np.concatenate([ks[:, None] + off[None, :], ks[:, None] - off[None, :]]).ravel())


@pytest.mark.parametrize("speed", [0.45, 0.9])
def test_mapped_first_arc_panel_near_the_pinch(monkeypatch, speed):
    # next to a singular point the pole pair +-ky_p sits |ky_p| from the arc's start t = 0;
    # the arc in t = kcore u^2 (ARC_MAP, split at ARC_SPLIT) halves the bisection levels
    # towards it. Same J (against the axis at tolerance 1e-9: within 1e-6 of max |J| at
    # tolerance 1e-7, as the unmapped arc; measured 2e-11 and 1.6e-10), and at the sweep's
    # tolerance 1e-4 measured 36-39 % fewer G evaluations on these 60 lines (0.45, 0.9 v_S)
    ground = SEED.ground
    load = replace(SEED.load, frequency=64.0, speed=speed * _v_s(ground))
    kx = _near_singular_lines(ground, load)
    ref, _ = _J(monkeypatch, ground, load, kx, 0.0, 1e-9, False)
    scale = np.max(np.abs(ref))
    out = {}
    for mapped in (False, True):
        monkeypatch.setattr(T, "ARC_MAP", mapped)
        J7, _ = _J(monkeypatch, ground, load, kx, 0.0, 1e-7, True)
        J4, n4 = _J(monkeypatch, ground, load, kx, 0.0, 1e-4, True)
        out[mapped] = (np.max(np.abs(J7 - ref)) / scale, np.max(np.abs(J4 - ref)) / scale, n4)
    assert out[True][0] < 1e-6 and out[False][0] < 1e-6
    assert out[True][1] < 1e-4
    assert out[True][2] < 0.7 * out[False][2]
