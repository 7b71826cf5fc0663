"""Track (Sheng) coupled to the ground: closed-form limits and invariants.

References used as independent checks (computed here with scipy, not with poro_model):
- beam on an elastic (Winkler) foundation, point load P, static: w(0) = P beta / (2 k),
  beta = (k / 4 EI)^(1/4) (Hetenyi); harmonic: w(0) = P/(2 pi) int dk / (EI k^4 + s), which
  equals P / (2 sqrt(2) EI^(1/4) s^(3/4)) (residues), s = k_f(omega) - m_R omega^2;
- moving constant load at speed c: w(x) = (P/2 pi) int e^{ikx} / (EI k^4 - m c^2 k^2 + k) dk,
  which is singular at the critical speed c_cr = (4 k EI / m^2)^(1/4).
"""

import math

import numpy as np
import pytest
from scipy import integrate

from poro_model.ground.layers import Ground, Layer, Rigid
from poro_model.ground.materials import BiotMedium, ElasticMedium
from poro_model.loads import RectangularLoad
from poro_model.response import moving_load_response
from poro_model.track import Track, rigid_track_response, track_response
from poro_model.transforms import line_flexibility

SEED_TRACK = dict(E=2.11e11, I=3.055e-5, rail_mass=60.34, pad_stiffness=60.0e6, pad_loss=0.2,
                  sleeper_mass=191.0, ballast_mass=1200.0, ballast_stiffness=3.15e8,
                  ballast_loss=1.0, ballast_half_width=0.8)
SOIL = BiotMedium(2.33e8, 1e8, 1816.0, 1000.0, 0.4, 1.0, 5.56e9, 1.0, 1e-9)
GROUND = Ground((Layer(SOIL, 18.0),), ElasticMedium(2.33e11, 1e11, 2000.0))
RIGID = Ground((), Rigid())


@pytest.mark.parametrize("a6", [0.0, 1e-9, 3e-9 - 2e-9j, 1e-6 + 1e-7j])
def test_static_force_balance(a6):
    # kx = 0, Omega = 0: the ballast passes the whole rail load to the ground (F/q = 1),
    # whatever the soil. With the seed's printed minus sign in eq. (27) this would be -1.
    tr = track_response(Track(**SEED_TRACK), 0.0, 0.0, a6)
    assert tr["force"] == pytest.approx(1.0, rel=1e-12)
    # and the static deflections are springs in series on top of the soil's
    t = Track(**SEED_TRACK)
    assert tr["ballast"] == pytest.approx(a6, rel=1e-12, abs=1e-30)
    assert tr["rail"] == pytest.approx(a6 + 1 / t.pad_stiffness + 1 / t.ballast_stiffness, rel=1e-12)


def _winkler(track):
    return 1.0 / (1.0 / track.pad_stiffness + 1.0 / track.ballast_stiffness)


def test_rigid_ground_static_point_load():
    # Rail on pads + ballast as springs in series on rigid ground: Hetenyi's closed form for
    # a distributed load over |x| < a (the point solution integrated over the strip by quad).
    # Line path tolerance 1e-4 -> compare to 2e-4.
    t = Track(**SEED_TRACK)
    k, EI = _winkler(t), t.EI
    beta = (k / (4 * EI)) ** 0.25
    a = 0.15
    P = 1.0

    def point(x):
        x = abs(x)
        return P * beta / (2 * k) * math.exp(-beta * x) * (math.cos(beta * x) + math.sin(beta * x))

    exact0 = integrate.quad(lambda s: point(s) / (2 * a), -a, a)[0]
    exact2 = integrate.quad(lambda s: point(2.0 - s) / (2 * a), -a, a)[0]
    r = moving_load_response(RIGID, RectangularLoad(P, a, 0.8, 0.0, 0.0), x=[0.0, 2.0], track=t)
    assert r.rail[0].real == pytest.approx(exact0, rel=2e-4)
    assert r.rail[1].real == pytest.approx(exact2, rel=2e-4, abs=2e-4 * exact0)
    assert np.all(r.ballast == 0) and np.all(r.u_z == 0)


@pytest.mark.parametrize("f", [20.0, 64.0, 150.0])
def test_rigid_ground_receptance(f):
    # Harmonic point-like load (a = 1 cm) on the track over rigid ground: the rail on a
    # frequency-dependent foundation k_f = kP - kP^2/(kP + kB - (mS + mB/3) w^2)
    # (sleeper and consistent ballast mass between the springs), closed-form point
    # receptance P/(2 sqrt 2 EI^1/4 s^3/4). Finite a changes it by O((beta a)^2) ~ 1e-4.
    t = Track(**SEED_TRACK)
    w = 2 * math.pi * f
    kp = t.pad_stiffness * (1 + 1j * t.pad_loss)
    kb = t.ballast_stiffness * (1 + 1j * t.ballast_loss)
    kf = kp - kp ** 2 / (kp + kb - (t.sleeper_mass + t.ballast_mass / 3) * w ** 2)
    s = kf - t.rail_mass * w ** 2
    exact = 1.0 / (2 * math.sqrt(2) * t.EI ** 0.25 * s ** 0.75)
    # the independent 1D wavenumber integral of the same rail equation
    quad = sum(integrate.quad(lambda k, part=part: (1 / (t.EI * k ** 4 + s)).real if part else
                              (1 / (t.EI * k ** 4 + s)).imag, 0, np.inf)[0] * (1 if part else 1j)
               for part in (True, False)) / math.pi
    assert quad == pytest.approx(exact, rel=1e-8)
    r = moving_load_response(RIGID, RectangularLoad(1.0, 0.01, 0.8, f, 0.0), x=[0.0], track=t)
    assert r.rail[0] == pytest.approx(exact, rel=5e-4)


