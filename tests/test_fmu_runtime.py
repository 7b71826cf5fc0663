"""Runtime of the track-ground FMU (poro_model.fmu.runtime, poro_model.fmu.build), run with fmpy.

The kernels here are synthetic (made in the test): rail[l] = C exp(-l/tau) with a positive
definite coupling matrix C, ballast a scaled copy, soil a Gaussian in xi times a decay in l.
A direct (loop) convolution in numpy is the reference.
"""

import ctypes
import gc
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from poro_model.fmu.build import build_fmu  # noqa: E402
from poro_model.fmu.kernel_file import (  # noqa: E402
    KERNEL_FORMAT_VERSION,
    KernelFileError,
    write_kernel_file,
)
from poro_model.fmu.runtime.kernels import decode_kernels  # noqa: E402

NW, NO, N_MEM, DT, SPEED = 4, 2, 300, 1e-3, 25.0   # N_MEM > 128: head/tail split
STATUS_DISCARD, STATUS_FATAL = 2, 4


# --------------------------------------------------------------------------- synthetic kernels
def make_kernels(path, *, nw=NW, no=NO, n_mem=N_MEM, dt=DT, speed=SPEED, scale=1.0, seed=0, **override):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(nw, nw))
    C = (A @ A.T + nw * np.eye(nw)) * 1e-9 * scale          # positive definite [m/N]
    lag = np.arange(n_mem)
    rail = C[None] * (np.exp(-lag / 60.0) * np.cos(0.07 * lag))[:, None, None]
    ballast = 0.4 * C[None] * np.exp(-lag / 90.0)[:, None, None]
    xi = np.linspace(-1.2, 1.5, 55) ** 3                       # non-uniform, increasing
    soil = np.stack([(1.0 + 0.3 * j) * 1e-10 * scale * np.exp(-(xi[:, None] / 0.8) ** 2)
                     * np.exp(-lag / 15.0)[None, :] * np.cos(0.2 * lag)[None, :] for j in range(no)]) \
        if no else np.zeros((0, xi.size, n_mem))
    data = dict(format_version=KERNEL_FORMAT_VERSION, dt=dt, speed=speed, n_mem=n_mem,
                # wheel 1 enters the soil kernels' xi range after 45 ms, wheel 4 is out of it
                wheel_position=np.array([-4.5, -2.7, 0.5, 2.3][:nw]) if nw <= 4 else np.arange(nw) * 2.0,
                observer_x=np.linspace(-0.3, 0.4, no), observer_y=np.full(no, 3.5),
                rail=rail, ballast=ballast, soil_xi=xi, soil=soil)
    data.update(override)
    write_kernel_file(path, data)
    # the kernels as stored (float32, trimmed): what the FMU computes with
    return {k: np.asarray(v) for k, v in decode_kernels(open(path, "rb").read()).items()}


def reference(k, forces, t0=0.0):
    """Direct convolution: forces (n_steps, nw) -> rail, ballast (n_steps, nw), soil (n_steps, no)."""
    n_steps, nw = forces.shape
    n_mem, dt, speed = int(k["n_mem"]), float(k["dt"]), float(k["speed"])
    xi_grid, S = k["soil_xi"], k["soil"]
    no = k["observer_x"].size
    rail, ballast, soil = np.zeros((n_steps, nw)), np.zeros((n_steps, nw)), np.zeros((n_steps, no))
    for n in range(n_steps):
        m = np.arange(max(0, n - n_mem + 1), n + 1)
        lag = n - m
        rail[n] = np.einsum("lji,li->j", k["rail"][lag], forces[m])
        ballast[n] = np.einsum("lji,li->j", k["ballast"][lag], forces[m])
        xw = k["wheel_position"][None, :] + speed * (t0 + (m[:, None] + 0.5) * dt)   # (m, nw)
        for j in range(no):
            xi = k["observer_x"][j] - xw
            inside = (xi >= xi_grid[0]) & (xi <= xi_grid[-1])
            kk = np.clip(np.searchsorted(xi_grid, xi) - 1, 0, xi_grid.size - 2)
            w = (xi - xi_grid[kk]) / (xi_grid[kk + 1] - xi_grid[kk])
            g = (1 - w) * S[j, kk, lag[:, None]] + w * S[j, kk + 1, lag[:, None]]
            soil[n, j] = np.sum(np.where(inside, g, 0.0) * forces[m])
    return rail, ballast, soil


