"""Two rails on one sleeper: exact limits of the track algebra and of the footprint kernels.

Independent references: the two-rail equations assembled as one 8 x 8 linear system and solved
by numpy (not the heave/roll closed forms of poro_model.track); springs in series on rigid
ground; the static elastic half-space G = (1 - nu)/(mu kr) with scipy quadrature and the
closed form int_0^inf j1(z)^2 / z dz = 1/4.
"""

import math

import numpy as np
import pytest
from scipy import integrate

from poro_model.case import CaseError, load_case
from poro_model.footprint import roll_flexibility, roll_line_flexibility, spherical_j1
from poro_model.ground.layers import Ground
from poro_model.ground.materials import ElasticMedium, ParameterError
from poro_model.track import (
    Track,
    track_coefficients,
    track_response,
    track_springs,
    two_rail_modes,
    two_rail_sides,
    whole_track,
)

# a standard-gauge track: per-rail UIC60 and pads; whole-track sleepers and ballast
TWO = dict(E=2.11e11, I=3.055e-5, rail_mass=60.34, pad_stiffness=60.0e6, pad_loss=0.2,
           sleeper_mass=382.0, ballast_mass=2400.0, ballast_stiffness=6.3e8, ballast_loss=1.0,
           ballast_half_width=1.5, rails=2, rail_spacing=1.5)
KX = np.array([0.0, 0.0, 0.4, 1.3, 3.0, -2.0])
OM = np.array([0.0, 150.0, 0.0, 200.0, -400.0, 600.0])
A6 = np.array([1e-9, 2e-9 - 1e-9j, 0.0, 4e-10 - 3e-10j, 1e-10 + 1e-11j, 1e-6])
AR = np.array([3e-10, 1e-9 - 5e-10j, 0.0, 2e-10 - 1e-10j, 5e-11 + 1e-12j, 1e-7])


def _assembled(track, kx, om, a6, ar, qL, qR):
    """Solve the eight two-rail equations (w_L, w_R, w_S, theta, w_B, psi, F, M) directly."""
    A1, _, _, _, kp = track_coefficients(track, kx, om)
    _, kb = track_springs(track, om)
    w2 = om ** 2
    d, r2 = 0.5 * track.rail_spacing, track.ballast_half_width ** 2 / 3.0
    mS, mB, J = track.sleeper_mass, track.ballast_mass, track.roll_inertia
    K = np.zeros((8, 8), complex)
    K[0, [0, 2, 3]] = A1, -kp, -kp * d                                 # left rail
    K[1, [1, 2, 3]] = A1, -kp, kp * d                                  # right rail
    # sleeper heave + ballast top: pad forces, inertia, consistent-mass ballast element
    K[2, [0, 1, 2, 4]] = kp, kp, mS * w2 + mB * w2 / 3 - 2 * kp - kb, mB * w2 / 6 + kb
    # sleeper roll + ballast top: pad moments, roll inertia, ballast roll element (r^2)
    K[3, [0, 1, 3, 5]] = kp * d, -kp * d, J * w2 + r2 * (mB * w2 / 3 - kb) - 2 * kp * d ** 2, \
        r2 * (mB * w2 / 6 + kb)
    K[4, [2, 4, 6]] = mB * w2 / 6 + kb, mB * w2 / 3 - kb, -1.0         # ballast base, heave
    K[5, [3, 5, 7]] = r2 * (mB * w2 / 6 + kb), r2 * (mB * w2 / 3 - kb), -1.0
    K[6, [4, 6]] = 1.0, -a6                                            # ground, heave
    K[7, [5, 7]] = 1.0, -ar                                            # ground, roll
    return np.linalg.solve(K, np.array([qL, qR, 0, 0, 0, 0, 0, 0], complex))


