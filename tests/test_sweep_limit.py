"""sweep: c -> 0+ is not c = 0 with hysteretic damping, said in the output and offered as the
normalisation (``normalize='limit'``, CLI ``--normalize limit``).

At c = 0 a constant load sees no loss (sgn 0 = 0); at any c > 0 every kx != 0 sees
Omega = -kx c != 0 and so the full loss factor. Case: our soft site with the seed's
hysteretic track (ballast loss 1.0), tests/cases/soft_site_track.toml.
"""

import json
from dataclasses import replace
from pathlib import Path

import pytest

from poro_model.case import load_case
from poro_model.response import has_sign_jump, sweep

PATH = Path(__file__).parent / "cases" / "soft_site_track.toml"
CASE = load_case(PATH)
LOAD = replace(CASE.load, frequency=0.0, speed=0.0)


def test_limit_normalisation_is_continuous_in_speed():
    s = sweep(CASE.ground, LOAD, [0.1], track=CASE.track, workers=1, normalize="limit")
    assert s.normalize == "limit" and s.u_max_at_zero_speed_limit is not None
    # u_max(0.1 m/s) / u_max(0+) = 1 + O(c / c_S) (c/c_S = 2e-3 here): within 1e-3 ...
    assert abs(s.u_max_normalized[0] - 1) < 1e-3
    # ... while c = 0 is off by the jump (measured +0.62 % for u_max through this track)
    jump = s.u_max_at_zero_speed_limit / s.u_max_at_zero_speed - 1
    assert abs(jump) > 3e-3
    assert s.note and "c -> 0+" in s.note and f"{100 * jump:+.2f} %" in s.note


def test_no_jump_without_hysteretic_loss_or_with_a_harmonic_load():
    viscous = replace(CASE.track, damping="viscous")
    lossless_soil = replace(CASE.ground, layers=tuple(
        replace(l, medium=replace(l.medium, loss_factor=0.0)) for l in CASE.ground.layers),
        base=replace(CASE.ground.base, loss_factor=0.0))
    assert has_sign_jump(CASE.ground, LOAD, CASE.track)
    assert has_sign_jump(CASE.ground, LOAD, None)               # the soil's loss alone
    assert not has_sign_jump(lossless_soil, LOAD, viscous)
    assert not has_sign_jump(CASE.ground, replace(LOAD, frequency=10.0), CASE.track)


@pytest.mark.slow
def test_cli_sweep_says_so(cli):
    # the text and JSON outputs carry the note and the normaliser (3 solves: ~1 min loaded)
    r = cli("sweep", str(PATH), "--speeds", "0.1:0.1:1", "--frequency", "0", "--workers", "1",
            "--normalize", "limit", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["normalized_by"] == "c->0+" and "hysteretic" in out["note"]
    assert out["u_max_at_zero_speed_limit"] > 0
