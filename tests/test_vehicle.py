"""The vehicle (poro_model.vehicle) coupled to track FMUs built from SYNTHETIC kernels.

The synthetic track (vehicle.synthetic_track_kernels): one rail mass per wheel on a spring-damper,
the masses of a bogie joined by a spring; its rail kernels are the exact zero-order-hold step
responses of that 4-DOF system, so its continuous receptance is known in closed form.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from poro_model import vehicle as V
from poro_model.fmu.build import build_fmu

REPO = Path(__file__).resolve().parent.parent
SPEED = 25.0


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """Synthetic track FMUs: dt = 1 ms (the default step) and dt = 0.1 ms (explicit stable)."""
    d = tmp_path_factory.mktemp("vehicle_fmu")
    out = {}
    for tag, dt, memory in (("1ms", 1e-3, 0.3), ("0.1ms", 1e-4, 0.15)):
        data, track = V.synthetic_track_kernels(d / f"k{tag}.npz", dt=dt, memory=memory, speed=SPEED)
        out[tag] = (build_fmu(d / f"k{tag}.npz", d / f"track{tag}.fmu", model_name="VehTest"), data, track)
    return out


def _fit_amplitude(t, y, omega):
    """Amplitude of the omega component of y(t) (least squares with a constant)."""
    A = np.stack([np.cos(omega * t), np.sin(omega * t), np.ones_like(t)], axis=1)
    c = np.linalg.lstsq(A, y, rcond=None)[0]
    return np.hypot(c[0], c[1])


# ------------------------------------------------------------------------------ vehicle model
def test_vehicle_static_loads_are_the_weight_share_and_determinate():
    veh = V.Vehicle()
    p = veh.params
    per_wheel = p.share * (p.car_mass + 2 * p.bogie_mass + 4 * p.wheelset_mass) * p.gravity / 4
    np.testing.assert_allclose(veh.static_loads, per_wheel, rtol=1e-12)
    # statically determinate: any wheel displacements leave the static wheel loads unchanged
    zw = np.array([1e-3, 2.5e-3, -0.7e-3, 0.2e-3])
    q = veh.static_state(zw)
    F = veh.f_gravity[6:] - veh.K[6:] @ q
    np.testing.assert_allclose(F, veh.static_loads, rtol=1e-9)
    np.testing.assert_allclose(veh.K[:6] @ q, veh.f_gravity[:6], rtol=1e-9, atol=1e-6)


def test_random_roughness_rms_and_seed():
    a, b, c = V.RandomRoughness(seed=3), V.RandomRoughness(seed=3), V.RandomRoughness(seed=4)
    x = np.linspace(0.0, 800.0, 200001)
    assert np.array_equal(a(x), b(x)) and not np.allclose(a(x), c(x))
    # rms of the sum of cosines = sqrt(integral of the PSD) (profile length 1000 m)
    assert np.std(a.profile) == pytest.approx(a.rms_theory, rel=1e-9)
    k1, k2 = 2 * np.pi / a.lambda_max, 2 * np.pi / a.lambda_min
    theory = np.sqrt(a.S0 / (a.w - 1) * (k1 ** (1 - a.w) - k2 ** (1 - a.w)))
    assert a.rms_theory == pytest.approx(theory, rel=0.02)


# ------------------------------------------------------------------------------ (1) couplings
def test_explicit_implicit_iterated_agree_smooth_case(fmus):
    """Smooth case: sinusoid of 2 m wavelength (12.5 Hz), Hertz contact, dt = 0.1 ms (the explicit
    coupling is stable there: k_H (c_ii - d_ii) ~ 0.04 << 1). Explicit vs implicit: the dynamic
    force differs by an O(dt) time shift of the contact law (start vs end of step): within 2 % of
    the dynamic force amplitude. Implicit vs iterated-with-rollback: the same equations (the FMU
    is linear, so free + compliance F is its exact response): to 1e-9 relative."""
    fmu = fmus["0.1ms"][0]
    rough = V.SineRoughness(0.3e-3, 1.0)
    kw = dict(duration=0.5, roughness=rough, settle=0.1, ramp=0.05)
    res = {c: V.simulate(fmu, coupling=c, **kw) for c in ("explicit", "implicit")}
    res["iterated"] = V.simulate(fmu, coupling="iterated", **dict(kw, duration=0.3))
    F0 = res["implicit"].static_loads
    dyn = res["implicit"].forces - F0
    amp = np.abs(dyn).max()
    assert amp > 0.05 * F0.max()                     # a real dynamic load (not a trivial case)
    assert not res["explicit"].summary["diverged"]
    assert res["explicit"].summary["explicit_stability_number"] < 0.1
    err = np.abs(res["explicit"].forces - res["implicit"].forces).max()
    print("explicit vs implicit", err / amp)
    assert err < 0.02 * amp, (err, amp)
    n = res["iterated"].forces.shape[0]
    np.testing.assert_allclose(res["iterated"].forces, res["implicit"].forces[:n], rtol=1e-9,
                               atol=1e-9 * F0.max())
    np.testing.assert_allclose(res["iterated"].rail, res["implicit"].rail[:n], rtol=1e-9,
                               atol=1e-12)
    assert res["iterated"].summary["max_contact_residual_N"] <= 1e-10 * F0.max()


def test_explicit_coupling_unstable_at_1ms_is_reported(fmus):
    r = V.simulate(fmus["1ms"][0], coupling="explicit", duration=0.5,
                   roughness=V.SineRoughness(0.1e-3, 1.0), settle=0.1)
    assert r.summary["explicit_stability_number"] > 1
    assert r.summary["diverged"] and 0.1 < r.summary["diverged_at_s"] < 0.5
    assert r.forces.shape[0] == round(r.summary["diverged_at_s"] / r.dt)


# ------------------------------------------------------------------------------ (2) statics
@pytest.mark.parametrize("coupling", ["implicit", "explicit"])
def test_static_equilibrium_smooth_rail(fmus, coupling):
    """No roughness: after settling the contact forces equal the static wheel loads (weight share).
    settle = 0: the vehicle starts on the undeformed rail and must settle by itself (dt = 0.1 ms
    for the explicit coupling, whose start is the harshest: the full static load at once)."""
    fmu = fmus["1ms" if coupling == "implicit" else "0.1ms"][0]
    duration = 12.0 if coupling == "implicit" else 1.0
    r = V.simulate(fmu, coupling=coupling, duration=duration, settle=0.0 if coupling == "implicit" else 0.15)
    F0 = r.static_loads
    np.testing.assert_allclose(F0, r.summary["static_wheel_load_N"], rtol=1e-12)
    np.testing.assert_allclose(r.forces[-1], F0, rtol=1e-6)
    # the steady rail displacement is the kernels' static compliance times the static loads
    data = fmus["1ms" if coupling == "implicit" else "0.1ms"][1]
    np.testing.assert_allclose(r.rail[-1], data["rail"].sum(axis=0) @ F0, rtol=1e-6)


# ------------------------------------------------------------------------------ (3) frequency domain
def test_linear_contact_sine_matches_frequency_domain(fmus):
    """Linearised contact k_H = 1.5 C_H^(2/3) F0^(1/3), sinusoid 0.1 mm / 0.6 m at 25 m/s
    (41.7 Hz, near the wheel-on-track resonance), dt = 1 ms, implicit coupling; steady amplitude of
    the contact force from the time series vs

    * the continuous-time frequency-domain solution (I/k_H + R(omega) - V(omega)) F = -r with
      R(omega) = sum_l rail[l] e^{-i omega (l+1) dt} i omega dt / (1 - e^{-i omega dt}) (the
      kernels' DFT read as ZOH step responses) and the vehicle's continuous receptance V: within
      2 % (the sampled-data effects of the 1 ms step are O((omega dt)^2), here ~0.5 %);
    * the same with the synthetic track's closed-form receptance (K - omega^2 M + i omega C)^-1;
    * the exact sampled-data solution (R = sum_l rail[l] e^{-i omega l dt}, ZOH vehicle): to 1e-6.
    """
    fmu, data, (Mt, Ct, Kt) = fmus["1ms"]
    amp, lam = 0.1e-3, 0.6
    r = V.simulate(fmu, coupling="implicit", contact="linear", duration=2.0,
                   roughness=V.SineRoughness(amp, lam), settle=0.3, ramp=0.1)
    veh = V.Vehicle(data["wheel_position"])
    kH = 1.5 * veh.params.hertz_constant ** (2 / 3) * veh.static_loads ** (1 / 3)
    omega = 2 * np.pi * SPEED / lam
    period = 2 * np.pi / omega
    window = r.t >= r.t[-1] - np.floor(1.0 / period) * period + 1e-9     # last ~1 s, whole periods
    td = np.array([_fit_amplitude(r.t[window], r.forces[window, i] - veh.static_loads[i], omega)
                   for i in range(4)])
    assert td.min() > 0.1 * veh.static_loads.min()   # a strong dynamic response
    args = (data["rail"], data["dt"], veh, kH, data["wheel_position"], SPEED, amp, lam)
    cont = np.abs(V.frequency_domain_force(*args, discrete=False))
    disc = np.abs(V.frequency_domain_force(*args, discrete=True))
    np.testing.assert_allclose(td, cont, rtol=0.02)
    np.testing.assert_allclose(td, disc, rtol=1e-6)
    R_exact = np.linalg.inv(Kt - omega ** 2 * Mt + 1j * omega * Ct)
    r_hat = -1j * amp * np.exp(1j * 2 * np.pi / lam * data["wheel_position"])
    exact = np.abs(np.linalg.solve(np.diag(1 / kH) + R_exact - veh.wheel_receptance(omega), -r_hat))
    np.testing.assert_allclose(td, exact, rtol=0.02)


# ------------------------------------------------------------------------------ (4) end to end
def test_example_end_to_end_writes_plots(fmus, tmp_path):
    fmu = fmus["1ms"][0]
    report = V.run_example(fmu, tmp_path / "out", duration=0.8, settle=0.1, verbose=False)
    assert set(report["cases"]) == {"sine", "random"}
    for case in report["cases"].values():
        imp = case["implicit"]
        assert not imp["diverged"] and imp["dynamic_factor"] > 1.0 and imp["max_soil_displacement_m"] > 0
        assert imp["us_per_step"] > 0 and "explicit" in case
    pngs = sorted(p.name for p in (tmp_path / "out").glob("*.png"))
    assert pngs == sorted(f"{c}_{n}.png" for c in ("sine", "random")
                          for n in ("contact_forces", "rail_displacement", "soil_displacement"))
    for p in (tmp_path / "out").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    assert (tmp_path / "out" / "summary.json").is_file()


def test_script_runs_on_a_synthetic_track(tmp_path):
    import subprocess
    r = subprocess.run([sys.executable, str(REPO / "examples" / "vehicle" / "run_vehicle.py"), "--synthetic",
                        "--out", str(tmp_path), "--duration", "0.4", "--couplings", "implicit"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "random_contact_forces.png").is_file()


# ------------------------------------------------------------------------------ poro-model demo
def test_demo_builds_caches_and_rebuilds(tmp_path, monkeypatch, capsys):
    """poro_model.demo with the case's table replaced by a quick real one (the built-in two-rail
    track on rigid ground: no soil, no observers) and both FMUs built from it (the fixed-speed
    two-rail FMU and the two-rail variable-speed FMU, 0.2 s memory). The first run computes the
    table once and builds both FMUs from it; the whole vehicle accelerates on two rails; the
    rail under the static loads equals the fixed-speed FMU's at the same speed (run 1 at 20 m/s,
    the range's MIN). The second run reuses the two-rail FMU (no accelerating run, no table), a
    changed case file rebuilds it and its table, --rebuild rebuilds both from one new table."""
    from poro_model import demo
    from poro_model.case import load_case
    from poro_model.fmu import build as fmu_build
    from poro_model.fmu.kernel_file import make_kernels, make_variable_speed_kernels, write_kernel_file
    from poro_model.ground.layers import Ground, Rigid
    from poro_model.receptance import Envelope, ReceptanceTable

    two = tmp_path / "two.toml"
    two.write_text("# stand-in two-rail case\n")
    track = load_case(demo.TWO_RAIL_CASE).track
    calls, tables = [], []

    def case_table(case_path, envelope, *, workers=None, progress=None, log=print):
        tables.append((Path(case_path).name, envelope))
        env = Envelope(60.0, envelope.max_speed, envelope.max_spacing, ())
        return ReceptanceTable.compute(Ground((), Rigid()), track, env, workers=1)

    def build_case_fmu(case_path, out_fmu, *, wheels, observers, dt=1e-3, memory=2.0, speed=None,
                       speed_range=None, table=None, envelope=None, runtime="native", log=None, progress=None):
        assert table is not None and envelope is None        # the demo shares its table
        calls.append((Path(case_path).name, speed, speed_range, memory, Path(table).name))
        t = ReceptanceTable.load(table)
        k = tmp_path / f"k{len(calls)}.bin"
        if speed_range is None:
            arrays, _ = make_kernels(t, speed or 30.0, dt, wheels, (), 0.2)
        else:
            arrays, _ = make_variable_speed_kernels(t, speed_range, dt, wheels, (), 0.2)
        write_kernel_file(k, arrays)
        return build_fmu(k, out_fmu, model_name="DemoTrack", runtime=runtime, platforms=["x86_64-linux"])

    monkeypatch.setattr(fmu_build, "build_case_fmu", build_case_fmu)
    monkeypatch.setattr(fmu_build, "case_table", case_table)
    monkeypatch.setattr(demo, "TWO_RAIL_CASE", two)
    monkeypatch.setattr(fmu_build, "DEFAULT_WHEELS", [0.0, 2.5, 17.5, 20.0])
    out = tmp_path / "demo"
    argv = ["--out", str(out), "--duration", "0.5", "--speed", "20"]
    assert demo.main(argv) == 0
    text = capsys.readouterr().out
    assert "two rails" in text and "built in" in text and "implicit coupling" in text and "us/step" in text
    assert "left - right" in text and "accelerating 20 -> 70 m/s" in text and "static rail" in text
    assert "2. the whole vehicle on two rails accelerating" in text and "table of both FMUs" in text
    assert [c[0] for c in calls] == ["two.toml", "two.toml"] and calls[0][1] == 20.0 and calls[1][2] == (20.0, 70.0)
    assert {c[4] for c in calls} == {demo.TABLE_NAME} and len(tables) == 1    # one table for both
    assert tables[0][1].max_speed == 70.0 and tables[0][1].max_spacing == 20.0
    names = {p.name for p in (out / "fmu").iterdir()}
    assert {demo.FMU_NAME, demo.SPEED_FMU_NAME, demo.TABLE_NAME} <= names
    assert {n + ".json" for n in (demo.FMU_NAME, demo.SPEED_FMU_NAME, demo.TABLE_NAME)} <= names
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == sorted([f"{c}_{n}.png" for c in ("random", "equal")
                           for n in ("contact_forces", "rail_displacement", "soil_displacement")]
                          + ["accelerating_rail_displacement.png", "accelerating_soil_displacement.png"])
    summary = json.loads((out / "summary.json").read_text())
    run1 = summary["cases"]["random"]["implicit"]
    assert summary["cases"]["equal"]["implicit"]["max_left_right_force_difference_N"] <= 1e-6
    acc = json.loads((out / "accelerating.json").read_text())["summary"]
    assert acc["rails"] == 2 and acc["speed_range_m_per_s"][0] == 20.0 and acc["speed_range_m_per_s"][1] > 69.0
    assert acc["max_train_position_error_m"] <= 1e-9
    # the whole vehicle: 8 static loads adding up to its weight (the eighth each), as in run 1
    veh = summary["vehicle"]
    W = (veh["car_mass_kg"] + 2 * veh["bogie_mass_kg"] + 4 * veh["wheelset_mass_kg"]) * V.GRAVITY
    assert len(veh["static_wheel_loads_N"]) == 8 and acc["static_wheel_load_N"] == pytest.approx(W / 8, rel=1e-12)
    # the static rail of the variable-speed FMU = the fixed-speed FMU's at 20 m/s (the 0.5 % bound
    # of tests/test_vehicle_two_rail_speed.py), both rails alike; the random profiles differ left/right
    w_acc, w_fix = np.array(acc["static_rail_displacement_m"]), np.array(run1["static_rail_displacement_m"])
    assert w_acc.size == 8 and np.abs(w_acc - w_fix).max() <= 5e-3 * np.abs(w_fix).max()
    assert np.abs(w_acc[:4] - w_acc[4:]).max() <= 1e-9 * w_acc.max()
    assert acc["max_left_right_force_difference_N"] > 1e-3 * acc["static_wheel_load_N"]
    quick = argv + ["--no-accelerating"]
    assert demo.main(quick) == 0
    text = capsys.readouterr().out
    assert "reused" in text and "2. the whole vehicle" not in text and len(calls) == 2 and len(tables) == 1
    two.write_text("# stand-in two-rail case, changed\n")
    assert demo.main(quick) == 0
    assert len(calls) == 3 and calls[-1][0] == "two.toml" and len(tables) == 2
    assert demo.main(argv + ["--rebuild", "--speed-range", "10:40"]) == 0    # both rebuilt, another range
    assert len(calls) == 5 and calls[-1][2] == (10.0, 40.0) and len(tables) == 3
    assert tables[-1][1].max_speed == 40.0       # DEFAULT_ENVELOPE's, covering 20 and 40 m/s


def test_demo_refuses_bad_options(tmp_path, capsys):
    from poro_model import demo
    for argv, what in ((["--speed-range", "20:500"], "--speed-range"), (["--speed-range", "20:130"], "120"),
                       (["--speed-range", "20:500", "--no-accelerating"], "--speed-range"),  # the table's envelope
                       (["--duration", "25"], "--duration"),
                       (["--duration", "0.2"], "--duration")):
        assert demo.main(["--out", str(tmp_path / "o")] + argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("poro-model demo: error: ") and what in err
    assert not (tmp_path / "o").exists()
