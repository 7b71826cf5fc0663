"""The vehicle on a variable-speed FMU (speed an input, train_position an output): the
accelerating run of the example, positions from the integrated speed, the implicit coupling at a
changing speed, and the constant-speed limit against the fixed-speed FMU.

The FMUs are built from a small table of the built-in default track on RIGID ground (quick; no
soil, so no observers): the variable-speed kernels (format v3, 20..70 m/s) and, from the same
table, the fixed-speed kernels at 40 m/s.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from poro_model import vehicle as V
from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE, build_fmu
from poro_model.fmu.kernel_file import make_kernels, make_variable_speed_kernels, write_kernel_file
from poro_model.ground.layers import Ground, Rigid
from poro_model.receptance import Envelope, ReceptanceTable

RANGE = (20.0, 70.0)
MEMORY = 0.3


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("vehicle_speed")
    track = load_case(DEFAULT_CASE).track
    table = ReceptanceTable.compute(Ground((), Rigid()), track, Envelope(60.0, 70.0, 20.0, ()), workers=1)
    arrays, _ = make_variable_speed_kernels(table, RANGE, 1e-3, V.DEFAULT_WHEEL_POSITIONS, (), MEMORY)
    write_kernel_file(d / "variable.bin", arrays)
    fixed, _ = make_kernels(table, 40.0, 1e-3, V.DEFAULT_WHEEL_POSITIONS, (), MEMORY)
    write_kernel_file(d / "fixed.bin", fixed)
    return {"variable": build_fmu(d / "variable.bin", d / "variable.fmu", model_name="VehSpeed"),
            "fixed": build_fmu(d / "fixed.bin", d / "fixed.fmu", model_name="VehFixed")}


def test_accelerating_run_positions_speed_and_roughness(fmus, tmp_path):
    """20 -> 70 m/s over the coupled phase: the speed history, the FMU's train_position equal to
    the integrated speed (round-off), the wheels at wheel_position + train_position, the
    roughness read there; plots and accelerating.json written."""
    rough = V.RandomRoughness(seed=3)
    rep = V.run_accelerating(fmus["variable"], tmp_path, v_start=20.0, v_end=70.0, duration=1.0, roughness=rough,
                             settle=0.1, ramp=0.05, verbose=False)
    r, s = rep["result"], rep["summary"]
    dt = r.dt
    t_mid = r.t - 0.5 * dt
    expected = np.where(t_mid < 0.1, 20.0, 20.0 + 50.0 * np.clip((t_mid - 0.1) / 0.9, 0, 1))
    np.testing.assert_allclose(r.speeds, expected, rtol=1e-12)
    s_int = np.cumsum(r.speeds) * dt
    np.testing.assert_allclose(r.train_position, s_int, rtol=0, atol=1e-9)
    assert s["max_train_position_error_m"] <= 1e-9
    assert s["speed_range_m_per_s"][0] == 20.0 and s["speed_range_m_per_s"][1] > 69.9
    assert s["distance_m"] == pytest.approx(20.0 * 0.1 + 45.0 * 0.9, rel=1e-3)
    np.testing.assert_allclose(r.wheel_x, np.asarray(V.DEFAULT_WHEEL_POSITIONS)[None, :] + r.train_position[:, None],
                               rtol=0, atol=1e-9)
    coupled = slice(r.n_settle + 60, None)            # after the roughness' fade-in
    np.testing.assert_allclose(r.roughness_at_wheels[coupled], rough(r.wheel_x[coupled]), rtol=0, atol=1e-15)
    assert not s["diverged"] and s["dynamic_factor"] > 1.0
    def no_constants(name):
        raise AssertionError(f"accelerating.json holds {name}: not JSON")
    stored = json.loads((tmp_path / "accelerating.json").read_text(), parse_constant=no_constants)
    assert stored["summary"]["speed_m_per_s"] is None     # not one speed
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["accelerating.json", "accelerating_rail_displacement.png", "accelerating_soil_displacement.png"]


def test_implicit_contact_holds_on_the_fmu_outputs_at_changing_speed(fmus):
    """The implicit coupling predicts the end-of-step rail from the free displacement and the
    compliance read after setting the step's speed: the iterated coupling (doStep with rollback
    until the contact law holds on the FMU's actual outputs) needs no correction - its residual
    after the first doStep is at round-off, and the forces equal the implicit ones."""
    assert_iterated_equals_implicit(fmus["variable"], duration=0.4, roughness=V.SineRoughness(0.2e-3, 0.8),
                                    settle=0.1, ramp=0.05, speed=V.ramp_speed(20.0, 70.0, 0.1, 0.4))


def assert_iterated_equals_implicit(fmu, **kw):
    """The iterated coupling's residual after its first doStep is at round-off (1e-10 of the
    largest static load) and its forces equal the implicit coupling's (1e-9), on a run with a
    real dynamic load (> 5 % of the static one); ``kw``: V.simulate's options."""
    imp = V.simulate(fmu, coupling="implicit", **kw)
    it = V.simulate(fmu, coupling="iterated", **kw)
    F0 = imp.static_loads.max()
    assert it.summary["max_contact_residual_N"] <= 1e-10 * F0
    np.testing.assert_allclose(it.forces, imp.forces, rtol=0, atol=1e-9 * F0)
    assert np.abs(imp.forces[imp.n_settle:] - imp.static_loads).max() > 0.05 * F0   # a real dynamic load


def test_constant_speed_input_equals_the_fixed_speed_fmu(fmus):
    """40 m/s held on the variable-speed FMU vs the fixed-speed FMU of the same table: the
    vehicle's contact forces within 0.5 % of their dynamic amplitude and the rail within 0.5 %
    of its maximum (the variable-speed FMU's own accuracy against the fixed-speed kernels)."""
    err_F, err_w = constant_speed_errors(fmus["variable"], fmus["fixed"], 40.0, duration=0.5,
                                         roughness=V.SineRoughness(0.2e-3, 0.8), settle=0.1, ramp=0.05)
    print(f"constant 40 m/s: forces {err_F:.2e} of the dynamic amplitude, rail {err_w:.2e} of max")
    assert err_F < 5e-3 and err_w < 5e-3


def constant_speed_errors(variable, fixed, speed, **kw):
    """The vehicle on a variable-speed FMU held at ``speed`` [m/s] against the fixed-speed FMU
    of that speed, after settling: (largest force difference / the fixed run's dynamic force
    amplitude, largest rail difference / its largest rail); the run must carry a real dynamic
    load (> 5 % of the static one). ``kw``: V.simulate's options."""
    var = V.simulate(variable, speed=speed, **kw)
    fix = V.simulate(fixed, **kw)
    c = slice(var.n_settle, None)
    amp = np.abs(fix.forces[c] - fix.static_loads).max()
    assert amp > 0.05 * fix.static_loads.max()
    err_F = np.abs(var.forces[c] - fix.forces[c]).max() / amp
    err_w = np.abs(var.rail[c] - fix.rail[c]).max() / np.abs(fix.rail[c]).max()
    return err_F, err_w


def test_speed_outside_the_range_is_refused(fmus):
    """The FMU refuses a speed outside its range (fmi2Error, logged); the vehicle says so."""
    with pytest.raises(ValueError, match="refused .* .speed = 80 m/s"):
        V.simulate(fmus["variable"], duration=0.1, settle=0.05, speed=80.0)
    with pytest.raises(ValueError, match="refused .* .speed = 7[0-9.]+ m/s"):
        V.simulate(fmus["variable"], duration=0.2, settle=0.05, speed=V.ramp_speed(20.0, 80.0, 0.05, 0.2))
