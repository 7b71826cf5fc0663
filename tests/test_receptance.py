"""Stationary receptance tables and the moving Green's functions built from them (issue 5).

One small table (module fixture): the default case's ground and track (seed 4.2 track on the
18 m Biot layer with soil loss 0.03) for a small envelope (60 Hz, c <= 30 m/s, spacings <= 10
m, soil offset 5 m) on the default grid rule; about 4M flexibility evaluations.
"""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.receptance import Envelope, ReceptanceTable, TableFormatError, moving_receptance, zoh_kernels
from poro_model.receptance.greens import MIN_PERIOD
from poro_model.receptance.kernels import _Z
from poro_model.response import moving_load_response

CASE = load_case(DEFAULT_CASE)


@pytest.fixture(scope="module")
def table_path(small_table_path):
    return small_table_path


@pytest.fixture(scope="module")
def table(table_path):
    return ReceptanceTable.load(table_path)


def test_file_carries_provenance_and_checks_version(table_path, table, tmp_path):
    m = table.meta
    for key in ("format", "format_version", "package_version", "created", "case_text", "track",
                "envelope", "grid", "seconds", "evaluations"):
        assert key in m
    assert m["envelope"]["band_hz"] == 60.0 and m["envelope"]["offsets"] == [5.0]
    assert "[track]" in m["case_text"]
    # a future format version is refused with a clear message
    z = dict(np.load(table_path))
    meta = json.loads(str(z["meta"]))
    meta["format_version"] = 99
    z["meta"] = np.array(json.dumps(meta))
    bad = tmp_path / "v99.npz"
    np.savez(bad, **z)
    with pytest.raises(TableFormatError, match="format_version 99"):
        ReceptanceTable.load(bad)
    with pytest.raises(TableFormatError):
        ReceptanceTable.load(tmp_path / "missing.npz")


def test_stationary_symmetry(table):
    # c = 0: T even in kx -> H(d) = H(-d) to round-off
    w = 2 * math.pi * np.array([0.0, 10.0, 45.0])
    for q in ("rail", "ballast"):
        h = moving_receptance(table, 0.0, w, np.array([-3.0, 3.0]), q)
        assert np.allclose(h[:, 0], h[:, 1], rtol=1e-10)


def test_front_back_asymmetry_sign(table):
    # A constant load moving on a damped track: the deflection bowl lags behind the load
    # (|w| behind > ahead), as in the direct moving-load solution.
    h = moving_receptance(table, 25.0, [0.0], np.array([-2.0, 2.0]), "rail")[0].real
    direct = moving_load_response(CASE.ground, replace(CASE.load, half_length=0.01, frequency=0.0,
                                                      speed=25.0), x=[-2.0, 2.0], track=CASE.track)
    assert h[0] > h[1]
    assert direct.rail[0].real > direct.rail[1].real


@pytest.mark.parametrize("f, c", [(0.0, 25.0), (20.0, 15.0), (45.0, 25.0), (55.0, 0.0)])
def test_doppler_identity(table, f, c):
    # Moving-frame receptance from the stationary table = the direct moving-load response of
    # the track issue (point-like load a = 1 cm, same case, speed and frequency). The table's
    # error is its interpolation across the soil's narrow (kx, Omega) ridges; on this grid it
    # is measured at <= 0.5 % for the rail and shrinks with the grid (benchmark).
    x = np.array([0.0, -2.5, 2.5])
    direct = moving_load_response(CASE.ground, replace(CASE.load, half_length=0.01, frequency=f, speed=c),
                                  x=x, track=CASE.track)
    h = moving_receptance(table, c, [2 * math.pi * f], x, "rail")[0]
    assert np.max(np.abs(h - direct.rail)) < 5e-3 * abs(direct.rail[0])


def test_zoh_sum_is_static_moving_deflection(table):
    # sum_l r[l] = H(d, 0) (kept exact), and the truncated memory lacked little of it
    dt, n = 2e-3, 1000
    d = np.array([0.0, -2.5, 2.5])
    r, info = zoh_kernels(table, 20.0, dt, d, n, "rail")
    static = moving_receptance(table, 20.0, [0.0], d, "rail")[0].real
    assert np.allclose(r.sum(axis=0), static, rtol=1e-12)
    assert max(abs(v) for v in info["residual"]) < 1e-2


def test_harmonic_force_through_zoh_kernels(table):
    # A force e^{i w t} held per step: the discrete responses give, at the end of each step,
    # the steady amplitude R = sum_l r[l] e^{-i w l dt}, which must equal the continuous
    # H(w) Z(w) e^{i w dt} / dt up to the aliases above the internal band (< 1e-3 here).
    dt, n = 1e-3, 2000
    w = 2 * math.pi * 30.0
    r, _ = zoh_kernels(table, 20.0, dt, [0.0], n, "rail")
    R = np.sum(r[:, 0] * np.exp(-1j * w * dt * np.arange(n)))
    H = moving_receptance(table, 20.0, [w], 0.0, "rail")[0]
    expect = H * _Z(w, dt) * np.exp(1j * w * dt) / dt
    assert abs(R - expect) < 2e-3 * abs(expect)


