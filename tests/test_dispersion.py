"""Dispersion curves against disba (layered elastic), the Biot limits and the track's closed forms."""

from dataclasses import replace

import numpy as np
import pytest

from poro_model.case import load_case
from poro_model.ground.dispersion import ground_dispersion
from poro_model.ground.layers import Ground, Layer
from poro_model.ground.materials import ElasticMedium
from poro_model.track import track_branch, track_dispersion, track_response, two_rail_modes, whole_track

disba = pytest.importorskip("disba")   # the independent code (test extra); never our own modules

CASES = "examples/cases"


def _medium(vp, vs, rho, loss=0.0):
    mu = rho * vs ** 2
    return ElasticMedium(rho * vp ** 2 - 2 * mu, mu, rho, loss)


# thickness [m] (None: half-space), vP, vS [m/s], rho [kg/m3]
PROFILES = {
    "soft_over_stiff": [(5.0, 300., 150., 1800.), (10.0, 800., 400., 1900.), (None, 1500., 800., 2100.)],
    "inversion": [(3.0, 800., 400., 2000.), (4.0, 350., 150., 1800.), (None, 1200., 600., 2100.)],
    "gradient": [(2.0, 400., 200., 1800.), (4.0, 600., 300., 1900.), (8.0, 1000., 500., 2000.),
                 (None, 1800., 900., 2200.)],
}


def _ground(profile, loss=0.0):
    layers = tuple(Layer(_medium(*p[1:], loss), p[0]) for p in profile[:-1])
    return Ground(layers, _medium(*profile[-1][1:], loss))


def _disba(profile, f, modes):
    th = np.array([p[0] or 0.0 for p in profile]) / 1000     # disba: km, km/s, g/cm3
    vp, vs, rho = (np.array([p[i] for p in profile]) / 1000 for i in (1, 2, 3))
    pd = disba.PhaseDispersion(th, vp, vs, rho, dc=1e-4)
    out = np.full((f.size, modes), np.nan)
    for m in range(modes):
        cv = pd(np.sort(1 / f), mode=m, wave="rayleigh")
        for T, c in zip(cv.period, cv.velocity):
            out[np.argmin(np.abs(f - 1 / T)), m] = 1000 * c
    return out


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_layered_elastic_against_disba(name):
    f = np.linspace(2.0, 60.0, 30)
    ours = ground_dispersion(_ground(PROFILES[name]), f, modes=3).phase_velocity
    ref = _disba(PROFILES[name], f, 3)
    # the same modes exist at the same frequencies (the inversion profile's fundamental above
    # ~45 Hz is trapped in the buried soft layer: a clean zero of det K, invisible in G)
    np.testing.assert_array_equal(np.isnan(ours), np.isnan(ref))
    # disba refines its roots to ~1e-6 relative (dc = 0.1 m/s steps, then bisection); ours to 1e-12
    np.testing.assert_allclose(ours[~np.isnan(ref)], ref[~np.isnan(ref)], rtol=1e-5)


def test_damped_fundamental_scales_with_the_moduli():
    """Same loss eta in every medium: all moduli x (1 + i eta), so every pole kr -> kr / sqrt(1 + i eta)."""
    eta, prof = 0.02, PROFILES["soft_over_stiff"]
    f = np.linspace(14.0, 60.0, 12)     # above the 6-12 Hz osculation of modes 0 and 1 (see module doc)
    c0 = ground_dispersion(_ground(prof), f).phase_velocity[:, 0]
    d1 = ground_dispersion(_ground(prof, eta), f)
    kp = 2 * np.pi * f / c0 / np.sqrt(1 + 1j * eta)
    # the complex zero is extrapolated from real-axis samples by a quadratic: error O((Im kr)^3)
    np.testing.assert_allclose(d1.phase_velocity[:, 0], 2 * np.pi * f / kp.real, rtol=1e-4)


def _soil():
    return load_case(f"{CASES}/seed_4_2_track_K1e-9.toml").ground.layers[0].medium


def test_biot_halfspace_undrained_limit():
    m = replace(_soil(), permeability=1e-14)
    cu, cd = m.undrained().rayleigh_speed(), m.drained().rayleigh_speed()
    c = ground_dispersion(Ground((), m), [1.0, 10.0, 64.0]).phase_velocity[:, 0]
    # K -> 0: Gassmann's undrained medium; the residual fluid flow shifts c by ~ K m Omega / c^2
    assert np.all(np.abs(c - cu) < 1e-3 * (cu - cd))


