"""Two-rail track responses (line path): the symmetric load is the whole-track single beam, one-side
loads mirror, superposition of one-side loads, the soil field's mirror symmetry.

The example case examples/cases/two_rail_default.toml at 20 Hz, at rest (c = 0: the kx integrand
is even, half the work); tolerance 1e-3 keeps each solve to a few seconds (the checks below are
exact or relative to that tolerance).
"""

from dataclasses import replace

import numpy as np
import pytest

from poro_model.case import load_case
from poro_model.response import line_response, moving_load_response
from poro_model.track import whole_track

CASE = load_case("examples/cases/two_rail_default.toml")
LOAD = replace(CASE.load, frequency=20.0, speed=0.0)
X = np.array([-6.0, -1.0, 0.0, 0.5, 4.0])
TOL = 1e-3


def _line(rails, y):
    return line_response(CASE.ground, LOAD, x=X, y=y, track=CASE.track, rails=rails, tolerance=TOL)


@pytest.fixture(scope="module")
def left2():
    return _line("left", 2.0)


def test_symmetric_load_is_the_whole_track_single_beam():
    # the same quadrature on the same integrands: equal to round-off
    two = moving_load_response(CASE.ground, LOAD, x=X, track=CASE.track, numerics={"tolerance": TOL})
    one = moving_load_response(CASE.ground, replace(LOAD, amplitude=2.0 * LOAD.amplitude), x=X,
                               track=whole_track(CASE.track), numerics={"tolerance": TOL})
    np.testing.assert_allclose(two.u_z, one.u_z, rtol=1e-12)
    for name in ("rail", "sleeper", "ballast"):
        for side in ("left", "right"):
            np.testing.assert_allclose(two.sides[f"{name}_{side}"], getattr(one, name), rtol=1e-12)
    assert two.rail_max == pytest.approx(one.rail_max, rel=1e-12)


def test_one_side_loads_mirror(left2):
    # the right-rail load seen at y = -2 is the left-rail load seen at y = +2, exactly
    right = _line("right", -2.0)
    np.testing.assert_allclose(right.u, left2.u, rtol=1e-13)
    for name in ("rail", "sleeper", "ballast"):
        np.testing.assert_allclose(right.lines[f"{name}_right"], left2.lines[f"{name}_left"], rtol=1e-13)
        np.testing.assert_allclose(right.lines[f"{name}_left"], left2.lines[f"{name}_right"], rtol=1e-13)
    # and the loaded rail deflects more than the other one
    assert np.abs(left2.lines["rail_left"][2]) > 3 * np.abs(left2.lines["rail_right"][2])


def test_superposition_and_soil_mirror_symmetry(left2):
    # left + right = both (each solve adapts its own kx panels, so to the tolerance: 3e-3 of
    # the largest value); the symmetric load's soil field is even in y exactly, a one-side
    # load's is not (the roll part)
    both = _line("both", 2.0)
    right = _line("right", 2.0)
    both_m = _line("both", -2.0)
    np.testing.assert_array_equal(both.u, both_m.u)
    s = left2.u + right.u
    assert np.max(np.abs(s - both.u)) < 3 * TOL * np.max(np.abs(both.u))
    for key in both.lines:
        v = left2.lines[key] + right.lines[key]
        assert np.max(np.abs(v - both.lines[key])) < 3 * TOL * np.max(np.abs(both.lines[key])), key
    assert np.max(np.abs(left2.u - right.u)) > 0.05 * np.max(np.abs(left2.u))


def _case_file(tmp_path, load_extra=""):
    text = open("examples/cases/two_rail_default.toml").read()
    text = text.replace("speed = 30.0", "speed = 0.0" + load_extra)
    text += "\n[numerics]\ntolerance = 1e-3\n"
    p = tmp_path / "case.toml"
    p.write_text(text)
    return p


def test_cli_response_two_rail_keys(tmp_path, capsys):
    import json

    from poro_model import cli
    code = cli.main(["response", str(_case_file(tmp_path, '\nrails = "left"')), "--x=0,2", "--json"])
    out, err = capsys.readouterr()
    assert code == 0
    data = json.loads(out)
    assert data["rails"] == "left"
    for key in ("rail_left_max", "rail_right_max", "sleeper_left_max", "ballast_right_max", "rail_max"):
        assert key in data
    assert data["rail_left_max"] > 3 * data["rail_right_max"]
    assert data["rail_max"] == data["rail_left_max"]
    assert set(data["line"]) >= {"x", "u_z", "rail_left", "rail_right", "ballast_left", "ballast_right"}
    code = cli.main(["response", str(_case_file(tmp_path, '\nrails = "left"')), "--method", "fft2"])
    out, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "fft2" in err