def test_instantaneous_compliance_small_steps(table):
    # Steps down to 1e-4 s: the first tap is the rail's response within one step, governed by
    # the track at high frequency (T_rigid beyond the band). Refining the internal frequency
    # grid (oversample 8 -> 16) changes it by < 1 % (measured 0.02 %), and it is inertia-
    # dominated: doubling dt multiplies it by more than 2^1.5 (a free beam's t^1.5; a mass's
    # t^2 would give 4; a spring-like response would give ~1). Measured: 5.2.
    r1, _ = zoh_kernels(table, 20.0, 1e-4, [0.0], 2000, "rail", oversample=8)
    r2, _ = zoh_kernels(table, 20.0, 1e-4, [0.0], 2000, "rail", oversample=16)
    assert abs(r1[0, 0] - r2[0, 0]) < 1e-2 * abs(r2[0, 0])
    assert r1[0, 0] > 0
    r3, _ = zoh_kernels(table, 20.0, 2e-4, [0.0], 1000, "rail", oversample=8)
    assert r3[0, 0] / r1[0, 0] > 2 ** 1.5


def test_precursor_is_measured_and_causal_law_removes_it(table):
    # The seed's hysteretic (sgn Omega) loss is not causal: with ballast loss 1.0 the response
    # before t = 0 holds ~20 % of the static deflection (1/t-like tails of the loss's jump at
    # Omega = 0), folded into the first tap. The default case's causal viscous law leaves only
    # the soil's small hysteretic share (< 2 %). A coarse hysteretic table suffices to show it
    # (the share is a property of the track law, not of the soil's fine structure).
    _, info_v = zoh_kernels(table, 20.0, 1e-3, [0.0], 2000, "rail")
    track_h = replace(CASE.track, damping="hysteretic")
    th = ReceptanceTable.compute(CASE.ground, track_h, Envelope(60.0, 30.0, 10.0, (5.0,)), dk=0.4,
                                 dw=2 * math.pi * 4)
    _, info_h = zoh_kernels(th, 20.0, 1e-3, [0.0], 2000, "rail")
    assert abs(info_h["precursor_static_share"][0]) > 0.1
    assert abs(info_v["precursor_static_share"][0]) < 0.02


def test_fixed_speed_ballast_kernel_converged_in_the_frequency_period(table):
    # The soil's hysteretic loss (0.03) gives dT a precursor with slow 1/t tails that alias over
    # the frequency grid's period. The ground part's period floor MIN_PERIOD = 10 s (instead of
    # 2x the memory, 0.6 s here) brings the ballast kernel (d = 0, +-2.5 m; 0.3 s memory, 2 ms,
    # 25 m/s) to within 1e-3 of its largest value of the 40 s-period one: measured 3.9e-4 at
    # 10 s (the aliasing left, ~1/period), 2.7e-3 at the old 0.6 s. The reference puts only dT on
    # 40 s (min_period): the ballast's T_rigid is zero, so it equals the full 40 s computation
    # (checked: identical). The rail's aliasing is 7x smaller (2.3e-5 at 10 s, 1.5e-4 at 0.6 s).
    dt, c, n, d = 2e-3, 25.0, 150, [-2.5, 0.0, 2.5]
    assert not table.rigid_ground and MIN_PERIOD == 10.0
    r, info = zoh_kernels(table, c, dt, d, n, "ballast")
    assert info["period"] == pytest.approx(MIN_PERIOD)
    ref, info_ref = zoh_kernels(table, c, dt, d, n, "ballast", min_period=40.0)
    assert info_ref["period"] == pytest.approx(40.0)
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(r - ref)) < 1e-3 * scale
    old, _ = zoh_kernels(table, c, dt, d, n, "ballast", min_period=0.0)     # 2x the memory
    assert np.max(np.abs(old - ref)) > 2e-3 * scale     # the test can tell the two apart


def test_rigid_ground_kernels_keep_their_period():
    # On a rigid ground dT = 0: no ground part and no period floor, the kernels are those of
    # the period 2x the memory (here with the hysteretic track law, whose precursor would show
    # any change of period), bit for bit.
    from poro_model.ground.layers import Ground, Rigid

    track = replace(CASE.track, damping="hysteretic")
    rigid = ReceptanceTable.compute(Ground((), Rigid()), track, Envelope(60.0, 20.0, 1.0, ()), workers=1)
    assert rigid.rigid_ground
    r, info = zoh_kernels(rigid, 20.0, 2e-3, [0.0], 150, "rail")
    r0, _ = zoh_kernels(rigid, 20.0, 2e-3, [0.0], 150, "rail", min_period=0.0)
    assert info["period"] == pytest.approx(0.6) and np.array_equal(r, r0)


@pytest.mark.slow
def test_table_grid_convergence(table):
    # Halving both table spacings changes the moving-frame rail receptance by less than 1 % of
    # its maximum over the envelope (speeds 0, 15, 30 m/s; 0-60 Hz; d = 0 and 10 m). The
    # benchmark (band 250 Hz, 100 m/s, 20 m) measured 0.61 %.
    g = table.meta["grid"]
    fine = ReceptanceTable.compute(CASE.ground, CASE.track, Envelope(60.0, 30.0, 10.0, ()),
                                   dk=g["dk"] / 2, dw=g["domega"] / 2)
    w = 2 * math.pi * np.linspace(0, 60, 13)
    for c in (0.0, 15.0, 30.0):
        ref = np.max(np.abs(moving_receptance(fine, c, w, 0.0, "rail")))
        for d in (0.0, 10.0):
            diff = moving_receptance(table, c, w, d, "rail") - moving_receptance(fine, c, w, d, "rail")
            assert np.max(np.abs(diff)) < 1e-2 * ref