def test_biot_halfspace_drained_limit():
    """Drained needs c^2 / c_v << Omega << omega_c (pressure equalises over a wavelength, fluid
    inertia still locked). With water and the seed's frame the two bounds are only a factor ~3
    apart, so no drained regime exists there; a light pore fluid opens the window."""
    m = replace(_soil(), lambda0=0.0, rho_f=10.0, permeability=1e-5)
    cu, cd = m.undrained().rayleigh_speed(), m.drained().rayleigh_speed()
    low = m.drained().rayleigh_speed() ** 2 / m.consolidation_coefficient / (2 * np.pi)
    high = m.porosity / (m.permeability * m.rho_f * m.tortuosity) / (2 * np.pi)
    f = np.sqrt(low * high)                          # 60 Hz, a factor 10 from both bounds
    c = ground_dispersion(Ground((), m), [f]).phase_velocity[0, 0]
    # deviation ~ (bound ratio)^-1 ~ 1 % of the drained-undrained gap; measured 0.2 %
    assert abs(c - cd) < 0.01 * (cu - cd)
    c_lo = ground_dispersion(Ground((), m), [low / 30]).phase_velocity[0, 0]
    assert abs(c_lo - cu) < 0.1 * (cu - cd)           # far below the window: undrained again


def test_track_branch_and_poles():
    track = load_case(f"{CASES}/seed_4_2_track_K1e-9.toml").track
    f_on, f_res = track_branch(track)
    f = np.linspace(0.5 * f_on, 1.5 * f_res, 400)
    c = track_dispersion(track, f).phase_velocity[:, 0]
    inside = (f > f_on) & (f < f_res)
    assert np.all(np.isfinite(c[inside])) and np.all(np.isnan(c[f < f_on]))
    assert np.all(np.diff(c[inside]) < 0)                      # falls from infinity to 0
    # the phase velocity is a pole of the lossless rail response: |w_R| blows up at kx
    lossless = replace(track, pad_loss=0.0, ballast_loss=0.0)
    fi = 0.5 * (f_on + f_res)
    kx = 2 * np.pi * fi / track_dispersion(track, [fi]).phase_velocity[0, 0]
    eps = np.array([1e-6, 1e-4, 1e-2])
    w = np.abs(track_response(lossless, kx * (1 + eps), 2 * np.pi * fi, 0.0)["rail"])
    np.testing.assert_allclose(w * eps, (w * eps)[0], rtol=2e-2)   # simple pole: |w_R| ~ 1/|kx - k0|


def test_two_rail_track_wave_is_the_heave_pole():
    # two rails: the free wave is the heave one (rails in phase), a pole of the two-rail heave
    # rail response on rigid ground; the per-rail values with whole-track sleeper and ballast
    # (what the single-rail formula would see) give another, wrong branch
    two = load_case(f"{CASES}/two_rail_default.toml").track
    f_on, f_res = track_branch(two)
    assert (f_on, f_res) == track_branch(whole_track(two))
    per_rail = replace(two, rails=1, rail_spacing=None, sleeper_roll_inertia=None)
    assert track_branch(per_rail) != pytest.approx((f_on, f_res), rel=1e-2)
    fi = 0.5 * (f_on + f_res)
    kx = 2 * np.pi * fi / track_dispersion(two, [fi]).phase_velocity[0, 0]
    lossless = replace(two, pad_loss=0.0, ballast_loss=0.0)
    eps = np.array([1e-6, 1e-4, 1e-2])
    w = np.abs(two_rail_modes(lossless, kx * (1 + eps), 2 * np.pi * fi, 0.0, 0.0)["rail"])
    np.testing.assert_allclose(w * eps, (w * eps)[0], rtol=2e-2)   # simple pole at kx


def test_track_without_sleepers_is_the_winkler_beam():
    track = replace(load_case(f"{CASES}/seed_4_2_track_K1e-9.toml").track, sleeper_mass=0.0, ballast_mass=0.0)
    f_on, f_end = track_branch(track)
    assert f_end == np.inf
    f = np.geomspace(f_on * 1.0001, 50 * f_on, 20001)
    c = track_dispersion(track, f).phase_velocity[:, 0]
    # min over f of the phase velocity = (4 k EI / m^2)^(1/4); grid resolution 2e-4 in f -> < 1e-6 in c
    np.testing.assert_allclose(np.nanmin(c), track.critical_speed_winkler(), rtol=1e-6)


def test_layer_on_rigid_base():
    """One elastic layer on a rigid base: no surface wave below the first thickness resonance
    f_1 = c_S / 4H (the lowest cut-off, kr -> 0 with c -> infinity), and the fundamental tends to
    the layer's Rayleigh speed when the wavelength is short against H."""
    from poro_model.ground.layers import Rigid

    med, H = _medium(400.0, 200.0, 1800.0), 10.0
    g = Ground((Layer(med, H),), Rigid())
    f1 = med.shear_speed / (4 * H)
    c = ground_dispersion(g, [0.99 * f1, 1.01 * f1], c_max=2e4).phase_velocity[:, 0]
    assert np.isnan(c[0]) and c[1] > 5 * med.shear_speed     # 1 % above the cut-off: c ~ 2500 m/s
    c = ground_dispersion(g, [400.0]).phase_velocity[:, 0]   # default c_max: the layer's P speed
    # at f H / c_S = 20 the rigid base is felt only through exp(-2 kr H) ~ 1e-100
    np.testing.assert_allclose(c[0], med.rayleigh_speed(), rtol=1e-9)
