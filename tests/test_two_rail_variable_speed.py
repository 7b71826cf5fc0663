"""The two-rail variable-speed FMU (``speed`` an input; kernel format v3 with its two-rail
extension) in both runtimes: against the two-rail fixed-speed FMU at a constant speed, the
left/right split of a one-rail force and the heave of equal forces against the reference
convolution (poro_model.receptance.moving, heave and roll modes of the Green's function),
native = python, the C host, the FMI checker, the builder end to end and the refusals.

Short on purpose: the demo's two-rail case (Biot layer) on a small envelope (40 Hz, 25 m/s,
spacings 3 m, the 5 m offset: ~5 s of CPU), 2 wheels, 2 observers (one on each side of the
track), 0.2 s of memory at 2 ms."""

from __future__ import annotations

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
from test_fmu_variable_speed import REL_FLOAT32, REL_NATIVE

from poro_model.case import load_case
from poro_model.fmu.build import build_case_fmu, build_fmu
from poro_model.fmu.kernel_file import (
    load_kernels,
    make_kernels,
    make_variable_speed_kernels,
    variable_speed_grid,
    write_kernel_file,
)
from poro_model.fmu.runtime.kernels import VS_HEADER_SIZE_RAILS, KernelFileError
from poro_model.receptance import Envelope, ReceptanceTable
from poro_model.receptance.greens import greens_function, greens_sizes
from poro_model.receptance.moving import VariableSpeedTrack, simulate

CASE_PATH = Path(__file__).resolve().parent.parent / "examples" / "cases" / "two_rail_default.toml"
CASE = load_case(CASE_PATH)
ENVELOPE = Envelope(40.0, 25.0, 3.0, (5.0,))
RANGE = (10.0, 25.0)           # [m/s]
DT, MEMORY = 2e-3, 0.2         # [s]
WHEELS = [2.5, 0.0]
OBS = [(8.0, 5.0), (8.0, -5.0)]  # y > 0: the left rail's side
#: the variable-speed vs fixed-speed bound of the single-rail tests (tests/test_fmu_variable_speed.py:
#: 0.5 % of the largest response, the issue's bound); measured here 2.7e-4 rail, 9.1e-4 ballast,
#: 2.8e-3 soil (0.78 % with the fixed-observer rule's former kx step dk/4), 5.1e-4 free
#: displacement, 2.1e-4 compliance (the fixed-speed kernels' own xi grid and frequency period
#: against the Green's function's)
REL_FIXED = 5e-3
FORCE = 1e5                    # [N]


@pytest.fixture(scope="module")
def table():
    return ReceptanceTable.compute(CASE.ground, CASE.track, ENVELOPE, workers=1, case_text=CASE_PATH.read_text())


@pytest.fixture(scope="module")
def vs(table, tmp_path_factory):
    """The kernel file, its Green's function grid and the python and native FMUs."""
    tmp = tmp_path_factory.mktemp("vs2")
    arrays, info = make_variable_speed_kernels(table, RANGE, DT, WHEELS, OBS, MEMORY)
    kpath = write_kernel_file(tmp / "k.bin", arrays)
    out = {rt: build_fmu(kpath, tmp / f"{rt}.fmu", runtime=rt, platforms=["x86_64-linux"])
           for rt in ("python", "native")}
    out.update(kernels=Path(kpath), grid=info["grid"], arrays=arrays)
    return out


@pytest.fixture(scope="module")
def reference(table, vs):
    """The reference convolution in its heave and roll modes on the same Green's function."""
    G = greens_function(table, vs["grid"])
    return {mode: VariableSpeedTrack(G, WHEELS, OBS, RANGE, table=table, mode=mode) for mode in ("heave", "roll")}


def run_fmu(fmu, forces, speeds=None):
    """Drive an FMU in fmpy: per step set speed (if given) and the 4 contact forces (left 1, 2,
    right 1, 2), read free displacement and compliance, doStep, read the outputs."""
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    group = {k: [n for n in vr if n.startswith(p)] for k, p in (
        ("rail", "rail_displacement_"), ("ballast", "ballast_displacement_"), ("soil", "soil_displacement_"),
        ("free", "rail_free_displacement_"), ("compliance", "rail_compliance_"), ("force", "wheel_force_"),
        ("train_position", "train_position"))}
    assert group["force"] == ["wheel_force_left_1", "wheel_force_left_2", "wheel_force_right_1",
                              "wheel_force_right_2"]
    unzip = extract(fmu)
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    out = {k: np.zeros((forces.shape[0], len(v))) for k, v in group.items() if k != "force"}
    try:
        for n, f in enumerate(forces):
            if speeds is not None:
                s.setReal([vr["speed"]], [float(speeds[n])])
            s.setReal([vr[x] for x in group["force"]], list(f))
            for k in ("free", "compliance"):
                out[k][n] = s.getReal([vr[x] for x in group[k]])
            s.doStep(currentCommunicationPoint=n * DT, communicationStepSize=DT)
            for k in ("rail", "ballast", "soil", "train_position"):
                out[k][n] = s.getReal([vr[x] for x in group[k]])
    finally:
        s.terminate()
        s.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)
    return out