def test_closed_forms_match_the_assembled_system():
    # the heave/roll split is exact: 1e-10 relative (round-off of a solve with entries 1e-10..1e9)
    t = Track(**TWO)
    d = 0.5 * t.rail_spacing
    for i in range(KX.size):
        m = two_rail_modes(t, KX[i], OM[i], A6[i], AR[i])
        for qL, qR in ((1.0, 0.0), (0.3, -1.2)):
            s = two_rail_sides(t, m, qL, qR)
            x = _assembled(t, KX[i], OM[i], A6[i], AR[i], qL, qR)
            got = [s["rail_left"], s["rail_right"], 0.5 * (s["sleeper_left"] + s["sleeper_right"]),
                   (s["sleeper_left"] - s["sleeper_right"]) / (2 * d),
                   0.5 * (s["ballast_left"] + s["ballast_right"]),
                   (s["ballast_left"] - s["ballast_right"]) / (2 * d), s["force"], s["moment"]]
            scale = np.abs(x[[0, 0, 0, 3, 0, 3, 6, 7]]) + 1e-300
            assert np.all(np.abs(np.array(got) - x) <= 1e-10 * scale), (i, qL, qR)


def test_symmetric_load_is_the_single_rail_model_with_whole_track_values():
    # exact: the same formula with 2 EI, 2 m_R, 2 k_P under the load q_L + q_R = 2
    t = Track(**TWO)
    w = whole_track(t)
    m = two_rail_modes(t, KX, OM, A6, AR)
    single = track_response(w, KX, OM, A6)
    for name in ("rail", "sleeper", "ballast", "force"):
        np.testing.assert_allclose(m[name], 2.0 * single[name], rtol=1e-13, atol=0)
    s = two_rail_sides(t, m, 1.0, 1.0)
    np.testing.assert_array_equal(s["rail_left"], s["rail_right"])
    np.testing.assert_array_equal(s["moment"], 0.0)


@pytest.mark.parametrize("i", range(KX.size))
def test_antisymmetric_and_one_side_loads_mirror(i):
    t = Track(**TWO)
    m = two_rail_modes(t, KX[i], OM[i], A6[i], AR[i])
    anti = two_rail_sides(t, m, 1.0, -1.0)
    for name in ("rail", "sleeper", "ballast"):
        assert anti[name + "_left"] == -anti[name + "_right"]
    assert anti["force"] == 0
    left, right = two_rail_sides(t, m, 1.0, 0.0), two_rail_sides(t, m, 0.0, 1.0)
    for name in ("rail", "sleeper", "ballast"):
        assert left[name + "_left"] == right[name + "_right"]
        assert left[name + "_right"] == right[name + "_left"]
    assert left["moment"] == -right["moment"]


@pytest.mark.parametrize("a6, ar", [(0.0, 0.0), (1e-9, 3e-10), (3e-9 - 2e-9j, 1e-9 + 1e-10j), (1e-6, 1e-6)])
def test_static_force_and_moment_balance(a6, ar):
    # kx = Omega = 0: the ground carries F = q_L + q_R and M = d (q_L - q_R) whatever its
    # flexibilities (relative 1e-12: round-off)
    t = Track(**TWO)
    d = 0.5 * t.rail_spacing
    s = two_rail_sides(t, two_rail_modes(t, 0.0, 0.0, a6, ar), 0.7, -0.2)
    assert s["force"] == pytest.approx(0.5, rel=1e-12)
    assert s["moment"] == pytest.approx(0.9 * d, rel=1e-12)


