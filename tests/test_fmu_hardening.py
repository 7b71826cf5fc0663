"""The FMU refuses what it cannot honour: non-finite inputs, wrong call order, wrong steps.

The FMU under test is a fixture: ``fmu_under_test`` (the pythonfmu runtime, for the checks of its
statuses) and ``any_fmu`` (every runtime of ``FMU_BUILDERS``: pythonfmu and native, for the slow fuzz
test of what all runtimes promise). The kernels are the synthetic
ones of test_fmu_runtime.py. Refusal statuses: pythonfmu 0.7 can return only OK, Discard (a
refused doStep) and Fatal (a Python exception), see the runtime's module docstring; so a
refused doStep is checked to be Discard, and a refused fmi2SetReal of an input to return OK
with the reason logged and the next doStep refused.
"""

import ctypes
import gc
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract
from fmpy.fmi1 import FMICallException
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sanitizers import assert_clean
from test_fmu_runtime import DT, NW, STATUS_DISCARD, Sim, make_kernels, random_forces, reference

from poro_model.fmu.build import build_fmu

STATUS_OK, STATUS_ERROR = 0, 3
DRIVER = Path(__file__).with_name("fmu_fuzz_driver.py")


def _build_pythonfmu(directory: Path) -> Path:
    return build_fmu(directory / "k.npz", directory / "track.fmu", model_name="Hardening")


def _build_native(directory: Path) -> Path:
    return build_fmu(directory / "k.npz", directory / "track.fmu", model_name="Hardening", runtime="native")


#: runtime name -> function(directory with k.npz) -> path of the built FMU
FMU_BUILDERS = {"pythonfmu": _build_pythonfmu, "native": _build_native}


def _built(request, tmp_path_factory, runtime):
    d = tmp_path_factory.mktemp(f"fmu_{runtime}")
    k = make_kernels(d / "k.npz")
    fmu = FMU_BUILDERS[runtime](d)
    return Path(fmu), extract(fmu), k


@pytest.fixture(scope="module")
def fmu_under_test(request, tmp_path_factory):
    """(FMU path, unzip dir, kernels) of the pythonfmu runtime, whose statuses the tests below
    check (pythonfmu: a refused doStep is fmi2Discard, a refused input setReal returns OK)."""
    return _built(request, tmp_path_factory, "pythonfmu")


@pytest.fixture(scope="module", params=sorted(FMU_BUILDERS))
def any_fmu(request, tmp_path_factory):
    """The same for every runtime: the slow fuzz test checks what all runtimes promise (the native
    build compiles C: minutes on a loaded machine, so the default run fuzzes pythonfmu only)."""
    return _built(request, tmp_path_factory, request.param)


@pytest.fixture
def sim(fmu_under_test):
    fmu, unzipdir, _ = fmu_under_test
    s = Sim(fmu, unzipdir)
    yield s
    s.close()


def _logged(sim, *needles):
    return any(status == STATUS_ERROR and all(n in m for n in needles) for status, m in sim.messages)


def _discard(sim, t, dt):
    with pytest.raises(FMICallException) as e:
        sim.fmu.doStep(t, dt)
    assert e.value.status == STATUS_DISCARD


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), 1e300])
def test_non_finite_or_huge_force_is_refused_and_the_state_is_untouched(sim, fmu_under_test, bad):
    k = fmu_under_test[2]
    sim.init()
    F = random_forces(40, seed=11)
    sim.run(F[:20])
    before = sim.outputs()
    sim.fmu.setReal([sim.vr_in[2]], [bad])                 # returns OK (no fmi2Error in pythonfmu)
    assert _logged(sim, "wheel_force_3", repr(bad)), sim.messages
    _discard(sim, sim.t, DT)                               # and the step is refused
    assert _logged(sim, "refused", "wheel_force_3")
    for a, b in zip(before, sim.outputs()):
        assert np.array_equal(a, b)                        # nothing advanced
    rail, ballast, soil = sim.run(F[20:])                  # valid forces: the run goes on
    r_rail, r_ballast, r_soil = reference(k, F)
    np.testing.assert_allclose(rail, r_rail[20:], rtol=1e-10, atol=1e-13 * np.abs(r_rail).max())
    np.testing.assert_allclose(soil, r_soil[20:], rtol=1e-9, atol=1e-12 * np.abs(r_soil).max())
    assert np.all(np.isfinite(ballast))