def _forces(n, seed):
    return FORCE * (1 + 0.3 * np.random.default_rng(seed).standard_normal((n, 4)))


def _speeds(n, seed):
    rng = np.random.default_rng(seed)
    return np.clip(18.0 + np.cumsum(rng.normal(0.0, 0.4, n)), *RANGE)


def _simulate(model, speeds, forces):
    """The reference run from rest (the model keeps its history between runs)."""
    model.reset()
    return simulate(model, speeds, forces)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# --------------------------------------------------------------------------- the file
def test_kernel_file_two_rail_extension(vs, tmp_path):
    """The 112-byte header (rails = 2 at byte 104), contacts left then right, the side blocks'
    symmetry (the same-rail block of each side equal, the cross blocks reciprocal), and a bad
    extension refused by the reader."""
    data = vs["kernels"].read_bytes()
    assert int.from_bytes(data[8:12], "little") == 3 and int.from_bytes(data[12:16], "little") == VS_HEADER_SIZE_RAILS
    assert int.from_bytes(data[104:108], "little") == 2 and int.from_bytes(data[108:112], "little") == 0
    K = load_kernels(vs["kernels"])
    assert K.variable_speed and K.rails == 2 and K.nw == 4 and list(K.contact_side) == [0, 0, 1, 1]
    for c in (RANGE[0], 17.0, RANGE[1]):
        for C in K.step_matrices(c):
            assert np.array_equal(C[:2, :2], C[2:, 2:]) and np.array_equal(C[:2, 2:], C[2:, :2])
    # same-rail rows (heave + roll)/2 and cross rows (heave - roll)/2: both present, the cross smaller
    assert 0 < np.max(np.abs(K.rail_cross)) < np.max(np.abs(K.rail))
    bad = bytearray(data)
    bad[104:108] = (3).to_bytes(4, "little")
    (tmp_path / "bad.bin").write_bytes(bytes(bad))
    with pytest.raises(KernelFileError, match="rails = 3 must be 2"):
        load_kernels(tmp_path / "bad.bin")
    (tmp_path / "short.bin").write_bytes(data[:-4])
    with pytest.raises(KernelFileError, match="does not match its header"):
        load_kernels(tmp_path / "short.bin")


def test_size_check_counts_the_roll_functions(table, vs):
    """The working-memory estimate of a two-rail build holds the roll functions: its result
    bytes are those of the computed Green's function (heave and roll of rail and ballast, a
    heave and a roll soil row per offset), twice the one-mode count."""
    G = greens_function(table, vs["grid"])
    sizes = greens_sizes(table, vs["grid"], table.offsets.size)
    track = sum(getattr(G, q).nbytes for q in ("rail", "ballast", "rail_roll", "ballast_roll"))
    assert sizes["track_bytes"] == track and sizes["soil_bytes"] == G.soil.nbytes
    assert G.soil.shape[0] == 2 * table.offsets.size


# --------------------------------------------------------------------------- physics
def test_constant_speed_equals_fixed_speed_fmu(table, vs, tmp_path):
    """At a constant speed input the two-rail variable-speed FMU equals the two-rail fixed-speed
    FMU (rail and ballast under each contact, both soil observers, compliance and free
    displacement) within REL_FIXED, the single-rail tests' bound, in both runtimes."""
    c, n = 20.0, 200
    arrays, _ = make_kernels(table, c, DT, WHEELS, OBS, MEMORY)
    write_kernel_file(tmp_path / "fixed.bin", arrays)
    F = _forces(n, 1)
    fixed = run_fmu(build_fmu(tmp_path / "fixed.bin", tmp_path / "fixed.fmu", runtime="native",
                              platforms=["x86_64-linux"]), F)
    for rt in ("python", "native"):
        got = run_fmu(vs[rt], F, np.full(n, c))
        for key in ("rail", "ballast", "soil", "free", "compliance"):
            assert _rel(got[key], fixed[key]) < REL_FIXED, (rt, key, _rel(got[key], fixed[key]))
        assert np.allclose(got["train_position"], fixed["train_position"], rtol=1e-12, atol=0)


