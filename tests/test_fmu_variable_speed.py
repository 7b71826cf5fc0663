"""The variable-speed FMU (``speed`` an input; kernel format v3) in both runtimes: against the
fixed-speed FMU at a constant speed, against the independent time-domain solution
(tests/timedomain_track.py) for an accelerating and a braking history, native = python =
poro_model.receptance.moving, train_position, refusals, FMU state, the C host and the FMI
checkers."""

from __future__ import annotations

import dataclasses
import math
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from sanitizers import assert_clean
from test_fmu_native import TOOLS, _require_tool
from test_variable_speed import DT, FORCE, SOFT, T_HOLD, T_RAMP, _history, assert_time_domain

from poro_model.fmu.build import build_fmu
from poro_model.fmu.kernel_file import load_kernels, make_kernels, make_variable_speed_kernels, write_kernel_file
from poro_model.fmu.variables import fmu_variables
from poro_model.ground.layers import Ground, Rigid
from poro_model.receptance import Envelope, ReceptanceTable
from poro_model.receptance.greens import greens_function, greens_grid
from poro_model.receptance.moving import VariableSpeedTrack, simulate
from poro_model.track import Track

RANGE = (100.0, 220.0)         # [m/s] the soft track's critical speed (170 m/s) inside
WHEELS = [1.0, 0.0]
MEMORY = T_HOLD + T_RAMP + DT  # the whole run: no memory tail in the time-domain comparison
REL_NATIVE = 1e-12             # native vs python, of each output's max (summation order; seen ~2e-15)
REL_FLOAT32 = 1e-6             # python FMU vs moving.py: float32 rows and trimming at 1e-6 (seen 9e-9; 3.4e-5 at 1e-5)


@pytest.fixture(scope="module")
def soft_table():
    return ReceptanceTable.compute(Ground((), Rigid()), Track(**SOFT), Envelope(100.0, 250.0, 10.0, ()), workers=1)


def _build(table, tmp, name, wheels, runtimes=("python", "native")):
    arrays, _ = make_variable_speed_kernels(table, RANGE, DT, wheels, [], MEMORY)
    write_kernel_file(tmp / f"{name}.bin", arrays)
    return {rt: build_fmu(tmp / f"{name}.bin", tmp / f"{name}_{rt}.fmu", runtime=rt, platforms=["x86_64-linux"])
            for rt in runtimes}


@pytest.fixture(scope="module")
def vs_fmus(soft_table, tmp_path_factory):
    """Variable-speed FMUs (python, native) of the soft track: two wheels, and one wheel."""
    tmp = tmp_path_factory.mktemp("vsfmu")
    out = _build(soft_table, tmp, "two", WHEELS)
    out.update({f"one_{k}": v for k, v in _build(soft_table, tmp, "one", [0.0], ("native",)).items()})
    out["kernels"] = tmp / "two.bin"
    return out


def run_fmu(fmu, forces, speeds=None, dt=DT, *, keep=None):
    """Drive an FMU in fmpy: per step set speed (if given) and forces, read the predicted
    free displacement and compliance, doStep, read the outputs. Returns a dict of arrays."""
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    nw = forces.shape[1]
    no = sum(1 for n in vr if n.startswith("soil_displacement_"))
    names = {"rail": [f"rail_displacement_{i + 1}" for i in range(nw)],
             "ballast": [f"ballast_displacement_{i + 1}" for i in range(nw)],
             "soil": [f"soil_displacement_{j + 1}" for j in range(no)], "train_position": ["train_position"]}
    pred = {"free": [f"rail_free_displacement_{i + 1}" for i in range(nw)],
            "compliance": [f"rail_compliance_{i + 1}_{k + 1}" for i in range(nw) for k in range(nw)]}
    unzip = extract(fmu)
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    out = {k: np.zeros((forces.shape[0], len(v))) for k, v in {**names, **pred}.items()}
    try:
        for n, f in enumerate(forces):
            if speeds is not None:
                s.setReal([vr["speed"]], [float(speeds[n])])
            s.setReal([vr[f"wheel_force_{i + 1}"] for i in range(nw)], list(f))
            for k, v in pred.items():
                out[k][n] = s.getReal([vr[x] for x in v])
            s.doStep(currentCommunicationPoint=n * dt, communicationStepSize=dt)
            for k, v in names.items():
                out[k][n] = s.getReal([vr[x] for x in v])
            if keep is not None:
                keep(s, n, vr)
    finally:
        s.terminate()
        s.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)
    return out