@pytest.mark.parametrize("t, dt, needle", [
    (float("nan"), DT, "current communication point nan"),
    (float("inf"), DT, "current communication point inf"),
    (0.0, float("nan"), "step size nan"),
    (0.0, float("inf"), "step size inf"),
    (0.0, -DT, "step size"),
    (0.0, 0.0, "step size"),
    (0.0, 1e300, "step size"),
    (5 * DT, DT, "not the end of the previous step"),
])
def test_bad_time_or_step_is_refused(sim, t, dt, needle):
    sim.init()
    _discard(sim, t, dt)
    assert _logged(sim, needle), sim.messages
    sim.step([1e5] * NW)                                   # the instance goes on at t = 0
    assert np.all(np.isfinite(sim.outputs()[0]))


def test_do_step_out_of_the_state_machine_is_refused(sim):
    _discard(sim, 0.0, DT)                                 # instantiated
    assert _logged(sim, "refused", "before fmi2EnterInitializationMode")
    sim.fmu.setupExperiment(startTime=0.0)
    sim.fmu.enterInitializationMode()
    _discard(sim, 0.0, DT)                                 # initialization mode
    assert _logged(sim, "refused", "in initialization mode")
    sim.fmu.exitInitializationMode()
    sim.step([1e5] * NW)
    sim.fmu.terminate()
    _discard(sim, sim.t, DT)                               # terminated
    assert _logged(sim, "refused", "after fmi2Terminate")
    sim.fmu.enterInitializationMode()                      # ignored, logged
    assert _logged(sim, "fmi2EnterInitializationMode ignored", "terminated")


def test_step_of_whole_multiple_of_dt_is_sub_stepped_with_forces_held(fmu_under_test):
    fmu, unzipdir, _ = fmu_under_test
    F = random_forces(12, seed=12)
    a, b = Sim(fmu, unzipdir, "a"), Sim(fmu, unzipdir, "b")
    a.init()
    b.init()
    for f in F:
        out_a = a.step(f, dt=3 * DT)
        for _ in range(3):
            out_b = b.step(f)
        # rail and ballast do not depend on time: identical; the soil's xi uses t + i dt
        # against a host's running sum of dt (round-off 1e-16 relative)
        assert np.array_equal(out_a[0], out_b[0]) and np.array_equal(out_a[1], out_b[1])
        np.testing.assert_allclose(out_a[2], out_b[2], rtol=1e-12, atol=1e-25)
    a.close()
    b.close()


def _rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/statm")
def test_refused_calls_do_not_leak(sim):
    sim.messages = _Counter()
    fmu = sim.fmu
    vr = (ctypes.c_uint * 1)(sim.vr_in[0])
    nan = (ctypes.c_double * 1)(float("nan"))

    def refuse(n):
        for _ in range(n):
            try:
                fmu.fmi2DoStep(fmu.component, 0.0, DT, 1)  # not initialized: Discard
            except FMICallException:
                pass
            fmu.fmi2SetReal(fmu.component, vr, 1, nan)     # non-finite input: OK, logged

    refuse(500)
    gc.collect()
    before = _rss_bytes()
    refuse(20000)
    gc.collect()
    # 40000 refused calls: at the reported ~230 B each the growth would be ~9 MB
    assert _rss_bytes() - before < 1 * 2**20
    assert sim.messages.n >= 40000                          # every refusal was logged


class _Counter(list):
    """A messages list that only counts (so that the host keeps no memory per message)."""

    n = 0

    def append(self, item):
        self.n += 1