def test_left_force_split_and_equal_forces_heave(vs, reference):
    """While the speed changes: (a) forces on the left wheels only give, at the left contacts,
    heave(F/2) + roll(F/2) and at the right ones heave(F/2) - roll(F/2) (the reference
    convolution's two modes; soil: + sgn(y) roll), to REL_FLOAT32 (the file's float32 rows and
    trimming); the same forces on the right wheels mirror them (rails and observers swapped);
    (b) equal forces on both rails give the heave response on both, equal left and right."""
    n = 150
    speeds = _speeds(n, 7)
    F = _forces(n, 8)[:, :2]
    zero = np.zeros_like(F)
    heave = _simulate(reference["heave"], speeds, 0.5 * F)
    roll = _simulate(reference["roll"], speeds, 0.5 * F)
    left = run_fmu(vs["python"], np.hstack([F, zero]), speeds)
    for key in ("rail", "ballast"):
        expect = np.hstack([heave[key] + roll[key], heave[key] - roll[key]])
        assert _rel(left[key], expect) <= REL_FLOAT32, (key, _rel(left[key], expect))
        assert np.max(np.abs(left[key][:, 2:])) < np.max(np.abs(left[key][:, :2]))   # the far rail moves less
    assert _rel(left["soil"], heave["soil"] + roll["soil"]) <= REL_FLOAT32
    assert np.max(np.abs(left["soil"][:, 1])) < np.max(np.abs(left["soil"][:, 0]))     # y < 0: the far side
    right = run_fmu(vs["python"], np.hstack([zero, F]), speeds)
    for key in ("rail", "ballast"):
        assert _rel(right[key][:, 2:], left[key][:, :2]) <= 1e-12 and _rel(right[key][:, :2], left[key][:, 2:]) <= 1e-12
    assert _rel(right["soil"][:, ::-1], left["soil"]) <= 1e-12
    both = run_fmu(vs["python"], np.hstack([F, F]), speeds)
    full = _simulate(reference["heave"], speeds, F)
    for key in ("rail", "ballast"):
        assert _rel(both[key][:, 2:], both[key][:, :2]) <= 1e-12
        assert _rel(both[key], np.hstack([full[key], full[key]])) <= REL_FLOAT32, key
    assert _rel(both["soil"], full["soil"]) <= REL_FLOAT32
    assert _rel(both["soil"][:, 1], both["soil"][:, 0]) <= 1e-12


def test_native_equals_python(vs):
    """Random speed and force histories on all four contacts: native = python to REL_NATIVE of
    each output's largest value; implicit contact: rail = free + C F with the step's speed."""
    n = 200
    speeds, F = _speeds(n, 3), _forces(n, 4)
    py = run_fmu(vs["python"], F, speeds)
    nat = run_fmu(vs["native"], F, speeds)
    for key in ("rail", "ballast", "soil", "free", "compliance", "train_position"):
        assert _rel(nat[key], py[key]) <= REL_NATIVE, (key, _rel(nat[key], py[key]))
    C = py["compliance"].reshape(n, 4, 4)
    assert np.max(np.abs(py["free"] + np.einsum("nik,nk->ni", C, F) - py["rail"])) <= 1e-12 * np.max(np.abs(py["rail"]))


# --------------------------------------------------------------------------- C host, checker, builder
def _host(host, fmu, dest, *args, unpack=True):
    if unpack:
        with zipfile.ZipFile(fmu) as z:
            z.extractall(dest)
    so = next((Path(dest) / "binaries").glob("*/*.so"))
    token = read_model_description(fmu).guid
    return subprocess.run(["env", "-i", f"FMU_HOST_SPEED={RANGE[0]:g}:{RANGE[1]:g}", f"FMU_HOST_DT={DT:g}",
                           "FMU_HOST_FORCE_NAME=wheel_force_left_1", str(host), "2", str(so),
                           f"{dest}/resources/", token, "4", "2", *args], capture_output=True, text=True,
                          timeout=120)