# --------------------------------------------------------------------------- fmpy driver
class Sim:
    """One fmpy instance of an FMU, with its log messages captured."""

    def __init__(self, fmu, unzipdir, name="inst"):
        self.md = read_model_description(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = []

        def logger(env, instance, status, category, message):
            self.messages.append((status, (message or b"").decode("utf-8", "replace")))

        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(logger)
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._cb, loggingOn=True)
        self.t = 0.0
        nw = sum(1 for n in self.vr if n.startswith("wheel_force_"))
        no = sum(1 for n in self.vr if n.startswith("soil_displacement_"))
        self.nw, self.no = nw, no
        self.vr_in = [self.vr[f"wheel_force_{i + 1}"] for i in range(nw)]
        self.vr_rail = [self.vr[f"rail_displacement_{i + 1}"] for i in range(nw)]
        self.vr_ballast = [self.vr[f"ballast_displacement_{i + 1}"] for i in range(nw)]
        self.vr_soil = [self.vr[f"soil_displacement_{j + 1}"] for j in range(no)]
        self.vr_free = [self.vr[f"rail_free_displacement_{i + 1}"] for i in range(nw)]
        self.vr_comp = [self.vr[f"rail_compliance_{i + 1}_{k + 1}"] for i in range(nw) for k in range(nw)]

    def init(self, **params):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in params.items():
            self.fmu.setReal([self.vr[name]], [value])
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def step(self, forces, dt=DT):
        self.fmu.setReal(self.vr_in, list(forces))
        self.fmu.doStep(self.t, dt)
        self.t += dt
        return self.outputs()

    def outputs(self):
        v = self.fmu.getReal(self.vr_rail + self.vr_ballast + self.vr_soil)
        nw = self.nw
        return np.array(v[:nw]), np.array(v[nw:2 * nw]), np.array(v[2 * nw:])

    def free_and_compliance(self):
        free = np.array(self.fmu.getReal(self.vr_free))
        comp = np.array(self.fmu.getReal(self.vr_comp)).reshape(self.nw, self.nw)
        return free, comp

    def run(self, forces):
        out = [self.step(f) for f in forces]
        return tuple(np.array([o[i] for o in out]) for i in range(3))

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmu")
    k = make_kernels(d / "k.npz")
    fmu = build_fmu(d / "k.npz", d / "track.fmu", model_name="TestTrack")
    return fmu, extract(fmu), k


@pytest.fixture
def sim(built):
    fmu, unzipdir, _ = built
    s = Sim(fmu, unzipdir)
    yield s
    s.close()


def random_forces(n, nw=NW, seed=1):
    rng = np.random.default_rng(seed)
    return 5e4 + 2e4 * rng.normal(size=(n, nw))


# --------------------------------------------------------------------------- importers
def test_fmpy_validate_reports_no_problems(built):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(built[0])) == []


def test_fmutool_check_passes(built):
    beside = Path(sys.executable).parent / "fmutool"   # the test venv's script, PATH or not
    exe = str(beside) if beside.is_file() else shutil.which("fmutool")
    if exe is None:
        pytest.skip("fmu_manipulation_toolbox (fmutool) not installed")
    r = subprocess.run([exe, "-input", str(built[0]), "-check"], capture_output=True, text=True,
                       timeout=120)
    text = r.stdout + r.stderr
    assert r.returncode == 0, text
    assert "compliant with FMI-2.0" in text and "No semantic error" in text, text


def test_model_description_contract(built):
    fmu, _, k = built
    md = read_model_description(fmu)
    cs = md.coSimulation
    assert cs.needsExecutionTool is False          # PyFMI refuses an FMU that needs a tool
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.canHandleVariableCommunicationStepSize is False
    assert cs.modelIdentifier.startswith("TestTrack_") and cs.modelIdentifier == md.modelName
    assert md.defaultExperiment.stepSize == str(DT) or float(md.defaultExperiment.stepSize) == DT
    v = {x.name: x for x in md.modelVariables}
    assert v["speed"].causality == "parameter" and v["speed"].variability == "fixed"
    assert float(v["speed"].start) == SPEED
    for i in range(1, NW + 1):
        assert v[f"wheel_position_{i}"].causality == "parameter"
        assert float(v[f"wheel_position_{i}"].start) == k["wheel_position"][i - 1]
        assert v[f"wheel_force_{i}"].causality == "input"
        for name in (f"rail_displacement_{i}", f"ballast_displacement_{i}", f"rail_free_displacement_{i}"):
            assert v[name].causality == "output" and v[name].initial == "exact"
        for kk in range(1, NW + 1):
            c = v[f"rail_compliance_{i}_{kk}"]
            assert c.causality == "output" and float(c.start) == pytest.approx(k["rail"][0, i - 1, kk - 1])
    for j in range(1, NO + 1):
        for name in (f"observer_x_{j}", f"observer_y_{j}"):
            assert v[name].causality == "parameter" and v[name].variability == "fixed"
        assert v[f"soil_displacement_{j}"].initial == "exact"
    assert all("[" in x.description for x in md.modelVariables)   # units in the descriptions