# --------------------------------------------------------------------------- fuzz
_VALUES = st.sampled_from(["nan", "inf", "-inf", 1e300, -1e300, 0.0, 1e5, -3e4])
_TIMES = st.one_of(st.sampled_from(["nan", "inf", 0.0, DT, 2 * DT, -DT, 1e300]),
                   st.floats(-1.0, 1.0))
_STEPS = st.one_of(st.sampled_from(["nan", "inf", 0.0, DT, 2 * DT, 1.5 * DT, -DT, 1e300, 1e-300]),
                   st.floats(-1.0, 1.0))
_OP = st.one_of(
    st.tuples(st.just("setup"), _TIMES),
    st.tuples(st.just("enter")),
    st.tuples(st.just("exit")),
    st.tuples(st.just("terminate")),
    st.tuples(st.just("reset")),
    st.tuples(st.just("get")),
    st.tuples(st.just("force"), st.integers(0, NW - 1), _VALUES),
    st.tuples(st.just("step"), _TIMES, _STEPS),
    st.tuples(st.just("set"), st.sampled_from(["speed", "wheel_position_1", "observer_y_2",
                                               "rail_displacement_1"]), _VALUES),
)
_SEQUENCES = st.lists(st.lists(_OP, min_size=1, max_size=25), min_size=1, max_size=6)


def _is_refusal(op, status, init_done):
    """Whether a call was refused (status, or a setReal of a force the FMU cannot take)."""
    if status != STATUS_OK:
        return True
    if op[0] == "force":
        v = float(op[2])
        return not (abs(v) <= 1e9)
    return False


def _drive(fmu_path, sequences, valid, env=None):
    job = json.dumps({"valid": valid, "sequences": [[list(op) for op in ops] for ops in sequences]})
    r = subprocess.run([sys.executable, str(DRIVER), str(fmu_path)], input=job, capture_output=True,
                       text=True, timeout=300, env=env)
    if env is not None:
        assert_clean(r)
    assert r.returncode == 0, f"the host process ended with {r.returncode}: {r.stderr[-2000:]}"
    return json.loads(r.stdout)


def _check(result, sequences):
    ref = result["reference"]
    for ops, seq in zip(sequences, result["sequences"]):
        for op, (status, messages) in zip(ops, seq["calls"]):
            if _is_refusal(op, status, None):
                assert any(s >= STATUS_ERROR for s, _ in messages), (op, status, messages)
        assert seq["valid"] == ref, f"the valid run after {ops} differs from a fresh run"


def _fuzz(fmu_under_test, sequences, env=None):
    fmu = fmu_under_test[0]
    valid = random_forces(30, seed=13).tolist()
    _check(_drive(fmu, sequences, valid, env), sequences)


@pytest.fixture(scope="module")
def sanitized_native(sanitizers, tmp_path_factory):
    """(FMU, env) of the native runtime rebuilt under AddressSanitizer and UBSan
    (tests/sanitizers.py), and the environment that preloads the sanitizer into fmpy's process."""
    d = tmp_path_factory.mktemp("fmu_asan")
    make_kernels(d / "k.npz")
    fmu = build_fmu(d / "k.npz", d / "track.fmu", model_name="Hardening", runtime="native",
                    platforms=["x86_64-linux"])
    return sanitizers.repack(Path(fmu), d / "asan.fmu"), sanitizers.python_env(dict(os.environ))


@settings(max_examples=3, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(sequences=_SEQUENCES)
def test_fuzz_call_sequences_never_crash_the_host(fmu_under_test, sequences):
    _fuzz(fmu_under_test, sequences)


@settings(max_examples=4, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(sequences=_SEQUENCES)
def test_fuzz_native_under_sanitizers(sanitized_native, sequences):
    """The native runtime's refusals, resets and state machine under random call sequences with
    AddressSanitizer and UBSan in fmpy's process: no report, and the runs' contract as above."""
    fmu, env = sanitized_native
    _fuzz((fmu,), sequences, env)


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(sequences=_SEQUENCES)
def test_fuzz_call_sequences_never_crash_the_host_long(any_fmu, sequences):
    _fuzz(any_fmu, sequences)
