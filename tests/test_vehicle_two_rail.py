"""The full vehicle (poro_model.vehicle.FullVehicle) on two-rail track FMUs built from SYNTHETIC kernels.

The synthetic two-rail track (vehicle.synthetic_track_kernels(rails=2)): heave and roll are each
the single-rail synthetic 4-DOF system (roll with a stiffer spring); a rail per unit force on one
rail is (heave +- roll) / 2 (same / other rail). Its heave is by construction twice the
whole-track single-rail kernel (synthetic, scale = 0.5), so the symmetric run can be compared
with the whole vehicle on a single-rail whole-track FMU exactly (up to float32 storage).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_vehicle import _fit_amplitude

from poro_model import vehicle as V
from poro_model.fmu.build import build_fmu

REPO = Path(__file__).resolve().parent.parent
SPEED = 25.0
OBSERVERS_Y = (5.0, -5.0)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """Two-rail FMUs at dt = 1 ms (trimming tolerance 0: float32 rounding only) and 0.1 ms, and
    the single-rail whole-track FMU (kernels = heave / 2) at 1 ms."""
    d = tmp_path_factory.mktemp("vehicle2_fmu")
    out = {}
    for tag, rails, dt, memory, scale in (("two", 2, 1e-3, 0.3, 1.0), ("two_0.1ms", 2, 1e-4, 0.15, 1.0),
                                          ("whole", 1, 1e-3, 0.3, 0.5)):
        data, track = V.synthetic_track_kernels(d / f"k{tag}.npz", dt=dt, memory=memory, speed=SPEED,
                                                rails=rails, observer_x=(30.0, 30.0), observer_y=OBSERVERS_Y,
                                                scale=scale, tolerance=0.0)
        out[tag] = (build_fmu(d / f"k{tag}.npz", d / f"track_{tag}.fmu", model_name="VehTwo"), data, track)
    return out


# ------------------------------------------------------------------------------ the model
def test_full_vehicle_statics_and_balance():
    """Static loads: the weight's eighths on level rails; with twisted (non-level) contacts the
    indeterminate vehicle redistributes them, but the vertical force, the pitch and the roll
    moments stay balanced (sum F = W, sum F x = W x_c, sum F y = 0 for a centred mass)."""
    veh = V.FullVehicle()
    p = veh.params
    W = (p.car_mass + 2 * p.bogie_mass + 4 * p.wheelset_mass) * p.gravity
    np.testing.assert_allclose(veh.static_loads, W / 8, rtol=1e-12)
    assert veh.total_weight == pytest.approx(W, rel=1e-12)
    z = np.array([1e-3, 0.0, 0.5e-3, 0.2e-3, -0.4e-3, 0.3e-3, 0.0, 1e-3])     # a twisted track
    F = veh.static_forces(z)
    assert np.ptp(F) > 1e-3 * W                      # indeterminate: the twist changes the loads
    x, y = veh.contact_positions, np.where(veh.contact_side == 0, 1.0, -1.0) * p.contact_half_distance
    xc = 0.5 * (x.min() + x.max())
    assert F.sum() == pytest.approx(W, rel=1e-12)
    assert F @ x == pytest.approx(W * xc, rel=1e-12)
    assert abs(F @ y) <= 1e-9 * W
    # the half vehicle is determinate (its loads ignore the wheel displacements)
    half = V.Vehicle()
    np.testing.assert_allclose(half.static_forces(z[:4]), half.static_loads, rtol=1e-9)


def test_full_vehicle_symmetric_motion_is_the_half_vehicle():
    """Equal left and right forces: the full vehicle's contact receptance is the half vehicle's
    (full masses on two sides' suspensions), at any frequency; antisymmetric forces excite roll,
    which the half vehicle does not have (the receptance differs)."""
    full, half = V.FullVehicle(), V.Vehicle()
    for omega in (0.5, 2 * np.pi * 1.0, 2 * np.pi * 8.0, 2 * np.pi * 40.0):
        Vf, Vh = full.contact_receptance(omega), half.contact_receptance(omega)
        sym = Vf[:4, :4] + Vf[:4, 4:]
        np.testing.assert_allclose(sym, Vh, rtol=1e-9, atol=1e-12 * np.abs(Vh).max())
        np.testing.assert_allclose(Vf[4:, 4:] + Vf[4:, :4], Vh, rtol=1e-9, atol=1e-12 * np.abs(Vh).max())
        anti = Vf[:4, :4] - Vf[:4, 4:]
        assert np.abs(anti - Vh).max() > 1e-3 * np.abs(Vh).max()


def test_rail_profiles_common_and_difference():
    pair = V.RailProfiles.random(seed=2)
    x = np.linspace(0.0, 800.0, 100001)
    np.testing.assert_allclose(0.5 * (pair.left(x) + pair.right(x)), pair.common(x), atol=1e-15)
    d = pair.left(x) - pair.right(x)
    np.testing.assert_allclose(d, pair.difference(x), atol=1e-15)
    # the difference: the documented independent profile (seed + 1000, a quarter of the PSD:
    # half the rms), not a copy of the common one
    ref = V.RandomRoughness(seed=1002, S0=0.25 * pair.common.S0)
    assert np.array_equal(pair.difference(x), ref(x))
    assert pair.difference.rms_theory == pytest.approx(0.5 * pair.common.rms_theory, rel=1e-9)
    assert np.std(d) > 0.3 * np.std(pair.common(x))
    same = V.RailProfiles.random(seed=2, equal=True)
    assert np.array_equal(same.left(x), same.right(x)) and same.equal


# ------------------------------------------------------------------------------ on the FMU
def test_equal_profiles_give_equal_left_and_right(fmus):
    """Equal rail profiles, a symmetric vehicle and track: the left and right contact forces,
    rails and the soil at mirror observers (y = +-5 m) are equal to round-off."""
    r = V.simulate(fmus["two"][0], roughness=V.RailProfiles.random(1, equal=True), duration=0.8,
                   settle=0.2, ramp=0.1)
    F = r.forces
    # a real dynamic load after the settling (the FMU starts deflected under the static loads;
    # seen 2.3 % of the static load), so that the equalities below are not trivial
    dyn = np.abs(F[r.n_settle:] - r.static_loads).max()
    assert dyn > 0.01 * r.static_loads.max()
    np.testing.assert_allclose(F[:, :4], F[:, 4:], rtol=0, atol=1e-12 * F.max())
    np.testing.assert_allclose(r.rail[:, :4], r.rail[:, 4:], rtol=0, atol=1e-12 * np.abs(r.rail).max())
    np.testing.assert_allclose(r.soil[:, 0], r.soil[:, 1], rtol=0, atol=1e-12 * np.abs(r.soil).max())
    assert r.summary["max_left_right_force_difference_N"] <= 1e-12 * F.max()


def test_different_profiles_give_different_left_and_right(fmus):
    r = V.simulate(fmus["two"][0], roughness=V.RailProfiles.random(1), duration=0.8, settle=0.2, ramp=0.1)
    F0 = r.static_loads.max()
    diff = r.forces[:, :4] - r.forces[:, 4:]
    assert np.abs(diff).max() > 0.005 * F0           # ~1.7 % of F0 here
    assert np.abs(r.soil[:, 0] - r.soil[:, 1]).max() > 1e-3 * np.abs(r.soil).max()
    # the sum of the two wheel forces still follows the common profile's (the roll part is extra)
    assert r.summary["rails"] == 2 and not r.summary["diverged"]


def test_symmetric_run_equals_whole_vehicle_on_the_whole_track(fmus):
    """Equal profiles on two rails vs the whole vehicle (share 1, both sides' suspensions, an
    axle's two contacts: ``whole_vehicle_on_one_rail``) on the single-rail whole-track FMU (its
    kernels heave / 2, driven by the axle force): axle force = F_L + F_R, rail = w_L, soil equal.
    Tolerance: float32 storage of (heave +- roll) / 2 vs heave / 2 (measured 8e-10 forces,
    2.6e-8 rail, 3.2e-8 soil, relative to the maxima)."""
    kw = dict(duration=0.8, settle=0.2, ramp=0.1)
    two = V.simulate(fmus["two"][0], roughness=V.RailProfiles.random(1, equal=True), **kw)
    whole = V.Vehicle(params=V.whole_vehicle_on_one_rail())
    one = V.simulate(fmus["whole"][0], roughness=V.RandomRoughness(seed=1), vehicle=whole, **kw)
    axle = two.forces[:, :4] + two.forces[:, 4:]
    np.testing.assert_allclose(axle, one.forces, rtol=0, atol=1e-8 * one.forces.max())
    np.testing.assert_allclose(two.rail[:, :4], one.rail, rtol=0, atol=1e-6 * np.abs(one.rail).max())
    np.testing.assert_allclose(two.soil, one.soil, rtol=0, atol=1e-6 * np.abs(one.soil).max())


def test_two_rail_linear_sine_matches_frequency_domain(fmus):
    """Linearised contact, sinusoids 0.1 mm / 0.6 m at 25 m/s (41.7 Hz) with the right rail's
    phase shifted by pi/2 (heave and roll both excited), implicit coupling at dt = 1 ms: the
    steady force amplitudes of all 8 contacts vs the exact sampled-data solution of
    (I/k_H + R - V) F = -r over the 8 x 8 compliance (1e-6) and the continuous-time one (2 %:
    the 1 ms step's sampled-data effects, O((omega dt)^2))."""
    fmu, data, _ = fmus["two"]
    amp, lam = 0.1e-3, 0.6
    # left a sin(kx), right a sin(kx + pi/2) = a cos(kx): common (a/sqrt2) sin(kx + pi/4), difference
    # sqrt2 a sin(kx - pi/4)
    rough = V.RailProfiles(V.SineRoughness(amp / np.sqrt(2), lam, np.pi / 4),
                           V.SineRoughness(np.sqrt(2) * amp, lam, -np.pi / 4))
    x = np.linspace(0.0, 3.0, 301)
    np.testing.assert_allclose(rough.right(x), amp * np.cos(2 * np.pi * x / lam), atol=1e-15)
    r = V.simulate(fmu, coupling="implicit", contact="linear", duration=2.0, roughness=rough, settle=0.3, ramp=0.1)
    veh = V.FullVehicle(data["wheel_position"][:4])
    kH = 1.5 * veh.params.hertz_constant ** (2 / 3) * veh.static_loads ** (1 / 3)
    omega = 2 * np.pi * SPEED / lam
    period = 2 * np.pi / omega
    window = r.t >= r.t[-1] - np.floor(1.0 / period) * period + 1e-9
    td = np.array([_fit_amplitude(r.t[window], r.forces[window, i] - veh.static_loads[i], omega) for i in range(8)])
    assert td.min() > 0.05 * veh.static_loads.min()
    phase = np.repeat([0.0, np.pi / 2], 4)
    args = (data["rail"], data["dt"], veh, kH, data["wheel_position"], SPEED, amp, lam, phase)
    disc = np.abs(V.frequency_domain_force(*args, discrete=True))
    cont = np.abs(V.frequency_domain_force(*args, discrete=False))
    np.testing.assert_allclose(td, disc, rtol=1e-6)
    np.testing.assert_allclose(td, cont, rtol=0.02)
    assert np.abs(td[:4] - td[4:]).max() > 0.01 * td.max()     # left and right really differ


def test_two_rail_couplings_agree(fmus):
    """dt = 0.1 ms (explicit stable): explicit vs implicit within 2 % of the dynamic force (an
    O(dt) shift of the contact law), implicit vs iterated with rollback to 1e-9."""
    fmu = fmus["two_0.1ms"][0]
    rough = V.RailProfiles(V.SineRoughness(0.3e-3, 1.0), V.SineRoughness(0.2e-3, 1.7))
    kw = dict(duration=0.4, roughness=rough, settle=0.1, ramp=0.05)
    res = {c: V.simulate(fmu, coupling=c, **kw) for c in ("explicit", "implicit")}
    res["iterated"] = V.simulate(fmu, coupling="iterated", **dict(kw, duration=0.2))
    F0 = res["implicit"].static_loads
    amp = np.abs(res["implicit"].forces - F0).max()
    assert amp > 0.05 * F0.max() and not res["explicit"].summary["diverged"]
    assert np.abs(res["explicit"].forces - res["implicit"].forces).max() < 0.02 * amp
    n = res["iterated"].forces.shape[0]
    np.testing.assert_allclose(res["iterated"].forces, res["implicit"].forces[:n], rtol=1e-9, atol=1e-9 * F0.max())


def test_fixed_speed_fmu_refuses_a_speed_history(fmus):
    with pytest.raises(ValueError, match="speed is a parameter"):
        V.simulate(fmus["two"][0], duration=0.1, speed=V.ramp_speed(20.0, 30.0, 0.0, 0.1))
    r = V.simulate(fmus["two"][0], duration=0.1, settle=0.05, speed=SPEED)     # its own speed is fine
    travelled = r.wheel_x - r.wheel_x[0] + SPEED * r.dt
    np.testing.assert_allclose(travelled, np.repeat(SPEED * r.t[:, None], 8, 1), rtol=1e-12)


# ------------------------------------------------------------------------------ the example
def test_two_rail_example_end_to_end(fmus, tmp_path):
    report = V.run_example(fmus["two"][0], tmp_path / "out", duration=0.6, settle=0.1, couplings=("implicit",),
                           verbose=False)
    assert report["rails"] == 2 and set(report["cases"]) == {"random", "equal"}
    assert report["cases"]["equal"]["implicit"]["max_left_right_force_difference_N"] <= 1e-6
    assert report["cases"]["random"]["implicit"]["max_left_right_force_difference_N"] > 100.0
    assert report["vehicle"]["model"] == "full vehicle (two rails)"
    pngs = sorted(p.name for p in (tmp_path / "out").glob("*.png"))
    assert pngs == sorted(f"{c}_{n}.png" for c in ("random", "equal")
                          for n in ("contact_forces", "rail_displacement", "soil_displacement"))


def test_script_runs_the_full_vehicle_on_a_synthetic_two_rail_track(tmp_path):
    r = subprocess.run([sys.executable, str(REPO / "examples" / "vehicle" / "run_vehicle.py"), "--synthetic",
                        "--rails", "2", "--out", str(tmp_path), "--duration", "0.4", "--couplings", "implicit"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "left - right" in r.stderr and (tmp_path / "random_contact_forces.png").is_file()


@pytest.mark.slow
def test_symmetric_run_equals_whole_track_model_on_the_built_in_two_rail_case(tmp_path):
    """The built-in two-rail case (its Biot ground; a small envelope: 60 Hz, 30 m/s, observer at
    7.5 m; memory 1 s) with equal rail profiles against the whole vehicle on the single-rail
    FMU of its whole track (``poro_model.track.whole_track``): axle force = F_L + F_R within 1e-5
    of the force, rail and soil within 1e-4 of their maxima (two tables computed apart, the
    kernels' trimming at 1e-5 of each kernel's maximum and float32; measured 2.6e-7, 1.7e-5,
    2.0e-6)."""
    from poro_model.case import load_case
    from poro_model.fmu.build import DEFAULT_WHEELS
    from poro_model.fmu.kernel_file import make_kernels, write_kernel_file
    from poro_model.receptance import Envelope, ReceptanceTable
    from poro_model.track import whole_track

    case = load_case(REPO / "poro_model" / "data" / "default_two_rail_case.toml")
    fmu = {}
    for tag, track in (("two", case.track), ("whole", whole_track(case.track))):
        table = ReceptanceTable.compute(case.ground, track, Envelope(60.0, 30.0, 20.0, (7.5,)), workers=1)
        arrays, _ = make_kernels(table, 30.0, 1e-3, DEFAULT_WHEELS, ((30.0, 7.5),), 1.0)
        write_kernel_file(tmp_path / f"{tag}.bin", arrays)
        fmu[tag] = build_fmu(tmp_path / f"{tag}.bin", tmp_path / f"{tag}.fmu", model_name=f"Case{tag}")
    kw = dict(duration=1.5, settle=0.2, ramp=0.1)
    two = V.simulate(fmu["two"], roughness=V.RailProfiles.random(1, equal=True), **kw)
    one = V.simulate(fmu["whole"], roughness=V.RandomRoughness(seed=1),
                     vehicle=V.Vehicle(DEFAULT_WHEELS, V.whole_vehicle_on_one_rail()), **kw)
    c = slice(two.n_settle, None)
    axle = two.forces[c, :4] + two.forces[c, 4:]
    assert np.abs(axle - one.forces[c]).max() <= 1e-5 * one.forces.max()
    assert np.abs(two.rail[c, :4] - one.rail[c]).max() <= 1e-4 * np.abs(one.rail[c]).max()
    assert np.abs(two.soil[c] - one.soil[c]).max() <= 1e-4 * np.abs(one.soil[c]).max()
