"""wheel_preload: an FMU that starts deflected under static wheel loads (both runtimes, fixed
and variable speed).

The preload P is taken to have acted since long before the start, at the train's speed. Exact
reference for a fixed-speed FMU: the same FMU without preload, started n_mem steps earlier
(setupExperiment(startTime = -n_mem dt): the wheels are then n_mem steps behind, since the soil
geometry follows the host's time) and driven with P over those steps; from t = 0 on both see
the same force history, so every output (rail, ballast, soil) agrees to round-off. For a
variable-speed FMU the track outputs depend on the relative history only, so the preloaded
run equals an undeformed run n_mem steps later. Default case (Biot ground), one observer.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from poro_model.fmu.build import build_fmu
from poro_model.fmu.kernel_file import make_kernels, make_variable_speed_kernels, write_kernel_file
from poro_model.fmu.variables import fmu_variables
from poro_model.receptance import ReceptanceTable

DT, MEMORY, SPEED = 2e-3, 0.1, 25.0
WHEELS, OBSERVERS = [2.5, 0.0], [(6.0, 5.0)]
N_MEM = int(round(MEMORY / DT))
P = np.array([6.0e4, 8.0e4])           # [N] static wheel loads
REL = 1e-9                              # same arithmetic in another order (block FFT phases): round-off


@pytest.fixture(scope="module")
def fmus(small_table_path, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("preload")
    table = ReceptanceTable.load(small_table_path)
    arrays, _ = make_kernels(table, SPEED, DT, WHEELS, OBSERVERS, MEMORY)
    write_kernel_file(tmp / "fixed.bin", arrays)
    vs, _ = make_variable_speed_kernels(table, (5.0, 30.0), DT, WHEELS, OBSERVERS, MEMORY)
    write_kernel_file(tmp / "vs.bin", vs)
    out = {}
    for kind in ("fixed", "vs"):
        for rt in ("python", "native"):
            out[kind, rt] = build_fmu(tmp / f"{kind}.bin", tmp / f"{kind}_{rt}.fmu", runtime=rt,
                                      platforms=["x86_64-linux"])
    return out


def run(fmu, forces, *, preload=None, start=0.0, speed=None):
    """Outputs (rail, ballast, soil) per step of an FMU driven by ``forces`` (n, nw) in fmpy."""
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = ([f"rail_displacement_{i + 1}" for i in range(len(WHEELS))]
             + [f"ballast_displacement_{i + 1}" for i in range(len(WHEELS))] + ["soil_displacement_1"])
    unzip = extract(fmu)
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    s.setupExperiment(startTime=start)
    s.enterInitializationMode()
    if preload is not None:
        s.setReal([vr[f"wheel_preload_{i + 1}"] for i in range(len(WHEELS))], list(preload))
    if speed is not None:
        s.setReal([vr["speed"]], [speed])
    s.exitInitializationMode()
    out = np.zeros((len(forces), len(names)))
    try:
        initial = np.array(s.getReal([vr[n] for n in names]))
        for n, f in enumerate(forces):
            s.setReal([vr[f"wheel_force_{i + 1}"] for i in range(len(WHEELS))], list(f))
            s.doStep(currentCommunicationPoint=start + n * DT, communicationStepSize=DT)
            out[n] = s.getReal([vr[x] for x in names])
        position = s.getReal([vr["train_position"]])[0]
    finally:
        s.terminate()
        s.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)
    return out, initial, position


def _forces(n, seed=3):
    return P * (1 + 0.2 * np.random.default_rng(seed).standard_normal((n, len(WHEELS))))


def test_the_variable_table_ends_with_the_preloads():
    table = fmu_variables(2, 1)
    assert [v.name for v in table[-2:]] == ["wheel_preload_1", "wheel_preload_2"]
    assert all(v.causality == "parameter" and v.variability == "fixed" and v.unit == "N" for v in table[-2:])
    assert table[-3].name == "train_position"      # the older value references do not move
    two = [v.name for v in fmu_variables(1, 0, rails=2) if v.group == "wheel_preload"]
    assert two == ["wheel_preload_left_1", "wheel_preload_right_1"]


@pytest.mark.parametrize("rt", ["python", "native"])
def test_fixed_speed_preload_equals_an_earlier_start(fmus, rt):
    F = _forces(3 * N_MEM)
    got, initial, pos = run(fmus["fixed", rt], F, preload=P)
    early, _, _ = run(fmus["fixed", rt], np.concatenate([np.tile(P, (N_MEM, 1)), F]), start=-N_MEM * DT)
    ref = early[N_MEM:]
    for k in range(ref.shape[1]):
        assert np.max(np.abs(got[:, k] - ref[:, k])) <= REL * np.max(np.abs(ref[:, k])), k
    # the outputs before the first step are the preloaded state at t = 0 (the static deflection)
    assert np.allclose(initial, early[N_MEM - 1], rtol=REL, atol=0.0)
    assert pos == pytest.approx(SPEED * 3 * N_MEM * DT, rel=1e-12)     # train_position from t = 0
    # and the preload matters: after one step the undeformed start misses a good part of the
    # static deflection (the rail's quick reply on its pads is most of it; seen 19-43 %)
    cold, _, _ = run(fmus["fixed", rt], F)
    assert np.min(np.abs(cold[0, :4] - ref[0, :4]) / np.abs(ref[0, :4])) > 0.1


@pytest.mark.parametrize("rt", ["python", "native"])
def test_variable_speed_preload_equals_a_later_step(fmus, rt):
    F = _forces(2 * N_MEM)
    got, _, pos = run(fmus["vs", rt], F, preload=P, speed=SPEED)
    warm, _, _ = run(fmus["vs", rt], np.concatenate([np.tile(P, (N_MEM, 1)), F]), speed=SPEED)
    ref = warm[N_MEM:, :4]                         # rail and ballast: the relative history only
    for k in range(4):
        assert np.max(np.abs(got[:, k] - ref[:, k])) <= REL * np.max(np.abs(ref[:, k])), k
    assert pos == pytest.approx(SPEED * 2 * N_MEM * DT, rel=1e-12)


def test_runtimes_agree_on_the_preloaded_soil(fmus):
    """The soil too (observers fixed in space, the wheels coming from behind): native = python,
    fixed and variable speed, and the variable-speed FMU at a constant speed near the fixed one
    (their kernels differ by the fixed-speed kernels' interpolation: ~0.5 %)."""
    F = _forces(N_MEM)
    out = {key: run(fmu, F, preload=P, speed=SPEED if key[0] == "vs" else None)[0] for key, fmu in fmus.items()}
    for kind in ("fixed", "vs"):
        a, b = out[kind, "python"], out[kind, "native"]
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(a)), kind
    a, b = out["fixed", "native"][:, 4], out["vs", "native"][:, 4]
    assert np.max(np.abs(a - b)) <= 1e-2 * np.max(np.abs(a))