def _forces(n, nw, seed=1):
    rng = np.random.default_rng(seed)
    return FORCE * (1 + 0.3 * rng.standard_normal((n, nw)))


# --------------------------------------------------------------------------- the interface
def test_variable_table_speed_input_and_train_position():
    fixed, vs = fmu_variables(4, 2), fmu_variables(4, 2, speed_input=True)
    assert [v.name for v in fixed] == [v.name for v in vs]
    assert fixed[0].causality == "parameter" and fixed[0].variability == "fixed"
    assert vs[0].name == "speed" and vs[0].causality == "input" and vs[0].variability == "continuous"
    assert vs[0].unit == "m/s"
    tp = next(v for v in vs if v.name == "train_position")
    assert tp.causality == "output" and tp.unit == "m"
    # train_position and then the wheel preloads are appended: the older variables keep their
    # value references (train_position right after the compliances)
    assert tp.value_reference == next(v.value_reference for v in vs if v.name == "rail_compliance_4_4") + 1
    assert [v.group for v in vs[tp.value_reference + 1:]] == ["wheel_preload"] * 4
    assert [v.value_reference for v in vs] == list(range(len(vs)))


def test_model_description_declares_the_feedthrough(vs_fmus):
    md = read_model_description(vs_fmus["python"])
    speed = next(v for v in md.modelVariables if v.name == "speed")
    assert speed.causality == "input" and speed.variability == "continuous"
    for u in md.outputs:
        deps = [d.name for d in (u.dependencies or [])]
        if u.variable.name.startswith(("rail_free_displacement", "rail_compliance")):
            assert deps == ["speed"], u.variable.name
        else:
            assert deps == [], u.variable.name
    from fmpy.validation import validate_fmu
    for rt in ("python", "native"):
        assert validate_fmu(str(vs_fmus[rt])) == []


def test_kernel_file_v3_round_trip(soft_table, vs_fmus, tmp_path):
    """The v3 file reads back (float32 of the in-memory rows on the kept band); v2 files still load."""
    K = load_kernels(vs_fmus["kernels"])
    assert K.variable_speed and (K.speed_min, K.speed_max) == RANGE and K.nw == 2
    arrays, _ = make_variable_speed_kernels(soft_table, RANGE, DT, WHEELS, [], MEMORY)
    lo0 = int(K.track_lo[0] - arrays["track_lo"][0])
    ref = arrays["rail"][:, 0, lo0:lo0 + K.rail.shape[2]]
    got = K.rail[:, 0, :ref.shape[1]]
    assert np.max(np.abs(got - ref)) <= 1e-6 * np.max(np.abs(arrays["rail"]))
    fixed, _ = make_kernels(soft_table, 150.0, DT, WHEELS, [], 0.3)
    write_kernel_file(tmp_path / "v2.bin", fixed)
    assert not getattr(load_kernels(tmp_path / "v2.bin"), "variable_speed", False)


# --------------------------------------------------------------------------- physics
def test_constant_speed_equals_fixed_speed_fmu(soft_table, vs_fmus, tmp_path):
    """At a constant speed input (the critical 170 m/s) the variable-speed FMU's rail equals
    the fixed-speed FMU's within 0.5 % of the largest response (the issue's bound), in both
    runtimes, and so do the compliance a master uses for implicit contact and the free
    displacement. (On rigid ground the ballast displacement is zero in both; ballast and soil:
    the slow Biot-ground test.)"""
    c, n = 170.0, 300
    arrays, _ = make_kernels(soft_table, c, DT, WHEELS, [], MEMORY)
    write_kernel_file(tmp_path / "fixed.bin", arrays)
    fixed = run_fmu(build_fmu(tmp_path / "fixed.bin", tmp_path / "fixed.fmu", runtime="native",
                              platforms=["x86_64-linux"]), _forces(n, 2))
    for rt in ("python", "native"):
        got = run_fmu(vs_fmus[rt], _forces(n, 2), np.full(n, c))
        for key in ("rail", "free", "compliance"):
            err = np.max(np.abs(got[key] - fixed[key])) / np.max(np.abs(fixed[key]))
            assert err < 5e-3, (rt, key, err)
        assert np.max(np.abs(got["ballast"])) == 0.0 and np.max(np.abs(fixed["ballast"])) == 0.0
        # the fixed-speed FMU's train position is c t, the variable one's the integrated speed
        assert np.allclose(got["train_position"], fixed["train_position"], rtol=1e-12, atol=0)