def test_model_identifier_is_a_hash_of_the_inputs(tmp_path, built):
    make_kernels(tmp_path / "k.npz")
    make_kernels(tmp_path / "k2.npz", scale=2.0)
    a = build_fmu(tmp_path / "k.npz", tmp_path / "a.fmu", model_name="TestTrack")
    b = build_fmu(tmp_path / "k.npz", tmp_path / "b.fmu", model_name="TestTrack")
    c = build_fmu(tmp_path / "k2.npz", tmp_path / "c.fmu", model_name="TestTrack")
    mds = [read_model_description(p) for p in (a, b, built[0], c)]
    ids = [md.coSimulation.modelIdentifier for md in mds]
    assert ids[0] == ids[1] == ids[2] and ids[3] != ids[0]     # same kernels, same identity
    assert mds[0].guid == mds[1].guid and mds[3].guid != mds[0].guid
    assert a.read_bytes() == b.read_bytes()                    # a rebuild is byte for byte the same
    assert not any(i in sys.modules for i in ids)   # the build leaves no module behind


# --------------------------------------------------------------------------- physics of the runtime
def test_matches_direct_convolution(sim, built):
    k = built[2]
    sim.init()
    F = random_forces(420)     # > the sliding window (384 steps) and 6 blocks of 64
    rail, ballast, soil = sim.run(F)
    r_rail, r_ballast, r_soil = reference(k, F)
    assert np.abs(r_soil).max() > 0                          # the wheels pass the observers
    np.testing.assert_allclose(rail, r_rail, rtol=1e-10, atol=1e-13 * np.abs(r_rail).max())
    np.testing.assert_allclose(ballast, r_ballast, rtol=1e-10, atol=1e-13 * np.abs(r_ballast).max())
    np.testing.assert_allclose(soil, r_soil, rtol=1e-9, atol=1e-12 * np.abs(r_soil).max())


def test_constant_force_tends_to_sum_of_kernels(sim, built):
    k = built[2]
    sim.init()
    F = np.array([1e5, 8e4, 6e4, 9e4])
    for _ in range(N_MEM + 5):
        rail, ballast, _ = sim.step(F)
    np.testing.assert_allclose(rail, k["rail"].sum(axis=0) @ F, rtol=1e-12)
    np.testing.assert_allclose(ballast, k["ballast"].sum(axis=0) @ F, rtol=1e-12)


def test_superposition_of_two_wheels(built):
    fmu, unzipdir, _ = built
    F = random_forces(90)
    F1, F2 = F.copy(), F.copy()
    F1[:, 1:] = 0.0
    F2[:, [0, 2, 3]] = 0.0
    results = []
    for forces in (F1, F2, F1 + F2):
        s = Sim(fmu, unzipdir, "sup")
        s.init()
        results.append(s.run(forces))
        s.close()
    for a, b, ab in zip(*results):
        np.testing.assert_allclose(a + b, ab, rtol=1e-12, atol=1e-14 * np.abs(ab).max())


def test_free_displacement_and_compliance_predict_the_next_step(sim):
    sim.init()
    F = random_forces(80, seed=7)
    free, comp = sim.free_and_compliance()
    assert np.all(free == 0.0)
    assert np.all(np.linalg.eigvalsh(0.5 * (comp + comp.T)) > 0)
    for f in F:
        predicted = free + comp @ f
        rail, _, _ = sim.step(f)
        np.testing.assert_allclose(rail, predicted, rtol=1e-13, atol=1e-20)
        free, comp2 = sim.free_and_compliance()
        assert np.array_equal(comp, comp2)


def test_implicit_contact_without_iteration(sim):
    """A master solves a linear wheel spring k_c (F = k_c (z - u_rail)) in one shot per step."""
    sim.init()
    k_c, z = 1e9, 1e-4
    free, comp = sim.free_and_compliance()
    for _ in range(50):
        # F = k_c (z - free - comp F)  ->  (I + k_c comp) F = k_c (z - free)
        f = np.linalg.solve(np.eye(NW) + k_c * comp, k_c * (z - free))
        rail, _, _ = sim.step(f)
        np.testing.assert_allclose(f, k_c * (z - rail), rtol=1e-9)
        free, comp = sim.free_and_compliance()