def test_rigid_ground_static_springs_in_series():
    # per rail: pad k_P; shared: ballast k_B in heave, k_B r^2 in roll (r^2 = L^2/3)
    t = Track(**TWO)
    d, r2 = 0.5 * t.rail_spacing, t.ballast_half_width ** 2 / 3
    m = two_rail_modes(t, 0.0, 0.0, 0.0, 0.0)
    kP, kB = t.pad_stiffness, t.ballast_stiffness
    assert m["rail"] == pytest.approx(1 / kP + 2 / kB, rel=1e-12)
    assert m["sleeper"] == pytest.approx(2 / kB, rel=1e-12)
    assert m["ballast"] == 0
    assert m["sleeper_roll"] == pytest.approx(2 * d / (kB * r2), rel=1e-12)
    assert m["rail_roll"] == pytest.approx(1 / kP + 2 * d ** 2 / (kB * r2), rel=1e-12)
    # one rail loaded: the other rail moves by (1 - 3 d^2/L^2)/k_B (it lifts if d > L/sqrt 3)
    s = two_rail_sides(t, m, 1.0, 0.0)
    assert s["rail_right"] == pytest.approx(1 / kB - d ** 2 / (kB * r2), rel=1e-12)
    lift = two_rail_sides(Track(**dict(TWO, rail_spacing=2.0)), two_rail_modes(
        Track(**dict(TWO, rail_spacing=2.0)), 0.0, 0.0, 0.0, 0.0), 1.0, 0.0)
    assert lift["rail_right"] == pytest.approx((1 - 3 * 1.0 ** 2 / 1.5 ** 2) / kB, rel=1e-12)
    assert lift["rail_right"].real < 0


def test_rigid_ground_sleeper_roll_resonance():
    # rigid ground, kx = 0, no ballast mass, rigid pads against the roll: the sleeper-and-rails
    # roll resonance J_tot Omega^2 = k_B r^2 is a pole of theta (checked by the growth of |theta|)
    p = dict(TWO, ballast_mass=0.0, pad_stiffness=1e13, pad_loss=0.0, ballast_loss=0.0)
    t = Track(**p)
    d = 0.5 * t.rail_spacing
    J = t.roll_inertia + 2 * t.rail_mass * d ** 2
    om0 = math.sqrt(t.ballast_stiffness * t.ballast_half_width ** 2 / 3 / J)
    th = [abs(complex(two_rail_modes(t, 0.0, om0 * f, 0.0, 0.0)["sleeper_roll"])) for f in (0.9, 0.99, 0.999)]
    assert th[1] > 9 * th[0] and th[2] > 9 * th[1]


def test_default_roll_inertia_and_validation():
    t = Track(**TWO)
    assert t.roll_inertia == pytest.approx(382.0 * 1.5 ** 2 / 3)
    assert Track(**dict(TWO, sleeper_roll_inertia=100.0)).roll_inertia == 100.0
    with pytest.raises(ParameterError, match="rail_spacing"):
        Track(**dict(TWO, rail_spacing=3.0))
    with pytest.raises(ParameterError, match="rail_spacing"):
        Track(**{k: v for k, v in TWO.items() if k != "rail_spacing"})
    one = {k: v for k, v in TWO.items() if k not in ("rails", "rail_spacing")}
    with pytest.raises(ParameterError, match="rails = 2"):
        Track(**one, rail_spacing=1.5)
    # a single-rail track's dict (what tables and FMUs carry) has no two-rail keys
    from dataclasses import fields
    two_keys = {"rails", "rail_spacing", "sleeper_roll_inertia"}
    assert set(Track(**one).as_dict()) == {f.name for f in fields(Track)} - two_keys
    assert two_keys <= set(t.as_dict())
    with pytest.raises(ValueError, match="two_rail_modes"):
        track_response(t, 0.0, 0.0, 0.0)


def _case(track_extra):
    return {"load": {"amplitude": 1.0, "half_length": 0.1, "half_width": 0.1},
            "layers": [], "base": {"model": "elastic", "lambda": 2.33e8, "mu": 1e8, "rho": 2000.0},
            "track": {**{k: v for k, v in TWO.items() if k not in ("rails", "rail_spacing")},
                      **track_extra}}


