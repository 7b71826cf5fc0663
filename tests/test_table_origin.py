"""The receptance table at the static singularity: a soft layered site on a half-space base.

On a half-space base G(kr, 0) ~ C/kr, so the table's T grows like (C/pi) ln(1/k) towards
(kx, Omega) = (0, 0), where a constant moving load's path Omega = -kx c starts. The table
stores the bounded remainder and adds the logarithm S in closed form; the crossing of
Omega = 0 (where hysteretic losses jump) is a node of the kx rule with the mean of both
sides. Case: tests/cases/soft_site_track.toml (ours: 2.5 m soft clay, 8 m Biot sand, elastic
half-space; the seed's hysteretic track).
"""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from poro_model.case import load_case
from poro_model.receptance import Envelope, ReceptanceTable, moving_receptance
from poro_model.receptance.table import static_singular_coefficient
from poro_model.response import moving_load_response

CASE = load_case(Path(__file__).parent / "cases" / "soft_site_track.toml")
SPEED = 30.0


@pytest.fixture(scope="module")
def table():
    # band 2 Hz, c <= 30 m/s: the default grid rule (196 x 110 nodes)
    return ReceptanceTable.compute(CASE.ground, CASE.track, Envelope(2.0, SPEED, 5.0, ()), workers=1)


def _direct(f, x=(0.0,)):
    # point-like rail load (a = 1 cm) to compare with the table's unit point force
    load = replace(CASE.load, frequency=f, speed=SPEED, half_length=0.01)
    # (default tolerance 1e-4: it differs from 1e-6 by 1.6e-6 here)
    return moving_load_response(CASE.ground, load, track=CASE.track, x=list(x)).rail


def test_static_singular_coefficient_is_the_base_boussinesq_constant():
    # layers over an elastic half-space: lim kr G(kr, 0) = (lam + 2 mu) / (2 mu (lam + mu)) of
    # the base (the layers are thin against 1/kr); sampled at kr depth = 1e-9 (error ~ 1e-9)
    b = CASE.ground.base
    expect = (b.lam + 2 * b.mu) / (2 * b.mu * (b.lam + b.mu))
    assert abs(static_singular_coefficient(CASE.ground) / expect - 1) < 1e-6


def test_singular_transfer_closed_form(table):
    # (1/2 pi) int S(kx, w - kx c) e^{i kx d} dkx: closed form against adaptive quadrature of
    # S itself (a log singularity at kx = 0 for w = 0, split there); quad to 1e-10
    def S(k, om):
        return table.singular(k, om, floor=False)   # the exact S, as the transform
    for w, d in ((0.0, 0.0), (0.0, 2.5), (2 * math.pi * 10, 0.0), (2 * math.pi * 10, -3.0)):
        def re(k, w=w, d=d):
            return (S(k, w - k * SPEED) * np.cos(k * d)).real

        def im(k, w=w, d=d):
            return (S(k, w - k * SPEED) * np.sin(k * d)).real

        kmax = 60.0 / table.singular_scales[0]
        pts = [w / SPEED] if w else []
        num = sum(quad(f, a, b, points=[p for p in pts if a < p < b] or None, limit=400,
                       epsabs=0, epsrel=1e-11)[0] * u
                  for f, u in ((re, 1), (im, 1j)) for a, b in ((-kmax, 0.0), (0.0, kmax))) / (2 * math.pi)
        got = table.singular_transfer(SPEED, [w], [d])[0, 0]
        assert abs(got - num) < 1e-9 * abs(num), (w, d)


def test_constant_load_through_the_static_singularity(table):
    # the case: the table's rail receptance of a constant load at 30 m/s, before the
    # treatment +0.52 % (halving with each halving of the grid) and complex; now within 0.5 %
    # of the direct solution (measured 2e-4: the table's ky tolerance of 1e-3 sets the floor)
    # and real (a constant load's moving-frame response is real: imaginary part 0 to 1e-12).
    x = np.array([0.0, -2.5, 2.5])
    ref = _direct(0.0, x)
    h = moving_receptance(table, SPEED, [0.0], x, "rail")[0]
    assert np.max(np.abs(h - ref)) < 5e-3 * abs(ref[0])
    assert np.max(np.abs(h.imag)) < 1e-12 * abs(ref[0])


@pytest.mark.slow
def test_constant_load_converged_under_refinement():
    # default, half and quarter spacing (~2 min on 2 cores): each within 5e-4 of the direct
    # solution (measured 2e-4, 1e-5, 1.2e-4; before the treatment +0.52, +0.25, +0.11 %: the
    # remaining scatter is the ky tolerance 1e-3 of the table's entries, not the grid)
    ref = _direct(0.0)[0]
    for scale in (1.0, 0.5, 0.25):
        t = ReceptanceTable.compute(CASE.ground, CASE.track, Envelope(2.0, SPEED, 5.0, ()),
                                    dk=0.1 * scale, dw=2 * math.pi * 1.5 * scale)
        h = moving_receptance(t, SPEED, [0.0], 0.0, "rail")[0]
        assert abs(h - ref) < 5e-4 * abs(ref), scale


def test_two_rail_heave_carries_twice_the_logarithm():
    # heave per unit load on each rail puts F(0, 0) = 2 on the ground, so the heave quantities grow
    # like 2 (C/pi) ln(1/k): the table subtracts 2 S (with 1 S a logarithm stayed in the
    # interpolated remainder). The seed track on two rails over the soft site, constant load at
    # 30 m/s: the heave rail within 1e-3 of the direct two-rail solution (measured 5e-4; 1.4e-3
    # with 1 S)
    two = load_case(Path(__file__).parent.parent / "examples" / "cases" / "two_rail_default.toml")
    tab = ReceptanceTable.compute(CASE.ground, two.track, Envelope(2.0, SPEED, 5.0, ()), workers=1)
    assert tab.singular_factor("rail") == pytest.approx(2.0, rel=1e-6)
    assert tab.singular_factor("rail_roll") == 0.0
    load = replace(two.load, frequency=0.0, speed=SPEED, half_length=0.01)
    ref = moving_load_response(CASE.ground, load, track=two.track, x=[0.0], rails="both").sides["rail_left"][0]
    h = moving_receptance(tab, SPEED, [0.0], 0.0, "rail")[0]
    assert abs(h - ref) < 1e-3 * abs(ref)
