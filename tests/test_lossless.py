"""A fully lossless ground never hangs: a prompt one-line error naming the loss factor.

Case: tests/cases/soft_site_lossless.toml (ours: two elastic layers on an elastic half-space,
every loss factor 0). Before, ``response`` at 10 Hz and 30 m/s printed nothing for 150 s (the
adaptive quadrature bisecting towards poles on the real axis).
"""

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from poro_model.case import load_case
from poro_model.ground.materials import ParameterError
from poro_model.receptance import Envelope, ReceptanceTable
from poro_model.response import moving_load_response, sweep

PATH = Path(__file__).parent / "cases" / "soft_site_lossless.toml"
CASE = load_case(PATH)


@pytest.mark.parametrize("track", [None, CASE.track])
def test_harmonic_load_on_lossless_ground_is_refused(track):
    t0 = time.perf_counter()
    with pytest.raises(ParameterError, match=r"layers\[0\]\.loss_factor"):
        moving_load_response(CASE.ground, CASE.load, track=track)
    with pytest.raises(ParameterError, match="lossless"):
        sweep(CASE.ground, CASE.load, [0.0, 30.0], track=track, workers=1)
    with pytest.raises(ParameterError, match="lossless"):
        ReceptanceTable.compute(CASE.ground, CASE.track, Envelope(10.0, 30.0, 5.0, ()), workers=1)
    assert time.perf_counter() - t0 < 2.0   # before any G evaluation


def test_cli_error_is_one_line(cli):
    r = cli("response", str(PATH), timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("poro-model: error: the ground is lossless")
    assert "layers[0].loss_factor" in lines[0]


def test_constant_subcritical_load_on_lossless_ground_is_solved():
    # f = 0 below the slowest Rayleigh speed: no pole reaches the path, a finite real result
    res = moving_load_response(CASE.ground, replace(CASE.load, frequency=0.0, speed=20.0), x=[0.0])
    assert np.isfinite(res.u_max) and res.u_max > 0
    assert abs(res.u_origin.imag) < 1e-9 * abs(res.u_origin)


def test_any_loss_is_accepted():
    # a loss factor anywhere lifts the refusal (the solver then runs as usual)
    from poro_model.response import check_losses
    lay = CASE.ground.layers[1]
    g = replace(CASE.ground, layers=(CASE.ground.layers[0], replace(lay, medium=replace(lay.medium, loss_factor=0.01))))
    check_losses(g, 10.0, 30.0)
