"""The FMU of a real track case against the direct solutions (issue 6 verification).

Built into tmp_path from the shared small table of the default case (conftest), run with fmpy.
Tolerances: the kernels reproduce the table exactly (ZOH identities); the table's own error
against the direct moving-load solution is <= 0.5 % for the rail (test_receptance), and a few %
for the soil, whose table has the narrow ridges of a lightly damped ground.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from poro_model.case import load_case  # noqa: E402
from poro_model.fmu.build import (
    DEFAULT_CASE,
    build_fmu,  # noqa: E402
)
from poro_model.fmu.kernel_file import make_kernels, write_kernel_file  # noqa: E402
from poro_model.receptance import ReceptanceTable  # noqa: E402
from poro_model.response import (
    line_response,  # noqa: E402
    moving_load_response,  # noqa: E402
)

CASE = load_case(DEFAULT_CASE)
SPEED, DT = 20.0, 1e-3
WHEELS = (2.5, 0.0)
OBS = ((45.0, 5.0),)
MEMORY = 1.5


@pytest.fixture(scope="module")
def fmu_path(small_table_path, tmp_path_factory):
    table = ReceptanceTable.load(small_table_path)
    arrays, _ = make_kernels(table, SPEED, DT, WHEELS, OBS, memory=MEMORY, xi_range=40.0)
    d = tmp_path_factory.mktemp("fmu")
    kp = write_kernel_file(d / "kernels.npz", arrays)
    return build_fmu(kp, d / "track.fmu", model_name="PhysicsTest")


class Run:
    def __init__(self, path, name="a"):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def step(self, forces):
        self.fmu.setReal([self.vr[f"wheel_force_{i + 1}"] for i in range(len(forces))], list(forces))
        self.fmu.doStep(self.t, DT)
        self.t += DT

    def get(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def _direct(f, x):
    return moving_load_response(CASE.ground, replace(CASE.load, half_length=0.01, frequency=f, speed=SPEED),
                                x=x, track=CASE.track)


def test_constant_force_gives_static_moving_deflection(fmu_path):
    # 1 N held at wheel 1: after the memory, the rail at both wheels equals the direct static
    # moving-load deflection at d = 0 and d = x_2 - x_1 = -2.5 m (<= 0.5 %, the table's error).
    run = Run(fmu_path)
    for _ in range(1600):
        run.step([1.0, 0.0])
    rail = run.get(["rail_displacement_1", "rail_displacement_2"])
    run.close()
    direct = _direct(0.0, [0.0, -2.5]).rail.real
    assert abs(rail[0] - direct[0]) < 5e-3 * direct[0]
    assert abs(rail[1] - direct[1]) < 5e-3 * direct[0]


def test_harmonic_force_gives_moving_receptance(fmu_path, small_table_path):
    # F = cos(w t) at wheel 1: the steady rail response at wheel 1 has the amplitude and phase
    # of the moving-frame receptance (ZOH: the force held over each step acts like
    # cos(w (t - dt/2)) -> compare with H(w) Z(w) e^{i w dt}/dt), within 1 %.
    f = 25.0
    w = 2 * math.pi * f
    run = Run(fmu_path)
    n = 2600
    out = np.empty(n)
    for k in range(n):
        run.step([math.cos(w * k * DT), 0.0])
        out[k] = run.get(["rail_displacement_1"])[0]
    run.close()
    tail = np.arange(n - 400, n)
    # fit a cos + b sin at the end-of-step times t = (k + 1) dt
    A = np.stack([np.cos(w * (tail + 1) * DT), np.sin(w * (tail + 1) * DT)], axis=1)
    (a, b), *_ = np.linalg.lstsq(A, out[tail], rcond=None)
    measured = a - 1j * b               # a cos + b sin = Re((a - i b) e^{i w t})
    H = _direct(f, [0.0]).rail[0]
    Z = (1 - np.exp(-1j * w * DT)) / (1j * w) / DT * np.exp(1j * w * DT) * np.exp(-1j * w * DT)
    # force k holds cos(w k dt) over [k dt, (k+1) dt]: its phasor is e^{i w k dt}; the output
    # at (k+1) dt is R e^{i w k dt}, R = H Z e^{i w dt}/dt -> referred to t = (k+1) dt: H Z/dt
    expect = H * Z
    assert abs(measured - expect) < 1e-2 * abs(expect)


def test_two_wheels_superpose(fmu_path):
    rng = np.random.default_rng(3)
    F = rng.normal(size=(300, 2)) * 1e3
    outs = []
    for cols in ((0, 1), (0,), (1,)):
        run = Run(fmu_path, name=f"s{cols}")
        rec = []
        for k in range(300):
            f = np.zeros(2)
            f[list(cols)] = F[k, list(cols)]
            run.step(f)
            rec.append(run.get(["rail_displacement_1", "rail_displacement_2", "soil_displacement_1"]))
        run.close()
        outs.append(np.array(rec))
    assert np.allclose(outs[0], outs[1] + outs[2], rtol=1e-10, atol=1e-18)


def test_observer_passed_by_constant_load(fmu_path, small_table_path):
    # A constant 1 N at wheel 1 (x = 2.5 m at t = 0) passes the observer at (45, 5): the FMU's
    # soil displacement is the steady moving-frame field u(X - x_w(t), y = 5).
    # (1) against the same table's moving-frame soil receptance at omega = 0: the time-domain
    #     identity. The kernels keep the causal part of the table's response only, and the
    #     interpolated soil table is not exactly causal (its interpolation across the narrow
    #     ridges breaks the Kramers-Kronig pairing): measured 3.2 % of the peak here, the same
    #     with 3 s of memory, larger on coarser tables (a known limit, README) -> 4 %;
    # (2) against the direct line path (rail load, same track): the soil table's own error
    #     (its narrow ridges, README 'Receptance tables: accuracy'; 4-5 % of the peak for the
    #     table's steady field) plus (1): measured 6.5 % -> 8 %.
    run = Run(fmu_path)
    ts, us = [], []
    for _k in range(2700):
        run.step([1.0, 0.0])
        ts.append(run.t)
        us.append(run.get(["soil_displacement_1"])[0])
    run.close()
    ts, us = np.array(ts), np.array(us)
    sel = (ts > 1.6) & (ts < 2.6)   # after the 1.5 s memory; the load passes x = 45 m at 2.125 s
    x = OBS[0][0] - (WHEELS[0] + SPEED * ts[sel])   # observer in the load's moving frame
    load = replace(CASE.load, half_length=0.01, frequency=0.0, speed=SPEED)
    table = ReceptanceTable.load(small_table_path)
    from poro_model.receptance.kernels import _transfer_matrix
    via_table = _transfer_matrix(table, 0, SPEED, np.array([0.0]), x)[0].real
    assert np.max(np.abs(us[sel] - via_table)) < 4e-2 * np.max(np.abs(via_table))
    ref = line_response(CASE.ground, load, x=x, y=OBS[0][1], track=CASE.track).u.real
    assert np.max(np.abs(us[sel] - ref)) < 8e-2 * np.max(np.abs(ref))