@pytest.mark.parametrize("rt", ["python", "native"])
def test_bad_preload_refused(fmus, rt, capfd):
    md = read_model_description(fmus["fixed", rt])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(fmus["fixed", rt])
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate(loggingOn=True)
    try:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        refused = False
        try:
            s.setReal([vr["wheel_preload_1"]], [float("nan")])
            s.exitInitializationMode()
            s.doStep(currentCommunicationPoint=0.0, communicationStepSize=DT)
        except Exception:   # fmpy raises on fmi2Error / fmi2Discard
            refused = True
        assert refused
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    assert "wheel_preload_1" in capfd.readouterr().out + capfd.readouterr().err


def test_c_host_preload_matches_pythonfmu(host, fmus, tmp_path):
    """The native FMU preloaded in the C host (no Python) = the pythonfmu FMU preloaded in fmpy."""
    import subprocess

    from test_fmu_native import forces, unpack

    n, f0 = 2 * N_MEM, 7.0e4
    so, res, token = unpack(fmus["fixed", "native"], tmp_path)
    r = subprocess.run(["env", "-i", f"FMU_HOST_DT={DT!r}", f"FMU_HOST_PRELOAD={f0!r}", str(host), "2", str(so),
                        f"{res}/", token, str(len(WHEELS)), str(len(OBSERVERS)), "run", str(n)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    native = np.array([[float(x) for x in line.split()] for line in r.stdout.splitlines()])[:, :5]
    ref, _, _ = run(fmus["fixed", "python"], forces(n, len(WHEELS)), preload=[f0, f0])
    for k in range(5):
        assert np.max(np.abs(native[:, k] - ref[:, k])) <= REL * np.max(np.abs(ref[:, k])), k