def test_c_host(host, vs, tmp_path):
    """Without Python: the refusals (speeds out of the range, NaN, a NaN or huge force naming
    the variable, bad steps), train_position, FMU state round trips and sub-steps; the run
    equals the python FMU."""
    r = _host(host, vs["native"], tmp_path / "a", "checks")
    assert r.returncode == 0 and "FAIL" not in r.stdout, r.stdout + r.stderr
    assert f"speed range [{RANGE[0]:g}, {RANGE[1]:g}]" in r.stderr
    # the instantiation log counts the wheels as the modelDescription does (not the 4 contacts)
    assert "instantiated: two rails, 2 wheel(s) on each, 2 observer(s)" in r.stderr, r.stderr
    n = 200
    r = _host(host, vs["native"], tmp_path / "b", "run", str(n))
    assert r.returncode == 0, r.stderr
    native = np.array([[float(x) for x in line.split()] for line in r.stdout.splitlines()])
    steps = np.arange(n)
    speeds = RANGE[0] + (RANGE[1] - RANGE[0]) * 0.5 * (1 - np.cos(0.004 * steps))
    i = np.arange(4)[None, :]
    F = 5e4 + 2e4 * np.sin(0.013 * (steps[:, None] + 1) * (i + 1)) + 1e4 * np.cos(0.0071 * steps[:, None])
    py = run_fmu(vs["python"], F, speeds)
    # host columns: rail (4), ballast (4), soil (2), free (4), train_position
    for k, key in ((slice(0, 4), "rail"), (slice(4, 8), "ballast"), (slice(8, 10), "soil"), (slice(14, 15),
                                                                                          "train_position")):
        assert _rel(native[:, k], py[key]) <= REL_NATIVE, key



@pytest.mark.parametrize("kind", ["variable", "fixed"])
def test_c_host_under_sanitizers(sanitizers, table, vs, tmp_path, kind):
    """The C host's checks and a run with the two-rail runtime (variable speed, and a fixed-speed
    build of the same table) rebuilt from the FMU's sources under AddressSanitizer and UBSan
    (tests/sanitizers.py): nothing reported."""
    env = {"FMU_HOST_DT": f"{DT:g}", "FMU_HOST_FORCE_NAME": "wheel_force_left_1"}
    if kind == "variable":
        fmu = vs["native"]
        env["FMU_HOST_SPEED"] = f"{RANGE[0]:g}:{RANGE[1]:g}"
    else:
        arrays, _ = make_kernels(table, 20.0, DT, WHEELS, OBS, MEMORY)
        fmu = build_fmu(write_kernel_file(tmp_path / "fixed.bin", arrays), tmp_path / "fixed.fmu",
                        runtime="native", platforms=["x86_64-linux"])
    so = sanitizers.unpack(fmu, tmp_path / "san")
    args = (so, tmp_path / "san" / "resources", read_model_description(fmu).guid, 4, 2)
    for mode in (("checks",), ("run", 300)):
        assert_clean(sanitizers.run_host(2, *args, *mode, env=env))

def test_c_runtime_refuses_a_bad_two_rail_file(host, vs, tmp_path):
    """The native runtime refuses a two-rail file with rails != 2, a wrong contact layout (a right
    contact first) or a truncated file, naming the reason (instantiation fails)."""
    dest = tmp_path / "x"
    with zipfile.ZipFile(vs["native"]) as z:
        z.extractall(dest)
    kfile = dest / "resources" / "kernels.bin"
    data = kfile.read_bytes()
    K = load_kernels(vs["kernels"])
    n_c = K.residual_speed.size    # contact_side follows the float64 arrays (the format's table)
    side_at = VS_HEADER_SIZE_RAILS + 8 * (K.nw + 2 * K.no + n_c + K.n_mem + 4 * n_c * K.nw ** 2)
    assert data[side_at:side_at + 16] == np.array([0, 0, 1, 1], "<i4").tobytes()
    swapped = data[:side_at] + np.array([1, 0, 1, 0], "<i4").tobytes() + data[side_at + 16:]
    rails3 = data[:104] + (3).to_bytes(4, "little") + data[108:]
    for bad, needle in ((rails3, "rails = 3 must be 2"), (swapped, "contact_side must be the left wheels"),
                        (data[:-4], "does not match its header")):
        kfile.write_bytes(bad)
        r = _host(host, vs["native"], dest, "run", "1", unpack=False)
        assert r.returncode != 0 and needle in r.stderr, r.stderr


