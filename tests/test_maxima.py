"""Reported maxima are located, not read on the output grid.

u_max, rail_max, sleeper_max, ballast_max and x_at_max of the line path come from
``response.locate_maxima``: the 801-point window sampled, then the brackets of the largest
samples resampled and narrowed until the step is ~1e-5 of the sample spacing. Case: our soft
layered site (tests/cases/soft_site_track.toml) under a moving load, with and without the
track.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from poro_model import transforms as T
from poro_model.case import load_case
from poro_model.response import moving_load_response, sweep

CASE = load_case(Path(__file__).parent / "cases" / "soft_site_track.toml")
NAMES = ("u_z", "rail", "sleeper", "ballast")


@pytest.mark.parametrize("with_track", [False, True])
def test_maxima_located_between_samples(with_track):
    track = CASE.track if with_track else None
    res = moving_load_response(CASE.ground, replace(CASE.load, speed=30.0), track=track)
    X = res.grid["window"]
    dx = 2 * X / 800
    names = NAMES if with_track else NAMES[:1]
    # an independent dense search: 801 points within two sample spacings of each maximum
    pts = np.concatenate([np.linspace(res.maxima[n][1] - 2 * dx, res.maxima[n][1] + 2 * dx, 801)
                          for n in names])
    dense = np.abs(res.line_result.evaluate(pts)).reshape(-1, len(names), 801)
    for i, name in enumerate(names):
        sampled = float(np.max(np.abs(getattr(res, name))))
        located = res.maxima[name][0]
        # never below the samples; the dense search finds nothing larger (1e-10: round-off of
        # the direct sum) and its best point lies within 1e-7 of the located value (its step
        # 2e-4 m gives a dx^2 |u''| / 2 deficit ~ 1e-8 on these ~1 m scales)
        assert located >= sampled
        d = dense[i, i].max()
        assert d <= located * (1 + 1e-10)
        assert d >= located * (1 - 1e-7)
    assert (res.u_max, res.x_at_max) == res.maxima["u_z"]
    if with_track:
        assert res.rail_max == res.maxima["rail"][0]


def test_harmonic_maximum_between_samples():
    # a moving harmonic load (10 Hz, 30 m/s) on the soft site: the sampled maximum is below
    # the located one, which no denser sampling exceeds
    res = moving_load_response(CASE.ground, replace(CASE.load, frequency=10.0, speed=30.0))
    located, x0 = res.maxima["u_z"]
    assert located > float(np.max(np.abs(res.u_z)))
    dx = 2 * res.grid["window"] / 800
    dense = np.abs(res.line_result.evaluate(np.linspace(x0 - 2 * dx, x0 + 2 * dx, 801))[0]).max()
    assert located * (1 - 1e-7) <= dense <= located * (1 + 1e-10)


def test_sweep_reports_located_maxima():
    # sweep's u_max is the located one (the same call per speed)
    s = sweep(CASE.ground, CASE.load, [30.0], workers=1)
    r = moving_load_response(CASE.ground, replace(CASE.load, speed=30.0))
    assert s.u_max[0] == pytest.approx(r.u_max, rel=1e-12)


def test_line_result_evaluates_any_x():
    # the direct sum at new x equals a fresh computation at those x (same plan: same window)
    load = replace(CASE.load, speed=30.0)
    r1 = T.line_response(CASE.ground, load, x=[0.0, 1.3, -2.7], window=12.0)
    r2 = T.line_response(CASE.ground, load, x=[0.0], window=12.0)
    assert np.allclose(r2.evaluate([1.3, -2.7])[0], r1.u[1:], rtol=1e-12, atol=0)


def test_two_rail_side_maxima_located():
    # two rails, load on the left rail only (the sides differ): every side line's maximum is
    # located like the single rail's (never below its samples, no denser search exceeds it),
    # and rail_max is the larger side's located maximum
    two = load_case(Path(__file__).parents[1] / "examples" / "cases" / "two_rail_default.toml")
    res = moving_load_response(two.ground, replace(two.load, speed=30.0), track=two.track, rails="left")
    X = res.grid["window"]
    dx = 2 * X / 800
    names = ("u_z",) + tuple(res.sides)
    pts = np.concatenate([np.linspace(res.maxima[n][1] - 2 * dx, res.maxima[n][1] + 2 * dx, 801)
                          for n in names])
    dense = np.abs(res.line_result.evaluate(pts)).reshape(-1, len(names), 801)
    for i, name in enumerate(names):
        sampled = float(np.max(np.abs(res.u_z if name == "u_z" else res.sides[name])))
        located = res.maxima[name][0]
        assert located >= sampled
        assert located * (1 - 1e-7) <= dense[i, i].max() <= located * (1 + 1e-10)
    assert res.side_max("rail_left") == res.maxima["rail_left"][0] > res.side_max("rail_right")
    assert res.rail_max == res.maxima["rail_left"][0]