# --------------------------------------------------------------------------- state, reset, instances
def test_state_get_set_rollback(sim):
    sim.init()
    F = random_forces(420, seed=3)
    sim.run(F[:350])                # mid-block (350 = 5 * 64 + 30)
    state = sim.fmu.getFMUstate()
    t_saved = sim.t
    first = sim.run(F[350:420])     # completes a block and slides the buffers (at 384)
    sim.fmu.setFMUstate(state)
    sim.t = t_saved
    again = sim.run(F[350:420])
    for a, b in zip(first, again):
        assert np.array_equal(a, b)
    # serialized state, restored after an unrelated run
    blob = sim.fmu.serializeFMUstate(state)
    sim.run(random_forces(10, seed=9))
    restored = sim.fmu.deSerializeFMUstate(blob)
    sim.fmu.setFMUstate(restored)
    sim.t = t_saved
    third = sim.run(F[350:420])
    for a, b in zip(first, third):
        assert np.array_equal(a, b)
    sim.fmu.freeFMUstate(state)
    sim.fmu.freeFMUstate(restored)


def test_reset(sim):
    sim.init()
    F = random_forces(70, seed=4)
    first = sim.run(F)
    sim.fmu.reset()
    sim.init()
    assert np.all(sim.outputs()[0] == 0.0)
    second = sim.run(F)
    for a, b in zip(first, second):
        assert np.array_equal(a, b)


def test_three_instances_in_one_process(built):
    fmu, unzipdir, k = built
    sims = [Sim(fmu, unzipdir, f"i{n}") for n in range(3)]
    forces = [random_forces(70, seed=10 + n) for n in range(3)]
    for s in sims:
        s.init()
    out = [[] for _ in sims]
    for step in range(70):           # interleaved
        for n, s in enumerate(sims):
            out[n].append(s.step(forces[n][step])[0])
    for n, s in enumerate(sims):
        r_rail, _, _ = reference(k, forces[n])
        np.testing.assert_allclose(np.array(out[n]), r_rail, rtol=1e-11)
        s.close()


def test_two_different_fmus_in_one_process(tmp_path, built):
    fmu_a, unzip_a, k_a = built
    k_b = make_kernels(tmp_path / "kb.npz", scale=3.0, seed=5)
    fmu_b = build_fmu(tmp_path / "kb.npz", tmp_path / "b.fmu", model_name="TestTrack")
    a, b = Sim(fmu_a, unzip_a, "a"), Sim(fmu_b, extract(fmu_b), "b")
    a.init()
    b.init()
    F = random_forces(40, seed=6)
    ra = a.run(F)[0]
    rb = b.run(F)[0]
    np.testing.assert_allclose(ra, reference(k_a, F)[0], rtol=1e-11)
    np.testing.assert_allclose(rb, reference(k_b, F)[0], rtol=1e-11)
    a.close()
    b.close()


# --------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("name, value, build_value", [
    ("speed", SPEED * (1 + 1e-6), SPEED),
    ("wheel_position_2", 2.5, -2.7),
    ("observer_y_1", 4.0, 3.5),
])
def test_bad_parameter_is_refused_with_logged_reason(built, name, value, build_value):
    fmu, unzipdir, _ = built
    s = Sim(fmu, unzipdir, "bad")
    with pytest.raises(FMICallException) as e:
        s.init(**{name: value})
    # pythonfmu 0.7 maps every Python exception to fmi2Fatal (there is no fmi2Error path)
    assert e.value.status == STATUS_FATAL
    logged = " ".join(m for _, m in s.messages)
    assert name in logged and repr(build_value) in logged, logged
    s.fmu.freeInstance()
    gc.collect()
    # the process is alive and the FMU still works
    ok = Sim(fmu, unzipdir, "ok")
    ok.init()
    assert np.all(np.isfinite(ok.step([1e5] * NW)[0]))
    ok.close()


def test_speed_within_tolerance_is_accepted(sim):
    sim.init(speed=SPEED * (1 + 1e-10))
    assert np.isfinite(sim.step([1.0] * NW)[0]).all()


def test_fixed_parameter_cannot_change_after_initialization(sim):
    sim.init()
    with pytest.raises(FMICallException):
        sim.fmu.setReal([sim.vr["wheel_position_1"]], [0.0])
    assert any("wheel_position_1" in m and "fixed" in m for _, m in sim.messages)


