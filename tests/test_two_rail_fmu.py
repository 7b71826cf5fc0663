"""Two-rail FMU (slow: a two-rail table takes ~2 min on one core): its left/right contacts against
the direct two-rail solution, the mirror of left and right forces, and the soil observers on both
sides of the track (y > 0 on the left rail's side)."""

from dataclasses import replace

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from poro_model.case import load_case
from poro_model.fmu.build import build_fmu
from poro_model.fmu.kernel_file import make_kernels, write_kernel_file
from poro_model.receptance import Envelope, ReceptanceTable
from poro_model.response import line_response, moving_load_response

pytestmark = pytest.mark.slow

CASE = load_case("examples/cases/two_rail_default.toml")
SPEED, DT, MEMORY = 20.0, 1e-3, 1.5
WHEELS = (2.5, 0.0)
OBS = ((45.0, 5.0), (45.0, -5.0))
N_STEPS = 2700


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory):
    tab = ReceptanceTable.compute(CASE.ground, CASE.track, Envelope(60.0, 30.0, 10.0, (5.0,)), workers=1)
    arrays, _ = make_kernels(tab, SPEED, DT, WHEELS, OBS, memory=MEMORY, xi_range=40.0)
    d = tmp_path_factory.mktemp("fmu2")
    return build_fmu(write_kernel_file(d / "kernels.bin", arrays), d / "two.fmu", model_name="TwoRailTest",
                     runtime="native", platforms=["x86_64-linux"])


def _run(path, force_name, name):
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    outs = [n for n in vr if n.startswith(("rail_displacement", "ballast_displacement", "soil_displacement"))]
    rec, t = [], 0.0
    for _ in range(N_STEPS):
        fmu.setReal([vr[force_name]], [1.0])
        fmu.doStep(t, DT)
        t += DT
        rec.append(fmu.getReal([vr[n] for n in outs]))
    comp = {n: fmu.getReal([vr[n]])[0] for n in vr if n.startswith("rail_compliance")}
    fmu.terminate()
    fmu.freeInstance()
    rec = np.array(rec)
    return {n: rec[:, i] for i, n in enumerate(outs)}, comp


@pytest.fixture(scope="module")
def runs(fmu_path):
    return {side: _run(fmu_path, f"wheel_force_{side}_1", side) for side in ("left", "right")}


def test_layout_and_compliance_reciprocity(runs):
    (out, comp) = runs["left"]
    assert set(out) >= {"rail_displacement_left_1", "rail_displacement_right_2", "ballast_displacement_left_2"}
    assert len(comp) == 16
    # the same contact kernel matrix: left-to-right equals right-to-left
    assert comp["rail_compliance_left1_right1"] == comp["rail_compliance_right1_left1"]
    assert comp["rail_compliance_left1_left1"] == comp["rail_compliance_right1_right1"]


def test_constant_left_force_gives_the_two_rail_static_deflection(runs):
    # 1 N held at the left wheel 1: after the memory, both rails and ballast sides at both wheels
    # equal the direct two-rail static moving deflection (rails = 'left'); measured 4e-4 of the
    # loaded rail's deflection, so 5e-3 (the table's error, as for one rail)
    out, _ = runs["left"]
    d = moving_load_response(CASE.ground, replace(CASE.load, half_length=0.01, frequency=0.0, speed=SPEED),
                             x=[0.0, -2.5], track=CASE.track, rails="left")
    ref = d.sides["rail_left"][0].real
    k = 1599
    for name, i in (("rail_left", 1), ("rail_right", 1), ("ballast_left", 1), ("ballast_right", 1),
                    ("rail_left", 2), ("rail_right", 2)):
        kind, side = name.split("_")
        got = out[f"{kind}_displacement_{side}_{i}"][k]
        assert abs(got - d.sides[name][i - 1].real) < 5e-3 * ref, (name, i)


def test_right_force_mirrors_left_force(runs):
    left, _ = runs["left"]
    right, _ = runs["right"]
    for i in (1, 2):
        for kind in ("rail", "ballast"):
            np.testing.assert_allclose(right[f"{kind}_displacement_right_{i}"],
                                       left[f"{kind}_displacement_left_{i}"], rtol=1e-12, atol=1e-24)
    np.testing.assert_allclose(right["soil_displacement_2"], left["soil_displacement_1"], rtol=1e-12, atol=1e-24)


def test_observers_on_both_sides(runs):
    # the left force passes observers at y = +5 (its side) and y = -5: each is the direct line
    # path's field on its line (8 %: the soil table's error, as for one rail), and the near side
    # moves more than the far side
    out, _ = runs["left"]
    ts = DT * np.arange(1, N_STEPS + 1)
    sel = (ts > 1.6) & (ts < 2.6)
    x = OBS[0][0] - (WHEELS[0] + SPEED * ts[sel])
    load = replace(CASE.load, half_length=0.01, frequency=0.0, speed=SPEED)
    near, far = out["soil_displacement_1"][sel], out["soil_displacement_2"][sel]
    ref_near = line_response(CASE.ground, load, x=x, y=5.0, track=CASE.track, rails="left").u.real
    ref_far = line_response(CASE.ground, load, x=x, y=-5.0, track=CASE.track, rails="left").u.real
    scale = np.max(np.abs(ref_near))
    assert np.max(np.abs(near - ref_near)) < 8e-2 * scale
    assert np.max(np.abs(far - ref_far)) < 8e-2 * scale
    assert np.max(np.abs(near)) > np.max(np.abs(far))
