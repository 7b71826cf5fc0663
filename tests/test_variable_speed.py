"""The variable-speed method: the fixed-frame Green's function g(xi, tau) and the moving
convolution (poro_model.receptance.greens, .moving) against the fixed-speed kernels and an
independent time-domain solution (tests/timedomain_track.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from timedomain_track import moving_force_response

from poro_model.fmu.kernel_file import make_kernels
from poro_model.ground.layers import Ground, Rigid
from poro_model.receptance import Envelope, ReceptanceTable, moving_receptance
from poro_model.receptance.greens import greens_function, greens_grid, rigid_rail_line
from poro_model.receptance.moving import VariableSpeedTrack, simulate
from poro_model.track import Track

#: a soft track on rigid ground, viscous losses 0.1 at 30 Hz: the steady rail deflection under
#: a moving load peaks at 170 m/s (1.67 x static; Winkler estimate 116 m/s) and falls to 0.85 x
#: at 200 m/s, so the histories below cross a strongly changing response
SOFT = dict(E=2.11e11, I=3.055e-5, rail_mass=60.34, pad_stiffness=60e6, pad_loss=0.1, sleeper_mass=191.0,
            ballast_mass=1200.0, ballast_stiffness=20e6, ballast_loss=0.1, ballast_half_width=0.8,
            damping="viscous", damping_frequency=30.0)
DT = 1e-3
T_HOLD, T_RAMP = 0.2, 0.5          # [s] constant speed, then a linear ramp
FORCE = 100e3                      # [N]


@pytest.fixture(scope="module")
def soft():
    """(table, greens) of the soft track on rigid ground; memory covers the whole run."""
    track = Track(**SOFT)
    table = ReceptanceTable.compute(Ground((), Rigid()), track, Envelope(100.0, 250.0, 10.0, ()), workers=1)
    grid = greens_grid(table, DT, T_HOLD + T_RAMP + DT, (100.0, 220.0), 1.0)
    return table, greens_function(table, grid)


def _history(c0, c1):
    n = int(round((T_HOLD + T_RAMP) / DT))
    t = (np.arange(n) + 0.5) * DT
    return np.where(t < T_HOLD, c0, c0 + (c1 - c0) * np.clip((t - T_HOLD) / T_RAMP, 0, 1))


def test_rigid_rail_closed_form_matches_quadrature(soft):
    """The residue form of (1/2 pi) int (-ik)^p e^{ik xi} T_rigid dk against a fine trapezoid
    of the table's T_rigid on |k| < K = 200 rad/m: within 1e-6 relative plus the trapezoid's
    truncation (1/pi) int_K^inf k^(p-4) / EI dk = K^(p-3) / ((3 - p) pi EI)."""
    table, _ = soft
    xi = np.array([0.0, 0.3, 2.0, 6.0])
    k = np.linspace(-200.0, 200.0, 400001)
    for w in (0.0, 120.0, 900.0, 4000.0):
        T = table.rigid("rail", k, w)
        for p in (0, 1, 2):
            q = np.trapezoid((T * (-1j * k) ** p)[None, :] * np.exp(1j * np.outer(xi, k)), k, axis=1) / (2 * math.pi)
            A = rigid_rail_line(table.track, xi, [w], p)[0]
            tail = 200.0 ** (p - 3) / ((3 - p) * math.pi * table.track.EI)
            assert np.max(np.abs(A - q)) < 1e-6 * np.max(np.abs(q)) + tail, (w, p)


def test_critical_speed_inside_the_range(soft):
    """The exact steady moving-load peak of the soft track lies inside the histories' range
    (110-210 m/s) and the response changes by > 50 % across it."""
    table, _ = soft
    cs = np.arange(100.0, 221.0, 10.0)
    u = np.array([moving_receptance(table, c, [0.0], 0.0)[0].real for c in cs])
    assert 110 < cs[np.argmax(u)] < 210
    assert u.max() / u.min() > 1.5


def _fixed_speed_run(arrays, speed, forces, observers=()):
    """Direct fixed-speed convolution with kernel-file v1 arrays (what the v1 runtime does)."""
    rail, ballast = arrays["rail"], arrays["ballast"]
    n_mem = rail.shape[0]
    n = forces.shape[0]
    out_r = np.zeros((n, rail.shape[1]))
    out_b = np.zeros_like(out_r)
    out_s = np.zeros((n, len(observers)))
    wheels = arrays["wheel_position"]
    for m in range(n):
        L = min(m + 1, n_mem)
        Fh = forces[m - np.arange(L)]                          # (L, nw)
        out_r[m] = np.einsum("lji,li->j", rail[:L], Fh)
        out_b[m] = np.einsum("lji,li->j", ballast[:L], Fh)
        for o, (xo, _) in enumerate(observers):
            X = wheels[None, :] + speed * ((m - np.arange(L))[:, None] + 0.5) * arrays["dt"]
            xi = xo - X
            vals = np.array([np.interp(xi[l], arrays["soil_xi"], arrays["soil"][o, :, l], left=0, right=0)
                             for l in range(L)])
            out_s[m, o] = np.sum(vals * Fh)
    return out_r, out_b, out_s


def test_constant_speed_equals_fixed_speed_kernels_rail(soft):
    """At a constant speed the variable-speed convolution equals the fixed-speed kernels
    (make_kernels) within 0.5 % of the largest response (the issue's bound), at the critical
    speed of the soft track, for two wheels under a static plus random load."""
    table, greens = soft
    c = 170.0
    wheels = [1.0, 0.0]
    n_mem = greens.grid.n_mem
    arrays, _ = make_kernels(table, c, DT, wheels, [], n_mem * DT)
    rng = np.random.default_rng(1)
    n = 300
    forces = FORCE * (1 + 0.3 * rng.standard_normal((n, 2)))
    ref_r, _, _ = _fixed_speed_run(arrays, c, forces)
    model = VariableSpeedTrack(greens, wheels, speed_range=(100.0, 220.0), table=table)
    got = simulate(model, np.full(n, c), forces)
    err = np.max(np.abs(got["rail"] - ref_r)) / np.max(np.abs(ref_r))
    assert err < 5e-3, err
    # the compliance a master uses for implicit contact is the fixed-speed first tap
    C = model.predict(c)["rail_compliance"]
    assert np.max(np.abs(C - arrays["rail"][0])) < 5e-3 * np.max(np.abs(arrays["rail"][0]))


@pytest.mark.parametrize("c0, c1", [(110.0, 210.0), (210.0, 110.0)], ids=["accelerating", "braking"])
def test_against_time_domain(soft, c0, c1):
    """Against the independent finite-difference/Newmark solution, the rail deflection under
    the force agrees within 1 % of the static deflection (the issue's bound) for an
    accelerating and a braking history through the critical speed; freezing the speed (the
    steady response at the instantaneous speed) is worse by > 5x that bound and > 10x the
    convolution's own error (after the first 0.15 s, when the start-up transient of the sudden
    load has decayed; measured: convolution 0.25 % / 0.28 %, frozen 18 % / 25 % of static)."""
    table, greens = soft
    c = _history(c0, c1)
    model = VariableSpeedTrack(greens, [0.0], speed_range=(100.0, 220.0))
    got = simulate(model, c, [[FORCE]])
    assert_time_domain(table, c, got["rail"][:, 0], np.ravel(got["train_position"]))


def assert_time_domain(table, c, rail, train_position):
    """The checks of a run with the speed history c (one wheel, constant FORCE): train_position
    is the integrated speed to round-off; the rail under the force within 1 % of the static
    deflection of the independent FD/Newmark solution; the frozen-speed steady response worse
    by > 5 % of static and > 10x the run's own error after 0.15 s (the start-up transient)."""
    static = moving_receptance(table, 0.0, [0.0], 0.0)[0].real * FORCE
    pos = np.concatenate([[0.0], np.cumsum(c * DT)])
    assert np.max(np.abs(train_position - pos[1:])) <= 1e-12 * pos[-1]
    # time domain: dx = 2.5 cm, 4 sub-steps; halving both changes it by < 0.2 % of static (slow test)
    ref = moving_force_response(_td_params(), FORCE, pos + 50.0, DT, 0.0, 100.0 + pos[-1], 0.025, n_sub=4)
    err = np.max(np.abs(rail - ref)) / static
    assert err < 0.01, err
    t = (np.arange(c.size) + 1) * DT
    late = t > 0.15
    frozen = np.array([moving_receptance(table, ci, [0.0], 0.0)[0].real for ci in c[late][::5]]) * FORCE
    err_frozen = np.max(np.abs(frozen - ref[late][::5])) / static    # every 5th step: 1 ms of 5
    assert err_frozen > 0.05 and err_frozen > 10 * err, (err_frozen, err)


def _td_params():
    t = SOFT
    return dict(EI=t["E"] * t["I"], m_R=t["rail_mass"], m_S=t["sleeper_mass"], m_B=t["ballast_mass"],
                k_P=t["pad_stiffness"], k_B=t["ballast_stiffness"], eta_P=t["pad_loss"], eta_B=t["ballast_loss"],
                f_ref=t["damping_frequency"])


@pytest.mark.slow
def test_time_domain_reference_converged():
    """The time-domain reference changes by < 0.2 % of its peak when dx and the sub-step are
    halved (so its own error is far below the 1 % comparison bound)."""
    c = _history(110.0, 210.0)
    pos = np.concatenate([[0.0], np.cumsum(c * DT)])
    a = moving_force_response(_td_params(), FORCE, pos + 50.0, DT, 0.0, 100.0 + pos[-1], 0.025, n_sub=4)
    b = moving_force_response(_td_params(), FORCE, pos + 50.0, DT, 0.0, 100.0 + pos[-1], 0.0125, n_sub=8)
    assert np.max(np.abs(a - b)) < 2e-3 * np.max(np.abs(b))


def test_speed_outside_range_refused(soft):
    _, greens = soft
    model = VariableSpeedTrack(greens, [0.0], speed_range=(100.0, 220.0))
    for bad in (99.0, 221.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="outside the model's range"):
            model.step(bad, [FORCE])


@pytest.mark.slow
def test_constant_speed_equals_fixed_speed_kernels_biot_ground(small_table_path):
    """Default case (Biot layer, hysteretic soil loss 0.03): rail, ballast and soil of the
    variable-speed convolution at a constant 25 m/s equal make_kernels' fixed-speed kernels
    within 0.5 % of the largest response. The soil's hysteretic loss gives a precursor with slow
    1/t tails, folded into the first tap; the fixed-frame and the moving-frame computations
    alias it differently over a finite period: with a period of 2x the memory they differ by
    0.070 % (rail) and 0.41 % (ballast) of the largest response at this short 0.3 s memory.
    Both sides put the ground's part on a period of at least MIN_PERIOD = 10 s (greens_grid's and
    zoh_kernels' default):
    measured 0.017 %, 0.049 %, soil 0.21 %; rail and ballast are held to 0.1 %."""
    table = ReceptanceTable.load(small_table_path)
    dt, c = 2e-3, 25.0
    wheels, observers = [2.5, 0.0], [(8.0, 5.0)]
    grid = greens_grid(table, dt, 0.3, (0.0, 30.0), 2.5)
    greens = greens_function(table, grid)
    arrays, _ = make_kernels(table, c, dt, wheels, observers, grid.n_mem * dt)
    rng = np.random.default_rng(2)
    n = 200
    forces = 1e5 * (1 + 0.3 * rng.standard_normal((n, 2)))
    ref = dict(zip(("rail", "ballast", "soil"), _fixed_speed_run(arrays, c, forces, observers)))
    model = VariableSpeedTrack(greens, wheels, observers, speed_range=(0.0, 30.0), table=table)
    got = simulate(model, np.full(n, c), forces)
    for q in ("rail", "ballast", "soil"):
        err = np.max(np.abs(got[q] - ref[q])) / np.max(np.abs(ref[q]))
        assert err < (1e-3 if q != "soil" else 5e-3), (q, err)