@pytest.mark.parametrize("c0, c1", [(110.0, 210.0), (210.0, 110.0)], ids=["accelerating", "braking"])
def test_against_time_domain(soft_table, vs_fmus, c0, c1):
    """The native FMU driven with the speed history: the rail under the force within 1 % of the
    static deflection of the independent FD/Newmark solution; the frozen-speed steady response
    is worse by > 5 % of static and > 10x the FMU's error (after the start-up transient)."""
    c = _history(c0, c1)
    got = run_fmu(vs_fmus["one_native"], np.full((c.size, 1), FORCE), c)
    assert_time_domain(soft_table, c, got["rail"][:, 0], got["train_position"][:, 0])


def test_runtimes_equal_each_other_and_the_reference(soft_table, vs_fmus):
    """Over a random speed and force history: native = python to 1e-12 of each output's max
    (round-off of two summation orders), python = moving.VariableSpeedTrack to 1e-6 (the
    kernel file's float32 rows and its 1e-5 trimming; seen 1e-8)."""
    n = 400
    rng = np.random.default_rng(3)
    speeds = np.clip(160.0 + np.cumsum(rng.normal(0.0, 3.0, n)), *RANGE)
    F = _forces(n, 2, seed=4)
    py = run_fmu(vs_fmus["python"], F, speeds)
    nat = run_fmu(vs_fmus["native"], F, speeds)
    for key in ("rail", "free", "compliance", "train_position"):
        err = np.max(np.abs(py[key] - nat[key])) / np.max(np.abs(py[key]))
        assert err <= REL_NATIVE, (key, err)
    G = greens_function(soft_table, greens_grid(soft_table, DT, MEMORY, RANGE, 1.0))
    ref = simulate(VariableSpeedTrack(G, WHEELS, speed_range=RANGE, table=soft_table), speeds, F)
    err = np.max(np.abs(py["rail"] - ref["rail"])) / np.max(np.abs(ref["rail"]))
    assert err <= REL_FLOAT32, err
    # implicit contact: rail = free + C F with the step's speed
    C = py["compliance"].reshape(n, 2, 2)
    assert np.max(np.abs(py["free"] + np.einsum("nik,nk->ni", C, F) - py["rail"])) <= 1e-12 * np.max(np.abs(py["rail"]))


# --------------------------------------------------------------------------- refusals and state
def test_speed_outside_the_range_is_refused_python(vs_fmus, capfd):
    """pythonfmu cannot return fmi2Error: setReal logs at status Error and keeps the previous
    speed, and doStep is refused (Discard, logged) until a valid speed is set."""
    md = read_model_description(vs_fmus["python"])
    unzip = extract(vs_fmus["python"])
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    try:
        s.setReal([0], [150.0])
        s.doStep(0.0, DT)
        for bad in (99.0, 221.0, math.nan, math.inf):
            s.setReal([0], [bad])
            assert s.getReal([0]) == [150.0]
            with pytest.raises(Exception, match="discard"):
                s.doStep(DT, DT)
        err = capfd.readouterr().err
        assert "speed = 99.0 m/s is outside this FMU's speed range [100, 220]" in err
        assert "speed = nan" in err
        s.setReal([0], [120.0])
        s.doStep(DT, DT)
        position = next(v.valueReference for v in md.modelVariables if v.name == "train_position")
        assert abs(s.getReal([position])[0] - (150.0 + 120.0) * DT) <= 1e-15
    finally:
        s.terminate()
        s.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)


def test_fmu_state_holds_the_speed_history(vs_fmus):
    """get/set and serialized FMU states repeat a run bitwise after a varying speed (python)."""
    n = 60
    speeds = np.linspace(120.0, 200.0, n)
    F = _forces(n, 2, seed=5)
    saved = {}

    def keep(s, m, vr):
        if m == 29:
            saved["state"] = s.getFMUstate()
            saved["bytes"] = s.serializeFMUstate(saved["state"])
            saved["vr"] = vr
            saved["s"] = s
        if m == n - 1:
            out = [s.getReal([vr["rail_displacement_1"], vr["train_position"]])]
            for how in ("state", "bytes"):
                st = saved["state"] if how == "state" else s.deSerializeFMUstate(saved["bytes"])
                s.setFMUstate(st)
                for k in range(30, n):
                    s.setReal([vr["speed"], vr["wheel_force_1"], vr["wheel_force_2"]], [speeds[k], *F[k]])
                    s.doStep(k * DT, DT)
                out.append(s.getReal([vr["rail_displacement_1"], vr["train_position"]]))
            saved["out"] = out

    run_fmu(vs_fmus["python"], F, speeds, keep=keep)
    a, b, c = saved["out"]
    assert a == b == c


