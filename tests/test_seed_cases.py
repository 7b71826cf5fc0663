"""The seed's section 4.1 case: choices the paper leaves open."""

from dataclasses import replace

import pytest

from poro_model.case import load_case
from poro_model.ground.layers import Ground
from poro_model.response import moving_load_response


@pytest.mark.parametrize("speed", [0.0, 200.0])
def test_half_space_density_does_not_matter(cases_dir, speed):
    # The seed gives no density for its stiff half-space (lambda = 2.33e11, mu = 1e11 Pa); the
    # cases use 2000 kg/m3. Halving or doubling it changes u_max by < 2e-5 (measured 1.8e-5 at
    # c = 0 and 9e-6 at 200 m/s): the base is ~1000 times stiffer than the layer, so its
    # inertia is immaterial at 64 Hz. 1e-4 is the line path's tolerance.
    case = load_case(cases_dir / "seed_4_1_K1e-9.toml")
    load = replace(case.load, speed=speed)
    u = [moving_load_response(Ground(case.ground.layers, replace(case.ground.base, rho=rho)), load).u_max
         for rho in (1000.0, 2000.0, 4000.0)]
    assert abs(u[0] / u[1] - 1) < 1e-4
    assert abs(u[2] / u[1] - 1) < 1e-4