def test_fmucheck(vs, tmp_path):
    exe = TOOLS / "fmuCheck.linux64"
    _require_tool(exe)
    t = np.arange(0, 151) * DT
    rows = np.column_stack([t, 18.0 + 5.0 * np.sin(10 * t), *(np.full_like(t, f) for f in (8e4, 6e4, 7e4, 5e4))])
    header = "time,speed,wheel_force_left_1,wheel_force_left_2,wheel_force_right_1,wheel_force_right_2"
    np.savetxt(tmp_path / "in.csv", rows, delimiter=",", header=header, comments="")
    r = subprocess.run(["env", "-i", str(exe), "-h", f"{DT:g}", "-s", "0.3", "-i", str(tmp_path / "in.csv"),
                        "-o", str(tmp_path / "out.csv"), str(vs["native"])], capture_output=True, text=True,
                       timeout=120)
    text = r.stdout + r.stderr
    assert r.returncode == 0 and "0 Error(s)" in text and "Simulation finished successfully" in text, text
    res = np.genfromtxt(tmp_path / "out.csv", delimiter=",", names=True)
    assert res.size >= 150 and np.abs(res["rail_displacement_left_1"]).max() > 0


def test_cli_builds_a_two_rail_variable_speed_fmu(cli, table, tmp_path):
    """build-fmu --speed-range of the two-rail case (formerly refused) with a shared table: a
    python-runtime FMU of 2 x 2 contacts whose speed is an input; a range beyond the table's
    speed envelope is refused (exit 2, nothing written)."""
    table.save(tmp_path / "t.npz")
    out = tmp_path / "vs.fmu"
    args = ("build-fmu", CASE_PATH, "--table", tmp_path / "t.npz", "--memory", "0.1", "--dt", "2e-3",
            "--wheels", "2.5,0", "--observers", "8:5", "--workers", "1")
    r = cli(*args, "-o", out, "--speed-range", "10:25", "--runtime", "python")
    assert r.returncode == 0, r.stderr
    md = read_model_description(out)
    names = [v.name for v in md.modelVariables]
    assert next(v for v in md.modelVariables if v.name == "speed").causality == "input"
    assert {"wheel_force_left_2", "wheel_force_right_2", "rail_compliance_left1_right2"} <= set(names)
    r = cli(*args, "-o", tmp_path / "bad.fmu", "--speed-range", "10:40")
    assert r.returncode == 2 and "poro-model: error:" in r.stderr and not (tmp_path / "bad.fmu").exists(), r.stderr


# --------------------------------------------------------------------------- refusals
def test_speed_outside_the_range_is_refused_python(vs, capfd):
    """As for one rail: setReal logs at status Error and keeps the previous speed, doStep is
    refused (Discard) until a valid speed is set."""
    md = read_model_description(vs["python"])
    unzip = extract(vs["python"])
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    try:
        s.setReal([0], [15.0])
        s.doStep(0.0, DT)
        for bad in (9.0, 26.0, np.nan):
            s.setReal([0], [bad])
            assert s.getReal([0]) == [15.0]
            with pytest.raises(Exception, match="discard"):
                s.doStep(DT, DT)
        assert "speed = 9.0 m/s is outside this FMU's speed range [10, 25]" in capfd.readouterr().err
        s.setReal([0], [20.0])
        s.doStep(DT, DT)
    finally:
        s.terminate()
        s.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)


def test_bad_builds_refused(table, monkeypatch, tmp_path):
    """A speed range beyond the table's envelope, an observer offset the table lacks and a bad
    range are refused (ValueError naming them); a two-rail build too large for the working
    memory is refused before its table is computed, with the sizes."""
    with pytest.raises(ValueError, match="speed"):
        make_variable_speed_kernels(table, (10.0, 40.0), DT, WHEELS, OBS, MEMORY)
    with pytest.raises(ValueError, match="offset"):
        make_variable_speed_kernels(table, RANGE, DT, WHEELS, [(8.0, 7.0)], MEMORY)
    with pytest.raises(ValueError, match="MIN < MAX"):
        variable_speed_grid(table, (25.0, 10.0), DT, WHEELS, OBS, MEMORY)

    def no_table(cls, *args, **kwargs):
        raise AssertionError("the table was computed before the size check")

    monkeypatch.setattr(ReceptanceTable, "compute", classmethod(no_table))
    with pytest.raises(ValueError, match="MiB of working memory.*frequency period"):
        build_case_fmu(CASE_PATH, tmp_path / "x.fmu", speed_range=(0.0, 60.0), memory=60.0, log=lambda *a: None)
    assert not (tmp_path / "x.fmu").exists()