# --------------------------------------------------------------------------- C host and checkers
def _host(host, fmu, dest, *args):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    so = next((Path(dest) / "binaries").glob("*/*.so"))
    token = read_model_description(fmu).guid
    return subprocess.run(["env", "-i", f"FMU_HOST_SPEED={RANGE[0]:g}:{RANGE[1]:g}", str(host), "2", str(so),
                           f"{dest}/resources/", token, "2", "0", *args], capture_output=True, text=True, timeout=120)


def test_c_host_variable_speed(host, vs_fmus, tmp_path):
    """Without Python: refusals of out-of-range / NaN speeds (fmi2Error, logged), train_position,
    state round trips with the speed history, sub-steps; and the run equals the python FMU."""
    r = _host(host, vs_fmus["native"], tmp_path / "a", "checks")
    assert r.returncode == 0 and "FAIL" not in r.stdout, r.stdout + r.stderr
    assert "speed range [100, 220]" in r.stderr
    n = 300
    r = _host(host, vs_fmus["native"], tmp_path / "b", "run", str(n))
    assert r.returncode == 0, r.stderr
    native = np.array([[float(x) for x in line.split()] for line in r.stdout.splitlines()])
    steps = np.arange(n)
    speeds = RANGE[0] + (RANGE[1] - RANGE[0]) * 0.5 * (1 - np.cos(0.004 * steps))
    i = np.arange(2)[None, :]
    F = 5e4 + 2e4 * np.sin(0.013 * (steps[:, None] + 1) * (i + 1)) + 1e4 * np.cos(0.0071 * steps[:, None])
    py = run_fmu(vs_fmus["python"], F, speeds)
    for k, key in ((slice(0, 2), "rail"), (slice(6, 7), "train_position")):
        err = np.max(np.abs(native[:, k] - py[key])) / np.max(np.abs(py[key]))
        assert err <= REL_NATIVE, (key, err)



@pytest.mark.parametrize("key, nw", [("native", 2), ("one_native", 1)])
def test_c_host_variable_speed_under_sanitizers(sanitizers, vs_fmus, tmp_path, key, nw):
    """The C host's checks and a run with the variable-speed runtime rebuilt from the FMU's
    sources under AddressSanitizer and UBSan (tests/sanitizers.py): nothing reported."""
    so = sanitizers.unpack(vs_fmus[key], tmp_path / "san")
    env = {"FMU_HOST_SPEED": f"{RANGE[0]:g}:{RANGE[1]:g}", "FMU_HOST_DT": f"{DT:g}"}
    args = (so, tmp_path / "san" / "resources", read_model_description(vs_fmus[key]).guid, nw, 0)
    for mode in (("checks",), ("run", 300)):
        assert_clean(sanitizers.run_host(2, *args, *mode, env=env))