def test_setting_an_output_is_refused(sim):
    sim.init()
    with pytest.raises(FMICallException):
        sim.fmu.setReal([sim.vr["rail_displacement_1"]], [1.0])
    assert any("rail_displacement_1 is an output" in m for _, m in sim.messages)


def test_other_step_size_is_refused_and_the_instance_goes_on(sim, built):
    k = built[2]
    sim.init()
    F = random_forces(20, seed=8)
    sim.run(F[:10])
    with pytest.raises(FMICallException) as e:
        sim.step(F[10], dt=2 * DT)
    assert e.value.status == STATUS_DISCARD
    assert any("step size" in m and repr(DT) in m for _, m in sim.messages)
    # nothing was advanced: the same step with the right size goes on
    rail = sim.run(F[10:])[0]
    np.testing.assert_allclose(rail, reference(k, F)[0][10:], rtol=1e-11)


def test_bad_kernel_files_are_refused_by_the_build(tmp_path):
    cases = {
        "format_version": dict(format_version=99),
        "rail": dict(rail=np.zeros((N_MEM, NW, NW + 1))),
        "strictly increasing": dict(soil_xi=np.r_[np.linspace(-1, 1, 54), 0.5]),
        "dt": dict(dt=-1e-3),
        "non-finite": dict(ballast=np.full((N_MEM, NW, NW), np.nan)),
        "observer_x and observer_y": dict(observer_y=np.zeros(NO + 1)),
    }
    for needle, override in cases.items():
        with pytest.raises(KernelFileError, match=needle):
            make_kernels(tmp_path / "bad.npz", **override)
        assert not (tmp_path / "bad.npz").exists()
    with pytest.raises(KernelFileError, match="missing key"):
        write_kernel_file(tmp_path / "short.npz", {"dt": 1e-3})
    np.savez(tmp_path / "old.npz", dt=1e-3)     # a format-v1 (.npz) kernel file
    with pytest.raises(KernelFileError, match="npz"):
        build_fmu(tmp_path / "old.npz", tmp_path / "bad.fmu")
    assert not (tmp_path / "bad.fmu").exists()


def test_no_observers(tmp_path):
    k = make_kernels(tmp_path / "k0.npz", no=0, nw=2, n_mem=40)   # direct only (no tail)
    fmu = build_fmu(tmp_path / "k0.npz", tmp_path / "k0.fmu")
    s = Sim(fmu, extract(fmu), "no_obs")
    s.init()
    F = random_forces(100, nw=2)
    rail = s.run(F)[0]
    np.testing.assert_allclose(rail, reference(k, F)[0], rtol=1e-11)
    s.close()


# --------------------------------------------------------------------------- memory
def _rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _run_steps(sim, n):
    fmu, vr_in, vr_out = sim.fmu, sim.vr_in, sim.vr_rail + sim.vr_ballast + sim.vr_soil + sim.vr_free
    vr_in_c = (ctypes.c_uint * len(vr_in))(*vr_in)
    vr_out_c = (ctypes.c_uint * len(vr_out))(*vr_out)
    values_in = (ctypes.c_double * len(vr_in))(*([7e4] * len(vr_in)))
    values_out = (ctypes.c_double * len(vr_out))()
    t = sim.t
    for _ in range(n):
        fmu.fmi2SetReal(fmu.component, vr_in_c, len(vr_in), values_in)
        fmu.fmi2DoStep(fmu.component, t, DT, 1)
        fmu.fmi2GetReal(fmu.component, vr_out_c, len(vr_out), values_out)
        t += DT
    sim.t = t
    return list(values_out)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/statm")
def test_memory_flat_over_many_steps_quick(sim):
    sim.init()
    _run_steps(sim, 3000)
    gc.collect()
    before = _rss_bytes()
    _run_steps(sim, 30000)
    gc.collect()
    assert _rss_bytes() - before < 2 * 2**20


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/statm")
def test_memory_flat_over_a_million_steps(sim, built):
    k = built[2]
    sim.init()
    _run_steps(sim, 10000)
    gc.collect()
    before = _rss_bytes()
    t_start = time.perf_counter()
    out = _run_steps(sim, 10**6 - 10000)
    seconds = time.perf_counter() - t_start
    gc.collect()
    growth = _rss_bytes() - before
    print(f"10^6 steps: {seconds:.1f} s, RSS growth {growth / 2**20:.2f} MiB")
    assert growth < 4 * 2**20
    # constant force: the steady state is the sum of the kernels
    np.testing.assert_allclose(out[:NW], k["rail"].sum(axis=0) @ np.full(NW, 7e4), rtol=1e-9)
