"""Tests of poro_model.response: the result object, methods, sweeps and resolution warnings."""

import warnings

import numpy as np
import pytest

from poro_model.ground.layers import Ground
from poro_model.ground.materials import BiotMedium, ElasticMedium
from poro_model.loads import RectangularLoad
from poro_model.response import MovingLoadResponse, ResolutionWarning, moving_load_response, sweep


def halfspace(loss=0.3):
    return Ground((), ElasticMedium(2.0e8, 1.0e8, 1800.0, loss))


def biot_halfspace(loss=0.3):
    # the seed's soil (K = 1e-7) with a frame loss so that the fft2 images decay
    return Ground((), BiotMedium(2.33e8, 1e8, 1816.0, 1000.0, 0.4, 1.0, 5.56e9, 1.0, 1e-7, loss))


def test_result_fields_and_properties():
    load = RectangularLoad(1.0, 0.15, 0.15, 64.0, 100.0)
    r = moving_load_response(halfspace(), load, numerics={"tolerance": 1e-3})
    assert isinstance(r, MovingLoadResponse)
    assert r.method == "line" and r.speed == 100.0 and r.frequency == 64.0
    assert r.omega == pytest.approx(2 * np.pi * 64.0)
    # the maxima are located between the window's samples (tests/test_maxima.py): never below
    # the largest sample, within one sample spacing of it, and the peak's curvature over that
    # spacing bounds the gain (here 3.6e-5)
    j = np.argmax(np.abs(r.u_z))
    assert np.abs(r.u_z[j]) <= r.u_max <= np.abs(r.u_z[j]) * (1 + 1e-3)
    assert abs(r.x_at_max - r.x[j]) <= r.x[1] - r.x[0]
    assert np.isfinite(r.u_origin) and r.grid["evaluations"] > 0


def test_x_points_are_honoured_and_match_the_window():
    # the direct kx sum at requested x equals the window values (same quadrature): 1e-10
    load = RectangularLoad(1.0, 0.15, 0.15, 64.0, 100.0)
    num = {"tolerance": 1e-3}
    full = moving_load_response(halfspace(), load, numerics=num)
    xs = full.x[[100, 400, 650]]
    part = moving_load_response(halfspace(), load, x=xs, numerics=num)
    assert np.array_equal(part.x, xs)
    assert np.allclose(part.u_z, full.u_z[[100, 400, 650]], rtol=1e-10, atol=0)
    assert part.u_origin == pytest.approx(full.u_origin, rel=1e-10)


def test_line_equals_fft2_biot_moving():
    # damped Biot half-space, 1 m x 1 m load at 30 Hz moving at 100 m/s: fft2 converges with
    # a 1024^2 grid (period 80 m, S waves damped by e^-5 over it, kmax a = 20); 0.5 %
    g = biot_halfspace(0.3)
    load = RectangularLoad(1.0, 0.5, 0.5, 30.0, 100.0)
    line = moving_load_response(g, load, method="line")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResolutionWarning)
        fft = moving_load_response(g, load, method="fft2", numerics={"nk": 1024, "kmax": 40.0})
    assert abs(line.u_max / fft.u_max - 1) < 5e-3
    assert abs(line.u_origin / fft.u_origin - 1) < 5e-3


def test_sweep_normalises_by_zero_speed_even_if_not_listed():
    load = RectangularLoad(1.0, 0.15, 0.15, 64.0, 0.0)
    num = {"tolerance": 1e-3}
    s = sweep(halfspace(), load, [50.0, 150.0], numerics=num)
    u0 = moving_load_response(halfspace(), load, numerics=num).u_max
    assert s.u_max_at_zero_speed == pytest.approx(u0, rel=1e-12)
    assert np.allclose(s.u_max_normalized, s.u_max / u0)
    assert list(s.speed) == [50.0, 150.0] and s.frequency == 64.0


def test_resolution_warning_for_a_coarse_user_grid():
    load = RectangularLoad(1.0, 0.15, 0.15, 64.0, 0.0)
    with pytest.warns(ResolutionWarning, match="kmax"):
        moving_load_response(halfspace(), load, method="fft2", numerics={"nk": 64, "kmax": 20.0})
    with pytest.warns(ResolutionWarning, match="kmax"):
        moving_load_response(halfspace(), load, method="line", numerics={"kmax": 20.0, "tolerance": 1e-3})


def test_auto_is_line_and_bad_method_rejected():
    load = RectangularLoad(1.0, 0.15, 0.15, 0.0, 0.0)
    assert moving_load_response(halfspace(0.0), load, x=[0.0], numerics={"tolerance": 1e-3}).method == "line"
    with pytest.raises(ValueError):
        moving_load_response(halfspace(), load, method="fft3")