def test_fmucheck_and_fmusim(vs_fmus, tmp_path):
    exe = TOOLS / "fmuCheck.linux64"
    _require_tool(exe)
    t = np.arange(0, 301) * DT
    rows = np.column_stack([t, 150.0 + 50.0 * np.sin(10 * t), np.full_like(t, 8e4), np.full_like(t, 6e4)])
    header = "time,speed,wheel_force_1,wheel_force_2"
    np.savetxt(tmp_path / "in.csv", rows, delimiter=",", header=header, comments="")
    r = subprocess.run(["env", "-i", str(exe), "-h", "0.001", "-s", "0.3", "-i", str(tmp_path / "in.csv"),
                        "-o", str(tmp_path / "out.csv"), str(vs_fmus["native"])], capture_output=True, text=True,
                       timeout=120)
    text = r.stdout + r.stderr
    assert r.returncode == 0 and "0 Error(s)" in text and "Simulation finished successfully" in text, text
    exe = TOOLS / "fmusim"
    _require_tool(exe)
    out = tmp_path / "sim.csv"
    r = subprocess.run(["env", "-i", str(exe), "--interface-type", "cs", "--stop-time", "0.3", "--output-interval",
                        "0.001", "--input-file", str(tmp_path / "in.csv"), "--output-file", str(out),
                        str(vs_fmus["native"])], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "error" not in (r.stdout + r.stderr).lower(), r.stdout + r.stderr
    res = np.genfromtxt(out, delimiter=",", names=True)
    assert res.size >= 300 and np.abs(res["rail_displacement_1"]).max() > 0
    # fmusim holds the speed of each step: train_position is its integral
    assert res["train_position"][-1] > 0.3 * 100.0


# --------------------------------------------------------------------------- CLI
@pytest.mark.parametrize("value, needle", [("30:20", "MIN < MAX"), ("-1:20", "MIN < MAX"), ("a:b", "MIN:MAX"),
                                           ("nan:20", "MIN < MAX"), ("10", "MIN:MAX")])
def test_cli_speed_range_bad_values(cli, tmp_path, value, needle):
    r = cli("build-fmu", _default_case(), "-o", tmp_path / "x.fmu", f"--speed-range={value}")
    assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) <= 2, r.stderr
    assert not (tmp_path / "x.fmu").exists()


def test_cli_speed_range_with_speed_refused(cli, tmp_path):
    """(A two-rail case's --speed-range is built: tests/test_two_rail_variable_speed.py.)"""
    r = cli("build-fmu", _default_case(), "-o", tmp_path / "x.fmu", "--speed-range", "10:20", "--speed", "15")
    assert r.returncode == 2 and "exclude each other" in r.stderr, r.stderr


def test_cli_build_variable_speed_fmu(cli, small_table_path, tmp_path):
    """build-fmu --speed-range with a shared table: a python-runtime FMU whose speed is an input;
    a range beyond the table's speed envelope is refused (exit 2, nothing written)."""
    out = tmp_path / "vs.fmu"
    r = cli("build-fmu", _default_case(), "-o", out, "--table", small_table_path, "--speed-range", "5:25",
            "--memory", "0.2", "--dt", "2e-3", "--wheels", "2.5,0", "--observers", "8:5", "--runtime", "python",
            "--workers", "1")
    assert r.returncode == 0, r.stderr
    md = read_model_description(out)
    assert next(v for v in md.modelVariables if v.name == "speed").causality == "input"
    assert "[5, 25] m/s" in md.description or "5 to 25" in r.stdout or "[5, 25]" in md.description
    bad = tmp_path / "bad.fmu"
    r = cli("build-fmu", _default_case(), "-o", bad, "--table", small_table_path, "--speed-range", "5:80",
            "--memory", "0.2", "--dt", "2e-3", "--wheels", "2.5,0", "--observers", "8:5")
    assert r.returncode == 2 and "poro-model: error:" in r.stderr and not bad.exists(), r.stderr


def _default_case():
    from poro_model.fmu.build import DEFAULT_CASE
    return DEFAULT_CASE


def test_too_large_variable_speed_build_refused_before_the_table(monkeypatch, tmp_path):
    """A variable-speed build whose Green's function would exceed the working-memory cap
    (60 s of memory at 1 ms) is refused with the sizes named before the table is computed: the
    check runs on the table's plan (its axes, known without the solver)."""
    from poro_model.fmu.build import build_case_fmu

    def no_table(cls, *args, **kwargs):
        raise AssertionError("the table was computed before the size check")

    monkeypatch.setattr(ReceptanceTable, "compute", classmethod(no_table))
    with pytest.raises(ValueError, match="MiB of working memory.*frequency period"):
        build_case_fmu(_default_case(), tmp_path / "x.fmu", speed_range=(0.0, 60.0), memory=60.0,
                       log=lambda *a: None)
    assert not (tmp_path / "x.fmu").exists()


