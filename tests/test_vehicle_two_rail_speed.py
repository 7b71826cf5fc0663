"""The whole vehicle (FullVehicle) on a TWO-RAIL variable-speed FMU (``speed`` an input, 2 nw
contacts): the demo's accelerating run. Checks: the equal-profile run has equal left and right
forces and rails (the symmetric check), the different profiles give a real left/right
difference, the static loads balance the whole vehicle's weight, the rail under the static
loads and a whole run at a constant speed equal the two-rail fixed-speed FMU of the same table,
and the implicit coupling over the 8 x 8 compliance holds on the FMU's outputs while the speed
changes (against the iterated coupling).

The FMUs are built from a small table of the built-in two-rail track on RIGID ground (quick; no
soil, so no observers): the variable-speed kernels (format v3's two-rail extension, 20..70 m/s)
and, from the same table, the fixed-speed two-rail kernels at 20 and 40 m/s.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_vehicle_speed import assert_iterated_equals_implicit, constant_speed_errors

from poro_model import vehicle as V
from poro_model.case import load_case
from poro_model.demo import TWO_RAIL_CASE
from poro_model.fmu.build import build_fmu
from poro_model.fmu.kernel_file import make_kernels, make_variable_speed_kernels, write_kernel_file
from poro_model.ground.layers import Ground, Rigid
from poro_model.receptance import Envelope, ReceptanceTable

RANGE = (20.0, 70.0)
MEMORY = 0.3
#: the variable-speed FMU against the fixed-speed FMU of the same table: 0.5 % of the largest
#: response (the bound of tests/test_vehicle_speed.py and tests/test_two_rail_variable_speed.py)
REL_FIXED = 5e-3


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("vehicle_two_rail_speed")
    track = load_case(TWO_RAIL_CASE).track
    assert track.rails == 2
    table = ReceptanceTable.compute(Ground((), Rigid()), track, Envelope(60.0, 70.0, 20.0, ()), workers=1)
    wheels = V.DEFAULT_WHEEL_POSITIONS
    arrays, _ = make_variable_speed_kernels(table, RANGE, 1e-3, wheels, (), MEMORY)
    write_kernel_file(d / "variable.bin", arrays)
    out = {"variable": build_fmu(d / "variable.bin", d / "variable.fmu", model_name="VehSpeed2")}
    for c in (20.0, 40.0):
        fixed, _ = make_kernels(table, c, 1e-3, wheels, (), MEMORY)
        write_kernel_file(d / f"fixed{c:g}.bin", fixed)
        out[c] = build_fmu(d / f"fixed{c:g}.bin", d / f"fixed{c:g}.fmu", model_name="VehFixed2")
    return out


def _accelerate(fmus, tmp_path, roughness):
    return V.run_accelerating(fmus["variable"], tmp_path, v_start=RANGE[0], v_end=RANGE[1], duration=0.8,
                              roughness=roughness, settle=0.1, ramp=0.05, verbose=False)


def test_track_fmu_reads_two_rails_with_a_speed_input(fmus):
    track = V.TrackFMU(fmus["variable"])
    try:
        assert track.rails == 2 and track.variable_speed and track.nw == 4 and track.nc == 8
        assert track.contact_side.tolist() == [0] * 4 + [1] * 4
        assert track.compliance.shape == (8, 8)
    finally:
        track.close()


def test_equal_profiles_give_equal_left_and_right(fmus, tmp_path):
    """The same profile on both rails: a symmetric vehicle on a symmetric track, accelerating:
    left = right forces and rails to round-off (1e-9 of the static load; 1e-9 of the rail), while
    the dynamic load is real; positions and speeds as on one rail."""
    rep = _accelerate(fmus, tmp_path, V.RailProfiles.random(1, equal=True))
    r, s = rep["result"], rep["summary"]
    F0 = r.static_loads.max()
    c = slice(r.n_settle, None)
    assert r.rails == 2 and r.forces.shape[1] == 8
    assert np.abs(r.forces[c] - r.static_loads).max() > 0.05 * F0          # a real dynamic load
    assert np.abs(r.forces[:, :4] - r.forces[:, 4:]).max() <= 1e-9 * F0
    assert np.abs(r.rail[:, :4] - r.rail[:, 4:]).max() <= 1e-9 * np.abs(r.rail).max()
    assert s["max_left_right_force_difference_N"] <= 1e-9 * F0
    assert s["speed_range_m_per_s"][0] == RANGE[0] and s["speed_range_m_per_s"][1] > 69.9
    np.testing.assert_allclose(r.train_position, np.cumsum(r.speeds) * r.dt, rtol=0, atol=1e-9)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["accelerating.json", "accelerating_rail_displacement.png", "accelerating_soil_displacement.png"]


def test_different_profiles_load_the_rails_differently(fmus, tmp_path):
    """The random common + left/right difference profiles (the demo's): each side reads its own
    rail's profile at the wheel positions, and the left/right force difference is a sizeable
    part of the dynamic load."""
    rough = V.RailProfiles.random(1)
    rep = _accelerate(fmus, tmp_path, rough)
    r = rep["result"]
    F0 = r.static_loads.max()
    late = slice(r.n_settle + 60, None)           # after the fade-in
    np.testing.assert_allclose(r.roughness_at_wheels[late, :4], rough.left(r.wheel_x[late, :4]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.roughness_at_wheels[late, 4:], rough.right(r.wheel_x[late, 4:]), rtol=0, atol=1e-15)
    diff = np.abs(r.forces[late, :4] - r.forces[late, 4:]).max()
    dyn = np.abs(r.forces[late] - r.static_loads).max()
    assert 0.05 * dyn < diff and dyn > 0.05 * F0
    stored = json.loads((tmp_path / "accelerating.json").read_text())["summary"]
    assert stored["rails"] == 2 and stored["max_left_right_force_difference_N"] == pytest.approx(diff, rel=1e-9)


def test_static_loads_balance_the_weight_and_static_rail_equals_fixed_speed(fmus, tmp_path):
    """Force balance at rest: the 8 static loads add up to the whole vehicle's weight. The rail
    under them after the preloaded settling (speed 20 m/s, the range's MIN) equals the two-rail
    fixed-speed FMU's at 20 m/s within REL_FIXED."""
    veh = V.FullVehicle()
    p = veh.params
    W = (p.car_mass + 2 * p.bogie_mass + 4 * p.wheelset_mass) * p.gravity
    kw = dict(duration=0.15, settle=0.1, ramp=0.05, roughness=V.RailProfiles.random(1))
    var = V.simulate(fmus["variable"], speed=V.ramp_speed(20.0, 70.0, 0.1, 0.15), **kw)
    fix = V.simulate(fmus[20.0], **kw)
    assert var.static_loads.sum() == pytest.approx(W, rel=1e-12)
    np.testing.assert_array_equal(var.static_loads, fix.static_loads)
    w_var = np.array(var.summary["static_rail_displacement_m"])
    w_fix = np.array(fix.summary["static_rail_displacement_m"])
    err = np.abs(w_var - w_fix).max() / np.abs(w_fix).max()
    print(f"static rail: variable-speed {w_var.max() * 1e3:.5f} mm, fixed {w_fix.max() * 1e3:.5f} mm, {err:.2e}")
    assert w_fix.min() > 0 and err < REL_FIXED
    # both rails alike under the symmetric static loads
    assert np.abs(w_var[:4] - w_var[4:]).max() <= 1e-9 * np.abs(w_var).max()


def test_constant_speed_input_equals_the_fixed_speed_fmu(fmus):
    """40 m/s held on the two-rail variable-speed FMU vs the two-rail fixed-speed FMU of the same
    table, different rail profiles: the 8 contact forces within 0.5 % of their dynamic amplitude
    and the rail within 0.5 % of its maximum."""
    err_F, err_w = constant_speed_errors(fmus["variable"], fmus[40.0], 40.0, duration=0.5,
                                         roughness=V.RailProfiles.random(2), settle=0.1, ramp=0.05)
    print(f"two rails, constant 40 m/s: forces {err_F:.2e} of the dynamic amplitude, rail {err_w:.2e} of max")
    assert err_F < REL_FIXED and err_w < REL_FIXED


def test_implicit_coupling_holds_on_the_outputs_at_changing_speed(fmus):
    """Free displacement and the 8 x 8 compliance read after setting the step's speed predict the
    FMU's end-of-step rail: the iterated coupling's residual after its first doStep is at
    round-off and its forces equal the implicit ones."""
    assert_iterated_equals_implicit(fmus["variable"], duration=0.3, roughness=V.RailProfiles.random(3),
                                    settle=0.1, ramp=0.05, speed=V.ramp_speed(20.0, 70.0, 0.1, 0.3))