@pytest.mark.parametrize("ratio", [0.3, 0.7, 0.9])
def test_moving_constant_load_beam_on_winkler(ratio):
    # Negligible sleeper and ballast mass and no loss: a rail (m_R, EI) on springs k in
    # series; constant load at c < c_cr. Reference: the 1D wavenumber integral with quad.
    t = Track(**{**SEED_TRACK, "sleeper_mass": 0.0, "ballast_mass": 0.0, "pad_loss": 0.0,
                 "ballast_loss": 0.0})
    k, EI, m = _winkler(t), t.EI, t.rail_mass
    c_cr = (4 * k * EI / m ** 2) ** 0.25
    assert t.critical_speed_winkler() == pytest.approx(c_cr, rel=1e-14)
    c = ratio * c_cr
    a = 0.05

    def ref(x):
        def f(kk):
            return (math.cos(kk * x) * math.sin(kk * a) / (kk * a) if kk else 1.0) / (
                    EI * kk ** 4 - m * c ** 2 * kk ** 2 + k)
        return integrate.quad(f, 0, np.inf, limit=400)[0] / math.pi

    r = moving_load_response(RIGID, RectangularLoad(1.0, a, 0.8, 0.0, c), x=[0.0, 1.5], track=t)
    assert r.rail[0].real == pytest.approx(ref(0.0), rel=5e-4)
    assert r.rail[1].real == pytest.approx(ref(1.5), rel=5e-3, abs=5e-4 * ref(0.0))
    # closed form at the load: P beta/(2k) / sqrt(1 - (c/c_cr)^2)
    beta = (k / (4 * EI)) ** 0.25
    assert ref(0.0) == pytest.approx(beta / (2 * k) / math.sqrt(1 - ratio ** 2), rel=2e-3)


def test_pass_through_track_equals_no_track():
    # EI -> 0, masses -> 0, pad and ballast stiffness -> infinity: the track hands the rail
    # load straight to the ground, so the soil sees the 2a x 2L rectangle. Residual effects
    # ~ soil stiffness / k (1e8/1e16) and the quadrature tolerance 1e-4 -> compare to 1e-3.
    t = Track(E=1e-3, I=1e-3, rail_mass=0.0, pad_stiffness=1e16, pad_loss=0.0, sleeper_mass=0.0,
              ballast_mass=0.0, ballast_stiffness=1e16, ballast_loss=0.0, ballast_half_width=0.8)
    load = RectangularLoad(1.0, 0.15, 0.8, 64.0, 100.0)
    x = np.linspace(-3, 3, 13)
    rt = moving_load_response(GROUND, load, x=x, track=t)
    rn = moving_load_response(GROUND, load, x=x)
    assert np.max(np.abs(rt.u_z - rn.u_z)) < 1e-3 * rn.u_max
    assert np.max(np.abs(rt.ballast - rn.u_z)) < 1e-3 * rn.u_max


def test_line_flexibility_converges():
    # A6 of the seed ground: the adaptive ky quadrature converges as its tolerance shrinks
    # (each tenfold cut shrinks the change); 1e-4 agrees with 1e-6 to 3e-4 relative.
    kx = np.array([0.0, 0.5, 1.6, 3.0, 8.0])
    om = 2 * math.pi * 64 - kx * 60.0
    vals = [line_flexibility(GROUND, kx, om, 0.8, tolerance=t)[0] for t in (1e-3, 1e-4, 1e-5, 1e-6)]
    scale = np.max(np.abs(vals[-1]))
    d = [np.max(np.abs(vals[i] - vals[-1])) / scale for i in range(3)]
    assert d[1] < 3e-4 and d[2] < d[0]


def test_track_reduces_soil_displacement():
    # The seed's qualitative statement (section 4.2.1): the track lowers the soil displacement
    # (measured at c = 0, 64 Hz: 1.97e-9 m with the track against 3.34e-9 m without).
    t = Track(**SEED_TRACK)
    load = RectangularLoad(1.0, 0.15, 0.8, 64.0, 0.0)
    with_track = moving_load_response(GROUND, load, track=t)
    without = moving_load_response(GROUND, load)
    assert with_track.u_max < without.u_max
    assert with_track.rail_max > with_track.sleeper_max > with_track.ballast_max


@pytest.mark.parametrize("damping", ["hysteretic", "viscous", "constant-loss"])
def test_rigid_closed_form_equals_the_general_response(damping):
    # rigid_track_response (A6 = 0 substituted: w_R = A3 / D, w_S = -k_P / D, F = -k_P A4 / D)
    # against track_response(a6 = 0) on a (kx, Omega) grid through the track's resonances and
    # Omega = 0: equal to round-off (1e-12 of the quantity's largest value)
    track = Track(**SEED_TRACK, damping=damping)
    kx = np.linspace(-3.0, 3.0, 121)[:, None]
    om = 2 * np.pi * np.linspace(-150.0, 150.0, 301)[None, :]
    ref = track_response(track, kx, om, 0.0)
    for q in ("rail", "sleeper", "ballast", "force"):
        got = rigid_track_response(track, kx, om, q)
        assert got.shape == (121, 301)
        scale = np.max(np.abs(ref[q])) if q != "ballast" else 1.0
        np.testing.assert_allclose(got, ref[q], rtol=0, atol=1e-12 * scale)
    with pytest.raises(ValueError, match="quantity"):
        rigid_track_response(track, kx, om, "soil")