def test_plan_gives_the_tables_axes_and_greens_grid(soft_table):
    """The plan (before computing) has the computed table's axes, rigidity and so the same
    Green's function grid; on a flexible ground the period is at least MIN_PERIOD."""
    from poro_model.fmu.kernel_file import variable_speed_grid
    from poro_model.receptance.greens import MIN_PERIOD

    plan = ReceptanceTable.plan(Ground((), Rigid()), Track(**SOFT), soft_table.envelope)
    assert np.array_equal(plan.kx, soft_table.kx) and np.array_equal(plan.omega, soft_table.omega)
    assert plan.rigid_ground and soft_table.rigid_ground
    args = (RANGE, DT, WHEELS, [], 0.3)
    assert variable_speed_grid(plan, *args) == variable_speed_grid(soft_table, *args)
    assert variable_speed_grid(plan, *args).period_factor == 2.0      # rigid ground: 2x the memory
    flexible = dataclasses.replace(plan, rigid_ground=False)
    g = variable_speed_grid(flexible, *args)
    assert g.period_factor * g.n_mem * g.dt == pytest.approx(MIN_PERIOD)


# --------------------------------------------------------------------------- a flexible (Biot) ground with soil
BIOT = dict(dt=2e-3, memory=0.3, wheels=[2.5, 0.0], observers=[(8.0, 5.0)], range=(5.0, 30.0))


@pytest.fixture(scope="module")
def biot_fmus(small_table_path, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vsbiot")
    table = ReceptanceTable.load(small_table_path)
    arrays, info = make_variable_speed_kernels(table, BIOT["range"], BIOT["dt"], BIOT["wheels"], BIOT["observers"],
                                               BIOT["memory"])
    write_kernel_file(tmp / "k.bin", arrays)
    out = {rt: build_fmu(tmp / "k.bin", tmp / f"{rt}.fmu", runtime=rt, platforms=["x86_64-linux"])
           for rt in ("python", "native")}
    return table, info, out


def test_soil_scatter_runtimes_and_reference(biot_fmus):
    """Default case (Biot layer), one observer: native = python on rail, ballast and soil to 1e-12
    of each output's max; python = moving.VariableSpeedTrack on the same Green's function to 1e-6
    (float32 and trimming) while the speed changes."""
    table, info, fmus = biot_fmus
    n = 200
    speeds = np.linspace(8.0, 28.0, n)
    F = _forces(n, 2, seed=6)
    py = run_fmu(fmus["python"], F, speeds, dt=BIOT["dt"])
    nat = run_fmu(fmus["native"], F, speeds, dt=BIOT["dt"])
    for key in ("rail", "ballast", "soil", "free", "compliance"):
        scale = np.max(np.abs(py[key]))
        assert scale > 0, key
        assert np.max(np.abs(py[key] - nat[key])) <= REL_NATIVE * scale, key
    G = greens_function(table, info["grid"])
    ref = simulate(VariableSpeedTrack(G, BIOT["wheels"], BIOT["observers"], BIOT["range"], table=table), speeds, F)
    for key in ("rail", "ballast", "soil"):
        err = np.max(np.abs(py[key] - ref[key])) / np.max(np.abs(ref[key]))
        assert err <= REL_FLOAT32, (key, err)


@pytest.mark.slow
def test_constant_speed_equals_fixed_speed_fmu_biot_ground(biot_fmus, tmp_path):
    """Default case (hysteretic soil loss 0.03) at a constant 25 m/s: rail, ballast and soil of
    the variable-speed FMU equal the fixed-speed FMU within 0.5 % of the largest response (the
    issue's bound; measured 0.017 %, 0.049 %, 0.31 %: the soil 0.98 % with the rebuilt soil rows
    and the fixed-observer rule's former kx step dk/4). Both put the ground's part on a frequency
    period of at least MIN_PERIOD = 10 s (the hysteretic precursor's aliasing): rail and ballast
    are held to 0.1 %, which the fixed-speed kernels' former period of 2x the memory (0.6 s)
    missed (0.070 %, 0.41 %)."""
    table, _, fmus = biot_fmus
    c, dt = 25.0, BIOT["dt"]
    arrays, _ = make_kernels(table, c, dt, BIOT["wheels"], BIOT["observers"], BIOT["memory"])
    write_kernel_file(tmp_path / "f.bin", arrays)
    n = 200
    F = 1e5 * (1 + 0.3 * np.random.default_rng(2).standard_normal((n, 2)))
    fixed = run_fmu(build_fmu(tmp_path / "f.bin", tmp_path / "f.fmu", runtime="native"), F, dt=dt)
    got = run_fmu(fmus["native"], F, np.full(n, c), dt=dt)
    for key in ("rail", "ballast", "soil"):
        err = np.max(np.abs(got[key] - fixed[key])) / np.max(np.abs(fixed[key]))
        assert err < (1e-3 if key != "soil" else 5e-3), (key, err)