def test_case_keys():
    c = load_case(_case({"rails": 2, "rail_spacing": 1.5, "sleeper_roll_inertia": 250.0}))
    assert c.track.rails == 2 and c.track.rail_spacing == 1.5 and c.track.roll_inertia == 250.0
    assert load_case(_case({})).track.rails == 1
    two = _case({"rails": 2, "rail_spacing": 1.5})
    assert load_case(two).load_rails == "both"
    assert load_case({**two, "load": {**two["load"], "rails": "right"}}).load_rails == "right"
    with pytest.raises(CaseError, match="load.rails = 'middle' is not one of"):
        load_case({**two, "load": {**two["load"], "rails": "middle"}})
    one = _case({})
    with pytest.raises(CaseError, match=r"load.rails needs a two-rail track"):
        load_case({**one, "load": {**one["load"], "rails": "left"}})
    for extra, msg in (({"rail_spacing": 1.5}, "track.rail_spacing needs rails = 2"),
                       ({"rails": 2}, "track.rail_spacing is required"),
                       ({"rails": 3}, "track.rails = 3 must be 1 or 2"),
                       ({"rails": 2, "rail_spacing": 3.5}, r"track.rail_spacing = 3.5 is outside"),
                       ({"rails": 2, "rail_spacing": 1.5, "sleeper_roll_inertia": -1.0},
                        "track.sleeper_roll_inertia = -1.0 is outside")):
        with pytest.raises(CaseError, match=msg):
            load_case(_case(extra))


# --- the footprint kernels ------------------------------------------------------------------
LAM, MU = 2.33e8, 1e8
HALFSPACE = Ground((), ElasticMedium(LAM, MU, 2000.0))
C_STATIC = (LAM + 2 * MU) / (2 * MU * (LAM + MU))   # G = C / kr


def test_roll_flexibility_static_halfspace():
    # kx = 0: A_R = (1/2 pi) C (9/L^2) 2 int_0^inf j1^2/z dz = 9 C / (4 pi L^2) (closed form);
    # kx > 0: scipy quadrature of the same integral, period by period. Tolerance 1e-4: the
    # quadrature's (measured 4e-5, the truncation of the ky range at tol 1e-4)
    L = 1.5
    kx = np.array([0.0, 0.3, 2.0])
    a, _ = roll_flexibility(HALFSPACE, kx, 0.0, L)
    assert a[0] == pytest.approx(9 * C_STATIC / (4 * math.pi * L ** 2), rel=1e-4)
    for i in (1, 2):
        def h(ky, k=kx[i]):
            return C_STATIC / math.hypot(k, ky) * (3 * float(spherical_j1(ky * L)) / L) ** 2 / (2 * math.pi)
        step = math.pi / L
        ref = 2 * sum(integrate.quad(h, s, s + step)[0] for s in np.arange(0, 2000 * step, step))
        assert a[i].real == pytest.approx(ref, rel=1e-4)
        assert abs(a[i].imag) == 0


def test_roll_flexibility_is_the_galerkin_rotation_of_the_roll_field():
    # virtual work: A_R = int (3y/(2L^3)) K1(y) dy (Gauss-Legendre, 24 nodes on 0 < y < L, K1
    # odd); measured agreement 5e-6 at tol 1e-6, so 5e-5. K1 odd in y exactly.
    from poro_model.case import load_case as lc
    g = lc("poro_model/data/default_track_case.toml").ground
    L = 1.5
    kx, om = np.array([0.05, 0.5, 2.0]), np.array([0.0, 2 * math.pi * 30, 2 * math.pi * 60])
    ar, _ = roll_flexibility(g, kx, om, L, tolerance=1e-6)
    x, wq = np.polynomial.legendre.leggauss(24)
    ys, ws = 0.5 * L * (x + 1), 0.5 * L * wq
    K1 = np.array([roll_line_flexibility(g, kx, om, L, y, tolerance=1e-6)[0] for y in ys])
    gal = 2 * np.sum((ws * 3 * ys / (2 * L ** 3))[:, None] * K1, axis=0)
    np.testing.assert_allclose(gal, ar, rtol=5e-5)
    kp, km = (roll_line_flexibility(g, kx, om, L, y)[0] for y in (1.0, -1.0))
    np.testing.assert_array_equal(kp, -km)
    assert np.all(kp.real > 0)   # M > 0 pushes the left side (y > 0) down
